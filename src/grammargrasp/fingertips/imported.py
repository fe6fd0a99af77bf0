"""A fingertip from a mesh file: a printed design (``grammargrasp design`` writes one) for ``--fingertip``.

The mesh is in millimetres, in the fingertip frame (docs/formats.md): the design for the +y finger,
mount face on the plane y = +10 mm, contact surface toward -y, inside the 40 mm fingertip cube. The
simulator voxelizes it in the fingertip grid and merges the cells into boxes, as it does a dataset
design, and mirrors it on the -y finger.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import voxels as vx
from ..errors import InputError
from .design import DEFAULT_FRICTION, FINGERTIP_EXTENT
from .families import MOUNT_Y

MESH_UNITS = "mm"
"""Units of a fingertip mesh file (what ``design`` writes)."""


@dataclass(frozen=True)
class MeshFingertip:
    """A fingertip design given as a closed mesh in the fingertip frame (m)."""

    name: str
    """Where it came from (the file)."""
    mesh: vx.Mesh
    """Closed mesh, fingertip frame, metres."""
    friction: float = DEFAULT_FRICTION
    """Pad material friction at the reference environment (the printed pad's: the dataset default)."""

    family = "mesh"

    def voxels(self, n: int = 16, mirrored: bool = False) -> np.ndarray:
        """(n, n, n) bool occupancy in the fingertip grid, like ``Fingertip.voxels``."""
        occ = vx.voxelize_mesh(self.mesh, FINGERTIP_EXTENT, n)
        return occ[:, ::-1, :].copy() if mirrored else occ


def load_mesh_fingertip(path: str | Path, friction: float = DEFAULT_FRICTION) -> MeshFingertip:
    """Read a fingertip mesh (STL/OBJ/PLY, millimetres, fingertip frame); a clear error when it does not sit
    on the pad mount."""
    from ..io import load_mesh

    mesh = load_mesh(path, MESH_UNITS)
    lo, hi = mesh.bounds
    tol = 1e-6
    if hi[1] > MOUNT_Y + tol or np.abs(mesh.bounds).max() > FINGERTIP_EXTENT / 2 + tol:
        raise InputError(f"fingertip mesh {path} spans {np.round(lo * 1e3, 1).tolist()} to "
                         f"{np.round(hi * 1e3, 1).tolist()} mm: a fingertip must lie in front of the mount plane "
                         f"y = {MOUNT_Y * 1e3:.0f} mm inside the {FINGERTIP_EXTENT * 1e3:.0f} mm fingertip cube, "
                         "in millimetres (as `grammargrasp design` writes it)")
    tip = MeshFingertip(str(path), mesh, float(friction))
    if not tip.voxels().any():
        raise InputError(f"fingertip mesh {path} fills no cell of the 16^3 fingertip grid: it is too thin")
    return tip
