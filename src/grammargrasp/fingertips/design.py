"""One fingertip design: a primitive family, its parameters, a contact-surface perturbation, a friction.

The design's geometry is a heightfield solid in the fingertip frame (docs/formats.md): the contact
surface ``y = s(x, z) - d(x, z)`` sampled on an (x, z) grid over the pad (primitive ``s`` from the
family, perturbation ``d``), closed by side walls and the flat mount face ``y = MOUNT_Y``. The
triangulated heightfield *is* the design: it is watertight and outward-oriented by construction, and
the voxels, collision boxes and mass properties are all computed from it.

Perturbation (the paper's "perturbing the point cloud of the contact surface"): a displacement along
the contact normal (-y; positive = toward the object), ``d(x, z) = sum_k c_k cos(m_k pi u) cos(n_k pi v)``
with ``u = x / width + 1/2`` and ``v = z / height + 1/2`` in [0, 1] and the nine modes
``1 <= m + n <= 3``. Since each mode is bounded by 1, ``|d| <= sum |c_k| <= MAX_AMPLITUDE``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .. import voxels as vx
from ..errors import InputError
from .families import (
    FAMILIES,
    FAMILY_NAMES,
    MAX_PARAMS,
    MAX_PROTRUSION,
    MIN_THICKNESS,
    MOUNT_Y,
    Family,
    get_family,
)

FINGERTIP_EXTENT = 0.04
"""Side of the fingertip voxel grid (m), centred on the fingertip-frame origin."""
DEFAULT_GRID = 16
SURFACE_SPACING = 0.00025
"""Target (x, z) sampling step of the contact surface (m); family kinks are added exactly."""
MODES: tuple[tuple[int, int], ...] = tuple(
    (m, n) for order in (1, 2, 3) for m in range(order, -1, -1) for n in [order - m]
)
"""Cosine modes (m along x, n along z) of the perturbation, in coefficient order."""
N_MODES = len(MODES)
MAX_AMPLITUDE = 0.002
"""Bound on ``sum |c_k|``, hence on the perturbation's displacement anywhere (m)."""
FRICTION_RANGE = (0.3, 1.2)
"""Pad friction coefficients sampled (assumed, not measured: PLA-like 0.3-0.5 to rubber-like 0.8-1.2)."""
DEFAULT_FRICTION = 0.8


@dataclass(frozen=True)
class Fingertip:
    """A fingertip design, mounted as is on the +y finger and mirrored on the other (docs/formats.md)."""

    family: str
    """Registry name of the primitive family."""
    params: tuple[float, ...]
    """The family's parameters in ``Family.specs`` order, SI (a {name: value} dict is accepted)."""
    perturbation: tuple[float, ...] = field(default=(0.0,) * N_MODES)
    """Coefficients ``c_k`` of the contact-surface displacement, m, one per entry of ``MODES``."""
    friction: float = DEFAULT_FRICTION
    """Pad material's friction coefficient (Coulomb, dimensionless)."""

    def __post_init__(self) -> None:
        fam = get_family(self.family)
        raw = self.params
        if isinstance(raw, Mapping):  # {name: value} is accepted too, stored in spec order
            fam.validate({k: float(v) for k, v in raw.items()})
            raw = [raw[k] for k in fam.param_names]
        params = tuple(float(v) for v in np.asarray(raw, dtype=float).ravel())
        pert = tuple(float(v) for v in np.asarray(self.perturbation, dtype=float).ravel())
        object.__setattr__(self, "params", params)
        object.__setattr__(self, "perturbation", pert)
        object.__setattr__(self, "friction", float(self.friction))
        if len(params) != len(fam.specs):
            raise InputError(f"fingertip family {self.family!r} takes {len(fam.specs)} parameters "
                             f"({', '.join(fam.param_names)}), got {len(params)}")
        fam.validate(self.param_dict)
        if len(pert) != N_MODES or not np.all(np.isfinite(pert)):
            raise InputError(f"perturbation must be {N_MODES} finite coefficients, got {len(pert)}")
        if np.abs(pert).sum() > MAX_AMPLITUDE * (1 + 1e-9):
            raise InputError(f"perturbation sum |c_k| = {np.abs(pert).sum():.4g} m exceeds {MAX_AMPLITUDE} m")
        lo, hi = FRICTION_RANGE
        if not lo <= self.friction <= hi:
            raise InputError(f"fingertip friction {self.friction:g} is outside [{lo}, {hi}]")

    @property
    def family_def(self) -> Family:
        return FAMILIES[self.family]

    @property
    def family_index(self) -> int:
        """Index into the registry (``designs/family``)."""
        return FAMILY_NAMES.index(self.family)

    @property
    def param_dict(self) -> dict[str, float]:
        return dict(zip(self.family_def.param_names, self.params, strict=True))

    @property
    def width(self) -> float:
        return self.params[0]

    @property
    def height(self) -> float:
        return self.params[1]

    def param_vector(self) -> np.ndarray:
        """(MAX_PARAMS,) parameters, NaN-padded (a ``designs/params`` row)."""
        out = np.full(MAX_PARAMS, np.nan)
        out[: len(self.params)] = self.params
        return out

    def displacement(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Perturbation along -y (m) at pad coordinates x, z."""
        return perturbation_field(self.perturbation, self.width, self.height, x, z)

    def surface(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """y of the perturbed contact surface at pad coordinates x, z (m)."""
        return self.family_def.surface(self.param_dict, x, z) - self.displacement(x, z)

    @cached_property
    def mesh(self) -> vx.Mesh:
        """The exact watertight mesh, fingertip frame (+y finger)."""
        return build_mesh(self)

    def mirrored(self) -> vx.Mesh:
        """The mesh for the opposite (-y) finger: y -> -y, faces re-oriented outward."""
        return mirror_mesh(self.mesh)

    def voxels(self, n: int = DEFAULT_GRID, mirrored: bool = False) -> np.ndarray:
        """(n, n, n) bool occupancy in the fingertip grid (side FINGERTIP_EXTENT), index [x, y, z]."""
        if n not in vx.SUPPORTED_GRIDS:
            raise InputError(f"fingertip grid {n} is not supported: choose one of {vx.SUPPORTED_GRIDS}")
        occ = vx.voxelize_mesh(self.mesh, FINGERTIP_EXTENT, n)
        return occ[:, ::-1, :].copy() if mirrored else occ  # the grid is symmetric about y = 0


def perturbation_field(coeffs, width: float, height: float, x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``d(x, z) = sum_k c_k cos(m_k pi u) cos(n_k pi v)`` over the pad (m); see the module docstring."""
    u = np.asarray(x, dtype=float) / width + 0.5
    v = np.asarray(z, dtype=float) / height + 0.5
    out = np.zeros(np.broadcast_shapes(u.shape, v.shape))
    for c, (m, n) in zip(coeffs, MODES, strict=True):
        if c:
            out = out + c * np.cos(m * np.pi * u) * np.cos(n * np.pi * v)
    return out


def _axis_samples(extent: float, spacing: float, breaks: np.ndarray) -> np.ndarray:
    """Sorted samples over [-extent/2, extent/2]: a uniform grid, plus the kinks, minus near-duplicates."""
    half = extent / 2
    base = np.linspace(-half, half, int(np.ceil(extent / spacing)) + 1)
    b = np.unique(np.round(np.asarray(breaks, dtype=float), 12))
    b = b[(b > -half + 0.2 * spacing) & (b < half - 0.2 * spacing)]
    if b.size:
        near = np.abs(base[:, None] - b[None, :]).min(axis=1) < 0.3 * spacing
        near[[0, -1]] = False  # the pad's edges stay
        base = base[~near]
    return np.union1d(base, b)


def heightfield_mesh(xs: np.ndarray, zs: np.ndarray, ys: np.ndarray, mount_y: float) -> vx.Mesh:
    """Watertight, outward-oriented mesh of ``{(x, y, z): ys(x, z) <= y <= mount_y}`` over the grid.

    ``ys`` is (len(xs), len(zs)) and must lie below ``mount_y``. Top: two triangles per grid cell;
    sides: two per boundary edge; mount face: a fan from its centre.
    """
    nx, nz = len(xs), len(zs)
    X, Z = np.meshgrid(xs, zs, indexing="ij")
    top = np.stack([X, ys, Z], axis=-1).reshape(-1, 3)  # vertex (i, k) is i * nz + k
    idx = np.arange(nx * nz).reshape(nx, nz)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = [np.stack([a, b, c], 1), np.stack([a, c, d], 1)]  # normals toward -y
    # boundary loop, counter-clockwise in (i, k): the direction the top faces use on the rim
    ring = np.concatenate([idx[:-1, 0], idx[-1, :-1], idx[:0:-1, -1], idx[0, :0:-1]])
    nr = len(ring)
    bottom = top[ring].copy()
    bottom[:, 1] = mount_y
    centre = np.array([[(xs[0] + xs[-1]) / 2, mount_y, (zs[0] + zs[-1]) / 2]])
    p, q = ring, np.roll(ring, -1)
    pb = nx * nz + np.arange(nr)
    qb = np.roll(pb, -1)
    cb = np.full(nr, nx * nz + nr)
    faces += [np.stack([q, p, pb], 1), np.stack([q, pb, qb], 1), np.stack([cb, qb, pb], 1)]
    return vx.Mesh(np.concatenate([top, bottom, centre]), np.concatenate(faces).astype(np.int64))


def surface_grid(tip: Fingertip, spacing: float = SURFACE_SPACING) -> tuple[np.ndarray, ...]:
    """(xs, zs, ys): the sample grid of the contact surface and its y values (len(xs), len(zs))."""
    fam = tip.family_def
    bx, bz = fam.breaks(tip.param_dict) if fam.breaks else (np.empty(0), np.empty(0))
    xs = _axis_samples(tip.width, spacing, bx)
    zs = _axis_samples(tip.height, spacing, bz)
    ys = tip.surface(xs[:, None], zs[None, :])
    return xs, zs, ys


def build_mesh(tip: Fingertip, spacing: float = SURFACE_SPACING) -> vx.Mesh:
    """The design's watertight mesh, sampling the contact surface every ``spacing`` metres."""
    xs, zs, ys = surface_grid(tip, spacing)
    if ys.max() > MOUNT_Y - MIN_THICKNESS or ys.min() < -MAX_PROTRUSION:
        raise InputError(f"fingertip {tip.family}: contact surface spans y in "
                         f"[{ys.min():.4f}, {ys.max():.4f}] m, outside "
                         f"[{-MAX_PROTRUSION}, {MOUNT_Y - MIN_THICKNESS}]")
    return heightfield_mesh(xs, zs, ys, MOUNT_Y)


def mirror_mesh(mesh: vx.Mesh) -> vx.Mesh:
    """The mesh reflected through the plane y = 0, with faces re-oriented so normals stay outward."""
    return vx.Mesh(mesh.vertices * np.array([1.0, -1.0, 1.0]), mesh.faces[:, ::-1].copy())


def collision_boxes(tip: Fingertip, n: int = DEFAULT_GRID,
                    mirrored: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(centres (K, 3), half sizes (K, 3)) in metres, fingertip frame: boxes covering the voxels exactly.

    For the simulator; ``mirrored`` gives the boxes of the opposite (-y) finger.
    """
    boxes = vx.merge_boxes(tip.voxels(n, mirrored=mirrored))
    return vx.boxes_to_metric(boxes, FINGERTIP_EXTENT, n)


def default_fingertip(family: str) -> Fingertip:
    """The family's reference design: mid-range parameters (switches 0), no perturbation."""
    fam = get_family(family)
    params = tuple(0.0 if s.discrete else (s.low + s.high) / 2 for s in fam.specs)
    if family == "flat":
        params = (0.020, 0.025, 0.0005)  # close to the stock Franka pad
    return Fingertip(family, params)


def sample_perturbation(rng: np.random.Generator, max_amplitude: float = MAX_AMPLITUDE) -> np.ndarray:
    """(N_MODES,) coefficients: Gaussian with std 1/(m+n), rescaled so ``sum |c|`` ~ U(0, max_amplitude)."""
    if not 0 <= max_amplitude <= MAX_AMPLITUDE:
        raise InputError(f"max_amplitude {max_amplitude:g} m must lie in [0, {MAX_AMPLITUDE}]")
    order = np.array([m + n for m, n in MODES], dtype=float)
    raw = rng.standard_normal(N_MODES) / order
    return raw * (rng.uniform(0.0, max_amplitude) / np.abs(raw).sum())


def sample_fingertip(rng: np.random.Generator, family: str | None = None,
                     max_amplitude: float = MAX_AMPLITUDE) -> Fingertip:
    """A random design: family uniform over the registry (unless given), parameters uniform in their
    ranges, a perturbation from :func:`sample_perturbation`, friction uniform in FRICTION_RANGE."""
    name = FAMILY_NAMES[int(rng.integers(len(FAMILY_NAMES)))] if family is None else family
    fam = get_family(name)
    params = fam.sample(rng)
    pert = sample_perturbation(rng, max_amplitude)
    friction = rng.uniform(*FRICTION_RANGE)
    return Fingertip(name, tuple(params[k] for k in fam.param_names), tuple(pert), friction)


def fingertip_from_row(family_index: int, params: np.ndarray, perturbation: np.ndarray,
                       friction: float) -> Fingertip:
    """A design from one row of a fingertips dataset (``designs/*``)."""
    if not 0 <= int(family_index) < len(FAMILY_NAMES):
        raise InputError(f"family index {family_index} is outside the registry of {len(FAMILY_NAMES)}")
    name = FAMILY_NAMES[int(family_index)]
    k = len(FAMILIES[name].specs)
    return Fingertip(name, tuple(np.asarray(params, dtype=float)[:k]), tuple(perturbation), float(friction))
