"""The shipped autoencoder weights: one AE3 checkpoint that holds AE1, AE2 and AE3 (docs/autoencoders.md)."""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError

WEIGHTS_DIR = Path(__file__).resolve().parent
SHIPPED = WEIGHTS_DIR / "ae3.safetensors"


def shipped_weights() -> Path:
    """Path of the shipped Grammarizer checkpoint; a clear error if this install has none."""
    if not SHIPPED.is_file() or not SHIPPED.with_suffix(".json").is_file():
        raise InputError(f"no shipped weights in {WEIGHTS_DIR}: train them (`grammargrasp train ae1|ae2|ae3`) and "
                         "pass --weights runs/ae3")
    return SHIPPED


def load(path: str | Path | None = None):
    """The Grammarizer from ``path`` (an AE3 checkpoint or run folder), or the shipped one."""
    from ..checkpoint import load_grammarizer

    return load_grammarizer(path if path is not None else shipped_weights())
