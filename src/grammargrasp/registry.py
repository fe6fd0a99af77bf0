"""Names that the command line offers as ``choices`` and that its modules define, kept here so that
building the parser (``grammargrasp --help``, a usage error) imports neither torch nor MuJoCo.

Each name is defined once, here, and imported by the module that implements it.
"""

MODEL_KINDS = ("ae1", "ae2", "ae3")
"""The three autoencoders (:mod:`.checkpoint`)."""

PART_SPACES = ("latent", "pose")
"""The search spaces of :func:`.experiments.explore_part` (of ``explore.SPACES``): AE3's latent space, or
the raw pose."""

SPLITS = ("train", "val", "test")
"""The autoencoders' splits, in the order of their codes in the datasets."""
EVAL_SPLITS = (*SPLITS, "all")
"""The splits a checkpoint can be scored on (:mod:`.metrics`; ``all``: the whole dataset)."""
