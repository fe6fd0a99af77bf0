"""Exploration (paper section III.D, eq. 19-28): search spaces, reward, PoWER and CMA-ES, the loop.

See docs/exploration.md. The simulator and the Grammarizer plug in through the Protocols of
:mod:`.base` (Outcome, Objective) and :mod:`.spaces` (PoseDecoder, LatentPenalty).
"""

from .adapt import AdaptConfig, AdaptRecord, Agent, ChangePair, PhaseRecord, run_adaptation, run_protocol
from .base import PENALTY_ON, Explorer, Objective, Outcome, SearchSpace, SpaceSample, pose_seed
from .cmaes import CMAES, CMAESConfig
from .loop import EXPLORERS, RunResult, make_explorer, meta_path, run, state_path
from .power import PoWER, PoWERConfig
from .reward import QUALITY_FNS, RewardConfig, Rewards, StopConfig, StopRule, compute_rewards
from .spaces import (
    SPACES,
    LatentPenalty,
    LatentSpace,
    LatentSpaceConfig,
    PoseDecoder,
    PoseSpace,
    PoseSpaceConfig,
    ReanchoredPoseSpace,
    finalize_poses,
    grammarizer_callables,
    grammarizer_screen,
)
from .stats import plot_curves, rolling_success
from .survival import Interval, cluster_bootstrap_improvement, plot_km, rmst, summarize

__all__ = [
    "AdaptConfig", "AdaptRecord", "Agent", "CMAES", "CMAESConfig", "ChangePair", "EXPLORERS", "Explorer",
    "Interval", "LatentPenalty", "LatentSpace", "LatentSpaceConfig", "Objective", "Outcome", "PENALTY_ON",
    "PhaseRecord",
    "PoWER", "PoWERConfig", "PoseDecoder", "PoseSpace", "PoseSpaceConfig", "QUALITY_FNS", "ReanchoredPoseSpace",
    "RewardConfig", "Rewards", "RunResult", "SPACES", "SearchSpace", "SpaceSample", "StopConfig", "StopRule",
    "cluster_bootstrap_improvement", "compute_rewards", "finalize_poses", "grammarizer_callables", "grammarizer_screen",
    "make_explorer", "meta_path", "plot_curves", "plot_km", "pose_seed", "rmst", "rolling_success", "run",
    "run_adaptation", "run_protocol", "state_path", "summarize",
]
