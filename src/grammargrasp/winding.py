"""The inside test for meshes that are not simple closed solids: the generalized winding number.

A scanned part often has holes, and an export may leave edges shared by three faces; ray parity
(:func:`.voxels.voxelize_mesh`) is then undefined. A closed mesh that intersects itself (two bodies
concatenated into one file, a fold) has a parity that calls the overlap outside, and a divergence-
theorem volume that counts it twice. The winding number (the signed solid angle the surface subtends,
over 4 pi) is 1 inside a closed mesh, 2 where two closed parts overlap, and degrades gracefully where
it is open, so its > 1/2 region is the solid such a mesh means, when it means one. Pure functions.
"""

from __future__ import annotations

import numpy as np

from .errors import InputError
from .voxels import Mesh, z_crossings


def winding_numbers(mesh: Mesh, points: np.ndarray, far: float = 3.0, cluster_size: int = 32,
                    pairs_per_block: int = 1 << 16) -> np.ndarray:
    """(P,) generalized winding number of ``mesh`` at each of ``points`` (P, 3).

    The sum over triangles of the signed solid angle each subtends (Van Oosterom and Strackee's
    formula), over 4 pi: 1 inside and 0 outside a closed outward mesh, 2 where two closed parts overlap,
    and for a mesh with holes a smooth measure of insideness (inside where > 1/2).

    Large meshes are summed fast, after Barill et al. (2018) with one level of clusters: triangles are
    grouped by where they lie (about ``cluster_size`` a group); a point farther than ``far`` radii from
    a group's centre takes the group's dipole term (its area vector N at its centre c: N.(c - p) /
    |c - p|^3), nearer points the exact sum. ``far=inf`` is exact everywhere, and so is a mesh of one
    group. Blocks of about ``pairs_per_block`` (point, triangle) pairs keep memory bounded.
    """
    tri = mesh.vertices[mesh.faces]  # (F, 3 corners, 3)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    total = np.zeros(len(pts))
    for members in _clusters(tri, cluster_size):
        t = tri[members]
        area = 0.5 * np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])  # (T, 3) area vectors
        weight = np.linalg.norm(area, axis=1)
        centre = t.mean(axis=(0, 1)) if not weight.sum() > 0 else weight @ t.mean(axis=1) / weight.sum()
        radius = float(np.sqrt(((t - centre) ** 2).sum(axis=-1)).max())
        d = centre - pts  # (P, 3)
        dist = np.sqrt((d * d).sum(axis=1))
        near = dist <= far * radius
        if near.any():
            total[near] += _solid_angles(t, pts[near], pairs_per_block)
        if not near.all():
            total[~near] += d[~near] @ area.sum(axis=0) / dist[~near] ** 3
    return total / (4.0 * np.pi)


def _clusters(tri: np.ndarray, size: int) -> list[np.ndarray]:
    """Indices of the triangles in each cell of a grid over their centroids, about ``size`` a cell."""
    centroid = tri.mean(axis=1)
    lo, hi = centroid.min(axis=0), centroid.max(axis=0)
    g = max(1, round(np.sqrt(len(tri) / (2 * size))))  # a surface fills about 6 g^2 of the g^3 cells
    cell = np.minimum((g * (centroid - lo) / np.where(hi > lo, hi - lo, 1.0)).astype(np.int64), g - 1)
    key = (cell[:, 0] * g + cell[:, 1]) * g + cell[:, 2]
    order = np.argsort(key, kind="stable")
    return np.split(order, np.flatnonzero(np.diff(key[order])) + 1)


def _solid_angles(tri: np.ndarray, pts: np.ndarray, pairs_per_block: int) -> np.ndarray:
    """(P,) sum of the signed solid angles of the triangles (T, 3, 3) seen from each point, exactly."""
    total = np.zeros(len(pts))
    t_step = min(len(tri), pairs_per_block) or 1
    p_step = max(1, pairs_per_block // t_step)
    for t0 in range(0, len(tri), t_step):
        corner = [tri[t0 : t0 + t_step, m].T[:, None, :] for m in range(3)]  # 3 x (3 coords, 1, T)
        for p0 in range(0, len(pts), p_step):
            p = pts[p0 : p0 + p_step].T[:, :, None]  # (3, B, 1)
            (ax, ay, az), (bx, by, bz), (cx, cy, cz) = (v - p for v in corner)  # each (B, T)
            la, lb, lc = (np.sqrt(x * x + y * y + z * z) for x, y, z in ((ax, ay, az), (bx, by, bz), (cx, cy, cz)))
            det = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
            den = (la * lb * lc + (ax * bx + ay * by + az * bz) * lc + (bx * cx + by * cy + bz * cz) * la
                   + (cx * ax + cy * ay + cz * az) * lb)
            total[p0 : p0 + p_step] += 2.0 * np.arctan2(det, den).sum(axis=1)
    return total


WINDING_CELLS = 32
"""Lattice cells along the longest side of an open mesh's bounds when it is voxelized by winding number."""
WINDING_MEDIAN_MIN = 0.78
"""Least median winding number over the cells judged inside: below it the mesh is an open shell (a bowl, a
tube, a shallow tray) whose inside is a guess, not a solid with holes. A cube minus one face gives 0.87, a
5 x 4 x 3 box minus its top 0.82, a sphere minus a quarter of its height 0.86; a hemisphere shell 0.72,
an open tube 0.72, a 5 x 5 x 2 tray 0.75."""
WINDING_INVERTED_MAX = 0.1
"""Most cells turned inside out (winding number below -1/2), as a share of the cells judged inside: a small
fold of a scan is left outside, but a mesh that much of whose volume is inside out (a bow-tie prism, a body
exported with its faces reversed beside a correct one) has no side that is clearly inside."""


def winding_solid(mesh: Mesh, cells: int = WINDING_CELLS) -> tuple[Mesh, float]:
    """The closed solid that an open or self-intersecting mesh encloses, by its generalized winding number.

    The cells of a lattice (``cells`` along the longest side of the mesh's bounds) whose centre has a
    winding number above 1/2, returned as the closed mesh of their boundary, with the median winding
    number over those cells. A mesh whose faces all point inward counts as outward. Refused
    (InputError) where the inside is ambiguous: no cell inside, a median below
    :data:`WINDING_MEDIAN_MIN`, or more than :data:`WINDING_INVERTED_MAX` as many cells inside out.
    """
    if not np.ptp(mesh.vertices, axis=0).max() > 0:
        raise InputError("the mesh encloses no volume: all its vertices coincide")
    origin, pitch, shape = lattice(mesh.bounds, cells)
    idx = np.stack(np.meshgrid(*(np.arange(n) for n in shape), indexing="ij"), axis=-1).reshape(-1, 3)
    # centres nudged by an irrational fraction of a cell, so that none lies exactly on a face of CAD geometry
    w = winding_numbers(mesh, origin + (idx + 0.5 + _POINT_SHIFT) * pitch)
    if w.sum() < 0:
        w = -w
    inside = w > 0.5
    if not inside.any():
        raise InputError("the mesh encloses no volume (winding number below 1/2 everywhere): it is a "
                         "sheet or a shell, not a solid; close it in your CAD or scanning tool")
    median = float(np.median(w[inside]))
    if median < WINDING_MEDIAN_MIN:
        raise InputError(f"the mesh's inside is ambiguous (median winding number {median:.2f} inside, a "
                         f"solid with holes has >= {WINDING_MEDIAN_MIN}): it looks like an open shell; close "
                         "its holes in your CAD or scanning tool")
    inverted = int((w < -0.5).sum())
    if inverted > WINDING_INVERTED_MAX * inside.sum():
        raise InputError(f"the mesh's inside is ambiguous ({inverted} cells inside out, winding number below "
                         f"-1/2, beside {int(inside.sum())} inside): fix the orientation of its faces in your "
                         "CAD or scanning tool")
    return voxel_surface(inside.reshape(shape), origin, pitch), median


_POINT_SHIFT = np.array([1.0e-7 * np.sqrt(2.0), 1.0e-7 * np.sqrt(3.0), 1.0e-7 * np.sqrt(5.0)])


def closed_winding_range(mesh: Mesh, cells: int = 64) -> tuple[int, int]:
    """Least and greatest winding number of a closed, outward mesh over the space around it.

    0 and 1 for a simple solid; below 0 where the mesh is turned inside out, above 1 where it overlaps
    itself. Exact along rays: the winding number just above a crossing is the count of faces entered
    minus faces left below it, on rays along x, y and z through the columns of a lattice of ``cells``
    along the longest side of the bounds, so an overlap counts however thin it is along a ray, and is
    missed only where it slips between the rays of all three axes. A ray that meets an edge or a
    vertex may count a crossing twice; it then ends with a count other than 0 and is skipped, and
    stretches of zero length between crossings are not counted. Cost: that of three voxelizations.
    """
    low = high = 0
    tri = mesh.vertices[mesh.faces]  # (F, 3, 3)
    for axes in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):  # cyclic: a rotation, so faces keep their facing
        t = tri[..., axes]
        origin, pitch, shape = lattice(np.stack([t.min(axis=(0, 1)), t.max(axis=(0, 1))]), cells)
        centres = tuple(origin[a] + (np.arange(shape[a]) + 0.5) * pitch[a] for a in range(2))
        column, z, facing = z_crossings(t, origin[:2], pitch[:2], centres)
        if not len(column):
            continue
        order = np.lexsort((z, column))
        column, z, step = column[order], z[order], -facing[order]  # entering a face that faces down: +1
        first = np.r_[0, np.flatnonzero(np.diff(column)) + 1]  # each ray's first crossing
        per_ray = np.diff(np.r_[first, len(column)])
        count = np.cumsum(step)
        w = count - np.repeat(count[first] - step[first], per_ray)  # winding number above each crossing
        bad = np.repeat(w[first + per_ray - 1] != 0, per_ray)  # a ray that does not end outside
        stretch = np.zeros(len(column), bool)  # the open stretch above each crossing, below the next
        stretch[:-1] = (column[1:] == column[:-1]) & (z[1:] - z[:-1] > 1e-9 * float(np.ptp(t[..., 2])))
        counted = w[stretch & ~bad]
        if len(counted):
            low, high = min(low, int(counted.min())), max(high, int(counted.max()))
    return low, high


def lattice(bounds: np.ndarray, cells: int) -> tuple[np.ndarray, np.ndarray, tuple[int, int, int]]:
    """(origin (3,), pitch (3,), shape) of a lattice that fills the bounds exactly: ``cells`` along the
    longest side and nearly cubic cells along the others (so a box's faces are cell faces)."""
    lo, hi = np.asarray(bounds, dtype=np.float64)
    size = hi - lo
    shape = tuple(int(max(1, round(cells * s / size.max()))) for s in size)
    return lo, np.where(size > 0, size, size.max() / cells) / np.asarray(shape), shape


def voxel_surface(occupancy: np.ndarray, origin: np.ndarray, pitch: float | np.ndarray) -> Mesh:
    """The closed, outward-oriented mesh of the occupied cells' boundary (two triangles per exposed
    face); cell ``[i, j, k]`` spans ``origin + ([i, i + 1], [j, j + 1], [k, k + 1]) * pitch`` (per axis)."""
    occ = np.pad(np.asarray(occupancy, dtype=np.int8), 1)
    corners, tris = [], []
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]])
    for a in range(3):
        b, c = (a + 1) % 3, (a + 2) % 3  # e_b x e_c = e_a
        step = np.diff(occ, axis=a)  # +1: solid on the +a side (outward normal -a); -1: normal +a
        for sign in (1, -1):
            # (Q, 3): along a, the plane between padded cells j and j + 1, i.e. lattice corner j; along b
            # and c, padded cell k, i.e. cell k - 1, whose corners are k - 1 and k
            at = np.argwhere(step == sign)
            if not len(at):
                continue
            quad = np.repeat(at[:, None, :], 4, axis=1)
            quad[:, :, b] += square[:, 0] - 1
            quad[:, :, c] += square[:, 1] - 1
            turn = np.array([[0, 1, 2], [0, 2, 3]]) if sign == -1 else np.array([[0, 2, 1], [0, 3, 2]])
            base = sum(len(q) for q in corners)
            tris.append((base + 4 * np.arange(len(at))[:, None, None] + turn[None]).reshape(-1, 3))
            corners.append(quad.reshape(-1, 3))
    if not corners:
        raise InputError("no occupied cells: nothing to mesh")
    points = np.concatenate(corners)
    unique, inverse = np.unique(points, axis=0, return_inverse=True)
    faces = inverse.reshape(-1)[np.concatenate(tris)]
    return Mesh(np.asarray(origin, dtype=np.float64) + unique * pitch, faces.astype(np.int64))
