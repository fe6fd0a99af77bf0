"""Datasets in memory for training and evaluation: uint8 voxels, batches by indexing, splits by part.

Reads the HDF5 files of docs/formats.md, checking every field the autoencoders need.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..dataset import open_dataset
from ..errors import InputError


@dataclass(frozen=True)
class TargetArrays:
    """A target dataset (docs/formats.md) held in memory; batches are made by indexing."""

    path: str
    """Where it was read from."""
    grid_n: int
    """Voxels per side."""
    voxels: torch.Tensor
    """(S, n, n, n) uint8 occupancy."""
    physical: torch.Tensor
    """(S, 8) float64 [mass, com(3), I1, I2, I3, mu]."""
    environment: torch.Tensor
    """(S, 3) float64 [RH %, T degC, irradiance W/m^2]."""
    part_index: np.ndarray
    """(S,) int64 part of each sample (the split unit)."""

    def __len__(self) -> int:
        return len(self.part_index)


@dataclass(frozen=True)
class FingertipArrays:
    """A fingertip dataset held in memory: voxels per design, poses per sample."""

    path: str
    """Where it was read from."""
    grid_n: int
    """Voxels per side of the fingertip grid."""
    design_voxels: torch.Tensor
    """(D, n, n, n) uint8 occupancy of each design."""
    design_index: np.ndarray
    """(S,) int64 design of each sample (the split unit)."""
    pose: torch.Tensor
    """(S, 7) float64 TCP pose [x, y, z, qw, qx, qy, qz]."""

    def __len__(self) -> int:
        return len(self.design_index)

    @property
    def design_index_t(self) -> torch.Tensor:
        return torch.from_numpy(self.design_index)

    def voxels(self, rows: torch.Tensor) -> torch.Tensor:
        """(B,) sample rows -> (B, n, n, n) uint8 voxels of their designs."""
        return self.design_voxels[self.design_index_t[rows]]


def _read_h5(path: str | Path, kind: str, fields: list[str]) -> tuple[int | None, dict[str, np.ndarray]]:
    with open_dataset(path, kind, tuple(fields)) as f:  # exists, is ours, of this kind, version and fields
        arrays = {k: f[k][...] for k in fields}
        grid_n = int(f.attrs["grid_n"]) if "grid_n" in f.attrs else None
    return grid_n, arrays


def _check(p: str | Path, name: str, a: np.ndarray, shape: tuple) -> None:
    if a.shape != shape:
        raise InputError(f"{p}: {name} has shape {a.shape}, expected {shape}")
    if a.dtype.kind == "f" and not np.isfinite(a).all():
        raise InputError(f"{p}: {name} holds NaN or infinite values")


def load_targets(path: str | Path) -> TargetArrays:
    """Read a target dataset into memory (uint8 voxels), checking the fields AE1 needs."""
    fields = ["samples/voxels", "samples/physical", "samples/environment", "samples/part_index"]
    grid_n, a = _read_h5(path, "targets", fields)
    vox = a["samples/voxels"]
    s = len(vox)
    n = grid_n or (vox.shape[1] if vox.ndim == 4 else 0)
    if s == 0:
        raise InputError(f"{path}: the dataset has no samples")
    _check(path, "samples/voxels", vox, (s, n, n, n))
    _check(path, "samples/physical", a["samples/physical"], (s, 8))
    _check(path, "samples/environment", a["samples/environment"], (s, 3))
    _check(path, "samples/part_index", a["samples/part_index"], (s,))
    return TargetArrays(str(path), n, torch.from_numpy(vox.astype(np.uint8, copy=False)),
                        torch.from_numpy(a["samples/physical"].astype(np.float64)),
                        torch.from_numpy(a["samples/environment"].astype(np.float64)),
                        a["samples/part_index"].astype(np.int64))


@dataclass(frozen=True)
class TargetExtras:
    """What the feature metrics need beyond AE1's inputs; a field is None where the dataset lacks it."""

    label: np.ndarray | None
    """(S,) int64 feature class of each sample (-1: an imported mesh)."""
    stock_edge: np.ndarray | None
    """(S,) float64 stock cube edge of each sample's part, m (NaN: no stock, an imported mesh)."""
    rotation: np.ndarray | None
    """(S, 4) float64 the sample's rotation (w, x, y, z)."""
    scale: np.ndarray | None
    """(S,) float64 the sample's uniform scale."""
    translation: np.ndarray | None
    """(S, 3) float64 the sample's shift, m."""
    extent: float
    """Side of the target grid, m."""

    @property
    def has_stock(self) -> np.ndarray:
        """(S,) bool: samples whose exact stock is known."""
        if self.stock_edge is None or self.rotation is None or self.scale is None or self.translation is None:
            return np.zeros(0 if self.label is None else len(self.label), dtype=bool)
        return np.isfinite(self.stock_edge)


def load_target_extras(path: str | Path) -> TargetExtras:
    """Labels, each sample's stock (edge and augmentation) and the grid extent of a target dataset; any
    field the file lacks is None (the feature metrics then fall back, and say so)."""
    p = Path(path)
    with open_dataset(p, "targets") as f:
        def get(key: str) -> np.ndarray | None:
            return f[key][...] if key in f else None

        part = get("samples/part_index")
        edges = get("parts/stock_edge")
        label = get("samples/label")
        s = len(part) if part is not None else 0
        extras = TargetExtras(
            label=None if label is None else label.astype(np.int64),
            stock_edge=None if edges is None or part is None else edges.astype(np.float64)[part],
            rotation=get("samples/rotation"), scale=get("samples/scale"), translation=get("samples/translation"),
            extent=float(f.attrs.get("extent", 0.12)))
    for name in ("label", "stock_edge", "rotation", "scale", "translation"):
        a = getattr(extras, name)
        if a is not None and len(a) != s:
            raise InputError(f"{p}: {name} has {len(a)} rows, the dataset {s} samples")
    return extras


def load_fingertips(path: str | Path) -> FingertipArrays:
    """Read a fingertip dataset into memory, checking the fields AE2 needs."""
    grid_n, a = _read_h5(path, "fingertips", ["designs/voxels", "samples/design_index", "samples/pose"])
    vox, idx, pose = a["designs/voxels"], a["samples/design_index"].astype(np.int64), a["samples/pose"]
    d, s = len(vox), len(idx)
    n = grid_n or (vox.shape[1] if vox.ndim == 4 else 0)
    if s == 0 or d == 0:
        raise InputError(f"{path}: the dataset has no samples")
    _check(path, "designs/voxels", vox, (d, n, n, n))
    _check(path, "samples/pose", pose, (s, 7))
    if idx.min() < 0 or idx.max() >= d:
        raise InputError(f"{path}: samples/design_index points outside designs (0..{d - 1})")
    return FingertipArrays(str(path), n, torch.from_numpy(vox.astype(np.uint8, copy=False)), idx,
                           torch.from_numpy(pose.astype(np.float64)))


def split_by_group(groups: np.ndarray, val_fraction: float, test_fraction: float, seed: int,
                   what: str = "parts") -> dict[str, np.ndarray]:
    """Sample rows of train / val / test, split by group (part or design) so that no augmented copy
    of a held-out part is trained on. Seeded; the same groups and seed give the same split."""
    ids = np.random.default_rng(np.random.SeedSequence(seed)).permutation(np.unique(groups))
    n = len(ids)
    n_val = max(1, round(val_fraction * n)) if val_fraction > 0 else 0
    n_test = max(1, round(test_fraction * n)) if test_fraction > 0 else 0
    if n - n_val - n_test < 1 or n_val < 1:
        raise InputError(f"{n} {what} cannot fill train/val/test splits of {1 - val_fraction - test_fraction:.2f}/"
                         f"{val_fraction:.2f}/{test_fraction:.2f}: an empty split; use a larger dataset")
    groups_of = {"val": ids[:n_val], "test": ids[n_val : n_val + n_test], "train": ids[n_val + n_test :]}
    return {k: np.flatnonzero(np.isin(groups, v)) for k, v in groups_of.items()}


def paired(targets: TargetArrays, tips: FingertipArrays, pairs: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """(N, 2) pairs -> target voxels, physical, environment, fingertip voxels, pose of each pair."""
    t, g = pairs[:, 0], pairs[:, 1]
    return targets.voxels[t], targets.physical[t], targets.environment[t], tips.voxels(g), tips.pose[g]


def fixed_pairs(t_rows: torch.Tensor, g_rows: torch.Tensor, seed: int) -> torch.Tensor:
    """(N, 2) evaluation pairs, N = max of both: every row of the larger set once, the other drawn."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 7]))
    n = max(len(t_rows), len(g_rows))
    t = t_rows.numpy()[rng.permutation(n) % len(t_rows)]
    g = g_rows.numpy()[rng.permutation(n) % len(g_rows)]
    return torch.from_numpy(np.stack([t, g], axis=1))
