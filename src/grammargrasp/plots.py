"""Pictures people look at: voxels beside exact meshes, galleries of classes (matplotlib, Agg)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from .output import save_figure  # noqa: E402
from .voxels import Mesh  # noqa: E402

LIGHT = np.array([0.3, -0.5, 0.8])
"""Direction of the light that shades faces in the pictures (not normalised; only the order matters)."""


def voxel_faces(occupied: np.ndarray, edges: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The outer faces of a voxel grid: ((F, 4, 3) quads, (F, 3) outward unit normals).

    ``edges``: the cell edges along x, y and z (n + 1 values each). A face is kept where an occupied cell
    meets an empty one or the grid's border, so a solid block costs its surface, not its volume.
    """
    occ = np.asarray(occupied, dtype=bool)
    pad = np.pad(occ, 1)
    quads, normals = [], []
    for axis in range(3):
        u, v = (d for d in range(3) if d != axis)
        for sign in (1, -1):
            neighbour = np.roll(pad, -sign, axis=axis)[1:-1, 1:-1, 1:-1]
            idx = np.argwhere(occ & ~neighbour)
            if not len(idx):
                continue
            lo = np.stack([np.asarray(edges[d])[idx[:, d]] for d in range(3)], 1)
            hi = np.stack([np.asarray(edges[d])[idx[:, d] + 1] for d in range(3)], 1)
            plane = (hi if sign > 0 else lo)[:, axis]
            corners = []
            for cu, cv in ((lo, lo), (hi, lo), (hi, hi), (lo, hi)):
                c = np.empty((len(idx), 3))
                c[:, axis], c[:, u], c[:, v] = plane, cu[:, u], cv[:, v]
                corners.append(c)
            quads.append(np.stack(corners, 1))
            n = np.zeros((len(idx), 3))
            n[:, axis] = sign
            normals.append(n)
    if not quads:
        return np.zeros((0, 4, 3)), np.zeros((0, 3))
    return np.concatenate(quads), np.concatenate(normals)


def add_voxels(ax, occupied: np.ndarray, edges: Sequence[np.ndarray], color: str, edgecolor: str = "k",
               linewidth: float = 0.1) -> None:
    """Occupied cells on a 3D axis as one shaded collection of their outer faces.

    It draws what ``Axes3D.voxels`` draws, but as one collection rather than one per cell: ``voxels``
    took 140 s for six panels of nearly full 16^3 grids (2,000-odd collections each autoscaling the axes)."""
    quads, normals = voxel_faces(occupied, edges)
    shade = 0.45 + 0.55 * np.clip(normals @ (LIGHT / np.linalg.norm(LIGHT)), 0, 1)
    base = np.array(matplotlib.colors.to_rgb(color))
    ax.add_collection3d(Poly3DCollection(quads, facecolors=np.clip(shade[:, None] * base, 0, 1),
                                         edgecolors=edgecolor, linewidths=linewidth))


def draw_voxels(ax, voxels: np.ndarray, extent: float, color: str = "#4a90d9") -> None:
    """Occupied cells as cubes in the grid's metric frame (mm)."""
    n = voxels.shape[0]
    edges = (np.arange(n + 1) * extent / n - extent / 2) * 1000
    add_voxels(ax, voxels, (edges, edges, edges), color, edgecolor="#1f3b5a", linewidth=0.2)
    _frame(ax, extent)


def draw_mesh(ax, mesh: Mesh, extent: float, color: str = "#d98c4a") -> None:
    """The exact triangle mesh (mm), flat-shaded by facet normal."""
    tri = mesh.vertices[mesh.faces] * 1000
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True) + 1e-12
    shade = 0.45 + 0.55 * np.clip(normals @ np.array([0.3, -0.5, 0.8]) / 1.0, 0, 1)
    base = np.array(matplotlib.colors.to_rgb(color))
    coll = Poly3DCollection(tri, facecolors=np.clip(shade[:, None] * base, 0, 1), edgecolors="none")
    ax.add_collection3d(coll)
    _frame(ax, extent)


def _frame(ax, extent: float) -> None:
    h = extent / 2 * 1000
    ax.set_xlim(-h, h)
    ax.set_ylim(-h, h)
    ax.set_zlim(-h, h)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x mm", fontsize=6)
    ax.set_ylabel("y mm", fontsize=6)
    ax.set_zlabel("z mm", fontsize=6)
    ax.tick_params(labelsize=5)


def samples_figure(items: Sequence[tuple[str, np.ndarray, Mesh]], extent: float, out: str | Path) -> Path:
    """One row per item: its voxels beside its exact mesh."""
    fig = plt.figure(figsize=(6.4, 3.4 * len(items)))
    fig.subplots_adjust(hspace=0.45)
    for r, (title, vox, mesh) in enumerate(items):
        a = fig.add_subplot(len(items), 2, 2 * r + 1, projection="3d")
        draw_voxels(a, vox, extent)
        a.set_title(f"{title}: voxels {vox.shape[0]}^3", fontsize=8)
        b = fig.add_subplot(len(items), 2, 2 * r + 2, projection="3d")
        draw_mesh(b, mesh, extent)
        b.set_title(f"{title}: exact mesh", fontsize=8)
    return save_figure(fig, out, bbox_inches="tight")


def gallery_figure(items: Sequence[tuple[str, np.ndarray | None, Mesh | None]], extent: float,
                   out: str | Path, cols: int = 6, voxels: bool = True) -> Path:
    """A grid of small pictures, one per item (a class, a family), voxels or mesh."""
    rows = int(np.ceil(len(items) / cols))
    fig = plt.figure(figsize=(2.2 * cols, 2.3 * rows))
    for i, (title, vox, mesh) in enumerate(items):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d")
        if voxels and vox is not None:
            draw_voxels(ax, vox, extent)
        elif mesh is not None:
            draw_mesh(ax, mesh, extent)
        ax.set_title(title.replace("_", " "), fontsize=7)
        ax.set_axis_off()
    return save_figure(fig, out, bbox_inches="tight")
