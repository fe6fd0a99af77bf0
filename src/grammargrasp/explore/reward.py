"""The reward of eq. (23) and the stop rule of eq. (28).

``R = f(quality) - alpha P_T - beta P_G``, with ``P_T``, ``P_G`` the reconstruction terms
``|z^_T - z_T|^2`` and ``|z^_G - z_G|^2`` taken in AE3's standardised units as a per-element mean of
squares (:mod:`.spaces`; about 1 at the latent agent's initial spread). ``f`` is picked by name from
:data:`QUALITY_FNS`; the default is the identity on the simulator's quality in [0, 1] (which already
holds the success, stability and force terms). ``alpha = beta = 0.005`` comes from a measurement
(``grammargrasp bench penalty`` on 24 training-split tasks, docs/exploration.md): the largest weight
that keeps the mean penalty within 10 % of the quality's standard deviation over a batch was 0.0073
at the least, 0.026 at the median, so 0.005 keeps the rule on every measured task and reconstruction
never outweighs grasping, as the paper asks. In the pose spaces both terms are zero.

Which episodes the terms are charged on is the search space's (``SpaceSample.penalty_on``). ``every``
is eq. (23) as written. Its flaw shows when no episode has held yet: every quality is 0, the returns
differ only by the penalty, and PoWER's positive shift turns those small differences into the whole
weighting, so each update moves towards the least-perturbed rollouts and the spread narrows on the
start: without a success it falls to 17 % of its initial value in 10 batches and 7 % in 20 (the pose
agent, whose returns are then all equal, keeps 86 %; docs/exploration.md). A start that is a poor grasp
then traps the search. ``success`` charges the terms only on grasps that held, where they rank
feasible grasps by how well they reconstruct the pair; a failed grasp's reward is 0.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from .base import Outcome, SpaceSample

QUALITY_FNS: dict[str, Callable[[np.ndarray, np.ndarray], np.ndarray]] = {
    "identity": lambda quality, success: quality,
    "success_bonus": lambda quality, success: 0.5 * success + 0.5 * quality,
}
"""f(quality) by name: ``f(quality (B,), success (B,) as 0/1) -> (B,)``."""


@dataclass(frozen=True)
class RewardConfig:
    """Weights of eq. (23)."""

    alpha: float = 0.005
    """Weight of the target reconstruction term P_T (standardised units; see the module docstring)."""
    beta: float = 0.005
    """Weight of the gripper reconstruction term P_G (standardised units)."""
    quality_fn: str = "identity"
    """Name of f in QUALITY_FNS: identity (f = quality) or success_bonus (0.5 success + 0.5 quality)."""

    def __post_init__(self) -> None:
        if not (self.alpha >= 0 and self.beta >= 0):
            raise InputError(f"RewardConfig.alpha and beta must be >= 0, got {self.alpha}, {self.beta}")
        if self.quality_fn not in QUALITY_FNS:
            raise InputError(f"RewardConfig.quality_fn {self.quality_fn!r}: choose one of {', '.join(QUALITY_FNS)}")


@dataclass(frozen=True)
class Rewards:
    """Eq. (23) per episode of a batch, with its parts (``total = f_quality - target - gripper``)."""

    total: np.ndarray
    """(B,) R."""
    f_quality: np.ndarray
    """(B,) f(quality)."""
    target_term: np.ndarray
    """(B,) alpha |z^_T - z_T|^2."""
    gripper_term: np.ndarray
    """(B,) beta |z^_G - z_G|^2."""

    def parts(self, i: int) -> dict[str, float]:
        """The parts of episode ``i`` as a JSON-ready dict."""
        return {"f_quality": float(self.f_quality[i]), "target_term": float(self.target_term[i]),
                "gripper_term": float(self.gripper_term[i])}


def compute_rewards(outcomes: Sequence[Outcome], sample: SpaceSample, config: RewardConfig) -> Rewards:
    """Eq. (23) for a batch of outcomes and the space sample that produced their poses."""
    quality = np.array([float(o.quality) for o in outcomes], dtype=np.float64)
    success = np.array([bool(o.success) for o in outcomes], dtype=np.float64)
    if len(quality) != len(sample.poses):
        raise ValueError(f"objective returned {len(quality)} outcomes for {len(sample.poses)} poses")
    f = np.asarray(QUALITY_FNS[config.quality_fn](quality, success), dtype=np.float64)
    t = config.alpha * np.asarray(sample.target_penalty, dtype=np.float64)
    g = config.beta * np.asarray(sample.gripper_penalty, dtype=np.float64)
    if sample.penalty_on == "success":  # a failed grasp has nothing for the terms to rank (module docstring)
        t, g = t * success, g * success
    return Rewards(f - t - g, f, t, g)


@dataclass(frozen=True)
class StopConfig:
    """Eq. (28): stop once the success rate over the last ``window`` episodes reaches ``threshold``."""

    window: int = 20
    """M, episodes in the sliding window (the rule needs a full window)."""
    threshold: float = 0.8
    """R_success, the success rate to reach (the paper's 80%)."""

    def __post_init__(self) -> None:
        if self.window < 1:
            raise InputError(f"StopConfig.window must be >= 1, got {self.window}")
        if not 0 < self.threshold <= 1:
            raise InputError(f"StopConfig.threshold must lie in (0, 1], got {self.threshold}")


class StopRule:
    """Tracks the last M successes episode by episode; :meth:`update` says when eq. (28) first holds."""

    def __init__(self, config: StopConfig) -> None:
        self.config = config
        self.recent: deque[bool] = deque(maxlen=config.window)
        self.reached_at: int | None = None
        """1-based episode count at which the rule first held (None while it has not)."""
        self.count = 0

    @property
    def rate(self) -> float:
        """Success rate of the current window (over fewer episodes while it fills)."""
        return float(np.mean(self.recent)) if self.recent else 0.0

    def update(self, success: bool) -> bool:
        """Add one episode; True if the rule holds after it."""
        self.count += 1
        self.recent.append(bool(success))
        # compare counts, not floats: k / M >= threshold  <=>  k >= threshold * M (up to rounding)
        full = len(self.recent) == self.config.window
        held = full and sum(self.recent) >= self.config.threshold * self.config.window - 1e-9
        if held and self.reached_at is None:
            self.reached_at = self.count
        return held

    def state_dict(self) -> dict[str, Any]:
        return {"recent": list(self.recent), "reached_at": self.reached_at, "count": self.count}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.recent = deque((bool(s) for s in state["recent"]), maxlen=self.config.window)
        self.reached_at = state["reached_at"]
        self.count = int(state["count"])
