"""Symmetries of the voxel grid, drawn afresh for every sample of every epoch (``train ae1 --augment``).

The target grid is a cube centred on the target-frame origin (DESIGN.md), so each of its 48 symmetries
(a permutation of the three axes, then a flip of any of them) maps a part's occupancy onto the occupancy of
the same part turned (24 of them, the proper rotations) or mirrored (the other 24) about that origin, exactly,
cell for cell. Of the physical vector only the centre of mass moves: mass, the principal moments, friction
and the environment are the same for the turned or mirrored part. A machining feature's class is the same
too, since none of the 24 classes is told from its mirror image.

Symmetry ``s`` is ``(perm, flips)``: the new axis ``j`` is the old axis ``perm[j]``, then the new axes with
``flips[j]`` True run backwards. A point ``x`` goes to ``x'[j] = sign[j] * x[perm[j]]``. Index 0 is the
identity.
"""

from __future__ import annotations

import itertools

import torch

from ..registry import AUGMENTS


def _parity(perm: tuple[int, int, int]) -> int:
    inversions = sum(1 for a, b in itertools.combinations(perm, 2) if a > b)
    return -1 if inversions % 2 else 1


SYMMETRIES: tuple[tuple[tuple[int, int, int], tuple[bool, bool, bool]], ...] = tuple(
    (perm, flips) for perm in itertools.permutations(range(3)) for flips in itertools.product((False, True), repeat=3))
"""The 48 symmetries of the cube, the identity first."""

ROTATIONS = tuple(s for s in SYMMETRIES if _parity(s[0]) * (-1) ** sum(s[1]) == 1)
"""The 24 proper rotations among them (determinant +1), the identity first."""


def symmetry_set(augment: str) -> tuple:
    """The symmetries ``--augment`` draws from: "rotations" (24), "symmetries" (48) or "none" (the identity)."""
    if augment == "none":
        return SYMMETRIES[:1]
    if augment == "rotations":
        return ROTATIONS
    if augment == "symmetries":
        return SYMMETRIES
    raise ValueError(f"unknown augment {augment!r}; choose one of {', '.join(AUGMENTS)}")


def matrix(sym: tuple[tuple[int, int, int], tuple[bool, bool, bool]]) -> torch.Tensor:
    """(3, 3) orthogonal matrix M of a symmetry: a point x goes to M @ x."""
    perm, flips = sym
    m = torch.zeros(3, 3, dtype=torch.float64)
    for j in range(3):
        m[j, perm[j]] = -1.0 if flips[j] else 1.0
    return m


def apply(voxels: torch.Tensor, points: torch.Tensor | None, which: torch.Tensor, syms: tuple,
          *extra: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """Apply symmetry ``syms[which[b]]`` to sample ``b``.

    ``voxels`` (B, n, n, n) and each of ``extra`` (B, n, n, n) are turned alike; ``points`` (B, 3), a point
    per sample in the grid frame (the centre of mass), goes to ``M @ x``. -> (voxels, points, *extra), new
    tensors (the inputs are left as they are)."""
    if voxels.ndim != 4 or which.shape != voxels.shape[:1]:
        raise ValueError(f"voxels must be (B, n, n, n) with one symmetry index each, got {tuple(voxels.shape)} "
                         f"and {tuple(which.shape)}")
    grids = [voxels.clone(), *(e.clone() for e in extra)]
    pts = None if points is None else points.clone()
    for s in torch.unique(which).tolist():
        if s == 0 and syms[0] == SYMMETRIES[0]:
            continue  # the identity
        perm, flips = syms[s]
        rows = (which == s).nonzero().squeeze(1)
        dims = [1 + j for j in range(3) if flips[j]]
        for g, src in zip(grids, (voxels, *extra), strict=True):
            turned = src[rows].permute(0, 1 + perm[0], 1 + perm[1], 1 + perm[2])
            g[rows] = turned.flip(dims) if dims else turned
        if pts is not None:
            sign = torch.tensor([-1.0 if f else 1.0 for f in flips], dtype=points.dtype)
            pts[rows] = points[rows][:, list(perm)] * sign
    return (grids[0], pts, *grids[1:])
