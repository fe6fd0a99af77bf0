"""Metrics that see the machined feature, not only the stock (issue 10).

A target is a cube stock minus one machining feature, and most of its voxels are stock: a model that
keeps the stock and forgets the feature still scores a high IoU. Three figures look at the feature:

- **feature IoU**: IoU of the removed material, ``stock & ~part``, between the input and the
  reconstruction (thresholded at 0.5), inside the sample's stock. The stock of a generated sample is
  exact (``parts/stock_edge`` and the sample's rotation, scale and shift, with the same arithmetic as
  the generator's voxelization); where none is stored (an imported mesh) the stock is the input's
  occupied bounding box, an approximation that the output names.
- **bounding-box-fill baseline**: the trivial model that fills the input's occupied bounding box; its
  IoU is reported beside the model's.
- **linear probe**: multinomial logistic regression of the feature class from the latent, fitted on
  the training split and scored on the held-out split.

Pure functions: arrays in, new arrays out.
"""

from __future__ import annotations

import numpy as np
import torch

from .rotations import quat_to_matrix
from .voxels import cell_centres

PROBE_MAX_TRAIN = 20_000
"""Training latents the probe is fitted on at most (a seeded subset beyond that)."""


def stock_voxels(edge: np.ndarray, rotation: np.ndarray, scale: np.ndarray, translation: np.ndarray,
                 n: int, extent: float) -> np.ndarray:
    """(S,) stock edges (m), (S, 4) quaternions, (S,) scales, (S, 3) shifts -> (S, n, n, n) bool: the cells
    whose centre lies inside each sample's transformed stock cube. Same arithmetic as
    ``targets.voxelize_part``, so every occupied cell of a generated sample lies inside its stock."""
    pts = cell_centres(extent, n).reshape(-1, 3)  # (n^3, 3)
    out = np.empty((len(edge), n**3), dtype=bool)
    for s in range(len(edge)):
        inv_r = quat_to_matrix(rotation[s]).T / scale[s]
        local = (pts - translation[s]) @ inv_r.T  # (n^3, 3) in the part frame
        out[s] = np.all(np.abs(local) <= edge[s] / 2, axis=1)
    return out.reshape(len(edge), n, n, n)


def bbox_fill(voxels: np.ndarray) -> np.ndarray:
    """(S, n, n, n) occupancy -> (S, n, n, n) bool: each sample's occupied axis-aligned bounding box, filled
    (all False for an empty sample)."""
    v = np.asarray(voxels).astype(bool)
    out = np.zeros(v.shape, dtype=bool)
    for s in range(len(v)):
        idx = np.argwhere(v[s])
        if len(idx):
            (a, b, c), (x, y, z) = idx.min(0), idx.max(0) + 1
            out[s, a:x, b:y, c:z] = True
    return out


def set_iou(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Per-sample IoU (B,) of two boolean grids; NaN where both are empty (nothing to compare)."""
    a, b = a.flatten(1), b.flatten(1)
    inter = (a & b).sum(1).double()
    union = (a | b).sum(1).double()
    return torch.where(union > 0, inter / union.clamp_min(1), torch.full_like(union, float("nan")))


def feature_iou(pred: torch.Tensor, part: torch.Tensor, stock: torch.Tensor) -> torch.Tensor:
    """(B,) IoU of the removed material: ``stock & ~pred`` against ``stock & ~part`` (bool grids).
    NaN where the input removes nothing inside the stock (a feature smaller than a cell): such a sample
    says nothing about the feature and is left out of the mean."""
    removed = stock & ~part
    iou = set_iou(stock & ~pred, removed)
    return torch.where(removed.flatten(1).any(1), iou, torch.full_like(iou, float("nan")))


def nanmean(values: list[np.ndarray]) -> float:
    """Mean of the finite entries (NaN when there are none)."""
    v = np.concatenate(values) if values else np.zeros(0)
    v = v[np.isfinite(v)]
    return float(v.mean()) if len(v) else float("nan")


def probe_rows(rows: np.ndarray, seed: int, limit: int = PROBE_MAX_TRAIN) -> np.ndarray:
    """At most ``limit`` of ``rows``: all of them, or a seeded subset in their order."""
    if len(rows) <= limit:
        return rows
    rng = np.random.default_rng(np.random.SeedSequence([seed, 11]))
    return np.sort(rng.choice(rows, size=limit, replace=False))


def linear_probe(z_train: torch.Tensor, y_train: np.ndarray, z_test: torch.Tensor, y_test: np.ndarray,
                 n_classes: int, weight_decay: float = 1e-4, max_iter: int = 300) -> dict[str, float]:
    """Multinomial logistic regression of ``y`` from latents ``z`` (N, m): standardised with the training
    latents' mean and std, zero-initialised, fitted full-batch by L-BFGS in float64 with an L2 penalty
    ``weight_decay * |W|^2`` (deterministic). -> train and test accuracy, and the share of the most
    common training class on the test split (what a constant guess scores)."""
    zt, ze = z_train.detach().double().cpu(), z_test.detach().double().cpu()
    mean, std = zt.mean(0), zt.std(0).clamp_min(1e-8)
    xt, xe = (zt - mean) / std, (ze - mean) / std  # (N, m)
    yt, ye = torch.as_tensor(y_train, dtype=torch.int64), torch.as_tensor(y_test, dtype=torch.int64)
    w = torch.zeros(xt.shape[1], n_classes, dtype=torch.float64, requires_grad=True)
    b = torch.zeros(n_classes, dtype=torch.float64, requires_grad=True)
    opt = torch.optim.LBFGS([w, b], max_iter=max_iter, tolerance_grad=1e-9, tolerance_change=1e-12,
                            history_size=20, line_search_fn="strong_wolfe")

    def closure() -> torch.Tensor:
        opt.zero_grad()
        loss = torch.nn.functional.cross_entropy(xt @ w + b, yt) + weight_decay * w.square().sum()
        loss.backward()
        return loss

    with torch.enable_grad():
        opt.step(closure)
    with torch.no_grad():
        acc_train = float(((xt @ w + b).argmax(1) == yt).double().mean())
        acc_test = float(((xe @ w + b).argmax(1) == ye).double().mean())
    majority = int(np.bincount(np.asarray(y_train), minlength=n_classes).argmax())
    return {"probe_class_accuracy": acc_test, "probe_train_accuracy": acc_train,
            "probe_constant_accuracy": float((np.asarray(y_test) == majority).mean()),
            "probe_train_samples": len(yt), "probe_test_samples": len(ye)}
