"""``grammargrasp evaluate ae1|ae2|ae3``: a thin wrapper over grammargrasp.metrics.evaluate_checkpoint."""

from __future__ import annotations

import argparse

from .argtypes import positive_int


def register(subparsers: argparse._SubParsersAction) -> None:
    from ..registry import EVAL_SPLITS as SPLITS
    from ..registry import MODEL_KINDS as KINDS
    from ..weights import names_help

    p = subparsers.add_parser(
        "evaluate", help="reconstruction metrics of a trained AE1, AE2 or AE3",
        description="Accuracy (paper definition), IoU, physical-vector and pose errors on a split of the "
                    "dataset, re-made from the checkpoint's training config. See docs/autoencoders.md.")
    p.add_argument("model", choices=(*KINDS, "head"),
                   help="ae1|ae2|ae3: reconstruction (ae1 and ae2 also from an AE3 checkpoint, which holds "
                   "them); head: the grasp head's AUC beside a same-size raw-pose classifier (needs --grasps)")
    p.add_argument("--checkpoint", required=True,
                   help=f"weights file (MODEL.safetensors), run folder, or a shipped name ({names_help()})")
    p.add_argument("--data", required=True, help="target dataset (ae1, ae3) or fingertip dataset (ae2)")
    p.add_argument("--fingertips", help="fingertip dataset (ae3, head)")
    p.add_argument("--grasps", help="grasp dataset (head)")
    p.add_argument("--split", default="test", choices=SPLITS,
                   help="which split to score (default test)")
    p.add_argument("--batch-size", type=positive_int, default=256, help="evaluation batch size (default 256)")
    p.add_argument("--json", help="write the metrics as JSON here")
    p.add_argument("--plot", help="write a PNG of inputs beside reconstructions here")
    p.set_defaults(func=run)


def _head(args: argparse.Namespace) -> int:
    from ..errors import InputError
    from ..output import strict_json, write_text
    from ..train.grasp import head_report

    if not (args.grasps and args.fingertips):
        raise InputError("evaluate head needs --grasps (the grasp dataset) and --fingertips")
    if args.split == "all":
        raise InputError("evaluate head scores one held-out split: use --split test or val")
    from ..weights import resolve

    m = head_report(resolve(args.checkpoint), args.grasps, args.data, args.fingertips, split=args.split)
    print(f"grasp head on the {args.split} split ({m['candidates']} candidates of {m['pairs']} pairs, "
          f"positive rate {m['positive_rate']:.3f}):")
    print(f"  AUC from z_C (the head)         {m['head_auc']:.4f}")
    print(f"  AUC from the raw pose + [z_T, F_G] {m['raw_pose_auc']:.4f} (same-size MLP "
          f"{m['raw_pose_hidden']}, {m['raw_pose_epochs']} epochs)")
    print("  the head " + ("beats" if m["head_beats_raw_pose"] else "does NOT beat") + " the raw-pose classifier")
    print(f"  pose of its successful grasps, median: through AE3 {m['ae3_pose_mm']:.2f} mm, "
          f"{m['ae3_pose_deg']:.1f} deg; AE2's pose path alone {m['ae2_pose_mm']:.2f} mm, {m['ae2_pose_deg']:.1f} deg")
    if args.json:
        write_text(args.json, strict_json(m))
    return 0


def run(args: argparse.Namespace) -> int:
    from ..memory import keep_freed_memory
    from ..metrics import evaluate_checkpoint

    keep_freed_memory()  # large batches of 32^3 voxels: reuse freed pages (grammargrasp.memory)

    if args.model == "head":
        return _head(args)

    m = evaluate_checkpoint(args.model, args.checkpoint, args.data, args.fingertips, split=args.split,
                            plot=args.plot, batch_size=args.batch_size)
    n = m.get("n_samples", m.get("n_pairs"))
    print(f"{args.model} on the {args.split} split ({n} {'pairs' if args.model == 'ae3' else 'samples'}):")
    by_class = m.get("class_head_accuracy_by_class", {})
    for k, v in m.items():
        if k not in ("split", "n_samples", "n_pairs", "tolerance_rel", "feature_stock", "class_only",
                     "class_head_accuracy_by_class", "linear_latent_accuracy_by_size"):
            print(f"  {k:<28} {v:.4g}" if isinstance(v, float) else f"  {k:<28} {v}")
    if "linear_latent_accuracy_by_size" in m:
        print("  (linear: a linear code of z_GT as wide as z_C, principal components of the train split's; "
              "latent accuracy by its width: " + ", ".join(f"{k} {a:.3f}" for k, a in
                                                            m["linear_latent_accuracy_by_size"].items()) + ")")
    if by_class:
        print("  class head accuracy by class: " + ", ".join(f"{c} {a:.2f}" for c, a in by_class.items()))
    if m.get("class_only"):
        print("  (trained --class-only: a classifier, so no reconstruction is scored)")
    else:
        print(f"  (continuous elements counted correct within {100 * m['tolerance_rel']:.0f} %)")
    if "feature_stock" in m:
        print(f"  (feature IoU: removed material inside the stock; stock: {m['feature_stock']})")
    if args.model != "ae2" and args.split not in ("val", "test"):
        print("  (no linear probe: it fits on the train split and scores --split val or test)")
    if args.plot:
        print(f"picture: {args.plot}")
    if args.json:
        from ..output import strict_json, write_text

        write_text(args.json, strict_json(m))
    return 0
