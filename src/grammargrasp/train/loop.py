"""The one training loop: seeded batches, tqdm, CSV log, early stopping, atomic checkpoints, resume.

A ``Job`` bundles what differs between AE1, AE2 and AE3 (model, batch order, loss, metrics); ``fit``
runs it. Resuming restores model, optimizer and both generators, so a resumed run ends bit-identical
to an uninterrupted one.
"""

from __future__ import annotations

import csv
import io
import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from .. import checkpoint as ckpt
from ..errors import InputError
from ..memory import keep_freed_memory
from ..output import write_json, write_text
from .config import TrainConfig, TrainResult

log = logging.getLogger(__name__)
STATE_FILE = "last.safetensors"
LOG_FILE = "log.csv"


@dataclass
class Job:
    kind: str
    model: torch.nn.Module  # saved as the checkpoint (AE3: the Grammarizer)
    trainable: torch.nn.Module  # optimised; its state is in the resume file
    draw: Callable[[torch.Generator, np.random.Generator], torch.Tensor]  # epoch order (N, ...) of items
    loss: Callable[[torch.Tensor], tuple[torch.Tensor, dict[str, torch.Tensor]]]
    val_items: torch.Tensor
    info: dict  # normalisation etc. for the sidecar
    metrics: Callable[[torch.nn.Module], dict]


def seeds(seed: int) -> tuple[torch.Generator, torch.Generator, np.random.Generator]:
    """Init generator, batch-order generator, pairing generator: SeedSequence children of ``seed``."""
    init_ss, order_ss, pair_ss = np.random.SeedSequence(seed).spawn(3)
    g_init = torch.Generator().manual_seed(int(init_ss.generate_state(1, np.uint64)[0] >> 1))
    g_order = torch.Generator().manual_seed(int(order_ss.generate_state(1, np.uint64)[0] >> 1))
    return g_init, g_order, np.random.default_rng(pair_ss)


def setup(cfg: TrainConfig) -> torch.device:
    keep_freed_memory()  # a third less kernel time at 32^3 (grammargrasp.memory); same bytes trained
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    if str(cfg.device).startswith("cuda") and not torch.cuda.is_available():
        raise InputError(f"--device {cfg.device}: no CUDA GPU is visible to torch here; use --device cpu")
    os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
    torch.use_deterministic_algorithms(True, warn_only=True)
    torch.backends.cudnn.benchmark = False
    try:
        return torch.device(cfg.device)
    except RuntimeError as exc:
        raise InputError(f"device {cfg.device!r}: {exc}") from None


def lr_at(schedule: str, lr: float, step: int, total: int) -> float:
    """The learning rate of optimiser step ``step`` (0-based) of ``total``: "constant" ``lr``; "cosine" from
    ``lr`` to 0 along half a cosine; "onecycle" a linear rise from ``lr``/25 to ``lr`` over the first 30 %
    of the steps, then half a cosine down to ``lr``/25e4 (the shape of PyTorch's OneCycleLR defaults)."""
    if schedule == "constant":
        return lr
    t = min(max(step, 0), total) / max(total, 1)
    if schedule == "cosine":
        return lr * 0.5 * (1.0 + math.cos(math.pi * t))
    if schedule == "onecycle":
        lo, end, rise = lr / 25.0, lr / 25e4, 0.3
        if t < rise:
            return lo + (lr - lo) * t / rise
        return end + (lr - end) * 0.5 * (1.0 + math.cos(math.pi * (t - rise) / (1.0 - rise)))
    raise ValueError(f"unknown lr schedule {schedule!r}")


def train_epoch(job: Job, opt: torch.optim.Optimizer, order: torch.Tensor, batch_size: int,
                desc: str = "", lr_of_step: Callable[[int], float] | None = None,
                step0: int = 0) -> tuple[float, dict[str, float]]:
    """One pass over ``order`` in batches; -> mean loss and mean loss parts (sample-weighted). With
    ``lr_of_step``, each step ``step0 + k`` first sets the optimiser's learning rate to ``lr_of_step(step0 + k)``."""
    job.trainable.train()
    total, parts_sum, n = 0.0, {}, 0
    bar = tqdm(range(0, len(order), batch_size), desc=desc, leave=False, disable=None)
    for k, i in enumerate(bar):
        if lr_of_step is not None:
            for group in opt.param_groups:
                group["lr"] = lr_of_step(step0 + k)
        items = order[i : i + batch_size]
        loss, parts = job.loss(items)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        b = len(items)
        total += loss.item() * b
        for k, v in parts.items():
            parts_sum[k] = parts_sum.get(k, 0.0) + v.item() * b
        n += b
    return total / n, {k: v / n for k, v in parts_sum.items()}


@torch.no_grad()
def validate(job: Job, batch_size: int) -> tuple[float, dict[str, float]]:
    job.trainable.eval()
    total, parts_sum, n = 0.0, {}, len(job.val_items)
    for i in range(0, n, batch_size):
        items = job.val_items[i : i + batch_size]
        loss, parts = job.loss(items)
        total += float(loss) * len(items)
        for k, v in parts.items():
            parts_sum[k] = parts_sum.get(k, 0.0) + float(v) * len(items)
    return total / n, {k: v / n for k, v in parts_sum.items()}


def _append_log(path: Path, row: dict) -> None:
    new = not path.exists()
    with open(path, "a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(row))
        if new:
            w.writeheader()
        w.writerow(row)


def _truncate_log(path: Path, last_epoch: int) -> None:
    """Drop rows logged after the resumed state (a crash between log and state)."""
    if not path.exists():
        return
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return
    keep = [r for r in rows if int(r["epoch"]) <= last_epoch]
    text = io.StringIO()
    w = csv.DictWriter(text, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(keep)
    write_text(path, text.getvalue())  # a whole-file rewrite: atomic, so a kill here keeps the old log


def _comparable(cfg: TrainConfig) -> dict:
    """The config fields a resumed run must keep: all but where it runs and when it stops (``epochs``
    stays when the learning rate follows a schedule, since the schedule spans ``epochs``)."""
    free = ("patience", "threads", "device", "out") + (("epochs",) if cfg.lr_schedule == "constant" else ())
    return {k: v for k, v in cfg.to_json().items() if k not in free}


def _same_config(saved: dict | None, cfg: TrainConfig) -> bool:
    """Whether a run saved with config ``saved`` may resume as ``cfg``. A field the saved run predates
    (added to the config since) matches when ``cfg`` leaves it at its default, which is what the old run
    trained with."""
    import dataclasses
    import json

    if saved is None:
        return False
    now = _comparable(cfg)
    defaults = {f.name: json.loads(json.dumps(f.default)) for f in dataclasses.fields(cfg)
                if f.default is not dataclasses.MISSING}
    new_at_default = {k for k in set(now) - set(saved) if k in defaults and now[k] == defaults[k]}
    return {k: v for k, v in now.items() if k not in new_at_default} == saved


def _tensorboard(out: Path):  # noqa: ANN202 - optional dependency
    """A SummaryWriter in ``out/tensorboard`` when tensorboard is installed, else None."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        return None
    return SummaryWriter(str(out / "tensorboard"))


def fit(job: Job, cfg: TrainConfig, g_order: torch.Generator, rng: np.random.Generator,
         resume: bool) -> TrainResult:
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    state_path, log_path, weights = out / STATE_FILE, out / LOG_FILE, out / f"{job.kind}.safetensors"
    opt = torch.optim.Adam(job.trainable.parameters(), lr=cfg.lr)
    epoch, best, best_epoch, bad, step = 0, math.inf, 0, 0, 0
    if state_path.exists():
        if not resume:
            raise InputError(f"{out} already holds a run; pass --resume to continue it or choose another --out")
        st = ckpt.load_training_state(state_path, job.trainable, opt, g_order, rng)
        if st.get("kind") != job.kind or not _same_config(st.get("config"), cfg):
            raise InputError(f"{state_path}: saved with another configuration; only --epochs/--patience "
                             "may change on --resume (only --patience with an --lr-schedule)")
        epoch, best, best_epoch, bad = st["epoch"], st["best_val_loss"], st["best_epoch"], st["bad_epochs"]
        step = st.get("step", 0)  # runs saved before schedules existed: a constant rate needs no step
        _truncate_log(log_path, epoch)
        log.info("resuming %s from epoch %d", job.kind, epoch)
    elif resume:
        log.warning("%s: nothing to resume, starting from epoch 0", out)
    elif log_path.exists():
        log_path.unlink()
    write_json(out / "config.json", {"kind": job.kind, **cfg.to_json()}, indent=2, sort_keys=True, newline=True)
    base_info = {"training": cfg.to_json(), **job.info}
    tb = _tensorboard(out)
    while epoch < cfg.epochs and bad < cfg.patience:
        epoch += 1
        t0 = time.perf_counter()
        order = job.draw(g_order, rng)
        per_epoch = math.ceil(len(order) / cfg.batch_size)
        schedule = None if cfg.lr_schedule == "constant" else (
            lambda k, total=cfg.epochs * per_epoch: lr_at(cfg.lr_schedule, cfg.lr, k, total))
        tr_loss, tr_parts = train_epoch(job, opt, order, cfg.batch_size, desc=f"{job.kind} epoch {epoch}",
                                        lr_of_step=schedule, step0=step)
        step += per_epoch
        va_loss, va_parts = validate(job, cfg.batch_size)
        dt = time.perf_counter() - t0
        if va_loss < best:
            best, best_epoch, bad = va_loss, epoch, 0
            ckpt.save_model(weights, job.kind, job.model, {**base_info, "epoch": epoch, "val_loss": va_loss})
        else:
            bad += 1
        _append_log(log_path, {"epoch": epoch, "train_loss": tr_loss, "val_loss": va_loss,
                               **{f"train_{k}": v for k, v in tr_parts.items()},
                               **{f"val_{k}": v for k, v in va_parts.items()},
                               "seconds": round(dt, 3), "samples_per_s": round(len(order) / dt, 1)})
        ckpt.save_training_state(state_path, job.trainable, opt, g_order, rng, {
            "kind": job.kind, "config": _comparable(cfg), "epoch": epoch, "best_val_loss": best,
            "best_epoch": best_epoch, "bad_epochs": bad, "step": step})
        log.info("%s epoch %d: train %.5f val %.5f (%.1fs)", job.kind, epoch, tr_loss, va_loss, dt)
        if tb is not None:
            tb.add_scalars("loss", {"train": tr_loss, "val": va_loss}, epoch)
    if tb is not None:
        tb.close()
    best_model, side = ckpt.load_model(weights, job.kind)
    metrics = job.metrics(best_model.to(next(job.trainable.parameters()).device))
    keep = ("training", *job.info, "epoch", "val_loss")  # what the run wrote, plus the final metrics
    ckpt.save_model(weights, job.kind, best_model, {**{k: v for k, v in side.items() if k in keep},
                                                    "metrics": metrics})
    return TrainResult(job.kind, weights, log_path, epoch, best_epoch, best, bad >= cfg.patience, metrics)
