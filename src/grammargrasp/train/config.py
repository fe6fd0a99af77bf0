"""Training configurations (frozen, one docstring per field) and the result of a run."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..output import config_json
from ..registry import AUGMENTS, LR_SCHEDULES, POSE_ROTATIONS, check_arch


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """Fields shared by the three trainings."""

    out: str = "runs/ae"
    """Run folder: weights KIND.safetensors + KIND.json, last.safetensors (resume state), log.csv."""
    epochs: int = 50
    """Maximum number of epochs."""
    batch_size: int = 256
    """Samples (AE3: target-fingertip pairs) per optimiser step."""
    latent: int | None = None
    """Latent size (m_T, m_G or m_C); None takes the architecture's default (32, 48, 32)."""
    lr: float = 1e-3
    """Adam learning rate."""
    seed: int = 0
    """Seed of weight init, batch order and AE3 pairing (SeedSequence children)."""
    patience: int = 10
    """Early stopping: epochs without a lower validation loss before stopping."""
    val_fraction: float = 0.1
    """Share of PARTS (targets) / DESIGNS (fingertips) held out for validation."""
    test_fraction: float = 0.1
    """Share of parts / designs held out for testing (used by ``evaluate``, never in training)."""
    split_seed: int = 0
    """Seed of the part/design split; keep it equal across AE1, AE2 and AE3."""
    threads: int | None = None
    """torch intra-op threads; None leaves torch's default."""
    device: str = "cpu"
    """torch device ("cpu", "cuda")."""
    lr_schedule: str = "constant"
    """Learning rate over the run's ``epochs`` x steps (:func:`.loop.lr_at`): "constant" (``lr`` throughout),
    "cosine" (from ``lr`` down to 0) or "onecycle" (up from ``lr``/25 over the first 30 % of steps, then
    down to ``lr``/25e4). A function of the step alone, so a resumed run keeps it; ``--epochs`` then
    fixes the schedule and may not change on resume."""

    init_from: str = ""
    """AE1 / AE2 only (``--init-from``): start from the weights of this checkpoint (a run folder or weights
    file of the same kind and architecture, or an AE3 checkpoint for the AE1 / AE2 it holds), normalisation
    included, with a fresh optimiser and this run's ``lr``, schedule and epochs: a fine-tuning stage such as a
    cosine tail after a constant-rate run. Empty: weights drawn from ``seed`` (the paper's)."""

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "patience"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"lr_schedule {self.lr_schedule!r} (--lr-schedule): choose one of "
                             f"{', '.join(LR_SCHEDULES)}")
        if not (self.lr > 0):
            raise ValueError(f"lr must be > 0, got {self.lr}")
        if not (0 < self.val_fraction and 0 <= self.test_fraction and self.val_fraction + self.test_fraction < 1):
            raise ValueError("val_fraction must be > 0, test_fraction >= 0 and their sum < 1")

    def to_json(self) -> dict:
        return config_json(self)


@dataclass(frozen=True, kw_only=True)
class AE1Config(TrainConfig):
    """AE1 training: target dataset -> TargetAE."""

    data: str = ""
    """Target dataset (HDF5, kind "targets")."""
    channels: tuple[int, int, int] = (8, 32, 64)
    """Conv3d channels of the three stages."""
    hidden: int = 256
    """Fully connected width between CNN features and z_T."""
    vector_weight: float = 1.0
    """Weight of the standardised physical + environment reconstruction term."""
    pos_weight: float | None = None
    """BCE weight of occupied voxels; None = sqrt(empty / occupied) on the training split."""
    norm: str = "none"
    """GroupNorm after each voxel conv stage ("group") or none ("none", the paper's)."""
    block: str = "plain"
    """Voxel stages "plain" (the paper's) or "residual" (a residual unit after each)."""
    downsample: str = "maxpool"
    """The encoder halves the grid by "maxpool" (the paper's) or a "strided" conv."""
    feature_weight: float = 0.0
    """Extra BCE weight of the removed material's cells (inside the sample's stock, empty in the part: the
    machined feature), so the feature costs more than the stock when it is lost. 0: every cell alike
    (the paper's loss). Needs the stock a generated dataset stores; samples without one get no extra."""
    class_weight: float = 0.0
    """Weight of a cross-entropy term of the feature class, predicted from z_T by a linear head, so that
    the class is linear in the latent (the linear probe of ``evaluate ae1``). 0: no head (the paper's
    loss). Needs the labels a generated dataset stores; samples without one (label -1) are left out."""
    log_scales: bool = False
    """Standardise the mass and the principal moments as logarithms (``--log-scales``): across parts of every
    size the mass spans two orders of magnitude and the moments five, so in SI units the loss all but ignores
    the small parts' errors. False: SI standardisation (the paper's)."""
    class_only: bool = False
    """Train the encoder and the linear class head on the class cross-entropy alone, with no
    reconstruction: the supervised ceiling of the linear probe for this encoder and data (how much of the
    class a z_T of this architecture can hold linearly when asked for nothing else). The weights are a
    classifier, not an autoencoder: ``evaluate ae1`` scores only the class, and ``train ae3`` refuses them."""
    augment: str = "none"
    """Turn each training sample by a symmetry of the grid drawn afresh every epoch (``train/augment.py``):
    "rotations" (the 24 that turn the part), "symmetries" (those and the 24 mirror images) or "none" (the
    samples as stored, the paper's). The centre of mass turns with the voxels; validation is never turned."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_arch(self.norm, self.block, self.downsample)
        if self.augment not in AUGMENTS:
            raise ValueError(f"augment (--augment) must be one of {', '.join(AUGMENTS)}, got {self.augment!r}")
        if not self.feature_weight >= 0:
            raise ValueError(f"feature_weight (--feature-weight) must be >= 0, got {self.feature_weight}")
        if not self.class_weight >= 0:
            raise ValueError(f"class_weight (--class-weight) must be >= 0, got {self.class_weight}")
        if self.class_only and (self.feature_weight or self.class_weight):
            raise ValueError("class_only (--class-only) trains the class alone: it takes no feature_weight "
                             "(--feature-weight) or class_weight (--class-weight)")


@dataclass(frozen=True, kw_only=True)
class AE2Config(TrainConfig):
    """AE2 training: fingertip dataset (designs + poses) -> FingertipAE."""

    data: str = ""
    """Fingertip dataset (HDF5, kind "fingertips")."""
    pose_latent: int = 16
    """Size of F_p, the pose slots at the end of z_G."""
    channels: tuple[int, int, int] = (8, 32, 64)
    """Conv3d channels of the three stages."""
    hidden: int = 256
    """Fully connected width between CNN features and F_G."""
    pose_weight: float = 1.0
    """Weight of the pose term of eq. (7)."""
    pos_weight: float | None = None
    """BCE weight of occupied voxels; None = sqrt(empty / occupied) on the training split."""
    norm: str = "none"
    """GroupNorm after each voxel conv stage ("group") or none ("none", the paper's)."""
    block: str = "plain"
    """Voxel stages "plain" (the paper's) or "residual" (a residual unit after each)."""
    downsample: str = "maxpool"
    """The encoder halves the grid by "maxpool" (the paper's) or a "strided" conv."""
    rotation: str = "quat"
    """The pose decoder's rotation output: "quat" (the paper's) or "6d" (two matrix columns)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_arch(self.norm, self.block, self.downsample)
        if self.rotation not in POSE_ROTATIONS:
            raise ValueError(f"rotation {self.rotation!r} (--rotation): choose one of {', '.join(POSE_ROTATIONS)}")


TUNE_POSE = ("none", "encoder", "path")
"""Choices of ``AE3Config.tune_pose``."""


@dataclass(frozen=True, kw_only=True)
class AE3Config(TrainConfig):
    """AE3 training on (target, fingertip) pairs with AE1 and AE2 frozen."""

    data: str = ""
    """Target dataset (the one AE1 was trained on)."""
    fingertips: str = ""
    """Fingertip dataset (the one AE2 was trained on)."""
    ae1: str = ""
    """AE1 checkpoint (weights file or run folder)."""
    ae2: str = ""
    """AE2 checkpoint (weights file or run folder)."""
    alpha: float = 1.0
    """Weight of L_G + L_T in eq. (18)."""
    beta: float = 1.0
    """Weight of L_pose in eq. (18)."""
    hidden: tuple[int, ...] = (128, 128)
    """Encoder MLP widths (mirrored by the decoder)."""
    skip: bool = False
    """A linear path beside AE3's encoder and decoder MLPs (``FusionAEConfig.skip``, ``--fusion-skip``)."""
    pairs_per_epoch: int | None = None
    """Pairs drawn per epoch; None = the larger of the two training splits (random pairing only)."""
    grasps: str = ""
    """Grasp dataset (``data grasps``). Set: grasp-aware training (AE2's pose path on grasp poses, AE3 on
    (target, fingertip, successful grasp) triples, the grasp-quality head on every candidate). Empty:
    the random pairing of the paper (the ablation)."""
    head_weight: float = 1.0
    """Weight of the head's success cross-entropy (grasp-aware)."""
    quality_weight: float = 1.0
    """Weight of the head's quality regression, mean squared error in [0, 1] units (grasp-aware)."""
    head_hidden: tuple[int, ...] = (128, 64)
    """Hidden widths of the grasp-quality head (grasp-aware)."""
    latent_noise: float = 0.1
    """Std of the noise added to z_C before decoding the positives (grasp-aware): nearby z_C decode to
    nearby grasps, which is what the latent agent's perturbations rely on."""
    pose_steps: int = 3000
    """Adam steps of the AE2 pose-path fit on grasp poses, before AE3 (grasp-aware; deterministic)."""
    bank: int = 2048
    """Successful training grasps kept in the head as start candidates (grasp-aware)."""
    tune_pose: str = "none"
    """What of AE2's pose path trains with AE3 and the head after its refit (grasp-aware; train/grasp.py):
    "none" (both frozen), "encoder" (f_FC learns, the decoder stays frozen) or "path" (encoder and
    decoder learn). Tuned, F_p is shaped by what decides a grasp, not only by reconstruction."""
    pose_path_weight: float = 1.0
    """Weight of AE2's own pose round trip on every candidate while the pose path is tuned."""
    mask_schedule: tuple[float, ...] | None = None
    """The masked AE3 (grasp-aware only; docs/design.md): probabilities of the masking modes of
    ``train.mask.MASK_MODES`` for the masked copy of every successful triple (``--mask`` takes
    ``train.mask.MASK_SCHEDULE``). None: no mask token, no masked copies (the unmasked AE3)."""
    mask_weight: float = 0.5
    """Weight of the masked copies' reconstruction and pose terms beside the unmasked ones, in the training
    loss only: the validation loss (early stopping, the best epoch) is the unmasked AE3's."""
    mask_from: str = ""
    """The masked AE3 as a mask token on a trained one (docs/design.md, "The mask token alone"): an unmasked
    grasp-aware AE3 checkpoint (path or shipped name) whose AE1, AE2, AE3 and head are kept frozen; only the
    token is learnt, on the masked copies' terms, which are then also the validation loss. So the unmasked
    model's every output, and its metrics, are the checkpoint's exactly. Empty: AE3 trained whole."""
    mask_encoder: bool = False
    """With ``mask_from``: also learn a second encoder for masked inputs (``FusionAEConfig.mask_encoder``),
    started as a copy of the checkpoint's; the unmasked path stays the checkpoint's exactly."""
    mask_distil: float = 0.0
    """With ``mask_from``: > 0 trains the whole masked recipe from the checkpoint's AE3 and head, plus this weight
    x a term holding the unmasked encoding and decoding to the checkpoint's (train/grasp.py, ``_distil_job``).
    0: everything but the token (and ``mask_encoder``) frozen."""
    target_rows: int = 0
    """Grasp-aware only (train/grasp.py): extra targets per batch, drawn from every target sample of the
    split (not only the grasp pairs' few), each beside the F_G and F_p of a successful grasp of the batch;
    AE3 must give back their z_T slots. The grasp triples teach where grasps are, these rows teach z_C to
    carry any part. 0: none (the shipped recipes)."""
    target_weight: float = 1.0
    """Weight of the ``target_rows`` term (their z_T slots' standardised squared error)."""
    pose_rows: int = 0
    """Grasp-aware only (train/grasp.py): poses of the fingertip dataset's own split (the random poses AE2
    was trained on) added to every step of AE2's pose-path refit and, with ``tune_pose``, to every batch's
    pose round trip (weighted as it is, ``pose_path_weight``): AE2 keeps its round trip on any pose while
    it learns the grasp poses. 0: none (the shipped recipes)."""
    pose_hidden: int | None = None
    """Grasp-aware only: a fresh pose path of this width for AE2 (encoder and decoder MLPs, F_p's size kept),
    trained by the refit (``pose_steps`` > 0) in place of AE2's own; AE2's voxel path is kept. None: AE2's
    pose path as it was trained (the shipped recipes)."""
    pose_rows_weight: float | None = None
    """Weight of the ``pose_rows`` term while the pose path is tuned; None: ``pose_path_weight``, the
    candidates' round trip's. (In the refit both terms weigh 1.)"""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.grasps and (self.pose_steps < 0 or self.bank < 1 or self.latent_noise < 0):
            raise ValueError("pose_steps must be >= 0, bank >= 1 and latent_noise >= 0")
        if self.tune_pose not in TUNE_POSE:
            raise ValueError(f"tune_pose {self.tune_pose!r} (--tune-pose): choose one of {', '.join(TUNE_POSE)}")
        if self.tune_pose != "none" and not self.grasps:
            raise ValueError("--tune-pose trains the pose code on grasps: give grasps (--grasps)")
        if self.target_rows < 0 or self.target_weight < 0:
            raise ValueError("target_rows (--target-rows) and target_weight (--target-weight) must be >= 0")
        if self.target_rows and not self.grasps:
            raise ValueError("--target-rows adds targets to the grasp triples: give grasps (--grasps); the "
                             "random pairing already draws every target")
        if self.pose_path_weight < 0:
            raise ValueError("pose_path_weight (--pose-path-weight) must be >= 0")
        if self.pose_rows < 0 or (self.pose_rows_weight is not None and self.pose_rows_weight < 0):
            raise ValueError("pose_rows (--pose-rows) and pose_rows_weight (--pose-rows-weight) must be >= 0")
        if self.pose_hidden is not None and (not self.grasps or self.pose_hidden < 1 or self.pose_steps < 1):
            raise ValueError("--pose-hidden gives AE2 a fresh pose path for the refit to train: give grasps "
                             "(--grasps), a width >= 1 and --pose-steps >= 1")
        if self.pose_rows and not self.grasps:
            raise ValueError("--pose-rows keeps AE2's round trip while its pose path learns the grasp poses: "
                             "give grasps (--grasps)")
        if self.mask_schedule is not None:
            from .mask import check_schedule

            if not self.grasps:
                raise ValueError("the masked AE3 (mask_schedule) is trained on grasps: give grasps (--grasps)")
            check_schedule(tuple(self.mask_schedule))
            if not self.mask_weight > 0:
                raise ValueError(f"mask_weight must be > 0, got {self.mask_weight}")
        if self.init_from:
            raise ValueError("--init-from starts AE1 or AE2 from a checkpoint; AE3 takes its AE1 and AE2 from --ae1 "
                             "and --ae2, and a trained AE3 from --mask-from")
        if self.mask_distil < 0 or (self.mask_distil and not self.mask_from):
            raise ValueError("--mask-distil holds a masked AE3 to a trained one: give --mask-from and a weight >= 0")
        if self.mask_encoder and not self.mask_from:
            raise ValueError("--mask-encoder learns a masked path beside a trained AE3: give --mask-from")
        if self.mask_from:
            if self.mask_schedule is None:
                raise ValueError("--mask-from learns a mask token: give --mask (or --mask-schedule)")
            changed = [flag for flag, on in (("--tune-pose", self.tune_pose != "none"), ("--target-rows",
                       self.target_rows), ("--pose-rows", self.pose_rows), ("--pose-hidden", self.pose_hidden),
                       ("--fusion-skip", self.skip), ("--latent", self.latent)) if on]
            if changed:
                raise ValueError(f"--mask-from keeps the checkpoint's networks as they are: leave out "
                                 f"{', '.join(changed)}")


@dataclass(frozen=True)
class TrainResult:
    """What a training run produced."""

    kind: str
    """"ae1", "ae2" or "ae3"."""
    checkpoint: Path
    """Best weights (KIND.safetensors; sidecar beside it)."""
    log: Path
    """Per-epoch CSV log."""
    epochs_run: int
    """Last completed epoch."""
    best_epoch: int
    """Epoch of the lowest validation loss (the saved weights)."""
    best_val_loss: float
    """That loss."""
    stopped_early: bool
    """True when patience ran out before ``epochs``."""
    metrics: dict = field(default_factory=dict)
    """Validation-split metrics of the best weights (also in the sidecar)."""
