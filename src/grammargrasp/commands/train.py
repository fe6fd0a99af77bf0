"""``grammargrasp train ae1|ae2|ae3``: a thin wrapper over grammargrasp.train.train_ae1/2/3."""

from __future__ import annotations

import argparse

from ..errors import InputError
from .argtypes import positive_int

_SUMMARY = ("voxel_accuracy", "iou", "vector_accuracy", "pose_error_mm", "pose_error_deg", "latent_accuracy",
            "head_auc", "masked_fingertip_mse", "masked_fingertip_pose_mse",
            "target_iou", "fingertip_iou", "class_head_accuracy", "random_pose_error_deg")


def register(subparsers: argparse._SubParsersAction) -> None:
    from ..registry import AUGMENTS, LR_SCHEDULES, POSE_ROTATIONS, VOXEL_BLOCKS, VOXEL_DOWNSAMPLES, VOXEL_NORMS
    from ..registry import MODEL_KINDS as KINDS

    p = subparsers.add_parser(
        "train", help="train AE1 (target), AE2 (fingertip + pose) or AE3 (fusion)",
        description="Train one autoencoder; a checkpoint is written every epoch, --resume continues it. "
                    "AE3 needs the trained AE1 and AE2 (kept frozen). See docs/autoencoders.md.")
    p.add_argument("model", choices=KINDS)
    p.add_argument("--data", required=True, help="target dataset (ae1, ae3) or fingertip dataset (ae2), HDF5")
    p.add_argument("--fingertips", help="fingertip dataset (ae3)")
    from ..weights import NAMED

    shipped = ", ".join(NAMED)
    p.add_argument("--ae1", default="runs/ae1",
                   help="AE1 checkpoint or run folder, an AE3 checkpoint that holds it, or a shipped name "
                   f"({shipped}) (ae3; default runs/ae1)")
    p.add_argument("--ae2", default="runs/ae2",
                   help="AE2 checkpoint or run folder, an AE3 checkpoint that holds it, or a shipped name "
                   f"({shipped}) (ae3; default runs/ae2)")
    p.add_argument("--grasps", help="grasp dataset (ae3): grasp-aware training with the grasp-quality head; "
                   "without it AE3 is trained on random pairs, the paper's pairing (docs/grasps.md)")
    p.add_argument("--head-weight", type=float, default=1.0,
                   help="weight of the grasp head's success cross-entropy (ae3 --grasps; default 1)")
    p.add_argument("--tune-pose", choices=("none", "encoder", "path"), default="none",
                   help="what of AE2's pose path trains with AE3 and the head (ae3 --grasps), so the pose code F_p "
                   "is shaped by grasp success: none, the encoder, or encoder and decoder (path) (default none; "
                   "docs/grasp-aware.md)")
    p.add_argument("--pose-path-weight", type=float, default=1.0,
                   help="weight of AE2's own pose round trip while its pose path is tuned (default 1)")
    p.add_argument("--mask", action="store_true",
                   help="the masked AE3 (ae3 --grasps): a learned mask token, and every successful triple also "
                   "reconstructed from a copy with its fingertip slots (F_G) hidden, so that AE3 can propose a "
                   "fingertip for a part (docs/design.md)")
    p.add_argument("--mask-schedule", metavar="P1,P2,P3,P4",
                   help="probabilities of the masking modes fingertip, fingertip_part, fingertip_pose, "
                   "fingertip_target (implies --mask; default 0.5,0.2,0.2,0.1)")
    p.add_argument("--mask-from", metavar="CHECKPOINT",
                   help="make the masked AE3 on this unmasked grasp-aware AE3 (a path or shipped name, e.g. "
                   "grasp-aware): by default only the mask token is learnt, everything else frozen, so the unmasked "
                   "outputs stay the checkpoint's exactly (see --mask-encoder, --mask-distil); AE1 and AE2 come from "
                   "it (--ae1/--ae2 are not used; implies --mask; docs/design.md)")
    p.add_argument("--mask-encoder", action="store_true",
                   help="with --mask-from: also learn a second encoder for masked inputs, started as a copy of the "
                   "checkpoint's; the unmasked path stays the checkpoint's exactly")
    p.add_argument("--mask-distil", type=float, default=0.0, metavar="W",
                   help="with --mask-from: train the whole masked recipe from the checkpoint, plus W x a term that "
                   "holds its unmasked encoding and decoding to the checkpoint's (default 0: all but the token frozen)")
    p.add_argument("--mask-weight", type=float, default=0.5,
                   help="weight of the masked copies' terms in the training loss (--mask; default 0.5)")
    p.add_argument("--target-rows", type=int, default=0, metavar="K",
                   help="K extra targets a batch (ae3 --grasps), drawn from every target sample of the split, each "
                   "beside the fingertip and pose of a successful grasp of the batch; AE3 must give back their z_T, "
                   "so z_C carries any part, not only the grasp pairs' (default 0, none; docs/autoencoders.md)")
    p.add_argument("--target-weight", type=float, default=1.0,
                   help="weight of the --target-rows term (default 1)")
    p.add_argument("--pose-rows", type=int, default=0, metavar="K",
                   help="K poses a step of the fingertip dataset's own (the random poses AE2 was trained on) "
                   "beside the grasp poses, in AE2's pose-path refit and, with --tune-pose, in its round trip: AE2 "
                   "keeps its pose round trip on any pose while it learns the grasps' (ae3 --grasps; default 0, "
                   "none; docs/autoencoders.md)")
    p.add_argument("--pose-rows-weight", type=float, metavar="W",
                   help="weight of the --pose-rows term while the pose path is tuned (default: --pose-path-weight's)")
    p.add_argument("--pose-hidden", type=int, metavar="W",
                   help="give AE2 a fresh pose path of width W (its two MLPs; F_p keeps its size), trained by the "
                   "refit of --pose-steps in place of AE2's own (ae3 --grasps; default: AE2's pose path as trained)")
    p.add_argument("--pose-steps", type=int, default=3000, metavar="N",
                   help="Adam steps of the refit of AE2's pose path to the grasp poses, before AE3 (ae3 --grasps; "
                   "default 3000)")
    p.add_argument("--fusion-hidden", metavar="W1,W2,...",
                   help="AE3's encoder MLP widths, mirrored by its decoder (ae3; default 128,128)")
    p.add_argument("--fusion-skip", action="store_true",
                   help="a linear path beside AE3's encoder and decoder MLPs, so that z_C holds at least what a "
                   "linear code of its width holds (ae3; default: the MLPs alone, the paper's)")
    p.add_argument("--channels", metavar="C1,C2,C3",
                   help="Conv3d channels of the three voxel stages (ae1, ae2; default 8,32,64)")
    p.add_argument("--norm", choices=VOXEL_NORMS, default="none",
                   help="normalisation after each voxel conv (ae1, ae2): none (the paper's, default) or "
                        "group (GroupNorm)")
    p.add_argument("--block", choices=VOXEL_BLOCKS, default="plain",
                   help="voxel stages (ae1, ae2): plain (the paper's, default) or residual (a residual unit "
                        "of two convs after each)")
    p.add_argument("--downsample", choices=VOXEL_DOWNSAMPLES, default="maxpool",
                   help="how the voxel encoder halves the grid (ae1, ae2): maxpool (the paper's, default) "
                        "or strided (a stride-2 conv)")
    p.add_argument("--rotation", choices=POSE_ROTATIONS, default="quat",
                   help="what AE2's pose decoder outputs for the rotation (ae2): quat (a quaternion, the "
                        "paper's, default) or 6d (two columns of the rotation matrix, made orthonormal: "
                        "continuous in the rotation, unlike a quaternion)")
    p.add_argument("--feature-weight", type=float, default=0.0,
                   help="extra BCE weight of the removed material's cells, the machined feature (ae1; "
                        "default 0, every cell alike)")
    p.add_argument("--class-weight", type=float, default=0.0,
                   help="weight of a cross-entropy term of the feature class from z_T by a linear head, "
                        "so that the class is linear in the latent (ae1; default 0, no head)")
    p.add_argument("--log-scales", action="store_true",
                   help="standardise the mass and principal moments as logarithms, so a relative error costs "
                        "the same on small and large parts (ae1; default: SI units, the paper's)")
    p.add_argument("--class-only", action="store_true",
                   help="train AE1's encoder and class head on the class alone, no reconstruction: the "
                        "supervised ceiling of the linear probe for this encoder and data (ae1; the weights "
                        "are a classifier, not an autoencoder, so train ae3 refuses them)")
    p.add_argument("--augment", choices=AUGMENTS, default="none",
                   help="turn each training sample by a symmetry of the grid, drawn afresh every epoch (ae1): "
                        "rotations (the 24 that turn the part), symmetries (those and their 24 mirror images) "
                        "or none (the samples as stored, default); the centre of mass turns with the voxels")
    p.add_argument("--lr-schedule", choices=LR_SCHEDULES, default="constant",
                   help="learning rate over the --epochs: constant (default), cosine (down to 0) or "
                        "onecycle (a rise over 30 %% of the steps, then down); with a schedule --epochs "
                        "may not change on --resume")
    p.add_argument("--epochs", type=int, default=50, help="maximum epochs (default 50)")
    p.add_argument("--batch-size", type=positive_int, default=256, help="samples or pairs per step (default 256)")
    p.add_argument("--latent", type=positive_int, help="latent size m_T / m_G / m_C (default 32 / 48 / 32)")
    p.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate (default 1e-3)")
    p.add_argument("--seed", type=int, default=0, help="seed of init, batch order and pairing (default 0)")
    p.add_argument("--patience", type=int, default=10, help="early-stopping patience in epochs (default 10)")
    p.add_argument("--threads", type=int, help="torch threads (default: torch's)")
    p.add_argument("--device", default="cpu", help="torch device (default cpu)")
    p.add_argument("--out", help="run folder (default runs/MODEL)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last epoch")
    p.add_argument("--init-from", metavar="CHECKPOINT", default="",
                   help="ae1 / ae2: start from this checkpoint's weights (a run folder or weights file of the same "
                        "kind and architecture, or an AE3 checkpoint for its AE1 / AE2) with a fresh optimiser and "
                        "this run's --lr, --lr-schedule and --epochs, in a new --out: a fine-tuning stage, e.g. a "
                        "cosine tail after a constant-rate run (default: weights drawn from --seed)")
    p.add_argument("--json", help="write the result as JSON here")
    p.set_defaults(func=run)


def _ints(text: str, flag: str, what: str, example: str, count: int | None = None) -> tuple[int, ...]:
    """A comma list of positive ints (``count`` of them, if given) for ``flag``, or a one-line InputError."""
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        values = ()
    if not values or min(values) < 1 or (count is not None and len(values) != count):
        raise InputError(f"{flag} {text!r}: give {what}, e.g. {example}")
    return values


def _channels(text: str) -> tuple[int, int, int]:
    """--channels C1,C2,C3 -> three positive ints."""
    return _ints(text, "--channels", "three positive channel counts", "8,32,64", 3)  # type: ignore[return-value]


def _widths(text: str) -> tuple[int, ...]:
    """--fusion-hidden W1,W2,... -> positive ints."""
    return _ints(text, "--fusion-hidden", "positive layer widths", "128,128")


def _mask_from(args: argparse.Namespace) -> str:
    """--mask-from -> AE3Config.mask_from: a shipped name resolved to its file, a path as given."""
    if not args.mask_from:
        return ""
    from ..weights import NAMED, resolve

    path = resolve(args.mask_from)
    if args.mask_from not in NAMED and not path.exists():
        raise InputError(f"--mask-from {args.mask_from}: no such checkpoint; give an AE3 checkpoint, its run folder "
                         f"or a shipped name ({', '.join(NAMED)})")
    return str(path)


def _schedule(args: argparse.Namespace) -> tuple[float, ...] | None:
    """--mask / --mask-schedule -> AE3Config.mask_schedule (None: the unmasked AE3)."""
    if args.mask_schedule:
        try:
            return tuple(float(v) for v in args.mask_schedule.split(","))
        except ValueError:
            raise InputError(f"--mask-schedule {args.mask_schedule!r}: give four probabilities, e.g. "
                             "0.5,0.2,0.2,0.1") from None
    if args.mask or args.mask_from:
        from ..train.mask import MASK_SCHEDULE

        return MASK_SCHEDULE
    return None


def run(args: argparse.Namespace) -> int:
    from ..train import AE1Config, AE2Config, AE3Config, train_ae1, train_ae2, train_ae3

    common = dict(out=args.out or f"runs/{args.model}", epochs=args.epochs, batch_size=args.batch_size,
                  latent=args.latent, lr=args.lr, seed=args.seed, patience=args.patience,
                  threads=args.threads, device=args.device, lr_schedule=args.lr_schedule,
                  init_from=args.init_from)
    voxel = dict(norm=args.norm, block=args.block, downsample=args.downsample,
                 **({"channels": _channels(args.channels)} if args.channels else {}))
    if args.model == "ae3" and (args.channels or (args.norm, args.block, args.downsample) != (
            "none", "plain", "maxpool")):
        raise InputError("--channels, --norm, --block and --downsample shape AE1's and AE2's voxel stages: "
                         "give them to train ae1 / ae2 (AE3 takes those models as they are)")
    if args.model != "ae1" and args.feature_weight:
        raise InputError("--feature-weight weighs AE1's target voxels: give it to train ae1")
    if args.model != "ae2" and args.rotation != "quat":
        raise InputError("--rotation sets AE2's pose decoder: give it to train ae2 (AE3 takes AE2 as it is)")
    if args.model != "ae3" and (args.target_rows or args.target_weight != 1.0):
        raise InputError("--target-rows and --target-weight shape AE3's grasp-aware training: give them to "
                         "train ae3 --grasps")
    if args.model != "ae3" and (args.pose_rows or args.pose_steps != 3000 or args.pose_rows_weight is not None
                                or args.pose_hidden is not None):
        raise InputError("--pose-rows, --pose-rows-weight, --pose-hidden and --pose-steps shape AE2's pose path "
                         "inside AE3's grasp-aware training: give them to train ae3 --grasps")
    if args.model != "ae3" and (args.fusion_hidden or args.fusion_skip):
        raise InputError("--fusion-hidden and --fusion-skip shape AE3: give them to train ae3 (--channels shapes AE1 "
                         "and AE2)")
    if args.model != "ae1" and args.class_only:
        raise InputError("--class-only trains AE1's encoder as a classifier: give it to train ae1")
    if args.model != "ae1" and args.log_scales:
        raise InputError("--log-scales sets how AE1 standardises the physical vector: give it to train ae1")
    if args.model != "ae1" and args.augment != "none":
        raise InputError("--augment turns AE1's target samples: give it to train ae1")
    if args.model != "ae1" and args.class_weight:
        raise InputError("--class-weight trains a class head on AE1's z_T: give it to train ae1")
    try:
        if args.model == "ae1":
            cfg, fn = AE1Config(data=args.data, feature_weight=args.feature_weight,
                                      class_weight=args.class_weight, class_only=args.class_only,
                                      log_scales=args.log_scales, augment=args.augment, **voxel,
                                      **common), train_ae1
        elif args.model == "ae2":
            cfg, fn = AE2Config(data=args.data, rotation=args.rotation, **voxel, **common), train_ae2
        else:
            if not args.fingertips:
                raise InputError("train ae3 needs --fingertips (the fingertip dataset)")
            from ..weights import NAMED, resolve

            ae1, ae2 = (str(resolve(a)) if a in NAMED else a for a in (args.ae1, args.ae2))
            cfg, fn = AE3Config(data=args.data, fingertips=args.fingertips, ae1=ae1, ae2=ae2,
                                grasps=args.grasps or "", head_weight=args.head_weight,
                                tune_pose=args.tune_pose, pose_path_weight=args.pose_path_weight,
                                mask_schedule=_schedule(args), mask_weight=args.mask_weight,
                                target_rows=args.target_rows, target_weight=args.target_weight,
                                pose_rows=args.pose_rows, pose_steps=args.pose_steps,
                                pose_rows_weight=args.pose_rows_weight, skip=args.fusion_skip,
                                pose_hidden=args.pose_hidden, mask_from=_mask_from(args),
                                mask_encoder=args.mask_encoder, mask_distil=args.mask_distil,
                                **({"hidden": _widths(args.fusion_hidden)} if args.fusion_hidden else {}),
                                **common), train_ae3
    except ValueError as exc:
        raise InputError(str(exc)) from None
    res = fn(cfg, resume=args.resume)
    why = "stopped early" if res.stopped_early else "done"
    print(f"{res.kind}: {why} after {res.epochs_run} epochs; best epoch {res.best_epoch}, "
          f"val loss {res.best_val_loss:.5g}")
    shown = ", ".join(f"{k} {res.metrics[k]:.4g}" for k in _SUMMARY if k in res.metrics)
    print(f"validation: {shown}")
    print(f"weights: {res.checkpoint} (sidecar {res.checkpoint.with_suffix('.json').name}), log: {res.log}")
    if args.json:
        from ..output import strict_json, write_text

        write_text(args.json, strict_json({"kind": res.kind, "checkpoint": str(res.checkpoint),
                                           "epochs_run": res.epochs_run, "best_epoch": res.best_epoch,
                                           "best_val_loss": res.best_val_loss, "stopped_early": res.stopped_early,
                                           **res.metrics}))
    return 0
