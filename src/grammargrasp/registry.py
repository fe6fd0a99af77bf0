"""Names that the command line offers as ``choices`` and that its modules define, kept here so that
building the parser (``grammargrasp --help``, a usage error) imports neither torch nor MuJoCo.

Each name is defined once, here, and imported by the module that implements it.
"""

MODEL_KINDS = ("ae1", "ae2", "ae3")
"""The three autoencoders (:mod:`.checkpoint`)."""

PART_SPACES = ("latent", "pose")
"""The search spaces of :func:`.experiments.explore_part` (of ``explore.SPACES``): AE3's latent space, or
the raw pose."""

PENALTY_RULES = ("every", "success")
"""Which episodes the latent space's eq. (23) reconstruction terms are charged on (``explore --penalty-on``;
``explore.base.PENALTY_ON`` says what each means)."""
DEFAULT_PENALTY_ON = "success"
"""The rule of ``explore`` and ``sweep`` without ``--penalty-on`` (chosen on the validation split,
docs/grasp-aware.md)."""

LATENT_BASES = ("axes", "decoder")
"""The axes along which the latent explorer adapts its spread (``explore --latent-basis``): the latent
coordinates (the paper), or the decoder's pose-sensitive directions at the anchor
(``experiments.decoder_basis``)."""
DEFAULT_LATENT_BASIS = "decoder"
"""The basis of ``explore`` and ``sweep`` without ``--latent-basis`` (chosen on the validation split,
docs/grasp-aware.md, "Adapting the spread along the decoder's directions")."""

SPLITS = ("train", "val", "test")
"""The autoencoders' splits, in the order of their codes in the datasets."""
EVAL_SPLITS = (*SPLITS, "all")
"""The splits a checkpoint can be scored on (:mod:`.metrics`; ``all``: the whole dataset)."""

VOXEL_NORMS = ("none", "group")
"""Normalisation after each voxel conv stage of AE1/AE2 (:mod:`.models.layers`): none (the paper's), or
GroupNorm (one group per 8 channels)."""
VOXEL_BLOCKS = ("plain", "residual")
"""What each voxel stage holds beyond its conv: nothing (the paper's), or a residual unit of two convs."""
VOXEL_DOWNSAMPLES = ("maxpool", "strided")
"""How the voxel encoder halves the grid: MaxPool3d(2) after the conv (the paper's), or the conv at stride 2."""
POSE_ROTATIONS = ("quat", "6d")
"""What AE2's pose decoder outputs for the rotation (:class:`.models.FingertipAEConfig`): a quaternion (4
numbers, normalised; the paper's), or the first two columns of the rotation matrix (6 numbers,
Gram-Schmidt), which unlike a quaternion is a continuous function of the rotation."""
LR_SCHEDULES = ("constant", "cosine", "onecycle")
"""Learning-rate schedules of the trainings (:func:`.train.loop.lr_at`)."""
AUGMENTS = ("none", "rotations", "symmetries")
"""Grid symmetries AE1's training samples are turned by (:mod:`.train.augment`): none, the 24 rotations, or
those and their 24 mirror images."""


def check_arch(norm: str, block: str, downsample: str) -> None:
    """A clear error (ValueError) for an unknown voxel-architecture option."""
    for name, value, choices in (("norm", norm, VOXEL_NORMS), ("block", block, VOXEL_BLOCKS),
                                 ("downsample", downsample, VOXEL_DOWNSAMPLES)):
        if value not in choices:
            raise ValueError(f"{name} {value!r} (--{name}): choose one of {', '.join(choices)}")


DESIGN_WEIGHTS = "masked-frozen"
"""The shipped AE3 that ``design``, ``design-compare`` and ``bench design`` load without ``--weights``: the
frozen ``grasp-aware`` with a learnt mask token, which keeps the unmasked model exactly (docs/design.md, "The
frozen token becomes design's AE3"); ``masked`` (the whole recipe trained with masks) was the default before."""
DESIGN_STARTS = ("proposal", "families", "both")
"""Where ``grammargrasp design`` starts its search (``DesignConfig.starts``; docs/design.md)."""
DESIGN_BUDGET = 320
"""``grammargrasp design``'s default candidates: the episodes the 8 families' searches of ``design-compare`` share
(8 x 40), the budget at which ``--starts both`` beat the best family on 32 of 48 test parts (docs/design.md)."""
DESIGN_START = "both"
"""``grammargrasp design``'s default start (chosen on the validation split; docs/design.md, section 2)."""
DESIGN_STARTS_HELP = (
    "where the design search starts: proposal (AE3's masked completion); families (the proposal and "
    "the families' pads encoded beside the part, 7 candidates at 16^3, are simulated first and the explorer "
    "sets out from the best); both (the same 7 first, then the explorer sets out from the proposal and from "
    "the best of the families' encodings, with half of the rest of the budget each)")
