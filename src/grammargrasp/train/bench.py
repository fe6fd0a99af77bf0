"""Training-throughput benchmark: the full loop (indexing uint8 arrays, conversion, loss, step, logging)
beside the bare model step on a batch already in memory as float. Goal: loop >= 90 % of bare."""

from __future__ import annotations

import logging
import math
import resource
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from ..memory import allocator
from ..models import ae1_loss, ae2_loss
from ..output import library_versions, write_json
from .config import AE1Config, AE2Config
from .data import FingertipArrays, TargetArrays
from .jobs import _ae1_job, _ae2_job
from .loop import seeds, setup, train_epoch

log = logging.getLogger(__name__)


def random_boxes(count: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """(count, n, n, n) uint8 grids, each holding one random axis-aligned box."""
    lo = rng.integers(0, n // 2, size=(count, 3))
    hi = lo + rng.integers(2, n // 2 + 1, size=(count, 3))
    idx = np.arange(n)
    out = np.ones((count, n, n, n), dtype=bool)
    for a in range(3):
        inside = (idx >= lo[:, a, None]) & (idx < hi[:, a, None])  # (count, n)
        shape = [count, 1, 1, 1]
        shape[a + 1] = n
        out &= inside.reshape(shape)
    return out.astype(np.uint8)


def _synthetic(kind: str, count: int, n: int, rng: np.random.Generator) -> TargetArrays | FingertipArrays:
    vox = torch.from_numpy(random_boxes(count, n, rng))
    if kind == "ae1":
        return TargetArrays("<synthetic>", n, vox, torch.from_numpy(rng.random((count, 8))),
                            torch.from_numpy(rng.random((count, 3))), np.arange(count))
    q = rng.normal(size=(count, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    pose = np.concatenate([rng.normal(scale=0.05, size=(count, 3)), q], axis=1)
    return FingertipArrays("<synthetic>", n, vox, np.arange(count), torch.from_numpy(pose))


def bench_train(kind: str = "ae1", grid_n: int = 16, batch_size: int = 256, steps: int = 8,
                threads: int | None = 2, device: str = "cpu", seed: int = 0, rounds: int = 3,
                json_path: str | Path | None = None) -> dict:
    """Samples/s of the full training loop and of the bare model step on synthetic data.

    ``kind`` "ae1" or "ae2"; ``steps`` optimiser steps per timed run; ``rounds`` interleaved runs of
    each, the fastest kept. Writes the figures as JSON to ``json_path`` when given."""
    if kind not in ("ae1", "ae2"):
        raise ValueError(f"bench_train kind must be ae1 or ae2, got {kind!r}")
    rng = np.random.default_rng(seed)
    count = int(batch_size * steps / 0.8) + 16  # the training split (80 %) holds ``steps`` batches
    data = _synthetic(kind, count, grid_n, rng)
    with tempfile.TemporaryDirectory() as tmp:
        cls = AE1Config if kind == "ae1" else AE2Config
        cfg = cls(out=tmp, batch_size=batch_size, threads=threads, device=device, seed=seed)
    dev = setup(cfg)
    g_init, g_order, np_rng = seeds(seed)
    job = (_ae1_job if kind == "ae1" else _ae2_job)(cfg, data, dev, g_init)
    opt = torch.optim.Adam(job.trainable.parameters(), lr=cfg.lr)
    model = job.trainable

    # bare step: one fixed float batch already on the device, the same loss settings as the job
    rows = torch.arange(batch_size)
    pw = job.info["pos_weight"]
    if kind == "ae1":
        v, p, e = (a[rows].to(dev).float() for a in (data.voxels, data.physical, data.environment))
        def bare() -> torch.Tensor:
            return ae1_loss(model, v, p, e, pos_weight=pw)[0]
    else:
        v, q = data.voxels(rows).to(dev).float(), data.pose[rows].to(dev).float()
        def bare() -> torch.Tensor:
            return ae2_loss(model, v, q, pos_weight=pw)[0]

    def step() -> None:
        loss = bare()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    def sync() -> None:
        if dev.type == "cuda":
            torch.cuda.synchronize()

    order = job.draw(g_order, np_rng)[: batch_size * steps]

    def timed(fn: Callable[[], object]) -> float:
        sync()
        t0 = time.perf_counter()
        fn()
        sync()
        return time.perf_counter() - t0

    def bare_run() -> None:
        for _ in range(steps):
            step()

    step()
    train_epoch(job, opt, order[:batch_size], batch_size)  # warm-up both paths
    bare_s, loop_s = math.inf, math.inf
    faults, user_s, system_s = 0, 0.0, 0.0
    for _ in range(rounds):  # interleaved rounds, best of each: robust to other load on shared cores
        bare_s = min(bare_s, timed(bare_run))
        before = resource.getrusage(resource.RUSAGE_SELF)
        loop_s = min(loop_s, timed(lambda: train_epoch(job, opt, order, batch_size)))
        after = resource.getrusage(resource.RUSAGE_SELF)
        faults += after.ru_minflt - before.ru_minflt
        user_s += after.ru_utime - before.ru_utime
        system_s += after.ru_stime - before.ru_stime
    n = batch_size * steps
    result = {"kind": kind, "grid_n": grid_n, "batch_size": batch_size, "steps": steps, "rounds": rounds,
              "threads": torch.get_num_threads(), "device": str(dev), "allocator": allocator(),
              "bare_samples_per_s": n / bare_s, "loop_samples_per_s": n / loop_s,
              "loop_over_bare": bare_s / loop_s,
              # the loop's rounds, all threads: page faults (a fresh mapping zero-filled) and kernel time
              "loop_minor_faults_per_sample": faults / (rounds * n),
              "loop_system_time_share": system_s / max(user_s + system_s, 1e-9),
              "versions": library_versions()}
    log.info("bench train %s: loop %.0f samples/s, bare %.0f samples/s (%.0f %%)", kind,
             result["loop_samples_per_s"], result["bare_samples_per_s"], 100 * result["loop_over_bare"])
    if json_path is not None:
        write_json(json_path, result, indent=2, sort_keys=True, newline=True)
    return result
