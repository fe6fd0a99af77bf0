"""The exploration loop: ask a batch, map it to poses, run the episodes, reward them, tell the explorer.

:func:`run` writes one JSONL line per episode (``LOG_KEYS``) and, after every batch, the whole state
(explorer, bit-generator, stop window, log length) as JSON to ``LOG.state.json`` by write-then-rename;
``LOG.meta.json`` describes the run (space, explorer start, budget, seed, reward and stop settings,
library versions, git revision).
``resume=True`` truncates the log to the length the state records (dropping lines of a batch that
was cut short) and continues; the log and the final explorer state are then bit-identical to an
uninterrupted run with the same seed. Wall time is kept in the state, never in the log, so equal seeds
give equal logs (the outcome's own ``wall_time_s`` is dropped from the logged outcome for that reason).

Budget accounting: the budget counts episodes (one objective call per pose). Batches are whole,
except the last, which is cut to the budget and then not told (the run is over). With a stop rule
the run ends after the batch in which eq. (28) first holds; ``reached_at`` is the episode count at
which it held, the episodes after it in that batch are run and logged but not counted.
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from ..errors import InputError
from ..output import provenance, write_json
from .base import Explorer, Objective, SearchSpace, as_float_list, rng_from_state, rng_state
from .cmaes import CMAES, CMAESConfig
from .power import PoWER, PoWERConfig
from .reward import RewardConfig, StopConfig, StopRule, compute_rewards

log = logging.getLogger(__name__)

STATE_FORMAT_VERSION = 1
LOG_KEYS = ("episode", "batch", "params", "pose", "outcome", "success", "reward", "reward_parts",
            "policy_mean", "policy_std")
VOLATILE_OUTCOME_KEYS = ("wall_time_s",)
DEFAULT_REWARD = RewardConfig()
DEFAULT_STOP = StopConfig()

EXPLORERS: dict[str, Callable[[np.ndarray, np.ndarray], Explorer]] = {
    "power": lambda mean, std: PoWER(mean, std, PoWERConfig(rule="episodic")),
    "power_paper": lambda mean, std: PoWER(mean, std, PoWERConfig(rule="paper")),
    "cmaes": lambda mean, std: CMAES(mean, std, CMAESConfig()),
}
"""Explorers with their default settings by name: ``EXPLORERS[name](mean, std)``."""


def make_explorer(name: str, space: SearchSpace, config: PoWERConfig | CMAESConfig | None = None) -> Explorer:
    """An explorer started at the space's initial mean and spread (``config`` overrides the defaults)."""
    if name not in EXPLORERS:
        raise InputError(f"unknown explorer {name!r}: choose one of {', '.join(EXPLORERS)}")
    mean, std = space.initial_mean(), space.initial_std()
    if config is None:
        return EXPLORERS[name](mean, std)
    if isinstance(config, PoWERConfig) and name.startswith("power"):
        return PoWER(mean, std, config)
    if isinstance(config, CMAESConfig) and name == "cmaes":
        return CMAES(mean, std, config)
    raise InputError(f"explorer {name!r} does not take a {type(config).__name__}")


@dataclass
class RunResult:
    """What one :func:`run` did."""

    episodes: int
    """Episodes executed."""
    reached_at: int | None
    """1-based episode count at which eq. (28) first held; None if it never did (censored at the budget)."""
    successes: list[bool] = field(default_factory=list)
    """Success of every episode, in order."""
    rewards: list[float] = field(default_factory=list)
    """Eq. (23) reward of every episode, in order."""
    first_batch_success: float = float("nan")
    """Success rate of the first batch (the zero-shot rate right after a task change)."""
    wall_time_s: float = 0.0
    """Wall time spent in batches, s (summed over resumed pieces)."""
    wall_time_to_reach_s: float | None = None
    """Wall time until the end of the batch in which eq. (28) first held, s."""
    first_batch_spread_mm: float = float("nan")
    """Spread of the first batch's executed positions: per-axis standard deviation, mean over x, y, z, mm."""
    first_batch_spread_deg: float = float("nan")
    """Spread of the first batch's executed rotations: RMS angle from their mean rotation, degrees."""

    @property
    def reached(self) -> bool:
        return self.reached_at is not None


def pose_spread(poses: np.ndarray) -> tuple[float, float]:
    """(mm, deg): the per-axis position std (mean over axes) and the RMS angle of the rotations from their
    chordal mean (the leading eigenvector of sum q q^T, so q and -q count as one rotation)."""
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 7)
    if len(p) < 2:
        return float("nan"), float("nan")
    q = p[:, 3:] / np.linalg.norm(p[:, 3:], axis=1, keepdims=True)
    mean_q = np.linalg.eigh(q.T @ q)[1][:, -1]
    angle = 2 * np.arccos(np.clip(np.abs(q @ mean_q), 0.0, 1.0))
    return float(p[:, :3].std(axis=0).mean() * 1000), float(np.degrees(np.sqrt(np.mean(angle**2))))


def _make_rng(seed: int | np.random.SeedSequence | np.random.Generator) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        return np.random.default_rng(np.random.SeedSequence(int(seed)))
    if isinstance(seed, np.random.SeedSequence):
        return np.random.default_rng(seed)
    raise InputError(f"seed must be an int, a SeedSequence or a Generator, got {type(seed).__name__}")


def state_path(log_path: str | Path) -> Path:
    """Where :func:`run` keeps the resumable state of the log at ``log_path``."""
    p = Path(log_path)
    return p.with_name(p.name + ".state.json")


def meta_path(log_path: str | Path) -> Path:
    """The sidecar that describes the run logged at ``log_path`` (config, seed, versions, git revision)."""
    p = Path(log_path)
    return p.with_name(p.name + ".meta.json")


def _seed_description(seed: int | np.random.SeedSequence | np.random.Generator) -> Any:
    if isinstance(seed, np.random.SeedSequence):
        return {"entropy": seed.entropy, "spawn_key": list(seed.spawn_key)}
    if isinstance(seed, np.random.Generator):
        return {"generator_state": rng_state(seed)}
    return int(seed)


def _write_meta(path: Path, space: SearchSpace, explorer: Explorer, budget: int, seed: Any, reward: RewardConfig,
                stop: StopConfig | None) -> None:
    meta = {"format_version": STATE_FORMAT_VERSION, "space": space.name, "dim": space.dim,
            "explorer": explorer.name, "explorer_start": explorer.state_dict(), "budget": budget,
            "seed": _seed_description(seed), "reward": asdict(reward), "stop": None if stop is None else asdict(stop),
            **provenance()}
    write_json(path, meta, indent=2, sort_keys=True, newline=True, default=_json_default)


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def run(objective: Objective, space: SearchSpace, explorer: Explorer, budget: int,
        seed: int | np.random.SeedSequence | np.random.Generator, log_path: str | Path | None = None, *,
        resume: bool = False, reward: RewardConfig = DEFAULT_REWARD, stop: StopConfig | None = DEFAULT_STOP,
        progress: bool = True) -> RunResult:
    """Explore ``space`` with ``explorer`` on ``objective`` for at most ``budget`` episodes (module docstring).

    ``stop=None`` runs the whole budget. ``explorer`` is updated in place. Without ``log_path`` nothing is
    written and nothing can be resumed.
    """
    if budget < 1:
        raise InputError(f"budget must be >= 1 episode, got {budget}")
    rng = _make_rng(seed)
    rule = StopRule(stop or StopConfig())
    result = RunResult(episodes=0, reached_at=None)
    jsonl_bytes, batch = 0, 0
    spath = state_path(log_path) if log_path is not None else None
    if log_path is not None:
        Path(log_path).parent.mkdir(parents=True, exist_ok=True)
    if resume and spath is not None and spath.exists():
        st = json.loads(spath.read_text())
        if st.get("format_version") != STATE_FORMAT_VERSION:
            raise InputError(f"{spath}: state format {st.get('format_version')} is not {STATE_FORMAT_VERSION}")
        explorer.load_state_dict(st["explorer"])
        rng.bit_generator.state = rng_from_state(st["rng"]).bit_generator.state
        rule.load_state_dict(st["stop"])
        jsonl_bytes, batch = int(st["jsonl_bytes"]), int(st["batch"])
        result = RunResult(episodes=int(st["episodes"]), reached_at=st["reached_at"], successes=st["successes"],
                           rewards=st["rewards"], first_batch_success=st["first_batch_success"],
                           wall_time_s=st["wall_time_s"], wall_time_to_reach_s=st["wall_time_to_reach_s"],
                           first_batch_spread_mm=st.get("first_batch_spread_mm", float("nan")),
                           first_batch_spread_deg=st.get("first_batch_spread_deg", float("nan")))
        log.info("resuming %s at episode %d", log_path, result.episodes)
    elif spath is not None and log_path is not None:
        spath.unlink(missing_ok=True)  # a fresh run: an old state must not vouch for the new log
        _write_meta(meta_path(log_path), space, explorer, budget, seed, reward, stop)
    if log_path is not None:
        with open(log_path, "ab") as f:  # create, then cut to what the state vouches for
            f.truncate(jsonl_bytes)
    bar = tqdm(total=budget, initial=result.episodes, disable=not progress, desc=f"explore {space.name}",
               unit="ep", leave=False)
    while result.episodes < budget and not (stop is not None and result.reached):
        t0 = time.perf_counter()
        n = min(explorer.batch_size, budget - result.episodes)
        mean, std = as_float_list(explorer.mean), as_float_list(explorer.std)
        params = explorer.ask(rng)  # (N, dim)
        k = getattr(space, "oversample", 1)
        if k > 1 and space.screens(batch):  # a screened batch: draw k batches, execute the best-scored (no episode)
            pool = np.vstack([params, *(explorer.ask(rng) for _ in range(k - 1))])
            params = pool[space.select(pool, len(params))]
        sample = space.to_poses(params[:n])
        outcomes = list(objective(sample.poses))
        rw = compute_rewards(outcomes, sample, reward)
        if n == explorer.batch_size:
            explorer.tell(params, rw.total)
        lines = []
        for i, o in enumerate(outcomes):
            ep = result.episodes + 1
            success = bool(o.success)
            result.episodes = ep
            result.successes.append(success)
            result.rewards.append(float(rw.total[i]))
            if rule.update(success) and result.reached_at is None and stop is not None:
                result.reached_at = ep
            out = {k: v for k, v in o.to_dict().items() if k not in VOLATILE_OUTCOME_KEYS}
            lines.append(json.dumps({"episode": ep - 1, "batch": batch, "params": as_float_list(params[i]),
                                     "pose": as_float_list(sample.poses[i]), "outcome": out, "success": success,
                                     "reward": float(rw.total[i]), "reward_parts": rw.parts(i),
                                     "policy_mean": mean, "policy_std": std}, default=_json_default))
        if batch == 0:
            result.first_batch_success = float(np.mean([bool(o.success) for o in outcomes]))
            result.first_batch_spread_mm, result.first_batch_spread_deg = pose_spread(sample.poses)
        batch += 1
        result.wall_time_s += time.perf_counter() - t0
        if result.reached and result.wall_time_to_reach_s is None:
            result.wall_time_to_reach_s = result.wall_time_s
        bar.update(n)
        if log_path is not None and spath is not None:
            data = ("\n".join(lines) + "\n").encode()
            with open(log_path, "ab") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            jsonl_bytes += len(data)
            state = {
                "format_version": STATE_FORMAT_VERSION, "explorer": explorer.state_dict(), "rng": rng_state(rng),
                "stop": rule.state_dict(), "jsonl_bytes": jsonl_bytes, "batch": batch, "episodes": result.episodes,
                "reached_at": result.reached_at, "successes": result.successes, "rewards": result.rewards,
                "first_batch_success": result.first_batch_success, "wall_time_s": result.wall_time_s,
                "wall_time_to_reach_s": result.wall_time_to_reach_s, "space": space.name, "budget": budget,
                "first_batch_spread_mm": result.first_batch_spread_mm,
                "first_batch_spread_deg": result.first_batch_spread_deg}
            write_json(spath, state, indent=None, sort_keys=True)  # atomic: it vouches for the log's length
    bar.close()
    return result
