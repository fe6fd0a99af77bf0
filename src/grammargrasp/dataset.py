"""Chunked, parallel, resumable HDF5 dataset generation, and reading datasets back.

A dataset is made of ``n_units`` units (a target part, a fingertip design) that each own a child
seed ``SeedSequence(seed, spawn_key=(unit,))``, so the result does not depend on the number of
workers or on where a run was interrupted. Units are computed in chunks by worker processes; each
finished chunk is saved atomically as ``OUT.partial/chunk_NNNNNN.npz``. When every chunk exists they
are assembled in order into a temporary sibling that is renamed to ``OUT`` (:mod:`.output`); a killed
run resumes from the chunks on disk and the partial folder is removed at the end. See docs/formats.md.
"""

from __future__ import annotations

import contextlib
import json
import logging
import shutil
import signal
import threading
from collections.abc import Callable, Mapping
from pathlib import Path

import h5py
import numpy as np
from tqdm import tqdm

from .errors import InputError
from .output import atomic_output, git_revision, library_versions, write_json
from .parallel import check_backend, map_unordered
from .runfolder import check_same_settings

FORMAT_VERSION = 1
log = logging.getLogger(__name__)

ChunkFn = Callable[[dict, int, int, int], dict[str, np.ndarray]]


def unit_rng(seed: int, unit: int) -> np.random.Generator:
    """The generator of one unit: the ``unit``-th child of ``SeedSequence(seed)``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(unit,)))


def _chunk_path(partial: Path, index: int) -> Path:
    return partial / f"chunk_{index:06d}.npz"


def _save_chunk(partial: Path, index: int, arrays: Mapping[str, np.ndarray]) -> None:
    with atomic_output(_chunk_path(partial, index)) as tmp:
        np.savez(tmp, **{k.replace("/", "__"): v for k, v in arrays.items()})


def _load_chunk(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k.replace("__", "/"): z[k] for k in z.files}


def _run_chunk(args: tuple) -> tuple[int, dict[str, np.ndarray]]:
    fn, config, index, start, stop, seed = args
    return index, fn(config, start, stop, seed)


def generate(
    out: Path,
    kind: str,
    config: dict,
    n_units: int,
    chunk_fn: ChunkFn,
    seed: int,
    chunk_size: int = 64,
    workers: int = 1,
    overwrite: bool = False,
    attrs: Mapping[str, object] | None = None,
    progress: bool = True,
    backend: str = "process",
) -> Path:
    """Generate a dataset of ``n_units`` units into the HDF5 file ``out`` and return its path.

    ``chunk_fn(config, start, stop, seed)`` computes units ``start..stop-1`` and returns arrays keyed
    by HDF5 path (``"parts/class_id"``, ``"samples/voxels"``...); arrays of one key concatenate along
    axis 0 across chunks. ``config`` must be JSON-serialisable and fully determine the content.
    Chunks run in this process (``workers=1``), on ``workers`` processes, or on Ray (``backend="ray"``,
    :mod:`.parallel`); each chunk is saved as soon as it arrives, whatever the order.
    """
    out = Path(out)
    if n_units <= 0:
        raise InputError(f"count must be positive, got {n_units}")
    if workers <= 0:
        raise InputError(f"--workers must be positive, got {workers}")
    check_backend(backend, workers)
    if out.is_dir():  # refused before any work: replacing a folder by the file would delete what it holds
        raise InputError(f"--out {out} is a folder: give a file name, e.g. {out / (kind + '.h5')}")
    if out.exists() and not overwrite:
        raise InputError(f"{out} already exists: pass --overwrite to replace it, or choose another --out")
    if not out.parent.exists():
        raise InputError(f"output folder {out.parent} does not exist: create it first")
    partial = out.with_name(out.name + ".partial")
    manifest = {"kind": kind, "config": config, "seed": seed, "n_units": n_units, "chunk_size": chunk_size}
    manifest_path = partial / "manifest.json"
    if partial.exists():
        try:
            previous = json.loads(manifest_path.read_text())
        except (OSError, ValueError):
            previous = None
        check_same_settings(previous if isinstance(previous, dict) else None, manifest, partial,
                            "an interrupted run", f"rerun with the same settings to resume, or delete {partial} "
                            "to start over")
        log.info("resuming from %s", partial)
    else:
        partial.mkdir()
        write_json(manifest_path, manifest, indent=1)

    spans = [(i, s, min(s + chunk_size, n_units)) for i, s in enumerate(range(0, n_units, chunk_size))]
    todo = [(chunk_fn, config, i, a, b, seed) for i, a, b in spans if not _chunk_path(partial, i).exists()]
    done_units = n_units - sum(b - a for _, _, _, a, b, _ in todo)
    bar = tqdm(total=n_units, initial=done_units, unit=kind[:-1] if kind.endswith("s") else kind,
               desc=f"{kind} -> {out.name}", disable=not progress, dynamic_ncols=True)
    with _sigterm_interrupts():
        try:
            # on an interrupt: no new chunks start, running ones end, saved ones are kept
            run_on = "serial" if workers == 1 and backend != "ray" else backend
            for job, (index, arrays) in map_unordered(_run_chunk, todo, run_on, workers,
                                                      describe=lambda j: f"chunk {j[2]} (units {j[3]}-{j[4] - 1})"):
                _save_chunk(partial, index, arrays)
                bar.update(job[4] - job[3])
        finally:
            bar.close()
    _assemble(out, partial, [i for i, _, _ in spans], kind, config, seed, attrs or {}, overwrite)
    shutil.rmtree(partial)
    return out


@contextlib.contextmanager
def _sigterm_interrupts():
    """Treat SIGTERM like Ctrl-C while generating, so workers are stopped and chunks kept."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _assemble(out: Path, partial: Path, indices: list[int], kind: str, config: dict, seed: int,
              attrs: Mapping[str, object], overwrite: bool) -> None:
    """Concatenate the chunk files, in order, into one HDF5 file written under a temporary name."""
    first = _load_chunk(_chunk_path(partial, indices[0]))
    keys = sorted(first)
    totals = dict.fromkeys(keys, 0)
    for i in indices:
        with np.load(_chunk_path(partial, i), allow_pickle=False) as z:
            for k in keys:
                totals[k] += z[k.replace("/", "__")].shape[0]
    with atomic_output(out) as tmp, h5py.File(tmp, "w", track_order=False) as f:
        write_attrs(f, kind, config, seed, attrs)
        dsets = {}
        for k in keys:
            a = first[k]
            dsets[k] = create_dataset(f, k, (totals[k], *a.shape[1:]), a.dtype)
        offset = dict.fromkeys(keys, 0)
        for i in indices:
            arrays = first if i == indices[0] else _load_chunk(_chunk_path(partial, i))
            for k in keys:
                a = arrays[k]
                dsets[k][offset[k] : offset[k] + len(a)] = a
                offset[k] += len(a)


def write_attrs(f: h5py.File, kind: str, config: dict, seed: int, attrs: Mapping[str, object]) -> None:
    """The self-describing file attributes every dataset carries (docs/formats.md)."""
    f.attrs["format_version"] = FORMAT_VERSION
    f.attrs["kind"] = kind
    f.attrs["config"] = json.dumps(config, sort_keys=True)
    f.attrs["seed"] = seed
    f.attrs["versions"] = json.dumps(library_versions(), sort_keys=True)
    f.attrs["git_revision"] = git_revision() or "unknown"  # an HDF5 attribute cannot be None
    for k, v in attrs.items():
        f.attrs[k] = json.dumps(v) if isinstance(v, list | dict) else v


def create_dataset(f: h5py.File, key: str, shape: tuple, dtype, resizable: bool = False) -> h5py.Dataset:
    """A gzip-compressed, chunked dataset with no timestamps (same content -> same bytes)."""
    row = int(np.prod(shape[1:])) if len(shape) > 1 else 1
    rows = max(1, min(shape[0] or 1, (1 << 18) // max(row, 1)))
    resizable = resizable or shape[0] == 0  # an empty dataset can only be chunked with an open first axis
    return f.create_dataset(
        key, shape=shape, dtype=dtype, chunks=(rows, *shape[1:]), compression="gzip",
        compression_opts=4, shuffle=True, track_times=False,
        maxshape=(None, *shape[1:]) if resizable else None,
    )


def open_dataset(path: str | Path, kind: str, required: tuple[str, ...] = ()) -> h5py.File:
    """Open a dataset for reading, checking it is ours, of the right kind, version and fields."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"dataset {path} does not exist: make it with `grammargrasp data {kind}`")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise InputError(f"{path} is not a readable HDF5 file ({exc.__class__.__name__}): it may be "
                         "truncated or of another format; regenerate it") from None
    got_kind = f.attrs.get("kind")
    if got_kind != kind or "format_version" not in f.attrs:
        f.close()
        raise InputError(f"{path} is not a grammargrasp {kind} dataset (kind={got_kind!r}): "
                         f"make one with `grammargrasp data {kind}`")
    if int(f.attrs["format_version"]) != FORMAT_VERSION:
        f.close()
        raise InputError(f"{path} has format version {f.attrs['format_version']}, this version reads "
                         f"{FORMAT_VERSION}: regenerate it")
    missing = [k for k in required if k not in f]
    if missing:
        f.close()
        raise InputError(f"{path} lacks the fields {', '.join(missing)}: regenerate it with this version")
    return f


PROVENANCE_ATTRS = ("git_revision",)
"""File attributes that say which commit wrote a dataset, not what it holds."""


def content_digest(path: str | Path) -> str:
    """SHA-256 of what an HDF5 dataset file holds: every attribute but :data:`PROVENANCE_ATTRS` and every
    array's name, dtype, shape and bytes, in sorted order. Two runs of the same generator, seed and
    library versions give the same digest on any commit, while their file bytes differ in the commit."""
    import hashlib

    h = hashlib.sha256()

    def attrs(obj, name: str) -> None:
        for k in sorted(obj.attrs):
            if not (name == "/" and k in PROVENANCE_ATTRS):
                h.update(f"{name}@{k}={obj.attrs[k]!r}".encode())

    def visit(name: str, obj) -> None:
        attrs(obj, name)
        if isinstance(obj, h5py.Dataset):
            a = obj[()]
            h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
            h.update(np.ascontiguousarray(a).tobytes() if a.dtype.kind != "O" else repr(a.tolist()).encode())

    with h5py.File(path, "r") as f:
        attrs(f, "/")
        names: list[str] = []
        f.visit(names.append)
        for n in sorted(names):
            visit(n, f[n])
    return h.hexdigest()
