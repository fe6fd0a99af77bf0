"""The fingertips dataset (docs/formats.md, ``kind = "fingertips"``): generation and reading back.

One unit is one design; each design carries ``poses_per_design`` TCP poses (``samples/*``), so AE2
sees every geometry under several poses. Unit ``u`` draws everything from
``grammargrasp.dataset.unit_rng(seed, u)``: the design first, then its poses.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import dataset
from ..errors import InputError
from ..output import config_json
from .design import (
    FINGERTIP_EXTENT,
    MAX_AMPLITUDE,
    MODES,
    N_MODES,
    Fingertip,
    default_fingertip,
    fingertip_from_row,
    sample_fingertip,
)
from .families import FAMILIES, FAMILY_NAMES, MAX_PARAMS, get_family
from .poses import PoseDistribution, sample_poses

KIND = "fingertips"
FINGERTIP_GRIDS = (16, 32)
"""Voxels per side a fingertip dataset may use."""
POSE_NAMES = ["x_m", "y_m", "z_m", "qw", "qx", "qy", "qz"]


@dataclass(frozen=True)
class FingertipDataConfig:
    """What a fingertips dataset holds; stored as JSON in the file's ``config`` attribute."""

    count: int = 14_000
    """Number of designs (the paper's 14,000)."""
    grid: int = 16
    """Voxels per side of the fingertip grid (16 or 32; side 0.04 m)."""
    poses_per_design: int = 5
    """TCP poses drawn per design (samples = count x poses_per_design)."""
    max_amplitude: float = MAX_AMPLITUDE
    """Bound on the contact-surface perturbation, m."""
    families: tuple[str, ...] = FAMILY_NAMES
    """Families drawn from, uniformly."""
    pose: PoseDistribution = field(default_factory=PoseDistribution)
    """The TCP pose distribution."""

    def __post_init__(self) -> None:
        if self.count <= 0:
            raise InputError(f"--count must be positive, got {self.count}")
        if self.grid not in FINGERTIP_GRIDS:
            raise InputError(f"--grid must be {' or '.join(map(str, FINGERTIP_GRIDS))}, got {self.grid}")
        if self.poses_per_design <= 0:
            raise InputError(f"--poses-per-design must be positive, got {self.poses_per_design}")
        if not 0 <= self.max_amplitude <= MAX_AMPLITUDE:
            raise InputError(f"max_amplitude must lie in [0, {MAX_AMPLITUDE}] m, got {self.max_amplitude}")
        object.__setattr__(self, "families", tuple(self.families))
        if not self.families:
            raise InputError("give at least one fingertip family")
        for name in self.families:
            get_family(name)

    def to_json(self) -> dict:
        return config_json(self)

    @classmethod
    def from_json(cls, d: dict) -> FingertipDataConfig:
        return cls(**{**d, "families": tuple(d["families"]), "pose": PoseDistribution(**d["pose"])})


def make_chunk(config: dict, start: int, stop: int, seed: int) -> dict[str, np.ndarray]:
    """Designs ``start..stop-1`` and their poses, as arrays keyed by HDF5 path (a dataset chunk_fn)."""
    cfg = FingertipDataConfig.from_json(config)
    n, k, d = cfg.grid, cfg.poses_per_design, stop - start
    out = {
        "designs/family": np.empty(d, np.int16),
        "designs/params": np.empty((d, MAX_PARAMS)),
        "designs/perturbation": np.empty((d, N_MODES)),
        "designs/friction": np.empty(d),
        "designs/voxels": np.empty((d, n, n, n), np.uint8),
        "samples/design_index": np.repeat(np.arange(start, stop, dtype=np.int64), k),
        "samples/pose": np.empty((d * k, 7)),
    }
    for row, unit in enumerate(range(start, stop)):
        rng = dataset.unit_rng(seed, unit)
        name = cfg.families[int(rng.integers(len(cfg.families)))]
        tip = sample_fingertip(rng, name, cfg.max_amplitude)
        out["designs/family"][row] = tip.family_index
        out["designs/params"][row] = tip.param_vector()
        out["designs/perturbation"][row] = tip.perturbation
        out["designs/friction"][row] = tip.friction
        out["designs/voxels"][row] = tip.voxels(n)
        out["samples/pose"][row * k : (row + 1) * k] = sample_poses(rng, k, cfg.pose)
    return out


def file_attrs(grid: int) -> dict[str, object]:
    """The fingertips-specific attributes (beside the engine's common ones)."""
    return {
        "grid_n": grid,
        "extent": FINGERTIP_EXTENT,
        "family_names": list(FAMILY_NAMES),
        "param_names": {name: list(f.param_names) for name, f in FAMILIES.items()},
        "perturbation_modes": [list(m) for m in MODES],
        "pose_names": POSE_NAMES,
    }


def generate_fingertips(out: str | Path, config: FingertipDataConfig = FingertipDataConfig(), seed: int = 0,
                        workers: int = 1, overwrite: bool = False, chunk_size: int = 64,
                        progress: bool = True) -> Path:
    """Write the fingertips dataset to ``out`` (resumable; see grammargrasp.dataset.generate)."""
    return dataset.generate(Path(out), KIND, config.to_json(), config.count, make_chunk, seed=seed,
                            chunk_size=chunk_size, workers=workers, overwrite=overwrite,
                            attrs=file_attrs(config.grid), progress=progress)


def load_fingertip(path: str | Path, index: int) -> Fingertip:
    """Design ``index`` of a fingertips dataset."""
    keys = ("designs/family", "designs/params", "designs/perturbation", "designs/friction")
    with dataset.open_dataset(path, KIND, required=keys) as f:
        names = json.loads(f.attrs["family_names"])
        if names != list(FAMILY_NAMES):
            raise InputError(f"{path} was made with the families {names}, this version has "
                             f"{list(FAMILY_NAMES)}: regenerate it")
        count = len(f["designs/family"])
        if not 0 <= index < count:
            raise InputError(f"design index {index} is outside {path}, which holds {count} designs")
        return fingertip_from_row(int(f["designs/family"][index]), f["designs/params"][index],
                                  f["designs/perturbation"][index], float(f["designs/friction"][index]))


def resolve_fingertip(spec: str):
    """A fingertip from ``DATASET.h5:INDEX``, a registry name such as ``flat`` (DESIGN.md CLI rules), or a
    mesh file (``.stl``, ``.obj``, ``.ply``; millimetres, fingertip frame, as ``design`` writes it)."""
    from ..io import MESH_SUFFIXES

    if spec in FAMILIES:
        return default_fingertip(spec)
    if spec.lower().endswith(MESH_SUFFIXES):
        from .imported import load_mesh_fingertip

        return load_mesh_fingertip(spec)
    path, sep, index = spec.rpartition(":")
    if sep and index.isdigit():
        return load_fingertip(path, int(index))
    raise InputError(f"fingertip {spec!r} is neither DATASET.h5:INDEX, a family ({', '.join(FAMILIES)}) nor a "
                     "mesh file (.stl, .obj, .ply in mm)")
