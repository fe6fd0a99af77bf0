"""A decoded fingertip occupancy made printable: fitted to the pad mount, meshed, checked, written as STL.

All in the fingertip frame (docs/formats.md): the design for the +y finger, contact face toward -y,
mount plane ``y = MOUNT_Y`` (+10 mm), the grid a cube of side ``FINGERTIP_EXTENT`` (40 mm) with
``n`` cells per side. Pure functions, arrays in and new arrays out.

1. :func:`fit_to_mount`: the decoder's probabilities thresholded at 0.5, cut to the finger's pad
   mount (nothing behind the mount plane, nothing wider than the finger plate), reduced to the
   largest piece that touches the mount, and filled from the contact surface back to the mount in
   every column, so the pad is one solid heightfield with a flat mount face (printable face down,
   no overhangs). The simulator's pad and the STL are both made from this occupancy.
2. :func:`occupancy_mesh`: marching cubes at the 0.5 level (scikit-image, Lewiner), then light
   Laplacian smoothing that never moves a vertex of the mount face off its plane and never moves any
   vertex by more than :data:`SMOOTH_MAX_SHIFT` of a cell; if the smoothed mesh no longer voxelizes
   to the same occupancy, fewer smoothing passes are used (none, in the worst case: marching cubes
   at 0.5 separates every occupied cell centre from every empty one by construction).
3. :func:`mount_holes`: blind pilot holes from the mount face for the screws (:data:`MOUNT_HOLES`),
   placed on cell-corner lines so that no cell centre lies in a hole: the printed part voxelizes to
   the very occupancy that was simulated.
4. :func:`check_printable`: watertight, consistently wound, positive volume, mount face flat,
   and the mesh voxelizes back to the occupancy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import voxels as vx
from ..errors import InputError
from ..fingertips.design import FINGERTIP_EXTENT
from ..fingertips.families import MAX_PROTRUSION, MOUNT_Y
from ..sim.hand import FINGER_HALF

MOUNT_HALF_HEIGHT = 0.015
"""Half extent of the pad mount along z (the approach axis), m. ASSUMPTION: the hand model (hand.py)
gives the finger plate's width (2 x FINGER_HALF[0] = 20 mm) but not the length of its pad seat; 15 mm
is half the tallest pad of the design families (30 mm), so every dataset design fits it."""
MOUNT_HOLES = ((0.0, -0.005), (0.0, 0.005))
"""(x, z) of the screw holes in the mount face, m. ASSUMPTION: two screws 10 mm apart on the finger
plate's centre line (the hand model has no screw pattern). Both lie on cell-corner lines of the
16^3 fingertip grid (multiples of 2.5 mm), so no cell centre falls inside a hole."""
MOUNT_HOLE_DIAMETER = 0.0025
"""Diameter of the screw holes, m. ASSUMPTION: the pilot hole of an M3 self-tapping screw in a printed
plastic part. Below 2 x 1.77 mm (the distance from a cell-corner line to the nearest cell centres at
16^3), so a hole never reaches a cell centre."""
MOUNT_HOLE_DEPTH = 0.004
"""Depth of the blind screw holes from the mount face, m. ASSUMPTION. A hole is drilled only where
the pad is at least two cells (5 mm) thick around it, so it stays 1 mm short of the contact face."""
SMOOTH_ITERATIONS = 4
"""Laplacian smoothing passes on the marching-cubes mesh (light: the 2.5 mm steps are softened)."""
SMOOTH_LAMBDA = 0.5
"""Step of each smoothing pass toward the mean of a vertex's neighbours."""
SMOOTH_MAX_SHIFT = 0.2
"""Largest distance a vertex may move from its marching-cubes position, as a fraction of a cell."""
PLANE_TOLERANCE = 1e-9
"""How far (m) a mount-face vertex may lie from the plane y = MOUNT_Y and still count as on it."""


def mount_region(n: int) -> np.ndarray:
    """(n, n, n) bool: the cells a pad may occupy on the mount (in front of the mount plane, within the
    finger plate's width and the mount's height, no deeper than the families' largest protrusion)."""
    c = vx.cell_centres_1d(FINGERTIP_EXTENT, n)
    x, y, z = np.meshgrid(c, c, c, indexing="ij")
    return (y < MOUNT_Y) & (y > -MAX_PROTRUSION) & (np.abs(x) < FINGER_HALF[0]) & (np.abs(z) < MOUNT_HALF_HEIGHT)


def fit_to_mount(prob: np.ndarray, level: float = 0.5) -> np.ndarray:
    """(n, n, n) bool: a decoded occupancy (probabilities or bools) fitted to the pad mount (module
    docstring, step 1). All-False when nothing of the design touches the mount."""
    from scipy import ndimage

    p = np.asarray(prob)
    if p.ndim != 3 or len(set(p.shape)) != 1:
        raise InputError(f"a fingertip occupancy must be a cubic grid, got shape {p.shape}")
    n = p.shape[0]
    occ = (p > level) & mount_region(n)
    j_mount = int(np.searchsorted(vx.cell_centres_1d(FINGERTIP_EXTENT, n), MOUNT_Y)) - 1  # last layer in front
    labels, count = ndimage.label(occ)  # 6-connected pieces
    if count == 0:
        return np.zeros_like(occ)
    touching = np.unique(labels[:, j_mount, :])
    touching = touching[touching > 0]
    if len(touching) == 0:
        return np.zeros_like(occ)
    sizes = ndimage.sum(occ, labels, touching)
    occ = labels == touching[int(np.argmax(sizes))]
    # heightfield: each column solid from its front-most cell back to the mount layer
    has = occ.any(axis=1)  # (n, n) over (x, z)
    has = ndimage.binary_fill_holes(has)
    first = np.where(occ.any(axis=1), np.argmax(occ, axis=1), j_mount)  # front-most occupied j per column
    j = np.arange(n)[None, :, None]
    out = has[:, None, :] & (j >= first[:, None, :]) & (j <= j_mount)
    return out & mount_region(n)


@dataclass(frozen=True)
class PrintCheck:
    """What :func:`check_printable` found."""

    watertight: bool
    """Every edge is shared by exactly two faces."""
    winding_consistent: bool
    """Neighbouring faces are wound the same way."""
    volume_mm3: float
    """Enclosed volume, mm^3 (positive: outward normals)."""
    mount_face_flat: bool
    """The faces on the mount plane are flat (all their vertices on y = MOUNT_Y), and cover the mount."""
    mount_face_area_mm2: float
    """Area of the mount face, mm^2."""
    voxels_match: bool
    """The mesh voxelizes back to the occupancy it was made from."""

    @property
    def ok(self) -> bool:
        return (self.watertight and self.winding_consistent and self.volume_mm3 > 0 and self.mount_face_flat
                and self.voxels_match)


def _trimesh(mesh: vx.Mesh):
    import trimesh

    return trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)


def occupancy_mesh(occ: np.ndarray, iterations: int = SMOOTH_ITERATIONS) -> vx.Mesh:
    """Watertight, outward-oriented mesh (m, fingertip frame) of an occupancy (module docstring, step 2).

    ``iterations`` smoothing passes at most; fewer where more would change the voxelization."""
    from skimage.measure import marching_cubes

    occ = np.asarray(occ, dtype=bool)
    if occ.ndim != 3 or not occ.any():
        raise InputError("cannot mesh an empty fingertip occupancy: the design has no cell on the mount")
    n = occ.shape[0]
    h = FINGERTIP_EXTENT / n
    padded = np.pad(occ, 1).astype(np.float32)
    verts, faces, _, _ = marching_cubes(padded, level=0.5, spacing=(h, h, h), allow_degenerate=False)
    verts = verts.astype(np.float64) - FINGERTIP_EXTENT / 2 - h / 2  # padded cell 0's centre is -extent/2 - h/2
    faces = faces.astype(np.int64)
    mesh = vx.Mesh(verts, faces)
    if _trimesh(mesh).volume < 0:
        mesh = vx.Mesh(verts, faces[:, ::-1].copy())
    for k in range(iterations, 0, -1):
        smooth = smoothed(mesh, k)
        if np.array_equal(vx.voxelize_mesh(smooth, FINGERTIP_EXTENT, n), occ):
            return smooth
    return mesh


def smoothed(mesh: vx.Mesh, iterations: int, lam: float = SMOOTH_LAMBDA, max_shift: float = SMOOTH_MAX_SHIFT,
             n: int = 16) -> vx.Mesh:
    """Laplacian smoothing that keeps the mount face on its plane and every vertex within ``max_shift``
    cells (of an ``n`` grid) of where it started."""
    v0 = mesh.vertices
    v = v0.copy()
    limit = max_shift * FINGERTIP_EXTENT / n
    on_mount = np.abs(v0[:, 1] - MOUNT_Y) < PLANE_TOLERANCE
    edges = np.concatenate([mesh.faces[:, [0, 1]], mesh.faces[:, [1, 2]], mesh.faces[:, [2, 0]]])
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    deg = np.bincount(edges.ravel(), minlength=len(v)).astype(np.float64)
    for _ in range(iterations):
        s = np.zeros_like(v)
        np.add.at(s, edges[:, 0], v[edges[:, 1]])
        np.add.at(s, edges[:, 1], v[edges[:, 0]])
        v = v + lam * (s / np.maximum(deg, 1)[:, None] - v)
        shift = v - v0
        d = np.linalg.norm(shift, axis=1, keepdims=True)
        v = v0 + shift * np.minimum(1.0, limit / np.maximum(d, 1e-15))
        v[on_mount, 1] = MOUNT_Y  # the mount face stays flat (its vertices may slide within the plane)
    return vx.Mesh(v, mesh.faces.copy())


def hole_sites(occ: np.ndarray) -> list[tuple[float, float]]:
    """The :data:`MOUNT_HOLES` whose surroundings are thick enough to drill (:data:`MOUNT_HOLE_DEPTH`)."""
    n = occ.shape[0]
    c = vx.cell_centres_1d(FINGERTIP_EXTENT, n)
    h = FINGERTIP_EXTENT / n
    j_mount = int(np.searchsorted(c, MOUNT_Y)) - 1
    need = int(np.ceil((MOUNT_HOLE_DEPTH + 0.001) / h))  # cells of material behind the hole's bottom
    sites = []
    for x, z in MOUNT_HOLES:
        ii = np.flatnonzero(np.abs(c - x) < h)  # the four columns around a cell-corner line
        kk = np.flatnonzero(np.abs(c - z) < h)
        block = occ[np.ix_(ii, np.arange(j_mount - need + 1, j_mount + 1), kk)]
        if len(ii) == 2 and len(kk) == 2 and block.all():
            sites.append((x, z))
    return sites


def mount_holes(mesh: vx.Mesh, sites: list[tuple[float, float]]) -> vx.Mesh:
    """The mesh with blind holes drilled from the mount face at ``sites`` (x, z), by manifold3d."""
    if not sites:
        return mesh
    import manifold3d as m3

    solid = m3.Manifold(m3.Mesh64(np.ascontiguousarray(mesh.vertices, dtype=np.float64),
                                  np.ascontiguousarray(mesh.faces, dtype=np.uint64)))
    if solid.status() != m3.Error.NoError:
        raise InputError(f"the fingertip mesh is not a manifold solid ({solid.status()}); cannot drill holes")
    r = MOUNT_HOLE_DIAMETER / 2
    for x, z in sites:
        # a cylinder along +z, turned to run along -y from just behind the mount face into the pad
        cyl = m3.Manifold.cylinder(MOUNT_HOLE_DEPTH + 0.001, r, -1.0, 32, False)
        cyl = cyl.rotate([-90.0, 0.0, 0.0])  # about x: +z -> +y, so it spans y in [0, depth + 1 mm]
        cyl = cyl.translate([x, MOUNT_Y - MOUNT_HOLE_DEPTH, z])  # bottom at the depth, top 1 mm behind the face
        solid = solid - cyl
    out = solid.to_mesh64()
    return vx.Mesh(np.asarray(out.vert_properties[:, :3], dtype=np.float64), np.asarray(out.tri_verts, dtype=np.int64))


def check_printable(mesh: vx.Mesh, occ: np.ndarray) -> PrintCheck:
    """The checks of the module docstring, step 4."""
    tm = _trimesh(mesh)
    tri = mesh.vertices[mesh.faces]
    on = np.abs(tri[:, :, 1] - MOUNT_Y) < PLANE_TOLERANCE  # (F, 3)
    mount = on.all(axis=1)
    normals = tm.face_normals
    flat = bool(mount.any()) and bool(np.all(normals[mount, 1] > 1 - 1e-6))  # facing +y, toward the finger
    flat &= bool(np.all(mesh.vertices[:, 1] <= MOUNT_Y + PLANE_TOLERANCE))  # nothing behind the mount plane
    area = float(tm.area_faces[mount].sum()) * 1e6
    match = np.array_equal(vx.voxelize_mesh(mesh, FINGERTIP_EXTENT, occ.shape[0]), np.asarray(occ, dtype=bool))
    return PrintCheck(bool(tm.is_watertight), bool(tm.is_winding_consistent), float(tm.volume) * 1e9, flat, area,
                      bool(match))


def printable_mesh(occ: np.ndarray, holes: bool = True) -> tuple[vx.Mesh, PrintCheck, list[tuple[float, float]]]:
    """(mesh in m, its checks, the hole sites drilled) for a fitted occupancy; InputError if a check fails."""
    mesh = occupancy_mesh(occ)
    sites = hole_sites(occ) if holes else []
    mesh = mount_holes(mesh, sites)
    check = check_printable(mesh, occ)
    if not check.ok:
        raise InputError(f"the fingertip mesh failed its printability checks ({check}): not written")
    return mesh, check, sites
