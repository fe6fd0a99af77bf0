"""What ``grammargrasp design`` writes: the printable STL, its scores as JSON, and two pictures.

- ``design.stl``: the best design in millimetres, fingertip frame (mount face on y = +10 mm, contact
  surface toward -y), watertight, checked (:func:`.geometry.check_printable`); print one and mirror
  nothing: the same part mounts on both fingers, turned about the approach axis.
- ``design.json``: the robust objective and its conditions, the proposal's, the print checks, the
  pose, the settings, the reload command and provenance.
- ``design.png``: the part beside the design (and the design's contact relief).
- ``grasp.png``: the grasp, simulated with the pad read back from ``design.stl``.
- ``candidates.jsonl``: every candidate's pose and scores.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from .. import voxels as vx
from ..environment import Environment
from ..errors import InputError
from ..fingertips.design import FINGERTIP_EXTENT
from ..io import TargetSample
from ..output import provenance, write_bytes, write_json
from .geometry import MOUNT_HOLE_DEPTH, MOUNT_HOLE_DIAMETER, printable_mesh
from .search import SearchResult

log = logging.getLogger(__name__)
MM = 1000.0


def stl_bytes(mesh: vx.Mesh) -> bytes:
    """Binary STL of a mesh given in metres, written in millimetres."""
    import trimesh

    data = trimesh.Trimesh(mesh.vertices * MM, mesh.faces, process=False).export(file_type="stl")
    return data if isinstance(data, bytes) else data.encode()


def design_figure(sample: TargetSample, mesh: vx.Mesh, occ: np.ndarray, title: str, out: Path) -> Path:
    """The part (its exact mesh) beside the designed pad, and the pad's relief seen from the part."""
    import matplotlib.pyplot as plt

    from ..output import save_figure
    from ..plots import draw_mesh

    fig = plt.figure(figsize=(10.5, 3.6))
    a = fig.add_subplot(1, 3, 1, projection="3d")
    draw_mesh(a, sample.mesh, 0.12, color="#4a90d9")
    a.set_title(f"part: {sample.source}", fontsize=8)
    b = fig.add_subplot(1, 3, 2, projection="3d")
    draw_mesh(b, mesh, FINGERTIP_EXTENT)
    b.view_init(elev=20, azim=-120)
    b.set_title("designed pad (fingertip frame; mount face y = +10 mm)", fontsize=8)
    c = fig.add_subplot(1, 3, 3)
    n = occ.shape[0]
    h = FINGERTIP_EXTENT / n * MM
    depth = np.where(occ.any(axis=1), (occ.sum(axis=1)) * h, np.nan)  # (x, z): pad thickness, mm
    im = c.imshow(depth.T, origin="lower", cmap="viridis",
                  extent=[-FINGERTIP_EXTENT / 2 * MM, FINGERTIP_EXTENT / 2 * MM] * 2)
    fig.colorbar(im, ax=c, label="pad thickness from the mount, mm", shrink=0.8)
    c.set_xlabel("x mm (across the finger)", fontsize=7)
    c.set_ylabel("z mm (toward the part)", fontsize=7)
    c.set_title("contact relief", fontsize=8)
    fig.suptitle(title, fontsize=9)
    return save_figure(fig, out, bbox_inches="tight")


def write_design(out: str | Path, sample: TargetSample, result: SearchResult, environment: Environment,
                 settings: dict, render: bool = True) -> dict:
    """Write the files of the module docstring into ``out``; -> the JSON written as design.json."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    best = result.best
    if best.occupancy is None or not best.occupancy.any():
        raise InputError("no candidate decoded to a pad on the mount: raise --budget or try another --seed")
    mesh, check, holes = printable_mesh(best.occupancy)
    stl = out / "design.stl"
    write_bytes(stl, stl_bytes(mesh))
    summary = {k.replace("first_", "proposal_"): v for k, v in result.summary().items()}  # the first is AE3's
    pose = ",".join(repr(float(v)) for v in best.pose)  # exact: the reload gives the same outcome
    record = {
        "target": sample.source, **summary,
        "environment": environment.to_dict(), "settings": settings, "stl": stl.name,
        "stl_units": "mm", "pad_cells": int(best.occupancy.sum()),
        "print_check": {"watertight": check.watertight, "winding_consistent": check.winding_consistent,
                        "volume_mm3": check.volume_mm3, "mount_face_flat": check.mount_face_flat,
                        "mount_face_area_mm2": check.mount_face_area_mm2, "voxels_match": check.voxels_match},
        "mount_holes_mm": [[x * MM, z * MM] for x, z in holes], "mount_hole_diameter_mm": MOUNT_HOLE_DIAMETER * MM,
        "mount_hole_depth_mm": MOUNT_HOLE_DEPTH * MM,
        "reload": f"grammargrasp grasp --target {settings.get('target', sample.source)} --fingertip {stl} "
                  f"--pose {pose}" + (f" --units {settings['units']}" if settings.get("units") else ""),
        **provenance(),
    }
    title = (f"robust objective {best.score.objective:.3f}: held in {best.score.success_rate:.0%} of the conditions, "
             f"worst least holding force {best.score.holding_force_N:.2f} N")
    design_figure(sample, mesh, best.occupancy, title, out / "design.png")
    record["pictures"] = ["design.png"]
    if render:
        from ..fingertips.imported import load_mesh_fingertip
        from ..sim import Scene, SimTarget
        from ..sim.render import render_episode

        tip = load_mesh_fingertip(stl, settings.get("pad_friction", 0.8))
        try:
            outcome = render_episode(Scene(SimTarget.from_sample(sample), tip, environment), best.pose,
                                     out / "grasp.png")
            record["pictures"].append("grasp.png")
            record["reloaded_success"] = bool(outcome.success)
            record["reloaded_least_holding_force_N"] = outcome.least_holding_force_N
        except InputError as exc:  # no EGL: the rest is written, the picture is not
            log.warning("no grasp picture: %s", exc)
    write_json(out / "design.json", record, indent=2)
    return record
