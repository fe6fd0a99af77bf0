"""Every whole-file output, and the provenance that makes an output self-describing.

A write goes to a temporary sibling (same folder, so the rename never crosses file systems), is flushed
to disk, and is renamed onto the target with ``os.replace``: a reader finds the old file or the new one,
never half of one, even after a kill. On any failure the temporary is removed and an old file is left as
it was. Missing parent folders are made. Appends to logs (``records.jsonl``, episode logs, the training
CSV) stay appends by design and do not come here; rewriting a whole log does.

Provenance: :func:`library_versions`, :func:`git_revision` and :func:`config_json` (a frozen dataclass as
JSON-ready data), so that every output can carry its config, versions and source revision (STYLE 7).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from . import __version__
from .errors import InputError

LIBRARIES = ("numpy", "h5py", "torch", "mujoco", "trimesh", "manifold3d", "cma")
"""Libraries whose versions shape the results, recorded beside every dataset, checkpoint and run."""


@contextlib.contextmanager
def atomic_output(path: str | Path) -> Iterator[Path]:
    """Yield a temporary sibling of ``path`` to write; on success it replaces ``path``, on failure it is deleted.

    The temporary keeps the suffix, so writers that pick a format from the name (matplotlib, PIL, numpy,
    h5py) behave as for ``path`` itself.
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path} is a folder: give a file name")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        yield tmp
        _fsync(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _fsync(path: Path) -> None:
    """Flush a written file to disk, so the rename never outlives its content (a power cut, not a kill)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Atomically write ``data`` to ``path``."""
    with atomic_output(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | Path, text: str) -> Path:
    """Atomically write ``text`` (UTF-8) to ``path``."""
    return write_bytes(path, text.encode())


def write_json(path: str | Path, obj: Any, *, indent: int | None = 2, sort_keys: bool = False,
               newline: bool = False, default: Callable[[Any], Any] | None = None) -> Path:
    """Atomically write ``obj`` as JSON; ``indent``, ``sort_keys`` and a final ``newline`` as the file's
    readers and committed copies expect (they differ by output, and their bytes are kept)."""
    text = json.dumps(obj, indent=indent, sort_keys=sort_keys, default=default)
    return write_text(path, text + "\n" if newline else text)


def strict_json(obj: Any) -> str:
    """JSON that strict parsers accept: NaN and infinities (undefined or unreached figures) become null."""
    return json.dumps(_finite(obj), indent=2, sort_keys=True, allow_nan=False)


def _finite(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    return obj


def save_figure(fig: Any, path: str | Path, *, dpi: float = 110, **savefig: Any) -> Path:
    """Atomically save a matplotlib figure (format from the suffix) and close it, also on failure.
    ``dpi`` and ``savefig`` (e.g. ``bbox_inches="tight"``) go to ``Figure.savefig``."""
    import matplotlib.pyplot as plt

    try:
        with atomic_output(path) as tmp:
            fig.savefig(tmp, dpi=dpi, **savefig)
    finally:
        plt.close(fig)
    return Path(path)


# --- provenance ----------------------------------------------------------------------------------


def library_versions() -> dict[str, str]:
    """Versions of this package and of :data:`LIBRARIES`; ``"absent"`` for one that is not installed."""
    from importlib.metadata import PackageNotFoundError, version

    out = {"grammargrasp": __version__}
    for name in LIBRARIES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "absent"
    return out


def git_revision() -> str | None:
    """The git commit of the source tree, or None outside a checkout (an installed package, no git)."""
    try:
        rev = subprocess.run(["git", "-C", str(Path(__file__).resolve().parent), "rev-parse", "HEAD"],
                             capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    if rev.returncode != 0:
        return None
    return rev.stdout.strip() or None


def provenance() -> dict[str, Any]:
    """``{"versions": ..., "git_revision": ...}``, to put beside an output."""
    return {"versions": library_versions(), "git_revision": git_revision()}


def config_json(config: Any) -> dict[str, Any]:
    """A (frozen) dataclass config as JSON-ready data: nested dataclasses as dicts, tuples as lists.

    Lists, not tuples, so that the result equals the config read back from JSON (resume checks compare them).
    """
    if not dataclasses.is_dataclass(config) or isinstance(config, type):
        raise TypeError(f"config_json needs a dataclass instance, got {type(config).__name__}")
    return _lists(dataclasses.asdict(config))


def _lists(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _lists(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_lists(v) for v in value]
    return value
