"""The simulated grasp dataset (`grammargrasp data grasps`): candidates on (target, fingertip) pairs, run in MuJoCo.

A unit is one pair. Pair ``i`` draws, from its own child seed ``SeedSequence(seed, spawn_key=(i,))``:
its split (train / val / test, in the proportions of the autoencoders' split), a target sample and a
fingertip design from that split's pools (the parts and designs ``split_by_group`` assigns to it, so
test parts and designs never feed training), then its candidate poses (:mod:`.sampler`). Every
candidate is executed on the pair's exact geometry under the environment stored with the target
sample, and its outcome is stored. A pair the hand cannot open around in any direction is recorded
with ``graspable = False`` and no candidates, never dropped. Chunks of pairs run on processes or Ray
(:func:`..dataset.generate`): the same bytes for any worker count, resumable after a kill.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..output import config_json
from ..registry import SPLITS
from .sampler import SAMPLERS, SamplerConfig, propose

SPLIT_CODES = SPLITS
FAILURES = ("", "start_in_collision", "missed", "not_lifted", "dropped", "unstable")
"""Failure reasons by code ("" = held); unknown reasons raise, so a new one cannot be stored silently."""
OUTCOME_FLOATS = ("quality", "quality_success", "quality_stability", "quality_force", "least_holding_force_N",
                  "lifted_height_m", "slip_mm", "rotation_deg", "peak_penetration_mm")


@dataclass(frozen=True)
class GraspDataConfig:
    """What `data grasps` builds; every field goes into the file's config attribute."""

    targets: str
    """Target dataset (.h5), absolute path."""
    fingertips: str
    """Fingertip dataset (.h5), absolute path."""
    pairs: int = 4000
    """(target sample, fingertip design) pairs."""
    candidates: int = 64
    """Candidate poses per pair."""
    split_seed: int = 0
    """The autoencoders' split seed (TrainConfig.split_seed)."""
    val_fraction: float = 0.1
    """The autoencoders' validation share (of parts and of designs)."""
    test_fraction: float = 0.1
    """The autoencoders' test share."""
    sampler: SamplerConfig = field(default_factory=SamplerConfig)
    """How candidates are proposed."""
    variants: int = 8
    """Approach directions (yaws) tried per antipodal / top-down candidate for a collision-free start."""

    def __post_init__(self) -> None:
        if self.variants <= 0:
            raise InputError(f"variants must be positive, got {self.variants}")
        if self.pairs <= 0 or self.candidates <= 0:
            raise InputError(f"--pairs and --candidates must be positive, got {self.pairs} and {self.candidates}")
        if not (0 < self.val_fraction and 0 <= self.test_fraction and self.val_fraction + self.test_fraction < 1):
            raise InputError("val_fraction must be > 0, test_fraction >= 0 and their sum < 1")

    def to_json(self) -> dict:
        return config_json(self)

    @classmethod
    def from_json(cls, d: dict) -> GraspDataConfig:
        s = {k: tuple(v) if isinstance(v, list) else v for k, v in d["sampler"].items()}
        return cls(**{**d, "sampler": SamplerConfig(**s)})


_POOLS: dict[tuple, dict[str, tuple[np.ndarray, np.ndarray]]] = {}


def split_pools(cfg: GraspDataConfig) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per split: (target sample indices, fingertip design indices), as the autoencoders split them."""
    from ..adaptation import task_pools

    key = (cfg.targets, cfg.fingertips, cfg.split_seed, cfg.val_fraction, cfg.test_fraction)
    if key not in _POOLS:
        training = {"split_seed": cfg.split_seed, "val_fraction": cfg.val_fraction,
                    "test_fraction": cfg.test_fraction}
        _POOLS[key] = {s: task_pools(cfg.targets, cfg.fingertips, training, s) for s in SPLIT_CODES}
    return _POOLS[key]


def _pair(cfg: GraspDataConfig, rng: np.random.Generator) -> tuple[int, int, int]:
    """(split code, target sample, fingertip design) of one pair."""
    pools = split_pools(cfg)
    shares = np.array([1 - cfg.val_fraction - cfg.test_fraction, cfg.val_fraction, cfg.test_fraction])
    split = int(rng.choice(3, p=shares / shares.sum()))
    targets, tips = pools[SPLIT_CODES[split]]
    return split, int(rng.choice(targets)), int(rng.choice(tips))


def grasp_chunk(config: dict, start: int, stop: int, seed: int) -> dict[str, np.ndarray]:
    """Pairs ``start..stop-1``: their draws and every candidate's outcome (the generate() chunk function)."""
    from ..dataset import unit_rng
    from ..environment import Environment
    from ..experiments import min_width
    from ..fingertips import load_fingertip
    from ..io import read_target
    from ..sim import GraspEvaluator, SimTarget
    from ..sim.hand import HAND_OPENING
    from ..targets import PHYS_COM

    cfg = GraspDataConfig.from_json(config)
    pairs: dict[str, list] = {k: [] for k in ("pair", "split", "target", "fingertip", "class_id", "family",
                                              "graspable", "min_width_m", "n_candidates")}
    cand: dict[str, list] = {k: [] for k in ("pair", "pose", "sampler", "success", "failure", "unstable",
                                             "environment", *OUTCOME_FLOATS)}
    for i in range(start, stop):
        rng = unit_rng(seed, i)
        split, t, g = _pair(cfg, rng)
        sample = read_target(cfg.targets, t)
        tip = load_fingertip(cfg.fingertips, g)
        width = min_width(sample.mesh)
        graspable = width <= HAND_OPENING
        n = cfg.candidates if graspable else 0
        for k, v in zip(pairs, (i, split, t, g, sample.label, tip.family_index, graspable, width, n), strict=True):
            pairs[k].append(v)
        if not graspable:
            continue
        env = Environment.from_vector(sample.environment)
        with GraspEvaluator(SimTarget.from_sample(sample), tip, env,
                            backend="serial") as ev:
            poses, codes = propose(sample.mesh, sample.physical[PHYS_COM], n, rng, cfg.sampler,
                                   collides=ev.starts_in_collision, variants=cfg.variants)
            outcomes = ev.evaluate(poses)
        for p, c, o in zip(poses, codes, outcomes, strict=True):
            if o.failure_reason not in FAILURES:
                raise RuntimeError(f"unknown failure reason {o.failure_reason!r}: add it to FAILURES")
            cand["pair"].append(i)
            cand["pose"].append(p)
            cand["sampler"].append(c)
            cand["success"].append(o.success)
            cand["failure"].append(FAILURES.index(o.failure_reason))
            cand["unstable"].append(o.unstable)
            cand["environment"].append([*env.vector, env.gravity])
            for k in OUTCOME_FLOATS:
                v = getattr(o, k)
                cand[k].append(np.nan if v is None else float(v))
    dtypes = {"pair": np.int64, "split": np.int8, "target": np.int64, "fingertip": np.int64, "class_id": np.int16,
              "family": np.int16, "graspable": bool, "min_width_m": np.float64, "n_candidates": np.int32,
              "pose": np.float64, "sampler": np.int8, "success": bool, "failure": np.int8, "unstable": bool,
              "environment": np.float64}
    out = {f"pairs/{k}": np.asarray(v, dtype=dtypes[k]) for k, v in pairs.items()}
    shapes = {"pose": (0, 7), "environment": (0, 4)}
    for k, v in cand.items():
        a = np.asarray(v, dtype=dtypes.get(k, np.float64))
        out[f"candidates/{k}"] = a if len(v) else np.zeros(shapes.get(k, (0,)), dtype=a.dtype)
    return out


def generate_grasps(out: str | Path, config: GraspDataConfig, seed: int = 0, workers: int = 1,
                    backend: str = "process", chunk_size: int = 8, overwrite: bool = False,
                    progress: bool = True) -> Path:
    """Build the grasp dataset into ``out`` (see the module docstring); returns its path."""
    from ..dataset import generate, open_dataset

    for p, kind in ((config.targets, "targets"), (config.fingertips, "fingertips")):
        open_dataset(p, kind).close()  # a one-line error now if it is missing or not of its kind
    split_pools(config)  # a clear error now, not in a worker, if a split is empty
    attrs = {"samplers": list(SAMPLERS), "failures": list(FAILURES), "splits": list(SPLIT_CODES)}
    return generate(Path(out), "grasps", config.to_json(), config.pairs, grasp_chunk, seed, chunk_size=chunk_size,
                    workers=workers, backend=backend, overwrite=overwrite, attrs=attrs, progress=progress)


def grasp_summary(path: str | Path) -> dict:
    """Positive rates overall, by split, sampler, target class and fingertip family; pairs the hand cannot take."""
    from ..dataset import open_dataset
    from ..features import CLASS_NAMES
    from ..fingertips.design import FAMILY_NAMES

    with open_dataset(path, "grasps", ("pairs/pair", "candidates/success")) as f:
        cfg = json.loads(f.attrs["config"])
        pr = {k: f[f"pairs/{k}"][:] for k in ("split", "class_id", "family", "graspable")}
        c = {k: f[f"candidates/{k}"][:] for k in ("pair", "success", "sampler", "unstable", "lifted_height_m")}
    row = c["pair"]  # pairs are stored in order 0..P-1, so a pair's index is its row
    succ = c["success"].astype(float)

    def rate(mask: np.ndarray) -> dict:
        pairs_with = len(np.unique(c["pair"][mask & c["success"]]))
        return {"candidates": int(mask.sum()), "positive_rate": float(succ[mask].mean()) if mask.any() else
                float("nan"), "pairs_with_a_success": pairs_with, "pairs": len(np.unique(c["pair"][mask]))}

    everything = np.ones(len(succ), dtype=bool)
    # an episode records its lift only once held through the hold, so one unstable with a lift recorded went
    # unstable in the grip decay (what design's decays stopped early cannot see; docs/design.md)
    decay = int((c["unstable"] & (c["lifted_height_m"] != 0)).sum())
    return {
        "pairs": len(pr["split"]), "candidates_per_pair": cfg["candidates"], "episodes": len(succ),
        "ungraspable_pairs": int((~pr["graspable"]).sum()), "all": rate(everything),
        "by_split": {s: rate(pr["split"][row] == i) for i, s in enumerate(SPLIT_CODES)},
        "by_sampler": {s: rate(c["sampler"] == i) for i, s in enumerate(SAMPLERS)},
        "by_class": {n: rate(pr["class_id"][row] == i) for i, n in enumerate(CLASS_NAMES)},
        "by_family": {n: rate(pr["family"][row] == i) for i, n in enumerate(FAMILY_NAMES)},
        "unstable": {"episodes": int(c["unstable"].sum()), "held_through_the_hold": int(c["success"].sum()) + decay,
                     "in_the_grip_decay": decay},
    }
