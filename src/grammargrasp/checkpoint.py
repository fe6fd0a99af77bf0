"""Checkpoints without pickle: safetensors for tensors, JSON for everything else, atomic writes.

A model is ``NAME.safetensors`` (state dict incl. normalisation buffers) plus the sidecar ``NAME.json``
(format_version, kind, architecture, grid size, normalisation, training config, metrics, the weights'
SHA-256). An AE3 checkpoint holds the whole Grammarizer (``ae1.*``, ``ae2.*``, ``ae3.*``), so the
explorer needs one file. The resumable training state is one more safetensors file (model, optimizer
tensors, torch generator state) whose metadata carries the rest as JSON (epoch, numpy generator state,
optimizer hyper-parameters, early-stopping counters).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors import safe_open
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from .errors import InputError
from .models import (
    FingertipAE,
    FingertipAEConfig,
    FusionAE,
    FusionAEConfig,
    Grammarizer,
    GraspHead,
    GraspHeadConfig,
    TargetAE,
    TargetAEConfig,
)
from .output import library_versions, write_bytes, write_json
from .registry import MODEL_KINDS

FORMAT_VERSION = 1
KINDS = MODEL_KINDS


def build_model(kind: str, architecture: dict) -> torch.nn.Module:
    """A fresh model of ``kind`` from its JSON architecture (for ae3: {"ae1", "ae2", "ae3"})."""
    def cfg(cls: type, d: dict) -> Any:
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})

    if kind == "ae1":
        return TargetAE(cfg(TargetAEConfig, architecture))
    if kind == "ae2":
        return FingertipAE(cfg(FingertipAEConfig, architecture))
    if kind == "ae3":
        head = architecture.get("head")
        return Grammarizer(
            TargetAE(cfg(TargetAEConfig, architecture["ae1"])),
            FingertipAE(cfg(FingertipAEConfig, architecture["ae2"])),
            FusionAE(cfg(FusionAEConfig, architecture["ae3"])),
            None if head is None else GraspHead(cfg(GraspHeadConfig, head)),
        )
    raise InputError(f"unknown model kind {kind!r}; expected one of {', '.join(KINDS)}")


def architecture_of(kind: str, model: torch.nn.Module) -> dict:
    if kind == "ae3":
        arch = {k: getattr(model, k).config.to_json() for k in KINDS}
        if getattr(model, "head", None) is not None:
            arch["head"] = model.head.config.to_json()
        return arch
    return model.config.to_json()


def grid_of(kind: str, architecture: dict) -> dict[str, int]:
    """{"target": n} / {"fingertip": n} / both for ae3."""
    if kind == "ae1":
        return {"target": architecture["grid_n"]}
    if kind == "ae2":
        return {"fingertip": architecture["grid_n"]}
    return {"target": architecture["ae1"]["grid_n"], "fingertip": architecture["ae2"]["grid_n"]}


def model_paths(path: str | Path, kind: str) -> tuple[Path, Path]:
    """(weights, sidecar) for a weights file, a sidecar, or a run folder holding KIND.safetensors."""
    p = Path(path)
    if p.is_dir():
        p = p / f"{kind}.safetensors"
    if p.suffix == ".json":
        p = p.with_suffix(".safetensors")
    return p, p.with_suffix(".json")


def save_model(path: str | Path, kind: str, model: torch.nn.Module, info: dict) -> Path:
    """Write weights then sidecar (both atomic). ``info`` adds training, metrics, normalisation, ..."""
    weights, sidecar = model_paths(path, kind)
    arch = architecture_of(kind, model)
    tensors = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    meta = {"format_version": str(FORMAT_VERSION), "kind": kind, "architecture": json.dumps(arch, sort_keys=True)}
    data = canonical(st_save(tensors, metadata=meta))
    write_bytes(weights, data)
    write_json(sidecar, {
        **info,
        "format_version": FORMAT_VERSION,
        "kind": kind,
        "architecture": arch,
        "grid_n": grid_of(kind, arch),
        "weights_file": weights.name,
        "weights_sha256": hashlib.sha256(data).hexdigest(),
        "versions": library_versions(),
    }, indent=2, sort_keys=True, newline=True)
    return weights


def canonical(data: bytes) -> bytes:
    """The same safetensors file with its header's keys in sorted order. safetensors writes the metadata
    from a hash map whose order changes from one map to the next, so one model saved twice gave two
    files (and two ``weights_sha256``); the tensors' bytes and offsets are left as they are."""
    n = int.from_bytes(data[:8], "little")
    header = json.loads(data[8 : 8 + n])
    out = {}
    if "__metadata__" in header:
        out["__metadata__"] = dict(sorted(header.pop("__metadata__").items()))
    out.update(sorted(header.items()))
    text = json.dumps(out, separators=(",", ":"), ensure_ascii=False).encode()
    text += b" " * (-len(text) % 8)  # the data start stays 8-byte aligned, as the format asks
    return len(text).to_bytes(8, "little") + text + data[8 + n :]


def read_sidecar(path: str | Path, kind: str | None = None) -> dict:
    weights, sidecar = model_paths(path, kind or "ae1")
    if not sidecar.is_file():
        raise InputError(f"{sidecar}: checkpoint sidecar not found (expected beside {weights.name})")
    try:
        side = json.loads(sidecar.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{sidecar}: not valid JSON ({exc.msg if hasattr(exc, 'msg') else exc})") from None
    if side.get("format_version") != FORMAT_VERSION:
        raise InputError(f"{sidecar}: format_version {side.get('format_version')!r}, this code reads "
                         f"{FORMAT_VERSION}; retrain or convert the checkpoint")
    if kind is not None and side.get("kind") != kind:
        raise InputError(f"{sidecar}: checkpoint of {side.get('kind')}, expected {kind}")
    return side


def load_model(
    path: str | Path, kind: str, grid: dict[str, int] | None = None
) -> tuple[torch.nn.Module, dict]:
    """Load a model checked against its sidecar: format version, kind, grid size, architecture and the
    weights' SHA-256. ``grid`` (e.g. {"target": 16}) is what the caller's data needs. -> (model, sidecar)"""
    weights, sidecar = model_paths(path, kind)
    side = read_sidecar(weights, kind)
    for key, n in (grid or {}).items():
        have = side.get("grid_n", {}).get(key)
        if have != n:
            raise InputError(f"{sidecar}: checkpoint is for a {key} grid of {have}^3, the data is {n}^3")
    if not weights.is_file():
        raise InputError(f"{weights}: weights file not found")
    data = weights.read_bytes()
    if hashlib.sha256(data).hexdigest() != side.get("weights_sha256"):
        raise InputError(f"{weights}: weights do not match the sidecar's SHA-256 (truncated or replaced)")
    try:
        tensors = st_load(data)
        model = build_model(kind, side["architecture"])
        model.load_state_dict(tensors, strict=True)
    except InputError:
        raise
    except Exception as exc:  # safetensors errors, bad architecture, missing or mis-shaped keys
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(f"{weights}: cannot load the checkpoint: {msg}") from None
    return model.eval(), side


def component_weights(path: str | Path, kind: str) -> Path:
    """The weights file that holds model ``kind``: a file as given; in a run folder KIND.safetensors, or
    ae3.safetensors (an AE3 checkpoint holds AE1 and AE2) when the folder has no KIND.safetensors."""
    weights, _ = model_paths(path, kind)
    if Path(path).is_dir() and not weights.is_file():
        weights, _ = model_paths(path, "ae3")
    return weights


def load_component(path: str | Path, kind: str, grid: dict[str, int] | None = None) -> tuple[torch.nn.Module, dict]:
    """AE1 or AE2 from its own checkpoint or from an AE3 checkpoint, which holds both. -> (model, sidecar);
    from an AE3 checkpoint the sidecar is AE3's (its training split, its SHA-256)."""
    weights = component_weights(path, kind)
    side = read_sidecar(weights)
    if side.get("kind") != "ae3" or kind == "ae3":
        return load_model(weights, kind, grid)
    model, side = load_model(weights, "ae3", grid)
    return getattr(model, kind).eval(), side


def load_grammarizer(path: str | Path) -> tuple[Grammarizer, dict]:
    """The explorer's entry: an AE3 checkpoint (the whole Grammarizer). -> (grammarizer, sidecar)"""
    model, side = load_model(path, "ae3")
    assert isinstance(model, Grammarizer)
    return model, side


# --- resumable training state --------------------------------------------------------------------


def save_training_state(
    path: str | Path,
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    torch_gen: torch.Generator,
    np_gen: np.random.Generator,
    info: dict,
) -> None:
    """Everything a resume needs, in one atomically written safetensors file."""
    tensors = {f"model.{k}": v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    opt = optimizer.state_dict()
    for i, st in opt["state"].items():
        for name, value in st.items():
            if not torch.is_tensor(value):
                raise TypeError(f"optimizer state {name} is not a tensor")
            tensors[f"optim.{i}.{name}"] = value.detach().cpu().contiguous()
    tensors["rng.torch"] = torch_gen.get_state()
    state = {
        **info,
        "format_version": FORMAT_VERSION,
        "param_groups": opt["param_groups"],
        "numpy_rng": np_gen.bit_generator.state,
    }
    write_bytes(path, canonical(st_save(tensors, metadata={"state": json.dumps(state)})))


def load_training_state(
    path: str | Path,
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    torch_gen: torch.Generator,
    np_gen: np.random.Generator,
) -> dict:
    """Restore model, optimizer and both generators in place; -> the saved ``info`` dict."""
    path = Path(path)
    try:
        data = path.read_bytes()
        tensors = st_load(data)
        with safe_open(str(path), framework="pt") as f:
            state = json.loads(f.metadata()["state"])
    except Exception as exc:
        raise InputError(f"{path}: cannot read the training state ({type(exc).__name__}); "
                         "delete it to start over") from None
    if state.get("format_version") != FORMAT_VERSION:
        raise InputError(f"{path}: training-state format_version {state.get('format_version')!r}")
    try:
        model.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("model.")}, strict=True)
    except RuntimeError:
        raise InputError(f"{path}: saved for a model of another shape (another grid, latent size or "
                         "architecture): choose another --out, or delete it to start over") from None
    opt_state: dict[int, dict[str, torch.Tensor]] = {}
    for k, v in tensors.items():
        if k.startswith("optim."):
            _, i, name = k.split(".", 2)
            opt_state.setdefault(int(i), {})[name] = v
    groups = [{k: tuple(v) if isinstance(v, list) and k != "params" else v for k, v in g.items()}
              for g in state["param_groups"]]
    optimizer.load_state_dict({"state": opt_state, "param_groups": groups})
    torch_gen.set_state(tensors["rng.torch"])
    np_gen.bit_generator.state = state["numpy_rng"]
    return state
