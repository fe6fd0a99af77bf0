"""Voxel geometry core: grids, exact mesh voxelization, greedy box merge, mass properties.

All functions are pure: arrays in, new arrays out, SI units. A grid is a cube of side ``extent``
centred on the target-frame origin with ``n`` cells per side; index ``[i, j, k]`` is cell (x, y, z)
with centre ``-extent/2 + (i + 0.5) * extent / n`` (DESIGN.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError

SUPPORTED_GRIDS = (16, 32, 64)


@dataclass(frozen=True)
class Mesh:
    """A closed triangle mesh in metres: ``vertices`` (V, 3) float64, ``faces`` (F, 3) int64."""

    vertices: np.ndarray
    faces: np.ndarray

    def transformed(self, matrix: np.ndarray) -> Mesh:
        """The mesh under a 4x4 homogeneous transform (a similarity: rotation, uniform scale, shift)."""
        v = self.vertices @ matrix[:3, :3].T + matrix[:3, 3]
        return Mesh(v, self.faces.copy())

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3): lowest and highest corner of the axis-aligned bounding box."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])


def cell_size(extent: float, n: int) -> float:
    return extent / n


def cell_centres_1d(extent: float, n: int) -> np.ndarray:
    """(n,) centre coordinate of each cell along one axis."""
    return -extent / 2 + (np.arange(n) + 0.5) * (extent / n)


def cell_centres(extent: float, n: int) -> np.ndarray:
    """(n, n, n, 3) centre of every cell, indexed [i, j, k]."""
    c = cell_centres_1d(extent, n)
    return np.stack(np.meshgrid(c, c, c, indexing="ij"), axis=-1)


def supersample_points(extent: float, n: int, s: int) -> np.ndarray:
    """(n, n, n, s**3, 3) sub-cell centres for an occupancy fraction with s samples per axis."""
    h = extent / n
    sub = (np.arange(s) + 0.5) / s * h - h / 2  # offsets from a cell centre
    off = np.stack(np.meshgrid(sub, sub, sub, indexing="ij"), axis=-1).reshape(-1, 3)
    return cell_centres(extent, n)[..., None, :] + off


# --- exact voxelization of a watertight mesh -------------------------------------------------

# Rays are cast along +z through each column's centre, shifted by a tiny irrational fraction of a
# cell so that no ray passes exactly through a mesh edge or vertex of axis-aligned CAD geometry
# (such a ray would count one crossing twice). A cell is occupied when its centre is inside.
_RAY_SHIFT = np.array([1.0e-7 * np.sqrt(2.0), 1.0e-7 * np.sqrt(3.0)])


def voxelize_mesh(mesh: Mesh, extent: float, n: int, chunk: int = 2048) -> np.ndarray:
    """(n, n, n) bool occupancy: a cell is True when its centre lies inside the closed mesh.

    Uses the parity of ray crossings along z per column, which is exact for a watertight mesh.
    """
    if mesh.faces.size == 0:
        raise InputError("mesh has no faces: give a closed, non-empty triangle mesh")
    c = cell_centres_1d(extent, n)
    lo = np.full(2, -extent / 2)
    column, z, _ = z_crossings(mesh.vertices[mesh.faces], lo, np.full(2, extent / n), (c, c), chunk)
    hits = np.zeros((n * n, n + 1), dtype=np.int64)
    np.add.at(hits, (column, np.searchsorted(c, z)), 1)  # bin: number of cell centres below the crossing
    # crossings above centre k = sum over bins m > k
    above = np.cumsum(hits[:, ::-1], axis=1)[:, ::-1][:, 1:]  # (n*n, n)
    return (above % 2 == 1).reshape(n, n, n)


def z_crossings(tri: np.ndarray, lo: np.ndarray, pitch: np.ndarray, centres: tuple[np.ndarray, np.ndarray],
                chunk: int = 2048) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where rays along +z cross the triangles (T, 3, 3) of a mesh: (C,) column, height and facing.

    The rays run through the column centres ``centres`` = (x (nx,), y (ny,)) of a lattice with lower
    corner ``lo`` (2,) and cell ``pitch`` (2,), each shifted by :data:`_RAY_SHIFT` of a cell; column
    ``i * ny + j`` is the ray at (x[i], y[j]). Facing is +1 where the triangle faces up (its xy
    projection is counter-clockwise), -1 where it faces down, so the winding number of a closed mesh
    just above a crossing is the sum of -facing over the crossings up to it.
    """
    cx, cy = centres
    nx, ny = len(cx), len(cy)
    out: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    for start in range(0, len(tri), chunk):
        t = tri[start : start + chunk]
        x, y, z = t[..., 0], t[..., 1], t[..., 2]  # (T, 3) each
        area = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
        keep = np.abs(area) > 1e-30
        if not keep.any():
            continue
        x, y, z, area = x[keep], y[keep], z[keep], area[keep]
        # candidate columns: index ranges of column centres inside each triangle's xy bounding box
        i0 = np.clip(np.floor((x.min(1) - lo[0]) / pitch[0] - 0.5).astype(int), 0, nx - 1)
        i1 = np.clip(np.ceil((x.max(1) - lo[0]) / pitch[0] - 0.5).astype(int), 0, nx - 1)
        j0 = np.clip(np.floor((y.min(1) - lo[1]) / pitch[1] - 0.5).astype(int), 0, ny - 1)
        j1 = np.clip(np.ceil((y.max(1) - lo[1]) / pitch[1] - 0.5).astype(int), 0, ny - 1)
        wi, wj = i1 - i0 + 1, j1 - j0 + 1
        counts = wi * wj
        tid = np.repeat(np.arange(len(x)), counts)
        local = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        ci = i0[tid] + local // wj[tid]
        cj = j0[tid] + local % wj[tid]
        px = cx[ci] + _RAY_SHIFT[0] * pitch[0]
        py = cy[cj] + _RAY_SHIFT[1] * pitch[1]
        xt, yt = x[tid], y[tid]
        # barycentric weights from edge functions (same sign as the triangle's area when inside)
        w0 = (xt[:, 1] - px) * (yt[:, 2] - py) - (xt[:, 2] - px) * (yt[:, 1] - py)
        w1 = (xt[:, 2] - px) * (yt[:, 0] - py) - (xt[:, 0] - px) * (yt[:, 2] - py)
        w2 = (xt[:, 0] - px) * (yt[:, 1] - py) - (xt[:, 1] - px) * (yt[:, 0] - py)
        a = area[tid]
        inside = (w0 * a >= 0) & (w1 * a >= 0) & (w2 * a >= 0)
        if not inside.any():
            continue
        tid, ci, cj = tid[inside], ci[inside], cj[inside]
        zt = z[tid]
        zh = (w0[inside] * zt[:, 0] + w1[inside] * zt[:, 1] + w2[inside] * zt[:, 2]) / a[inside]
        out.append((ci * ny + cj, zh, np.sign(a[inside]).astype(np.int64)))
    if not out:
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64)
    return tuple(np.concatenate(parts) for parts in zip(*out, strict=True))


# --- greedy box merge ------------------------------------------------------------------------


def merge_boxes(occupancy: np.ndarray) -> np.ndarray:
    """Cover the occupied cells exactly, without overlap, by few axis-aligned boxes.

    Greedy: from the first free occupied cell in index order, grow along k, then j, then i as far as
    every cell of the grown face is occupied and still free. Returns (K, 6) int64 rows
    ``[i0, j0, k0, i1, j1, k1]`` with exclusive upper bounds.
    """
    occ = np.asarray(occupancy, dtype=bool)
    if occ.ndim != 3:
        raise InputError(f"occupancy must be a 3-D array, got shape {occ.shape}")
    free = occ.copy()
    ni, nj, nk = free.shape
    boxes = []
    flat = free.reshape(-1)
    while True:
        idx = int(np.argmax(flat))
        if not flat[idx]:
            break
        i, j, k = np.unravel_index(idx, free.shape)
        k1 = k + 1
        while k1 < nk and free[i, j, k1]:
            k1 += 1
        j1 = j + 1
        while j1 < nj and free[i, j1, k:k1].all():
            j1 += 1
        i1 = i + 1
        while i1 < ni and free[i1, j:j1, k:k1].all():
            i1 += 1
        free[i:i1, j:j1, k:k1] = False
        boxes.append((i, j, k, i1, j1, k1))
    return np.array(boxes, dtype=np.int64).reshape(-1, 6)


def boxes_to_metric(boxes: np.ndarray, extent: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Box index rows to (centres (K, 3), half sizes (K, 3)) in metres in the grid frame."""
    h = extent / n
    lo = -extent / 2 + boxes[:, :3] * h
    hi = -extent / 2 + boxes[:, 3:] * h
    return (lo + hi) / 2, (hi - lo) / 2


def paint_boxes(boxes: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """(shape) int count of boxes covering each cell; used to check a merge covers exactly once."""
    out = np.zeros(shape, dtype=np.int64)
    for i0, j0, k0, i1, j1, k1 in boxes:
        out[i0:i1, j0:j1, k0:k1] += 1
    return out


# --- mass properties -------------------------------------------------------------------------


@dataclass(frozen=True)
class MassProperties:
    """Rigid-body properties of a homogeneous solid, in SI units, in the mesh's frame.

    ``inertia`` is the tensor about the centre of mass; ``principal_moments`` ascend and
    ``principal_axes[:, a]`` is the axis of moment ``a`` (a right-handed rotation matrix).
    """

    volume: float
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    principal_moments: np.ndarray
    principal_axes: np.ndarray


def mass_properties(mesh: Mesh, density: float) -> MassProperties:
    """Exact mass properties of a closed, outward-oriented triangle mesh (divergence theorem)."""
    if density <= 0 or not np.isfinite(density):
        raise InputError(f"density must be positive, got {density}")
    a, b, c = (mesh.vertices[mesh.faces[:, m]] for m in range(3))
    d = np.einsum("ij,ij->i", a, np.cross(b, c))  # 6 x signed volume of tetrahedron (0, a, b, c)
    volume = d.sum() / 6.0
    if not volume > 0:
        raise InputError("mesh encloses no positive volume: check that it is closed and faces point outward")
    s = a + b + c
    first = (d[:, None] * s).sum(0) / 24.0
    com = first / volume
    outer = np.einsum("i,ij,ik->jk", d, a, a) + np.einsum("i,ij,ik->jk", d, b, b)
    outer += np.einsum("i,ij,ik->jk", d, c, c) + np.einsum("i,ij,ik->jk", d, s, s)
    second = outer / 120.0  # integral of x x^T over the solid, about the origin
    second_com = second - volume * np.outer(com, com)
    inertia = density * (np.trace(second_com) * np.eye(3) - second_com)
    inertia = (inertia + inertia.T) / 2
    moments, axes = np.linalg.eigh(inertia)
    if np.linalg.det(axes) < 0:
        axes[:, 2] = -axes[:, 2]
    return MassProperties(
        volume=float(volume),
        mass=float(density * volume),
        com=com,
        inertia=inertia,
        principal_moments=moments,
        principal_axes=axes,
    )
