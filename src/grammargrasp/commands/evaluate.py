"""``grammargrasp evaluate ae1|ae2|ae3``: a thin wrapper over grammargrasp.metrics.evaluate_checkpoint."""

from __future__ import annotations

import argparse
import json

from .argtypes import positive_int


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "evaluate", help="reconstruction metrics of a trained AE1, AE2 or AE3",
        description="Accuracy (paper definition), IoU, physical-vector and pose errors on a split of the "
                    "dataset, re-made from the checkpoint's training config. See docs/autoencoders.md.")
    p.add_argument("model", choices=["ae1", "ae2", "ae3"])
    p.add_argument("--checkpoint", required=True, help="weights file (MODEL.safetensors) or run folder")
    p.add_argument("--data", required=True, help="target dataset (ae1, ae3) or fingertip dataset (ae2)")
    p.add_argument("--fingertips", help="fingertip dataset (ae3)")
    p.add_argument("--split", default="test", choices=["train", "val", "test", "all"],
                   help="which split to score (default test)")
    p.add_argument("--batch-size", type=positive_int, default=256, help="evaluation batch size (default 256)")
    p.add_argument("--json", help="write the metrics as JSON here")
    p.add_argument("--plot", help="write a PNG of inputs beside reconstructions here")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..metrics import evaluate_checkpoint

    m = evaluate_checkpoint(args.model, args.checkpoint, args.data, args.fingertips, split=args.split,
                            plot=args.plot, batch_size=args.batch_size)
    n = m.get("n_samples", m.get("n_pairs"))
    print(f"{args.model} on the {args.split} split ({n} {'pairs' if args.model == 'ae3' else 'samples'}):")
    for k, v in m.items():
        if k not in ("split", "n_samples", "n_pairs", "tolerance_rel"):
            print(f"  {k:<28} {v:.4g}")
    print(f"  (continuous elements counted correct within {100 * m['tolerance_rel']:.0f} %)")
    if args.plot:
        print(f"picture: {args.plot}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(m, f, indent=2)
    return 0
