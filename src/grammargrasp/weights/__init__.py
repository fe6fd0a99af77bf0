"""The shipped autoencoder weights: AE3 checkpoints that hold AE1, AE2 and AE3 (docs/autoencoders.md).

- ``ae3-every-size.safetensors``, name ``every-size``, the default since 2026-12-24: the ``tuned-pose-6d``
  recipe and grasp data on the AE1 trained on parts of every size that fits the grid (``data targets
  --edge-range 0.04,0.11 --rotation fit``, 34-110 mm) with mass and inertia standardised in log space
  (``train ae1 --log-scales``, 50 epochs, ``docs/data/ae1-wide/wide-log-50``), screened level with
  ``tuned-pose-6d`` on the validation split (docs/grasp-aware.md, "AE1 trained on every part size") and
  chosen for the range of parts it covers;
- ``ae3-tuned-pose-6d.safetensors``, name ``tuned-pose-6d``, the default from 2026-12-22 to 2026-12-24: the
  ``tuned-pose`` recipe on the longer-trained autoencoders, AE1 after 50 epochs
  (``docs/data/reproduce-full/state/ae1``) and AE2 with the 6d rotation output after 50 epochs
  (``docs/data/ablation-ae2-full/6d-constant``; docs/autoencoders.md), chosen on the validation split
  (docs/grasp-aware.md, "The longer-trained autoencoders with the 6d rotation");
- ``ae3-tuned-pose.safetensors``, name ``tuned-pose``, the default from 2026-12-17 to 2026-12-22:
  grasp-aware, with AE2's pose path shaped by grasp success during AE3's training (``train ae3 --grasps
  ... --tune-pose path --pose-path-weight 10``; docs/grasp-aware.md, "The pose code shaped by success");
- ``ae3.safetensors``, name ``grasp-aware``: the first grasp-aware recipe (AE2's pose path refitted to
  the grasp dataset's poses, then frozen; AE3 and the grasp-quality head on the grasps;
  ``grammargrasp train ae3 --grasps``, docs/grasps.md), the default until 2026-12-17;
- ``ae3-random.safetensors``, name ``random-pairing``: AE3 on random (target, fingertip, random pose)
  pairs, the paper's pairing, kept for the ablation;
- ``ae3-masked.safetensors``, name ``masked``: the grasp-aware recipe plus a learned mask token over
  the fingertip slots (``train ae3 --grasps ... --mask``), which ``grammargrasp design`` needs to
  propose a fingertip for a part (docs/design.md), ``design``'s AE3 until 2026-12-25;
- ``ae3-masked-frozen.safetensors``, name ``masked-frozen``, ``design``'s AE3 since 2026-12-25: ``grasp-aware``
  frozen, bit for bit, with only a mask token learnt on the masked copies (``train ae3 --mask-from
  grasp-aware``), so that its unmasked metrics are ``grasp-aware``'s exactly (docs/design.md, "The frozen token
  becomes design's AE3").

Commands take ``--weights NAME`` for any of them, or a path to any AE3 checkpoint.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError

WEIGHTS_DIR = Path(__file__).resolve().parent
NAMED = {"every-size": WEIGHTS_DIR / "ae3-every-size.safetensors",
         "tuned-pose-6d": WEIGHTS_DIR / "ae3-tuned-pose-6d.safetensors",
         "tuned-pose": WEIGHTS_DIR / "ae3-tuned-pose.safetensors", "grasp-aware": WEIGHTS_DIR / "ae3.safetensors",
         "random-pairing": WEIGHTS_DIR / "ae3-random.safetensors", "masked": WEIGHTS_DIR / "ae3-masked.safetensors",
         "masked-frozen": WEIGHTS_DIR / "ae3-masked-frozen.safetensors"}
"""Shipped checkpoints by name (``--weights NAME``)."""
DEFAULT = "every-size"
"""The name of the weights a command loads without ``--weights``."""
SHIPPED = NAMED[DEFAULT]
"""The default shipped checkpoint."""


def shipped_weights(name: str = DEFAULT) -> Path:
    """Path of a shipped Grammarizer checkpoint; a clear error if this install has none."""
    path = NAMED[name]
    if not path.is_file() or not path.with_suffix(".json").is_file():
        raise InputError(f"no shipped weights {path.name} in {WEIGHTS_DIR}: train them (`grammargrasp train "
                         "ae1|ae2|ae3`) and pass --weights runs/ae3")
    return path


def resolve(path: str | Path | None) -> Path:
    """A --weights value: None (the default shipped weights), a shipped name, or a checkpoint path."""
    if path is None:
        return shipped_weights()
    if str(path) in NAMED:
        return shipped_weights(str(path))
    return Path(path)


def load(path: str | Path | None = None):
    """The Grammarizer from ``path`` (an AE3 checkpoint, run folder or shipped name), or the shipped one."""
    from ..checkpoint import load_grammarizer

    return load_grammarizer(resolve(path))


def names_help() -> str:
    """The shipped names for a ``--weights`` help text, the default first: "every-size (the default), ..."."""
    return ", ".join(f"{n} (the default)" if n == DEFAULT else n for n in NAMED)
