"""``grammargrasp show``: draw dataset samples, or a gallery of one part per class, as PNG."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    from ..voxels import SUPPORTED_GRIDS

    p = sub.add_parser(
        "show", help="draw samples (voxels beside the exact mesh) or a gallery of classes to PNG",
        description="Draw target samples of a dataset, voxels beside the exact mesh, or a gallery of one "
        "freshly generated part per FeatureNet class (--gallery targets). Writes a PNG.")
    p.add_argument("dataset", nargs="?", type=Path, help="a target dataset (.h5)")
    p.add_argument("--index", default="0,1,2", help="comma-separated sample indices (default 0,1,2)")
    p.add_argument("--gallery", choices=("targets", "fingertips"), default=None,
                   help="draw one example per class (targets) or per family (fingertips) instead")
    p.add_argument("--mesh", action="store_true", help="gallery: draw exact meshes instead of voxels")
    p.add_argument("--grid", type=int, default=16, choices=SUPPORTED_GRIDS, help="gallery: grid (default 16)")
    p.add_argument("--seed", type=int, default=0, help="gallery: random seed (default 0)")
    p.add_argument("--out", type=Path, default=Path("show.png"), help="output PNG (default show.png)")
    p.set_defaults(func=_show)


def _show(args: argparse.Namespace) -> int:
    from .. import plots

    if args.out.suffix.lower() != ".png":
        raise InputError(f"--out {args.out}: pictures are written as PNG; give a name ending in .png")
    args.out.parent.mkdir(parents=True, exist_ok=True)

    if args.gallery == "targets":
        out = plots.gallery_figure(target_gallery(args.grid, args.seed), 0.12, args.out, voxels=not args.mesh)
    elif args.gallery == "fingertips":
        from ..fingertips import gallery_items

        out = gallery_items(args.out, grid=args.grid, seed=args.seed, voxels=not args.mesh)
    else:
        if args.dataset is None:
            raise InputError("give a dataset to draw, or --gallery targets|fingertips")
        from ..io import read_target

        try:
            indices = [int(i) for i in args.index.split(",") if i.strip()]
        except ValueError:
            raise InputError(f"--index must be comma-separated integers, got {args.index!r}") from None
        items = []
        extent = 0.12
        for i in indices:
            s = read_target(args.dataset, i)
            name = "imported" if s.label < 0 else _class_name(s.label)
            items.append((f"#{i} {name}", s.voxels, s.mesh))
        out = plots.samples_figure(items, extent, args.out)
    print(f"wrote {out}")
    return 0


def _class_name(label: int) -> str:
    from ..features import CLASS_NAMES

    return CLASS_NAMES[label]


def target_gallery(grid: int, seed: int) -> list:
    """One part per class, unrotated and centred, with its voxels and mesh."""
    import numpy as np

    from ..features import CLASS_NAMES
    from ..targets import Augmentation, TargetConfig, sample_part, voxelize_part

    rng = np.random.default_rng(seed)
    config = TargetConfig(parts=1, samples=1, grid=grid)
    items = []
    for cid, name in enumerate(CLASS_NAMES):
        spec = sample_part(rng, cid, config)
        part = spec.part()
        vox, _ = voxelize_part(part, Augmentation(np.array([1.0, 0, 0, 0]), 1.0), grid, config.extent)
        items.append((name, vox, part.mesh()))
    return items
