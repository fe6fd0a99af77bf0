"""A PNG gallery of fingertip designs: voxels, mesh and contact-surface relief side by side."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .design import DEFAULT_GRID, FINGERTIP_EXTENT, Fingertip, build_mesh, default_fingertip, sample_fingertip
from .families import FAMILY_NAMES

log = logging.getLogger(__name__)


def gallery_designs(rng: np.random.Generator | None = None) -> list[Fingertip]:
    """One design per family: the reference designs, or perturbed random ones when ``rng`` is given."""
    if rng is None:
        return [default_fingertip(name) for name in FAMILY_NAMES]
    return [sample_fingertip(rng, name) for name in FAMILY_NAMES]


def _equal_axes(ax, lo: np.ndarray, hi: np.ndarray) -> None:
    from matplotlib.ticker import MaxNLocator

    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(4))
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(hi - lo)


def gallery_items(out: str | Path, grid: int = DEFAULT_GRID, seed: int = 0, voxels: bool = True) -> Path:
    """The ``grammargrasp show --gallery fingertips`` picture: one perturbed design per family, seeded."""
    return draw_gallery(out, gallery_designs(np.random.default_rng(seed)), grid=grid, voxels=voxels)


def draw_gallery(path: str | Path, designs: Sequence[Fingertip] | None = None, grid: int = DEFAULT_GRID,
                 dpi: int = 110, voxels: bool = True) -> Path:
    """Draw one row per design (voxels in the fingertip grid | mesh | contact relief) to a PNG file.

    The 3-D views look at the contact face (from -y); the relief map is the contact surface's
    protrusion toward the object (-y), in mm, over the pad (x across, z up). ``voxels=False`` leaves
    the voxel column out.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from ..output import save_figure
    from ..plots import add_voxels

    designs = gallery_designs() if designs is None else list(designs)
    cols = 3 if voxels else 2
    fig = plt.figure(figsize=(3.7 * cols, 2.9 * len(designs)))
    h = FINGERTIP_EXTENT / grid
    edges = -FINGERTIP_EXTENT / 2 + np.arange(grid + 1) * h
    for row, tip in enumerate(designs):
        col = 3 * row if voxels else 2 * row
        bound_mm = np.abs(tip.perturbation).sum() * 1e3
        title = f"{tip.family}  (friction {tip.friction:.2f}, |perturbation| <= {bound_mm:.2f} mm)"
        lo, hi = tip.mesh.bounds * 1e3
        if voxels:
            col += 1
            occ = tip.voxels(grid)
            ax = fig.add_subplot(len(designs), cols, col, projection="3d")
            add_voxels(ax, occ, (edges * 1e3,) * 3, "tab:orange", edgecolor="k", linewidth=0.2)
            ax.set_title(f"{tip.family}: {grid}^3 voxels ({int(occ.sum())})", fontsize=9)
            _equal_axes(ax, lo - 1, hi + 1)
            ax.view_init(elev=20, azim=-60)
            ax.set_xlabel("x mm", fontsize=7)
            ax.set_ylabel("y mm", fontsize=7)
            ax.set_zlabel("z mm", fontsize=7)
            ax.tick_params(labelsize=6)

        col += 1
        ax = fig.add_subplot(len(designs), cols, col, projection="3d")
        coarse = build_mesh(tip, spacing=0.0005)  # lighter to draw than the stored mesh
        tris = coarse.vertices[coarse.faces] * 1e3
        normal = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
        normal /= np.linalg.norm(normal, axis=1, keepdims=True) + 1e-30
        shade = 0.35 + 0.65 * np.clip(normal @ np.array([-0.3, -0.8, 0.5]), 0, 1)
        colours = np.column_stack([0.2 * shade, 0.45 * shade, 0.9 * shade, np.ones_like(shade)])
        ax.add_collection3d(Poly3DCollection(tris, facecolors=colours, edgecolor="none"))
        _equal_axes(ax, lo - 1, hi + 1)
        ax.view_init(elev=20, azim=-60)
        ax.set_title(title, fontsize=8)
        ax.set_xlabel("x mm", fontsize=7)
        ax.set_ylabel("y mm", fontsize=7)
        ax.set_zlabel("z mm", fontsize=7)
        ax.tick_params(labelsize=6)

        col += 1
        ax = fig.add_subplot(len(designs), cols, col)
        xs = np.linspace(-tip.width / 2, tip.width / 2, 161)
        zs = np.linspace(-tip.height / 2, tip.height / 2, 201)
        relief = -tip.surface(xs[:, None], zs[None, :]) * 1e3  # protrusion toward -y, mm
        im = ax.imshow(relief.T, origin="lower", cmap="viridis", aspect="equal",
                       extent=(xs[0] * 1e3, xs[-1] * 1e3, zs[0] * 1e3, zs[-1] * 1e3))
        fig.colorbar(im, ax=ax, shrink=0.8, label="protrusion mm")
        ax.set_xlabel("x mm", fontsize=7)
        ax.set_ylabel("z mm", fontsize=7)
        ax.set_title("contact relief", fontsize=9)
        ax.tick_params(labelsize=6)
    fig.tight_layout()
    path = save_figure(fig, path, dpi=dpi)
    log.info("wrote %s", path)
    return path
