"""``grammargrasp data targets|fingertips|grasps|import-mesh``: make the datasets."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from ..errors import InputError
from ..output import write_json

PAPER_PARTS, PAPER_SAMPLES = 24_000, 140_000


def register(sub: argparse._SubParsersAction) -> None:
    from ..io import UNITS
    from ..targets import PLA_DENSITY, ROTATIONS
    from ..voxels import SUPPORTED_GRIDS

    p = sub.add_parser("data", help="make the target and fingertip datasets, import your own part",
                       description="Make the HDF5 datasets the autoencoders train on (docs/formats.md).")
    dsub = p.add_subparsers(dest="data_command", metavar="DATASET", required=True)

    t = dsub.add_parser(
        "targets", help="FeatureNet machined parts, augmented, voxelized (AE1's data)",
        description="Generate FeatureNet parts (24 machining-feature classes on a cube stock), augment each "
        "by random rotation, scale and shift inside the grid, and write voxels, the physical vector "
        "[mass, com, I1..I3, mu] and an environment vector per sample. Parallel, resumable after a kill "
        "(rerun the same command), deterministic for a seed.")
    t.add_argument("--count", type=int, default=PAPER_SAMPLES, help="augmented samples (default: %(default)s, "
                   "the paper's size)")
    t.add_argument("--parts", type=int, default=None, help="distinct parts (default: count x 24/140, i.e. "
                   "24,000 for the paper's 140,000 samples)")
    t.add_argument("--grid", type=int, default=16, choices=SUPPORTED_GRIDS, help="cells per side (default 16)")
    t.add_argument("--extent", type=float, default=0.12, help="grid side in metres (default 0.12)")
    t.add_argument("--supersample", type=int, default=0, help="also store the occupied fraction per cell, "
                   "from S^3 sub-samples (default 0: off)")
    t.add_argument("--edge-range", default=None, metavar="MIN,MAX",
                   help="stock edge range in metres (default 0.04,0.075: what the hand can open around)")
    t.add_argument("--scale-range", default=None, metavar="MIN,MAX", help="augmentation scale (default 0.85,1.15)")
    t.add_argument("--rotation", choices=ROTATIONS, default="uniform",
                   help="augmentation rotation: uniform (default), cube (the stock stays axis-aligned, so every "
                   "edge below the grid extent fits, e.g. --edge-range 0.1,0.1 for FeatureNet's 100 mm parts) or fit "
                   "(uniform where the part fits the grid in some rotation, axis-aligned where it does not: with "
                   "--edge-range 0.04,0.11 one set spans every part size that fits the grid)")
    t.add_argument("--classes", default=None, help="comma-separated feature classes (default: all 24)")
    t.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    t.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes (default: all cores)")
    t.add_argument("--out", type=Path, default=Path("targets.h5"), help="output HDF5 (default targets.h5)")
    t.add_argument("--overwrite", action="store_true", help="replace an existing output")
    t.add_argument("--json", type=Path, default=None, help="also write the summary as JSON")
    t.set_defaults(func=_targets)

    m = dsub.add_parser(
        "import-mesh", help="turn your CAD part (STL/OBJ/PLY) into a target sample",
        description="Read a mesh, convert units, centre it in the target grid, voxelize it exactly and "
        "compute its mass properties (a mesh with holes is filled where they are flat; one with other holes, or a "
        "closed mesh that intersects itself, is voxelized by its generalized winding number, with a warning). "
        "Writes a one-sample dataset (--out), appends it to an existing dataset (--append), and/or writes a "
        "binvox file (--binvox).")
    m.add_argument("mesh", type=Path, help="PART.stl / .obj / .ply")
    m.add_argument("--units", choices=tuple(UNITS), default=None,
                   help="units of the file (guessed from its size, with a warning, if omitted)")
    m.add_argument("--grid", type=int, default=16, choices=SUPPORTED_GRIDS, help="cells per side (default 16)")
    m.add_argument("--extent", type=float, default=0.12, help="grid side in metres (default 0.12)")
    material = m.add_mutually_exclusive_group()
    material.add_argument("--density", type=float, default=None, help=f"kg/m^3 (default {PLA_DENSITY:g}, PLA)")
    material.add_argument("--mass", type=float, default=None,
                          help="the part's mass in kg, instead of --density (density = mass / volume)")
    m.add_argument("--friction", type=float, default=0.4, help="surface friction coefficient (default 0.4)")
    m.add_argument("--out", type=Path, default=None, help="write a one-sample target dataset here")
    m.add_argument("--append", type=Path, default=None, help="append the sample to this target dataset")
    m.add_argument("--binvox", type=Path, default=None, help="write the voxels as binvox")
    m.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    m.add_argument("--json", type=Path, default=None, help="also write the summary as JSON")
    m.set_defaults(func=_import_mesh)

    from .data_fingertips import register_fingertips
    from .data_grasps import register_grasps

    register_fingertips(dsub)
    register_grasps(dsub)


def _pair(text: str, flag: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"{flag} takes MIN,MAX (two numbers), got {text!r}") from None
    return lo, hi


def _targets(args: argparse.Namespace) -> int:
    import time

    from ..targets import CLASS_NAMES, TargetConfig, generate_targets

    if args.count <= 0:
        raise InputError(f"--count must be positive, got {args.count}")
    parts = args.parts if args.parts is not None else max(1, round(args.count * PAPER_PARTS / PAPER_SAMPLES))
    classes = tuple(c.strip() for c in args.classes.split(",")) if args.classes else tuple(CLASS_NAMES)
    ranges = {k: _pair(getattr(args, k), "--" + k.replace("_", "-")) for k in ("edge_range", "scale_range")
              if getattr(args, k) is not None}
    config = TargetConfig(parts=parts, samples=args.count, grid=args.grid, extent=args.extent,
                          supersample=args.supersample, classes=classes, rotation=args.rotation, **ranges)
    t0 = time.perf_counter()
    out = generate_targets(args.out, config, args.seed, workers=args.workers, overwrite=args.overwrite)
    seconds = time.perf_counter() - t0
    poses = _poses(out)
    code = report_written(out, seconds, f"{args.count} samples of {parts} parts at {args.grid}^3",
                          (args.count, "samples"), args.json, parts=parts, samples=args.count, grid=args.grid,
                          poses=poses)
    lo, hi = poses["size_mm"]
    aligned = ", ".join(f"{b['size_mm'][0]:.0f}-{b['size_mm'][1]:.0f} mm: {100 * b['axis_aligned']:.0f} %"
                        for b in poses["bands"])
    print(f"  parts of {lo:.0f}-{hi:.0f} mm after the scale; axis-aligned samples: "
          f"{100 * poses['axis_aligned']:.1f} % ({aligned})")
    return code


def _poses(path: Path) -> dict:
    """Sizes and axis-aligned fraction of a target set just written (:func:`targets.poses_by_size`)."""
    import h5py

    from ..targets import poses_by_size
    from ..training_range import sample_sizes

    with h5py.File(path, "r") as f:
        rotations = f["samples/rotation"][:]
    return poses_by_size(sample_sizes(path), rotations)


def report_written(out: Path, seconds: float, what: str, rate_of: tuple[int, str], json_path: Path | None,
                   **figures) -> int:
    """Print one line for a dataset just written (what, time, rate of ``rate_of`` = (count, unit), size) and
    write the same as JSON to ``json_path``: out, ``figures``, seconds, UNIT_per_s, bytes. Exit code 0."""
    count, unit = rate_of
    summary = {"out": str(out), **figures, "seconds": round(seconds, 2), f"{unit}_per_s": round(count / seconds, 1),
               "bytes": out.stat().st_size}
    print(f"wrote {out}: {what} in {seconds:.1f} s ({summary[f'{unit}_per_s']} {unit}/s, "
          f"{summary['bytes'] / 1e6:.1f} MB)")
    if json_path is not None:
        write_json(json_path, summary)
    return 0


def _import_mesh(args: argparse.Namespace) -> int:
    from ..io import write_binvox
    from ..targets import PHYS_COM, PHYS_MASS, PHYS_MOMENTS
    from ..training_range import shipped_sidecar, warn_outside
    from ..userparts import append_imported, import_mesh, write_imported
    from ..weights import DEFAULT

    if args.out is None and args.append is None and args.binvox is None:
        raise InputError("say where the sample goes: --out NEW.h5, --append DATASET.h5 and/or --binvox F.binvox")
    part = import_mesh(args.mesh, args.units, args.grid, args.extent, args.density, args.friction, mass=args.mass)
    warn_outside(part.physical, shipped_sidecar(), f"the {DEFAULT} weights", float(part.size.max()), DEFAULT)
    size = " x ".join(f"{s * 1000:.1f}" for s in part.size)
    mass, com, moments = part.physical[PHYS_MASS], part.physical[PHYS_COM], part.physical[PHYS_MOMENTS]
    print(f"{args.mesh}: {size} mm, mass {mass * 1000:.1f} g ({part.density:.0f} kg/m^3), {int(part.voxels.sum())} of "
          f"{args.grid ** 3} voxels occupied, principal moments {', '.join(f'{m:.3e}' for m in moments)} kg m^2")
    summary = {"mesh": str(args.mesh), "size_mm": [round(s * 1000, 3) for s in part.size],
               "mass_kg": float(mass), "density_kg_m3": part.density, "com_m": [float(c) for c in com],
               "principal_moments_kgm2": [float(m) for m in moments], "voxels_occupied": int(part.voxels.sum())}
    if args.binvox is not None:
        write_binvox(args.binvox, part.voxels, (-args.extent / 2,) * 3, args.extent)
        print(f"wrote {args.binvox}")
    if args.out is not None:
        write_imported(args.out, part, args.grid, args.extent, args.overwrite, source=str(args.mesh))
        print(f"wrote {args.out}")
    if args.append is not None:
        index = append_imported(args.append, part)
        summary["appended_index"] = index
        print(f"appended to {args.append} as sample {index} (use {args.append}:{index})")
    if args.json is not None:
        write_json(args.json, summary)
    return 0
