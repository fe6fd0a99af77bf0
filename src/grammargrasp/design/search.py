"""``grammargrasp design``: the masked AE3 proposes a fingertip for a part, the explorer refines it.

1. **Start.** The learnt start of the part with the reference pad (:data:`START_FINGERTIP`, the
   grasp head's best-scored grasp proposal on the exact mesh, no episode run) gives a pose p0. The
   masked AE3 encodes the part and p0 with the fingertip slots F_G hidden behind its mask token:
   ``z_C0 = E([z_T, MASK, F_p(p0)])``; ``z_C0`` is anchored so that it decodes to p0 (the latent
   agent's pose anchor). Decoded, ``z_C0`` is AE3's proposal: a fingertip and p0.
2. **Exploration.** The project's explorers (PoWER by default, CMA-ES) search a perturbation
   ``delta`` of ``z_C0``, with the latent agent's spread (matched to the pose agent's in pose space).
   Each candidate ``z_C0 + delta`` is decoded by AE3 then AE2 to fingertip voxels and a pose, so
   both the fingertip slots and the pose slots of z_GT change.
3. **Simulation.** The decoded voxels are fitted to the pad mount (:func:`.geometry.fit_to_mount`)
   and become the pad's collision boxes, mirrored on both fingers: the path a dataset design takes
   (``sim.hand.fingertip_from_voxels``). The candidate is scored by the robust objective
   (:mod:`.objective`), one episode per condition.

The first candidate is the proposal itself (``delta = 0``); the best candidate is the one of highest
objective (the first of equals). Same seed, same candidates and outcomes, bit for bit.

**Starts** (``DesignConfig.starts``). ``proposal`` (the default): the search starts at the proposal.
``families``: the first candidates are the proposal and each of the 8 families' reference pads
(those that encode differently: 6 at 16^3) encoded by AE3 beside the part, at that pad's own learnt
start pose (``z_C = E([z_T, F_G(family),
F_p(p0_family)])``, anchored to that pose); the explorer then starts at the best of them, with the
spread matched there. The candidates stay designs: each is decoded from z_C to voxels and fitted to
the mount like any other. The starts count against the budget (7 of the default 40 at 16^3).
``both``: the same starts, then the explorer sets out twice, from the proposal and from the best of the
families' encodings, with half of the rest of the budget each.

``DesignConfig()`` is the plain search (40 candidates from the proposal), the unit of ``design-compare``'s
baselines; the ``design`` command runs ``registry.DESIGN_BUDGET`` candidates from ``registry.DESIGN_START``
by default, the setting its comparison measured.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..environment import Environment
from ..errors import InputError
from ..fingertips import DEFAULT_FRICTION, Fingertip, default_fingertip
from ..io import TargetSample
from ..registry import DESIGN_STARTS
from ..sim import DEFAULT_CONFIG, SimTarget
from ..sim.hand import FingertipGeometry, fingertip_from_voxels
from .geometry import fit_to_mount
from .objective import CONDITIONS, RobustObjective, RobustScore

log = logging.getLogger(__name__)

START_FINGERTIP = "flat"
"""The reference pad whose learnt start gives the pose the masked AE3 proposes a fingertip for."""
PAD_FRICTION = DEFAULT_FRICTION
"""Friction coefficient of a printed pad (the fingertip dataset's default material, 0.8). The comparison
gives the families and the random dataset design the same value: it compares shapes."""


@dataclass(frozen=True)
class DesignConfig:
    """Settings of one design search."""

    budget: int = 40
    """Candidates to simulate, the proposal included; each costs one episode per condition."""
    explorer: str = "power"
    """Explorer over the perturbation of z_C: power (episodic PoWER) or cmaes."""
    seed: int = 0
    """Seed of the explorer's draws."""
    conditions: tuple[str, ...] = tuple(CONDITIONS)
    """The robust objective's conditions (names of ``objective.CONDITIONS``)."""
    pad_friction: float = PAD_FRICTION
    """Friction coefficient of the pad material at the reference environment."""
    starts: str = "proposal"
    """Where the search starts (module docstring, "Starts"): "proposal", "families" or "both"."""

    def __post_init__(self) -> None:
        if self.starts not in DESIGN_STARTS:
            raise InputError(f"unknown start {self.starts!r}: choose one of {', '.join(DESIGN_STARTS)}")
        if self.budget < 1:
            raise InputError(f"--budget must be >= 1 candidate, got {self.budget}")
        if self.explorer not in ("power", "power_paper", "cmaes"):
            raise InputError(f"unknown explorer {self.explorer!r}: choose power or cmaes")
        if not 0 < self.pad_friction <= 5:
            raise InputError(f"pad friction must be in (0, 5], got {self.pad_friction}")


@dataclass
class Candidate:
    """One simulated candidate."""

    index: int
    pose: np.ndarray
    occupancy: np.ndarray | None
    score: RobustScore


@dataclass
class SearchResult:
    """What a search found; ``best`` is the candidate of highest objective (the first of equals)."""

    best: Candidate
    first: Candidate
    """The first candidate: the proposal (design) or the start pose (a fixed pad)."""
    candidates: int
    episodes: int
    wall_time_s: float
    start_pose: np.ndarray
    objectives: list[float] = field(default_factory=list)
    start: str = "proposal"
    """Which start the explorer set out from (the best of the starts; "proposal" or a family's name)."""

    def summary(self) -> dict:
        """Flat JSON-ready figures."""
        b, f = self.best.score, self.first.score
        return {"objective": b.objective, "success_rate": b.success_rate, "holding_force_N": b.holding_force_N,
                "force_score": b.force_score, "best_candidate": self.best.index,
                "best_pose": [float(v) for v in self.best.pose], "conditions": b.conditions,
                "first_objective": f.objective, "first_success_rate": f.success_rate,
                "first_holding_force_N": f.holding_force_N, "candidates": self.candidates,
                "episodes": self.episodes, "wall_time_s": self.wall_time_s,
                "start_pose": [float(v) for v in self.start_pose], "start": self.start}


NO_PAD = RobustScore(0.0, 0.0, DEFAULT_CONFIG.grip_force, 0.0, {"all": {"success": False, "failure_reason": "no_pad"}})
"""The score of a candidate whose decoded fingertip has no cell on the mount (nothing simulated)."""


def _search(propose: Callable[[np.ndarray], list[tuple[FingertipGeometry | None, np.ndarray, np.ndarray | None]]],
            objective: RobustObjective, mean: np.ndarray, std: np.ndarray, config: DesignConfig,
            log_path: str | Path | None, progress: bool, desc: str, starts: np.ndarray | None = None,
            std_at: Callable[[np.ndarray], np.ndarray] | None = None, both: bool = False
            ) -> tuple[Candidate, Candidate, int, list[float], list[int]]:
    """The loop: the starts first (default: the mean alone), then the explorer's batches from the best
    start (first of equals), with ``std_at(that start)`` as its spread where given, else ``std``. With
    ``both`` (and more than one start) the explorer sets out twice, first from the first start (the
    proposal), then from the best of the others, each with half of what the starts leave of the budget
    (the first gets the odd candidate); -> (best, first, candidates, objectives, indices of the starts the
    explorer set out from)."""
    from tqdm import tqdm

    from ..explore.loop import EXPLORERS
    from ..output import write_text

    starts = mean[None] if starts is None else np.asarray(starts, dtype=np.float64)
    rng = np.random.default_rng(np.random.SeedSequence(config.seed))
    best = first = None
    best_pad: FingertipGeometry | None = None
    objectives: list[float] = []
    lines: list[str] = []
    bar = tqdm(total=config.budget, desc=desc, unit="cand", disable=not progress, leave=False)
    batch = 0

    def run(params: np.ndarray) -> list[float]:
        nonlocal best, first, best_pad
        scores = []
        for pad, pose, occ in propose(params):
            s = NO_PAD if pad is None else objective.score(pad, pose)
            c = Candidate(len(objectives), pose, occ, s)
            objectives.append(s.objective)
            scores.append(s.objective)
            if best is None or s.objective > best.score.objective:
                best, best_pad = c, pad
            first = first or c
            lines.append(json.dumps({"candidate": c.index, "batch": batch, "pose": [float(v) for v in pose],
                                     "pad_cells": None if occ is None else int(occ.sum()), **s.to_dict()}))
            bar.update(1)
        return scores

    run(starts[: config.budget])
    batch = 1
    scored = objectives[: len(starts)]
    if both and len(scored) > 1:
        chosen = [0, 1 + int(np.argmax(scored[1:]))]
    else:
        chosen = [int(np.argmax(scored))]
    left = config.budget - len(objectives)
    ends = [config.budget - left // len(chosen) * (len(chosen) - 1 - k) for k in range(len(chosen))]
    for k, end in zip(chosen, ends, strict=True):
        explorer = EXPLORERS[config.explorer](starts[k], std if std_at is None else std_at(starts[k]))
        while len(objectives) < end:
            params = explorer.ask(rng)[: end - len(objectives)]
            scores = run(params)
            if len(params) == explorer.batch_size:
                explorer.tell(params, np.array(scores))
            batch += 1
    bar.close()
    if log_path is not None:
        write_text(log_path, "\n".join(lines) + "\n")
    assert best is not None and first is not None
    if best_pad is not None:  # the best's figures under every condition in full (the search needed its worst)
        best = Candidate(best.index, best.pose, best.occupancy, _in_full(objective, best_pad, best))
    return best, first, len(objectives), objectives, chosen


def _in_full(objective: RobustObjective, pad: FingertipGeometry, best: Candidate) -> RobustScore:
    """``best``'s score with every episode run in full, not counted among the search's episodes. Equal to the
    search's but for per-condition figures, unless a stopped decay would have gone unstable (a warning)."""
    episodes = objective.episodes
    full = objective.score(pad, best.pose, full=True)
    objective.episodes = episodes
    if full.objective != best.score.objective:
        log.warning("candidate %d: objective %.6g in full against %.6g with the decays stopped early (an "
                    "instability in a stopped decay); reporting the full one", best.index, full.objective,
                    best.score.objective)
    return full


def _pads(friction: float) -> Callable[[np.ndarray], FingertipGeometry | None]:
    """Decoded probabilities -> the fitted pad's geometry, one object per distinct occupancy (so that
    the objective's compiled scenes are reused when a design repeats)."""
    cache: dict[bytes, FingertipGeometry | None] = {}

    def pad(occ: np.ndarray) -> FingertipGeometry | None:
        key = np.packbits(occ).tobytes()
        if key not in cache:
            cache[key] = fingertip_from_voxels(occ, friction, "designed") if occ.any() else None
        return cache[key]

    return pad


def design_start(grammarizer, sample: TargetSample, environment: Environment) -> tuple[np.ndarray, np.ndarray]:
    """(z_C0 anchored, p0): step 1 of the module docstring."""
    from ..experiments import learnt_start, pose_anchor
    from ..sim import GraspEvaluator

    require_masked(grammarizer)
    _check_grid(grammarizer, sample)
    ref = default_fingertip(START_FINGERTIP)
    with GraspEvaluator(SimTarget.from_sample(sample), ref, environment, backend="serial") as ev:
        p0 = learnt_start(grammarizer, sample, ref, environment.vector, ev.starts_in_collision)[0]
    z0 = grammarizer.encode_without_fingertip(sample.voxels[None].astype(np.uint8), sample.physical[None],
                                              environment.vector[None], p0[None])[0]
    return pose_anchor(grammarizer, np.asarray(z0, dtype=np.float64), p0), p0


def require_masked(grammarizer) -> None:
    """A clear error (InputError) for weights with no mask token, which cannot propose a fingertip."""
    if not getattr(grammarizer, "masked", False):
        raise InputError("design needs a masked AE3 (a mask token over the fingertip slots): use --weights "
                         "masked-frozen or train one with `grammargrasp train ae3 --grasps ... --mask`")


def _check_grid(grammarizer, sample: TargetSample) -> None:
    n_t = grammarizer.ae1.config.grid_n
    if sample.voxels.shape[0] != n_t:
        raise InputError(f"the weights are for a {n_t}^3 target grid, the part is voxelized at "
                         f"{sample.voxels.shape[0]}^3: import it with --grid {n_t}")


def design_part(sample: TargetSample, grammarizer, environment: Environment | None = None,
                config: DesignConfig = DesignConfig(), log_path: str | Path | None = None,
                progress: bool = True) -> SearchResult:
    """Design a fingertip for ``sample`` (module docstring); every candidate simulated on the true part."""
    from ..experiments import check_graspable, matched_latent_std
    from ..explore import finalize_poses
    from ..explore.spaces import PoseSpaceConfig

    t0 = time.perf_counter()
    check_graspable(sample)
    env = environment or Environment.from_vector(sample.environment)
    z0, p0 = design_start(grammarizer, sample, env)
    std = matched_latent_std(grammarizer.decode_pose, z0)
    labels, starts = ["proposal"], [np.zeros(len(z0))]
    if config.starts in ("families", "both"):
        for name, z in family_starts(grammarizer, sample, env, config.pad_friction):
            labels.append(name)
            starts.append(z - z0)
    objective = RobustObjective(SimTarget.from_sample(sample), env, config.conditions, max_pads=8)
    pad_of = _pads(config.pad_friction)
    workspace = PoseSpaceConfig().workspace

    def propose(delta: np.ndarray):
        prob, poses = grammarizer.decode_fingertip(z0[None] + delta)
        poses = finalize_poses(np.asarray(poses, dtype=np.float64), workspace)
        out = []
        for pr, pose in zip(prob, poses, strict=True):
            occ = fit_to_mount(pr)
            out.append((pad_of(occ), pose, occ))
        return out

    def std_at(delta: np.ndarray) -> np.ndarray:
        return np.full(len(z0), std if not delta.any() else matched_latent_std(grammarizer.decode_pose, z0 + delta))

    best, first, n, objs, chosen = _search(propose, objective, np.zeros(len(z0)), np.full(len(z0), std), config,
                                           log_path, progress, "design", np.stack(starts), std_at,
                                           both=config.starts == "both")
    return SearchResult(best, first, n, objective.episodes, time.perf_counter() - t0, p0, objs,
                        "+".join(labels[k] for k in chosen))


def family_starts(grammarizer, sample: TargetSample, environment: Environment,
                  pad_friction: float = PAD_FRICTION) -> list[tuple[str, np.ndarray]]:
    """(family name, z_C) for the 8 families' reference pads: each encoded beside the part at that pad's
    learnt start pose, and anchored to it (module docstring, "Starts"); no episode is run. A family whose
    z_C equals an earlier one's is left out (at 16^3 `ridged` and `knurled` voxelize exactly as `flat`: their
    ridges are finer than a cell), since it would only repeat that candidate."""
    from dataclasses import replace

    from ..experiments import encode_task, learnt_start, pose_anchor
    from ..fingertips import FAMILY_NAMES
    from ..sim import GraspEvaluator

    target = SimTarget.from_sample(sample)
    out = []
    for name in FAMILY_NAMES:
        tip = replace(default_fingertip(name), friction=pad_friction)
        with GraspEvaluator(target, tip, environment, backend="serial") as ev:
            p0 = learnt_start(grammarizer, sample, tip, environment.vector, ev.starts_in_collision)[0]
        z = pose_anchor(grammarizer, encode_task(grammarizer, sample, tip, environment.vector, p0)[0], p0)
        if not any(np.array_equal(z, seen) for _, seen in out):
            out.append((name, z))
    return out


def explore_pad(sample: TargetSample, tip: Fingertip, grammarizer, environment: Environment | None = None,
                config: DesignConfig = DesignConfig(), log_path: str | Path | None = None,
                progress: bool = True, label: str = "pad") -> SearchResult:
    """The baseline of the comparison: a fixed pad (``tip``, at ``config.pad_friction``), its pose explored
    with the same explorer, budget and robust objective, from the learnt start of that pad, relative to
    it (the pose agent's spread)."""
    from dataclasses import replace

    from ..experiments import check_graspable, learnt_start
    from ..explore.spaces import ReanchoredPoseSpace
    from ..sim import GraspEvaluator
    from ..sim.hand import fingertip_geometry

    t0 = time.perf_counter()
    check_graspable(sample)
    _check_grid(grammarizer, sample)
    env = environment or Environment.from_vector(sample.environment)
    tip = replace(tip, friction=config.pad_friction)
    target = SimTarget.from_sample(sample)
    with GraspEvaluator(target, tip, env, backend="serial") as ev:
        p0 = learnt_start(grammarizer, sample, tip, env.vector, ev.starts_in_collision)[0]
    space = ReanchoredPoseSpace(p0)
    pad = fingertip_geometry(tip)
    occ = tip.voxels(16)
    objective = RobustObjective(target, env, config.conditions)

    def propose(params: np.ndarray):
        return [(pad, pose, occ) for pose in space.to_poses(params).poses]

    best, first, n, objs, _ = _search(propose, objective, space.initial_mean(), space.initial_std(), config,
                                      log_path, progress, label)
    return SearchResult(best, first, n, objective.episodes, time.perf_counter() - t0, p0, objs)


def config_dict(config: DesignConfig) -> dict:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(config).items()}
