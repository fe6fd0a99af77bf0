"""A user's CAD part as a target sample: voxels and physical vector, standalone or appended; and
:func:`resolve_target`, the one reading of a target reference (``DATASET.h5:INDEX``, a mesh file,
``box:...``) that every command and the API use.

The mesh is centred on the target grid by its bounding box (no rotation), voxelized exactly by ray
parity, and its mass properties come from the mesh itself at the given density (or at the density that
gives the given mass); the simulator uses the same density, so it weighs the part as its physical
vector says.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from .dataset import create_dataset, open_dataset, write_attrs
from .errors import InputError
from .io import TargetSample, load_mesh, read_target
from .output import atomic_output
from .targets import PLA_DENSITY, TargetConfig, dataset_attrs
from .voxels import Mesh, mass_properties, voxelize_mesh

DEFAULT_ENVIRONMENT = (50.0, 20.0, 0.0)  # RH %, degC, W/m^2: an indoor lab
TARGET_HELP = "DATASET.h5:INDEX, a mesh file (STL/OBJ/PLY, with --units), or box:EDGE / box:X,Y,Z (m)"
"""What :func:`resolve_target` reads, for a command's ``--help``."""


@dataclass(frozen=True)
class ImportedPart:
    """A user's part in the target frame: its mesh, voxels and vectors."""

    mesh: Mesh
    voxels: np.ndarray  # (n, n, n) uint8
    physical: np.ndarray  # (8,)
    environment: np.ndarray  # (3,)
    shift: np.ndarray  # applied to centre the part, m
    extent: float  # side of the grid it was voxelized in, m
    density: float  # kg/m^3: physical[PHYS_MASS] (kg) is density x the mesh's volume

    @property
    def size(self) -> np.ndarray:
        return self.mesh.bounds[1] - self.mesh.bounds[0]


def import_mesh(path: str | Path, units: str | None, grid: int = 16, extent: float = 0.12,
                density: float | None = None, friction: float = 0.4,
                environment: tuple[float, float, float] = DEFAULT_ENVIRONMENT,
                mass: float | None = None) -> ImportedPart:
    """Load, centre, check and voxelize a user's mesh; refuse a part that does not fit the grid.

    The material is ``density`` (kg/m^3) or, given ``mass`` (kg) instead, the density that gives the
    mesh that mass; with neither, PLA."""
    if density is not None and mass is not None:
        raise InputError("give the part's --density or its --mass, not both")
    if mass is not None and not (np.isfinite(mass) and mass > 0):
        raise InputError(f"--mass must be a positive number of kg, got {mass}")
    TargetConfig(parts=1, samples=1, grid=grid, extent=extent, density=density or PLA_DENSITY)  # validates
    if not 0 < friction < 5:
        raise InputError(f"friction must be in (0, 5), got {friction}")
    mesh = load_mesh(path, units)
    lo, hi = mesh.bounds
    shift = -(lo + hi) / 2
    centred = Mesh(mesh.vertices + shift, mesh.faces)
    size = hi - lo
    if np.any(size > extent):
        dims = " x ".join(f"{s * 1000:.1f}" for s in size)
        raise InputError(f"{path} is {dims} mm, larger than the {extent * 1000:.0f} mm target grid: check "
                         "--units, or scale the part down")
    vox = voxelize_mesh(centred, extent, grid).astype(np.uint8)
    if not vox.any():
        raise InputError(f"{path} is smaller than one {extent / grid * 1000:.1f} mm voxel: check --units")
    if mass is not None:
        density = mass / mass_properties(centred, 1.0).volume
    density = PLA_DENSITY if density is None else float(density)
    props = mass_properties(centred, density)
    physical = np.concatenate([[props.mass], props.com, props.principal_moments, [friction]])  # PHYSICAL_NAMES
    return ImportedPart(centred, vox, physical, np.asarray(environment, dtype=np.float64), shift, extent, density)


def resolve_target(spec: str, units: str | None = None, grid: int = 16) -> TargetSample:
    """The target a reference names (DESIGN.md CLI conventions): sample INDEX of ``DATASET.h5:INDEX``; a mesh
    file in ``units`` (imported at ``grid``^3, PLA, lab environment); or ``box:EDGE`` / ``box:X,Y,Z``, a box of
    those edges in metres centred on the grid (PLA, the simulator's default part friction, lab environment)."""
    if spec.startswith("box:"):
        return _box_target(spec, grid)
    head, sep, tail = spec.rpartition(":")
    if sep and head.lower().endswith((".h5", ".hdf5")):
        try:
            index = int(tail)
        except ValueError:
            raise InputError(f"{spec!r}: the index after ':' must be an integer") from None
        return read_target(head, index)
    part = import_mesh(spec, units, grid=grid)
    return TargetSample(voxels=part.voxels.astype(bool), physical=part.physical, environment=part.environment,
                        mesh=part.mesh, label=-1, source=spec, density=part.density)


def _box_target(spec: str, grid: int, extent: float = 0.12) -> TargetSample:
    """``box:EDGE`` or ``box:X,Y,Z`` (m) as a target sample; a box that does not fit the grid is the
    simulator's to refuse, as for any target."""
    from .sim.scene import DEFAULT_PART_FRICTION, box_mesh

    try:
        edges = [float(v) for v in spec[4:].split(",")]
    except ValueError:
        raise InputError(f"bad box target {spec!r}: use box:0.05 or box:0.05,0.04,0.03 (metres)") from None
    if len(edges) not in (1, 3):
        raise InputError(f"bad box target {spec!r}: give one edge or three (metres)")
    mesh = box_mesh(edges[0] if len(edges) == 1 else tuple(edges))
    props = mass_properties(mesh, PLA_DENSITY)
    physical = np.concatenate([[props.mass], props.com, props.principal_moments, [DEFAULT_PART_FRICTION]])
    return TargetSample(voxels=voxelize_mesh(mesh, extent, grid), physical=physical,
                        environment=np.asarray(DEFAULT_ENVIRONMENT, dtype=np.float64), mesh=mesh, label=-1,
                        source=spec, density=PLA_DENSITY)


def _rows(part: ImportedPart) -> dict[str, np.ndarray]:
    m = np.eye(4)
    return {
        "parts/class_id": np.array([-1], np.int16), "parts/stock_edge": np.array([np.nan]),
        "parts/params": np.full((1, 8), np.nan), "samples/label": np.array([-1], np.int16),
        "samples/voxels": part.voxels[None], "samples/physical": part.physical[None],
        "samples/environment": part.environment[None], "samples/transform": m[None],
        "samples/rotation": np.array([[1.0, 0, 0, 0]]), "samples/scale": np.array([1.0]),
        "samples/translation": np.zeros((1, 3)),
    }


def write_imported(out: str | Path, part: ImportedPart, grid: int, extent: float, overwrite: bool = False,
                   source: str = "") -> None:
    """A one-sample target dataset holding the imported part (same schema as generated ones)."""
    out = Path(out)
    if out.exists() and not overwrite:
        raise InputError(f"{out} already exists: pass --overwrite to replace it, or --append to add to it")
    config = {"imported": str(source), "grid": grid, "extent": extent}
    with atomic_output(out) as tmp, h5py.File(tmp, "w") as f:
        write_attrs(f, "targets", config, 0, dataset_attrs(TargetConfig(parts=1, samples=1, grid=grid,
                                                                         extent=extent, density=part.density)))
        for k, v in _rows(part).items():
            create_dataset(f, k, v.shape, v.dtype, resizable=True)[...] = v
        create_dataset(f, "samples/part_index", (1,), np.int64, resizable=True)[...] = 0
        _write_mesh(f, 0, part.mesh)


def append_imported(dataset: str | Path, part: ImportedPart) -> int:
    """Append the part to an existing target dataset (copy, append, rename); returns its sample index."""
    dataset = Path(dataset)
    with open_dataset(dataset, "targets", ("samples/voxels",)) as src:
        n, ext = int(src.attrs["grid_n"]), float(src.attrs["extent"])
        if part.voxels.shape[0] != n or abs(part.extent - ext) > 1e-12:
            raise InputError(f"{dataset} uses a {n}^3 grid of {ext} m; import with --grid {n} --extent {ext}")
        rows = _rows(part)
        n_parts = src["parts/class_id"].shape[0]
        index = src["samples/voxels"].shape[0]
        rows["samples/part_index"] = np.array([n_parts], np.int64)
        rows["samples/occupancy"] = part.voxels[None].astype(np.float16)
        keys = [f"{g}/{k}" for g in ("parts", "samples") for k in src[g]]
        missing = [k for k in rows if k != "samples/occupancy" and k not in keys]
        if missing:
            raise InputError(f"{dataset} lacks {', '.join(missing)}: regenerate it with this version")
        with atomic_output(dataset) as tmp, h5py.File(tmp, "w") as dst:
            for k, v in src.attrs.items():
                dst.attrs[k] = v
            history = json.loads(src.attrs.get("appended", "[]"))
            dst.attrs["appended"] = json.dumps(history + [index])
            for key in keys:
                if key not in rows:
                    raise InputError(f"{dataset} has a field {key} this version cannot fill: regenerate it")
                d = src[key]
                out = create_dataset(dst, key, (d.shape[0] + 1, *d.shape[1:]), d.dtype, resizable=True)
                step = max(1, (1 << 24) // max(1, int(np.prod(d.shape[1:])) * d.dtype.itemsize))
                for a in range(0, d.shape[0], step):
                    block = d[a : a + step]
                    out[a : a + len(block)] = block
                out[d.shape[0]] = rows[key][0]
            if "meshes" in src:
                src.copy(src["meshes"], dst, "meshes")
            _write_mesh(dst, n_parts, part.mesh)
    return index


def _write_mesh(f: h5py.File, part_index: int, mesh: Mesh) -> None:
    g = f.require_group(f"meshes/{part_index}")
    g.create_dataset("vertices", data=mesh.vertices, track_times=False)
    g.create_dataset("faces", data=mesh.faces, track_times=False)
