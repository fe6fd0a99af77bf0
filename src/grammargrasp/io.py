"""All reading and writing of geometry: binvox files, user meshes (STL/OBJ/PLY), target samples.

Units are converted here, at the edge: everything returned is in metres.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputError
from .output import write_bytes
from .voxels import Mesh
from .winding import WINDING_CELLS, closed_winding_range, winding_solid

log = logging.getLogger(__name__)

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
MESH_SUFFIXES = (".stl", ".obj", ".ply")


# --- binvox ------------------------------------------------------------------------------------
# Header lines, then run-length pairs (value, count <= 255). Voxel order: y fastest, then z, then x.


def write_binvox(path: str | Path, voxels: np.ndarray, translate=(0.0, 0.0, 0.0), scale: float = 1.0) -> None:
    """Write a cubic boolean grid ``voxels[x, y, z]``; the grid spans ``translate + [0, scale]^3``."""
    vox = np.asarray(voxels, dtype=bool)
    n = vox.shape[0]
    if vox.ndim != 3 or vox.shape != (n, n, n):
        raise InputError(f"binvox needs a cubic grid, got shape {vox.shape}")
    flat = vox.transpose(0, 2, 1).ravel().astype(np.uint8)
    change = np.flatnonzero(np.diff(flat)) + 1
    starts = np.concatenate([[0], change])
    lengths = np.diff(np.concatenate([starts, [flat.size]]))
    out = bytearray()
    for s, ln in zip(starts, lengths, strict=True):
        v = flat[s]
        while ln > 0:
            k = min(ln, 255)
            out += bytes((v, k))
            ln -= k
    header = (f"#binvox 1\ndim {n} {n} {n}\ntranslate {translate[0]:.9g} {translate[1]:.9g} {translate[2]:.9g}\n"
              f"scale {scale:.9g}\ndata\n").encode()
    write_bytes(path, header + bytes(out))


def read_binvox(path: str | Path) -> tuple[np.ndarray, np.ndarray, float]:
    """(voxels[x, y, z] bool, translate (3,), scale) of a binvox file."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror}") from None
    if not raw.startswith(b"#binvox"):
        raise InputError(f"{path} is not a binvox file (no '#binvox' header)")
    dims, translate, scale, pos = None, np.zeros(3), 1.0, 0
    lines = raw.split(b"\n")
    for i, line in enumerate(lines):
        pos += len(line) + 1
        words = line.decode("ascii", "replace").split()
        if not words:
            continue
        if words[0] == "dim":
            dims = tuple(int(w) for w in words[1:4])
        elif words[0] == "translate":
            translate = np.array([float(w) for w in words[1:4]])
        elif words[0] == "scale":
            scale = float(words[1])
        elif words[0] == "data":
            break
        if i > 10:
            raise InputError(f"{path}: binvox header has no 'data' line")
    if dims is None or len(set(dims)) != 1:
        raise InputError(f"{path}: binvox header lacks a cubic 'dim' line")
    body = np.frombuffer(raw[pos:], dtype=np.uint8)
    if body.size % 2:
        raise InputError(f"{path}: binvox data is truncated")
    values, counts = body[0::2], body[1::2].astype(np.int64)
    n = dims[0]
    if counts.sum() != n**3:
        raise InputError(f"{path}: binvox data holds {counts.sum()} voxels, the header says {n ** 3}")
    flat = np.repeat(values.astype(bool), counts)
    return flat.reshape(n, n, n).transpose(0, 2, 1).copy(), translate, scale


# --- user meshes -------------------------------------------------------------------------------


def guess_units(extent_in_file_units: float) -> str:
    """A guess of a mesh file's units from its largest extent: the largest unit in which the part is 1 cm to
    12 cm across (what the 120 mm target grid holds), else by size alone (parts of 1 cm to 0.5 m)."""
    for name in ("m", "cm", "mm"):
        if 0.01 <= extent_in_file_units * UNITS[name] <= 0.12:
            return name
    if extent_in_file_units < 0.5:
        return "m"
    return "cm" if extent_in_file_units < 50 else "mm"


def load_mesh(path: str | Path, units: str | None) -> Mesh:
    """Read an STL/OBJ/PLY mesh, convert it to metres and make sure it is a closed solid.

    A mesh that is not watertight is repaired (merged vertices, filled holes, consistent normals)
    when its holes are flat. Otherwise (a scan with holes, edges shared by three faces), and for a
    closed mesh that intersects itself (two overlapping bodies in one file, a fold: found by
    :func:`.winding.closed_winding_range`), its solid is what its generalized winding number encloses
    (:func:`.winding.winding_solid`), with a warning, and only a mesh whose inside is ambiguous (a
    sheet, an open shell, much of it inside out) is refused. ``units=None`` guesses, with a warning.
    """
    import trimesh

    path = Path(path)
    if units is not None and units not in UNITS:
        raise InputError(f"unknown units {units!r}: use one of {', '.join(UNITS)}")
    if not path.exists():
        raise InputError(f"mesh file {path} does not exist: check the path")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise InputError(f"{path}: unsupported mesh format {path.suffix!r}: use {', '.join(MESH_SUFFIXES)}")
    if path.stat().st_size == 0:
        raise InputError(f"{path} is empty: export the part again")
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # noqa: BLE001  (trimesh raises many types on garbage)
        raise InputError(f"{path} could not be read as {path.suffix[1:].upper()} ({exc.__class__.__name__}): "
                         "the file is truncated or not a mesh") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise InputError(f"{path} holds no triangles: export the part as a triangle mesh")
    if not np.all(np.isfinite(loaded.vertices)):
        raise InputError(f"{path} has NaN or infinite vertex coordinates: fix the export")
    loaded = trimesh.Trimesh(loaded.vertices, loaded.faces, process=True)  # merge the STL's split vertices
    if units is None:
        units = guess_units(float(np.max(loaded.extents)))
        log.warning("no --units given for %s: guessing '%s' from its size; pass --units to be sure", path, units)
    if not loaded.is_watertight:
        repaired = _fill_flat_holes(loaded, path)
        if repaired is None:
            solid = _winding_solid(loaded, path, f"is not a closed solid ({_open_edges(loaded)})")
            return Mesh(solid.vertices * UNITS[units], solid.faces)
        loaded = repaired
    if loaded.volume < 0:
        loaded.invert()
    if not loaded.volume > 0:
        raise InputError(f"{path} encloses no volume: export a solid part")
    closed = Mesh(np.asarray(loaded.vertices, dtype=np.float64), np.asarray(loaded.faces, dtype=np.int64))
    low, high = closed_winding_range(closed)
    if (low, high) != (0, 1):
        where = []
        if high > 1:
            where.append(f"{high} where it overlaps itself")
        if low < 0:
            where.append(f"{low} where it is inside out")
        closed = _winding_solid(loaded, path, f"is closed but intersects itself (winding number {', '.join(where)})")
    return Mesh(closed.vertices * UNITS[units], closed.faces)


def _fill_flat_holes(mesh, path: Path):
    """Close a mesh's holes when that is unambiguous: every hole's rim lies in one plane; else None."""
    import trimesh

    repaired = mesh.copy()
    repaired.merge_vertices()
    edges = repaired.edges_sorted
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    rim = unique[counts == 1]
    scale = float(np.max(repaired.extents))
    safe = len(rim) > 0 and not np.any(counts > 2)
    if safe:
        for loop in trimesh.graph.connected_components(rim, min_len=3):
            pts = repaired.vertices[loop]
            flatness = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)[-1] / np.sqrt(len(pts))
            safe &= flatness <= 1e-6 * scale
    if safe:
        trimesh.repair.fill_holes(repaired)
        trimesh.repair.fix_normals(repaired)
    if not (safe and repaired.is_watertight and repaired.is_winding_consistent):
        return None
    log.warning("%s was not watertight; repaired by filling its flat holes", path)
    return repaired


def _open_edges(mesh) -> str:
    """What keeps a mesh from being closed: its count of boundary edges and of edges shared by 3+ faces."""
    _, counts = np.unique(mesh.edges_sorted, axis=0, return_counts=True)
    flaws = [f"{n} {what}" for n, what in ((int((counts == 1).sum()), "boundary edges"),
                                           (int((counts > 2).sum()), "edges shared by 3+ faces")) if n]
    return ", ".join(flaws) or "not watertight"


def _winding_solid(mesh, path: Path, flaw: str) -> Mesh:
    """The solid a mesh with holes or self-intersections encloses by its winding number, in file units;
    ``flaw`` says what is wrong with it (after the path) in the warning, or in the error if it is refused."""
    import trimesh

    fixed = mesh.copy()
    trimesh.repair.fix_winding(fixed)  # one orientation per connected piece, as the winding number needs
    log.info("%s: winding numbers of %d triangles at up to %d points", path, len(fixed.faces), WINDING_CELLS**3)
    try:
        solid, median = winding_solid(Mesh(np.asarray(fixed.vertices, dtype=np.float64),
                                           np.asarray(fixed.faces, dtype=np.int64)))
    except InputError as exc:
        raise InputError(f"{path} {flaw}, and {exc}") from None
    log.warning("%s %s: voxelized by generalized winding number (%d cells along its longest side, median "
                "winding number %.2f inside)", path, flaw, WINDING_CELLS, median)
    return solid


def write_mesh(path: str | Path, mesh: Mesh) -> None:
    """Write a mesh in metres; the format follows the suffix (STL, OBJ or PLY)."""
    import trimesh

    path = Path(path)
    data = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).export(file_type=path.suffix[1:].lower())
    write_bytes(path, data if isinstance(data, bytes) else data.encode())


# --- target samples ----------------------------------------------------------------------------


@dataclass(frozen=True)
class TargetSample:
    """One target as every later stage sees it: voxels, vectors and the exact mesh (target frame)."""

    voxels: np.ndarray
    physical: np.ndarray
    environment: np.ndarray
    mesh: Mesh
    label: int
    source: str
    density: float
    """Material density, kg/m^3: physical[PHYS_MASS] (kg) is density x the mesh's volume. The simulator weighs
    the part with it, so its mass and inertia are the physical vector's."""


def read_target(path: str | Path, index: int) -> TargetSample:
    """Sample ``index`` of a target dataset, with its exact mesh rebuilt in the target frame.

    A generated part's density is the dataset's (all its parts share it); an imported part's is its
    mass over its mesh's volume, since each import may name its own (``--density``, ``--mass``)."""
    from .dataset import open_dataset
    from .targets import PHYS_MASS, part_mesh
    from .voxels import mass_properties

    with open_dataset(path, "targets", ("samples/voxels", "samples/physical", "parts/class_id")) as f:
        n = f["samples/voxels"].shape[0]
        if not -n <= index < n:
            raise InputError(f"{path} has {n} samples; index {index} is out of range")
        index %= n
        try:
            p = int(f["samples/part_index"][index])
            cls = int(f["parts/class_id"][p])
            transform = f["samples/transform"][index]
            if cls >= 0:
                mesh = part_mesh(cls, f["parts/params"][p], float(f["parts/stock_edge"][p]))
            else:
                mesh = Mesh(f[f"meshes/{p}/vertices"][()], f[f"meshes/{p}/faces"][()])
            mesh = mesh.transformed(transform)
            physical = f["samples/physical"][index]
            if cls >= 0 and "density" in f.attrs:
                density = float(f.attrs["density"])
            else:
                density = float(physical[PHYS_MASS]) / mass_properties(mesh, 1.0).volume
            return TargetSample(
                voxels=f["samples/voxels"][index].astype(bool),
                physical=physical,
                environment=f["samples/environment"][index],
                mesh=mesh,
                label=int(f["samples/label"][index]),
                source=f"{path}:{index}",
                density=density,
            )
        except (OSError, KeyError) as exc:
            raise InputError(f"{path} is damaged or truncated ({exc.__class__.__name__}): regenerate it") from None
