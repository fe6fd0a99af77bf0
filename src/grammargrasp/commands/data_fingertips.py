"""``grammargrasp data fingertips``: the fingertip designs dataset (AE2's data)."""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from ..fingertips.data import FINGERTIP_GRIDS, FingertipDataConfig, generate_fingertips
from ..fingertips.design import FINGERTIP_EXTENT
from ..fingertips.families import FAMILY_NAMES
from .argtypes import positive_int
from .data import report_written


def register_fingertips(data_subparsers: argparse._SubParsersAction) -> None:
    """Add ``fingertips`` to the ``data`` command group."""
    defaults = FingertipDataConfig()
    p = data_subparsers.add_parser(
        "fingertips", help="generate the fingertip designs dataset (HDF5)",
        description="Sample fingertip designs (primitive family + parameters + smooth contact-surface "
                    "perturbation + pad friction), voxelize each in its own grid, and draw TCP poses "
                    "per design. Parallel over processes; rerun the same command to resume after a kill.",
    )
    p.add_argument("--out", type=Path, default=Path("fingertips.h5"),
                   help="output HDF5 (default fingertips.h5)")
    p.add_argument("--count", type=int, default=defaults.count,
                   help="number of designs (default %(default)s)")
    p.add_argument("--grid", type=int, default=defaults.grid, choices=FINGERTIP_GRIDS,
                   help=f"voxels per side of the {FINGERTIP_EXTENT} m fingertip grid (default %(default)s)")
    p.add_argument("--poses-per-design", type=int, default=defaults.poses_per_design,
                   help="TCP poses per design; samples = count x this (default %(default)s)")
    p.add_argument("--families", nargs="+", default=list(defaults.families), metavar="NAME",
                   help=f"families to draw from, uniformly (default all: {' '.join(FAMILY_NAMES)})")
    p.add_argument("--seed", type=int, default=0, help="root seed (default %(default)s)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="worker processes (default: all cores)")
    p.add_argument("--chunk-size", type=positive_int, default=64, help="designs per chunk file (default %(default)s)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    p.add_argument("--json", type=Path, default=None, help="also write the summary as JSON")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    config = FingertipDataConfig(count=args.count, grid=args.grid, poses_per_design=args.poses_per_design,
                                 families=tuple(args.families))
    t0 = time.perf_counter()
    out = generate_fingertips(args.out, config, seed=args.seed, workers=args.workers,
                              overwrite=args.overwrite, chunk_size=args.chunk_size)
    return report_written(out, time.perf_counter() - t0,
                          f"{config.count} designs x {config.poses_per_design} poses at {config.grid}^3",
                          (config.count, "designs"), args.json, designs=config.count,
                          samples=config.count * config.poses_per_design, grid=config.grid)
