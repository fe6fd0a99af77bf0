"""The range of parts a set of weights was trained on, stored in the sidecar, and the one-line warning
when a user's part lies outside it (issue 10).

The range is measured, never assumed: per element of the physical vector ``[mass, com(3), I1, I2, I3,
mu]``, the minimum and maximum over the target samples of the training split, and the part's *size*,
the longest edge of its bounding box in its own frame: for a generated part the stock edge after the
augmentation's scale (``parts/stock_edge`` x ``samples/scale``; a feature never shortens the stock's
extent along all of its axes), for a user's mesh or box its bounding box as given (``import-mesh``
centres a mesh without rotating it). A sample of a generated dataset sits rotated in the target frame,
so its size is not checked when it is the user's target (its physical vector still is). The
generator's own ranges (stock edge, scale, friction) are kept beside it when the dataset records them.

``python -m grammargrasp.training_range --checkpoint W.safetensors --data TARGETS.h5 --write`` adds the
range to an existing sidecar (the shipped ones were made so), from the split its training config names.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

import numpy as np

from .targets import PHYSICAL_NAMES

log = logging.getLogger(__name__)

SIZE_KEY = "size_m"
_GENERATOR_KEYS = ("edge_range", "scale_range", "friction_range", "extent")
# how each quantity is shown in the warning: (name, unit, factor)
_SHOW = {SIZE_KEY: ("size", "mm", 1e3), "mass_kg": ("mass", "g", 1e3), "com_x_m": ("COM x", "mm", 1e3),
         "com_y_m": ("COM y", "mm", 1e3), "com_z_m": ("COM z", "mm", 1e3), "I1_kgm2": ("I1", "kg m^2", 1.0),
         "I2_kgm2": ("I2", "kg m^2", 1.0), "I3_kgm2": ("I3", "kg m^2", 1.0), "mu": ("friction", "", 1.0)}


def training_range(physical: np.ndarray, size: np.ndarray | None = None, generator: dict | None = None,
                   source: str = "") -> dict:
    """The stored range: min and max of each physical element over ``physical`` (S, 8), the training
    split's vectors, and of ``size`` (S,) in m where it is finite; ``generator`` is the dataset's generating
    config (its ranges are copied)."""
    p = np.asarray(physical, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != len(PHYSICAL_NAMES) or len(p) == 0:
        raise ValueError(f"physical must be (S, {len(PHYSICAL_NAMES)}) with S > 0, got {p.shape}")
    out: dict = {"source": source, "samples": len(p)}
    sz = np.zeros(0) if size is None else np.asarray(size, dtype=np.float64)
    sz = sz[np.isfinite(sz)]
    if len(sz):
        out[SIZE_KEY] = [float(sz.min()), float(sz.max())]
    for k, name in enumerate(PHYSICAL_NAMES):
        out[name] = [float(p[:, k].min()), float(p[:, k].max())]
    if generator:
        out["generator"] = {k: generator[k] for k in _GENERATOR_KEYS if k in generator}
    return out


def outside(physical: np.ndarray, rng: dict, size: float | None = None) -> list[str]:
    """The quantities of one part (physical vector (8,), size in m or None) outside ``rng``, each as
    'mass 820 g (trained 13.6 to 518 g)'; empty when the part lies inside."""
    p = np.asarray(physical, dtype=np.float64)
    values = {n: float(p[k]) for k, n in enumerate(PHYSICAL_NAMES)}
    if size is not None:
        values = {SIZE_KEY: float(size), **values}
    found = []
    for key, v in values.items():
        if key not in rng:
            continue
        lo, hi = rng[key]
        if not lo <= v <= hi:
            name, unit, f = _SHOW[key]
            u = f" {unit}" if unit else ""
            found.append(f"{name} {_fmt(v * f)}{u} (trained {_fmt(lo * f)} to {_fmt(hi * f)}{u})")
    return found


def _fmt(x: float) -> str:
    if x == 0 or 1e-2 <= abs(x) < 1e3:
        return f"{x:.3g}"
    return f"{x:.0f}" if 1e3 <= abs(x) < 1e6 else f"{x:.2e}"


def covering_weights(physical: np.ndarray, size: float | None = None, skip: str | None = None) -> str | None:
    """The first shipped weights' name (``weights.NAMED`` order) whose training range holds the part, other
    than ``skip`` and any whose sidecar this install lacks or stores no range; None when none does."""
    from .weights import NAMED

    for name, path in NAMED.items():
        side = path.with_suffix(".json")
        if name == skip or not side.is_file():
            continue
        rng = json.loads(side.read_text()).get("training_range")
        if rng and not outside(physical, rng, size):
            return name
    return None


def warn_outside(physical: np.ndarray, sidecar: dict | None, weights: str = "the weights",
                 size: float | None = None, loaded: str | None = None) -> str | None:
    """Log one warning line when the part lies outside the range ``sidecar`` was trained on, naming the
    shipped weights trained on parts like it if there are any (``loaded``: the name of the weights in use,
    never suggested); -> the line, or None (inside, or a sidecar without a stored range)."""
    rng = (sidecar or {}).get("training_range")
    if not rng:
        return None
    found = outside(physical, rng, size)
    if not found:
        return None
    line = (f"warning: this part lies outside what {weights} were trained on: {'; '.join(found)}; "
            "expect poorer reconstructions and latents")
    better = covering_weights(physical, size, skip=loaded)
    if better:
        line += f"; the {better} weights were trained on parts like it (--weights {better})"
    log.warning(line)
    return line


def target_size(sample) -> float | None:
    """The size to check of a resolved target (``io.TargetSample``): its mesh's longest bounding-box edge,
    None for a sample of a generated dataset (rotated in the target frame; module docstring)."""
    if sample.label >= 0:
        return None
    lo, hi = sample.mesh.bounds
    return float(np.max(hi - lo))


def shipped_sidecar() -> dict | None:
    """The default shipped weights' sidecar, or None when this install has none."""
    from .weights import SHIPPED

    p = SHIPPED.with_suffix(".json")
    return json.loads(p.read_text()) if p.is_file() else None


def dataset_generator(path: str | Path) -> dict | None:
    """The generating config stored in a target dataset's attributes, or None."""
    import h5py

    with h5py.File(path, "r") as f:
        text = f.attrs.get("config")
    try:
        return json.loads(text) if text is not None else None
    except (TypeError, json.JSONDecodeError):
        return None


def range_of_split(data: str | Path, training: dict) -> dict:
    """The range over the training split of target dataset ``data``, the split rebuilt from a sidecar's
    ``training`` config (split_seed, val_fraction, test_fraction) as training made it."""
    from .train.data import load_targets, split_by_group

    tg = load_targets(data)
    rows = split_by_group(tg.part_index, training.get("val_fraction", 0.1), training.get("test_fraction", 0.1),
                          training.get("split_seed", 0), "parts")["train"]
    return training_range(tg.physical[rows].numpy(), sample_sizes(data)[rows], dataset_generator(data),
                          Path(data).name)


def sample_sizes(data: str | Path) -> np.ndarray:
    """(S,) size of each sample of a target dataset, m: stock edge x scale (NaN without a stock)."""
    from .train.data import load_target_extras

    ex = load_target_extras(data)
    if ex.stock_edge is None or ex.scale is None:
        n = 0 if ex.label is None else len(ex.label)
        return np.full(n, np.nan)
    return ex.stock_edge * ex.scale


def main(argv: list[str] | None = None) -> int:
    """Compute the training range of a checkpoint from its target dataset; print it, or write it in."""
    from .checkpoint import model_paths, read_sidecar
    from .errors import InputError
    from .output import write_json

    ap = argparse.ArgumentParser(prog="python -m grammargrasp.training_range", description=main.__doc__)
    ap.add_argument("--checkpoint", required=True, help="weights file (KIND.safetensors) with its sidecar")
    ap.add_argument("--data", required=True, help="the target dataset the sidecar's training config names")
    ap.add_argument("--write", action="store_true", help="store the range in the sidecar (else print it)")
    args = ap.parse_args(argv)
    try:
        side = read_sidecar(args.checkpoint)
        named = Path(str(side.get("training", {}).get("data", ""))).name
        if named != Path(args.data).name:
            raise InputError(f"the sidecar says it was trained on {named!r}, not {Path(args.data).name!r}")
        rng = range_of_split(args.data, side.get("training", {}))
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.write:
        _, sidecar = model_paths(args.checkpoint, side["kind"])
        write_json(sidecar, {**side, "training_range": rng}, indent=2, sort_keys=True, newline=True)
        print(f"wrote training_range into {sidecar}")
    else:
        print(json.dumps(rng, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
