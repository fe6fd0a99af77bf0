"""The adaptation protocol (paper, results): learn a task, change the gripper or the target, re-learn.

For each change pair (task A -> task B), each agent and each seed:

1. phase 1: a fresh explorer learns task A until eq. (28) holds (success rate over the last M
   episodes >= R_success) or its budget cap is spent;
2. the task changes: the explorer forgets its reward memory (:meth:`Explorer.on_change`) but keeps
   its policy (mean and spread; ``AdaptConfig.reset_spread`` re-opens the spread instead). The agent's
   space is rebuilt for task B by its ``space_for`` (the latent agents: z_C re-encoded from the new
   pair, the perturbation policy carried over; the pose agent keeps its pose policy in the same pose
   space), or, for an agent with ``space_after``, from what phase 1 learned: the space is re-anchored
   on the learned grasp moved to task B and the policy mean moves to the new anchor;
3. phase 2: episodes are counted from the change until eq. (28) holds again (a fresh window) or the
   cap is spent.

A phase that hits its cap is *censored*: it is recorded with ``reached_at = None`` and the number of
episodes it ran, never as if it had succeeded at the cap. Phase 2 runs even after a censored phase 1
(flagged by ``phase1.reached``). The protocol knows nothing of the simulator: it takes a callable
``objective_for(task)`` and, per agent, ``space_for(task)``; tasks are opaque keys.

Seeds: run (pair i, seed s) draws from ``SeedSequence(s, spawn_key=(i,))``, spawned into one child per
phase; every agent gets the same children, so agents are paired by (pair, seed).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from ..errors import InputError
from .base import Objective, SearchSpace
from .cmaes import CMAESConfig
from .loop import RunResult, make_explorer, run
from .power import PoWERConfig
from .reward import RewardConfig, StopConfig

log = logging.getLogger(__name__)

KINDS = ("gripper", "target")


@dataclass(frozen=True)
class ChangePair:
    """One task change: phase 1 learns ``before``, phase 2 ``after``."""

    name: str
    """Label of the pair (unique within an experiment)."""
    kind: str
    """What changed: gripper (the fingertip) or target."""
    before: Hashable
    """Task key of phase 1, passed to ``objective_for`` and ``space_for`` (e.g. (target id, fingertip id))."""
    after: Hashable
    """Task key of phase 2."""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise InputError(f"ChangePair.kind {self.kind!r}: choose one of {', '.join(KINDS)}")


@dataclass(frozen=True)
class Agent:
    """An explorer family in one search space."""

    name: str
    """Label, e.g. latent or pose."""
    space_for: Callable[[Hashable], SearchSpace]
    """Task -> search space (latent: anchored on the task's z_C; pose: the pose space)."""
    explorer: str = "power"
    """Registry name in EXPLORERS."""
    explorer_config: PoWERConfig | CMAESConfig | None = None
    """Explorer settings; None = the registry's defaults."""
    space_after: Callable[[Hashable, Hashable, SearchSpace, np.ndarray], tuple[SearchSpace, np.ndarray]] | None = None
    """At the change, (task A, task B, phase 1's space, the policy mean) -> (phase 2's space, the mean the
    policy moves to): a space re-anchored on what phase 1 learned. None = ``space_for(task B)``, the
    policy carried over as it is."""


@dataclass(frozen=True)
class AdaptConfig:
    """Budgets and rules of the adaptation protocol."""

    phase1_budget: int = 400
    """Episode cap of phase 1 (learning the first task)."""
    phase2_budget: int = 400
    """Episode cap of phase 2 (after the change)."""
    stop: StopConfig = field(default_factory=StopConfig)
    """Eq. (28): window M and threshold R_success."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """Eq. (23) weights."""
    reset_spread: bool = False
    """At the change, put the policy spread back to its initial value (default: keep the learned one)."""

    def __post_init__(self) -> None:
        if self.phase1_budget < 1 or self.phase2_budget < 1:
            raise InputError("AdaptConfig budgets must be >= 1 episode")


@dataclass
class PhaseRecord:
    """One phase of one run. Everything but the wall times is a function of the seed alone."""

    reached_at: int | None
    """Episodes (counted from the phase start) until eq. (28) held; None = censored at the cap."""
    episodes_run: int
    """Episodes executed in the phase (the cap when censored)."""
    cap: int
    """The phase's episode cap."""
    first_batch_success: float
    """Success rate of the phase's first batch (after the change: the zero-shot success)."""
    successes: list[bool]
    """Per-episode success, in order."""
    spread_mm: float = float("nan")
    """Position spread of the first batch as executed (per-axis std, mean over axes), mm."""
    spread_deg: float = float("nan")
    """Rotation spread of the first batch as executed (RMS angle from the mean rotation), degrees."""
    wall_time_s: float | None = None
    """Wall time of the phase, s (kept in timings.jsonl, not records.jsonl: it varies run to run)."""
    wall_time_to_reach_s: float | None = None
    """Wall time until eq. (28) held (end of that batch), s; None when censored or not timed."""

    @property
    def reached(self) -> bool:
        return self.reached_at is not None

    @classmethod
    def from_result(cls, r: RunResult, cap: int) -> PhaseRecord:
        return cls(r.reached_at, r.episodes, cap, r.first_batch_success, list(r.successes), r.first_batch_spread_mm,
                   r.first_batch_spread_deg, r.wall_time_s, r.wall_time_to_reach_s)

    def to_dict(self) -> dict[str, Any]:
        """The deterministic fields, successes as a compact string of 0/1."""
        return {"reached_at": self.reached_at, "episodes_run": self.episodes_run, "cap": self.cap,
                "first_batch_success": self.first_batch_success, "spread_mm": self.spread_mm,
                "spread_deg": self.spread_deg, "successes": "".join("1" if v else "0" for v in self.successes)}

    @classmethod
    def from_dict(cls, d: dict[str, Any], timing: dict[str, Any] | None = None) -> PhaseRecord:
        succ = d["successes"]
        succ = [c == "1" for c in succ] if isinstance(succ, str) else [bool(v) for v in succ]
        t = timing or {}
        return cls(d["reached_at"], int(d["episodes_run"]), int(d["cap"]), float(d["first_batch_success"]), succ,
                   float(d.get("spread_mm", float("nan"))), float(d.get("spread_deg", float("nan"))),
                   t.get("wall_time_s", d.get("wall_time_s")), t.get("wall_time_to_reach_s",
                                                                    d.get("wall_time_to_reach_s")))


@dataclass
class AdaptRecord:
    """One (agent, pair, seed) run of the protocol."""

    agent: str
    """Agent name."""
    pair: str
    """Change pair name."""
    kind: str
    """gripper or target."""
    seed: int
    """The run's seed."""
    phase1: PhaseRecord
    """Learning the first task."""
    phase2: PhaseRecord
    """Re-learning after the change."""

    @property
    def key(self) -> tuple[str, str, int]:
        return (self.agent, self.pair, self.seed)

    def to_dict(self) -> dict[str, Any]:
        """The record as it goes into records.jsonl: the same bytes for the same seed, whatever ran it."""
        return {"agent": self.agent, "pair": self.pair, "kind": self.kind, "seed": self.seed,
                "phase1": self.phase1.to_dict(), "phase2": self.phase2.to_dict()}

    def timing_dict(self) -> dict[str, Any]:
        """The wall times, as they go into timings.jsonl beside the records."""
        return {"agent": self.agent, "pair": self.pair, "seed": self.seed,
                **{f"phase{i}": {"wall_time_s": p.wall_time_s, "wall_time_to_reach_s": p.wall_time_to_reach_s}
                   for i, p in ((1, self.phase1), (2, self.phase2))}}

    @classmethod
    def from_dict(cls, d: dict[str, Any], timing: dict[str, Any] | None = None) -> AdaptRecord:
        t = timing or {}
        return cls(d["agent"], d["pair"], d["kind"], int(d["seed"]),
                   PhaseRecord.from_dict(d["phase1"], t.get("phase1")),
                   PhaseRecord.from_dict(d["phase2"], t.get("phase2")))


def run_adaptation(pair: ChangePair, pair_index: int, agent: Agent, objective_for: Callable[[Hashable], Objective],
                   seed: int, config: AdaptConfig = AdaptConfig(), log_dir: str | Path | None = None) -> AdaptRecord:
    """Both phases of one (agent, pair, seed) run; see the module docstring."""
    s1, s2 = np.random.SeedSequence(seed, spawn_key=(pair_index,)).spawn(2)
    space1 = agent.space_for(pair.before)
    explorer = make_explorer(agent.explorer, space1, agent.explorer_config)
    logs = [None, None]
    if log_dir is not None:
        d = Path(log_dir) / agent.name / pair.name / f"seed{seed}"
        logs = [d / "phase1.jsonl", d / "phase2.jsonl"]
    kw = {"reward": config.reward, "stop": config.stop, "progress": False}
    r1 = run(objective_for(pair.before), space1, explorer, config.phase1_budget, s1, logs[0], **kw)
    explorer.on_change()
    if config.reset_spread:
        explorer.reset_spread()
    if agent.space_after is None:
        space2 = agent.space_for(pair.after)
    else:
        space2, mean2 = agent.space_after(pair.before, pair.after, space1, explorer.mean)
        explorer.recenter(mean2)
    if space2.dim != space1.dim:
        raise InputError(f"agent {agent.name}: the space changed size at the change ({space1.dim} -> {space2.dim})")
    r2 = run(objective_for(pair.after), space2, explorer, config.phase2_budget, s2, logs[1], **kw)
    return AdaptRecord(agent.name, pair.name, pair.kind, seed, PhaseRecord.from_result(r1, config.phase1_budget),
                       PhaseRecord.from_result(r2, config.phase2_budget))


def run_protocol(pairs: Sequence[ChangePair], agents: Sequence[Agent], objective_for: Callable[[Hashable], Objective],
                 seeds: Sequence[int], config: AdaptConfig = AdaptConfig(), log_dir: str | Path | None = None,
                 progress: bool = True) -> list[AdaptRecord]:
    """Every (pair, seed, agent) run, in that order; written to ``log_dir/records.jsonl`` when given."""
    names = [p.name for p in pairs]
    if len(set(names)) != len(names):
        raise InputError("change pair names must be unique")
    if len({a.name for a in agents}) != len(agents):
        raise InputError("agent names must be unique")
    jobs = [(i, p, s, a) for i, p in enumerate(pairs) for s in seeds for a in agents]
    records = []
    for i, p, s, a in tqdm(jobs, desc="adapt", unit="run", disable=not progress):
        rec = run_adaptation(p, i, a, objective_for, s, config, log_dir)
        log.info("%s %s seed %d: phase1 %s, phase2 %s", a.name, p.name, s, rec.phase1.reached_at, rec.phase2.reached_at)
        records.append(rec)
    if log_dir is not None:
        write_records(Path(log_dir) / "records.jsonl", records)
    return records


def timings_path(records_path: str | Path) -> Path:
    """Where the wall times of the records at ``records_path`` are kept (``timings.jsonl`` beside them)."""
    return Path(records_path).with_name("timings.jsonl")


def record_line(r: AdaptRecord) -> str:
    return json.dumps(r.to_dict(), sort_keys=True) + "\n"


def timing_line(r: AdaptRecord) -> str:
    return json.dumps(r.timing_dict(), sort_keys=True) + "\n"


def write_records(path: str | Path, records: Sequence[AdaptRecord]) -> None:
    """One JSON line per record, in the given order, written atomically; the wall times go to timings.jsonl."""
    from ..output import write_text

    for target, line in ((Path(path), record_line), (timings_path(path), timing_line)):
        write_text(target, "".join(line(r) for r in records))


def read_records(path: str | Path, strict: bool = True) -> list[AdaptRecord]:
    """The records of :func:`write_records`, with the wall times of timings.jsonl where it has them.

    ``strict=False`` stops at the first line that does not parse (a line cut by a kill) instead of raising.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such records file: give the records.jsonl of an adapt run")
    timings = {}
    tp = timings_path(path)
    if tp.is_file():
        for line in tp.read_text().splitlines():
            try:
                t = json.loads(line)
                timings[(t["agent"], t["pair"], int(t["seed"]))] = t
            except (ValueError, KeyError, TypeError):
                break
    out = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            d = json.loads(line)
            out.append(AdaptRecord.from_dict(d, timings.get((d["agent"], d["pair"], int(d["seed"])))))
        except (ValueError, KeyError, TypeError) as exc:
            if strict:
                raise InputError(f"{path}, line {n}: not an adaptation record ({exc})") from None
            break
    return out
