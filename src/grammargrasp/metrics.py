"""Reconstruction metrics of AE1, AE2, AE3 (paper section IV-B plus IoU and pose errors) and pictures.

Accuracy is the paper's: the share of elements reconstructed correctly. A voxel is correct when its
probability thresholded at 0.5 equals the input; a continuous element x is correct when
``|x^ - x| <= tol * max(|x|, s)`` with ``tol`` = 5 % and ``s`` the element's training-split standard
deviation (stored in the model), so values near zero (a centre of mass, a temperature) are judged
against their spread. Quaternion elements use s = 1 (unit sphere). Mostly-empty grids inflate voxel
accuracy, so IoU of occupied voxels is reported beside it. Keys are flat, with units in their names.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch

from .feature_metrics import bbox_fill, feature_iou, nanmean
from .models import FingertipAE, Grammarizer, TargetAE
from .registry import EVAL_SPLITS
from .targets import N_PHYSICAL, PHYS_COM, PHYS_MASS

THRESHOLD = 0.5
TOLERANCE = 0.05
SPLITS = EVAL_SPLITS
_PHYS = ["mass", "com_x", "com_y", "com_z", "I1", "I2", "I3", "mu"]


class _Acc:
    """Running sums of per-element correctness and per-sample values."""

    def __init__(self) -> None:
        self.counts: dict[str, list[float]] = {}
        self.values: dict[str, list[np.ndarray]] = {}

    def count(self, key: str, correct: torch.Tensor) -> None:
        c = self.counts.setdefault(key, [0.0, 0.0])
        c[0] += float(correct.sum())
        c[1] += correct.numel()

    def add(self, key: str, v: torch.Tensor) -> None:
        self.values.setdefault(key, []).append(v.detach().cpu().double().numpy())

    def share(self, *keys: str) -> float:
        return sum(self.counts[k][0] for k in keys) / sum(self.counts[k][1] for k in keys)

    def mean(self, key: str) -> float:
        return float(np.concatenate(self.values[key]).mean())

    def median(self, key: str) -> float:
        return float(np.median(np.concatenate(self.values[key])))


def _batches(n: int, bs: int) -> Iterator[slice]:
    for i in range(0, n, bs):
        yield slice(i, min(i + bs, n))


def iou(prob: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Per-sample IoU (B,) of occupied voxels, prediction thresholded at 0.5; empty vs empty = 1."""
    p = (prob >= THRESHOLD).flatten(1)
    t = target.bool().flatten(1)
    inter = (p & t).sum(1).double()
    union = (p | t).sum(1).double()
    return torch.where(union > 0, inter / union.clamp_min(1), torch.ones_like(union))


def within(pred: torch.Tensor, true: torch.Tensor, scale: torch.Tensor, tol: float = TOLERANCE) -> torch.Tensor:
    """Elementwise |pred - true| <= tol * max(|true|, scale)."""
    return (pred - true).abs() <= tol * torch.maximum(true.abs(), scale)


def pose_errors(pred: torch.Tensor, true: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, 7) poses -> position error in mm (B,) and rotation angle between them in degrees (B,)."""
    mm = 1000.0 * (pred[:, :3] - true[:, :3]).double().norm(dim=1)
    dot = (pred[:, 3:] * true[:, 3:]).double().sum(1).abs().clamp(max=1.0)
    return mm, torch.rad2deg(2.0 * torch.acos(dot))


def _voxels(acc: _Acc, prefix: str, prob: torch.Tensor, target: torch.Tensor) -> None:
    acc.count(f"{prefix}voxel", (prob >= THRESHOLD) == target.bool())
    acc.add(f"{prefix}iou", iou(prob, target))


def _pose(acc: _Acc, prefix: str, pred: torch.Tensor, true: torch.Tensor, pos_std: torch.Tensor) -> None:
    true = true.to(pred.dtype)
    sign = torch.where((pred[:, 3:] * true[:, 3:]).sum(1, keepdim=True) < 0, -1.0, 1.0)
    aligned = torch.cat([pred[:, :3], pred[:, 3:] * sign], dim=1)  # q^ with the sign nearest q
    scale = torch.cat([pos_std, torch.ones(4, device=pred.device)])
    acc.count(f"{prefix}pose", within(aligned, true, scale))
    mm, deg = pose_errors(pred, true)
    acc.add(f"{prefix}mm", mm)
    acc.add(f"{prefix}deg", deg)


def _vector(acc: _Acc, prefix: str, phys: torch.Tensor, env: torch.Tensor, phys_t: torch.Tensor,
            env_t: torch.Tensor, std: torch.Tensor) -> None:
    pred, true = torch.cat([phys, env], 1).double(), torch.cat([phys_t, env_t], 1).double()
    acc.count(f"{prefix}vector", within(pred, true, std.double()))
    err = (pred - true).abs()
    rel = err / true.abs().clamp_min(1e-12)
    for i, name in enumerate(_PHYS):
        if not name.startswith("com"):
            acc.add(f"{prefix}{name}_rel", rel[:, i])
    acc.add(f"{prefix}com_mm", 1000.0 * (pred[:, PHYS_COM] - true[:, PHYS_COM]).norm(dim=1))
    for i, name in enumerate(["rh", "temperature", "irradiance"]):
        acc.add(f"{prefix}{name}", err[:, N_PHYSICAL + i])


def _vector_keys(acc: _Acc, prefix: str, out: str = "") -> dict[str, float]:
    d = {f"{out}{n}_rel_error": acc.mean(f"{prefix}{n}_rel") for n in _PHYS if not n.startswith("com")}
    d[f"{out}com_error_mm"] = acc.mean(f"{prefix}com_mm")
    d[f"{out}rh_error_pct"] = acc.mean(f"{prefix}rh")
    d[f"{out}temperature_error_C"] = acc.mean(f"{prefix}temperature")
    d[f"{out}irradiance_error_W_m2"] = acc.mean(f"{prefix}irradiance")
    return d


def _feature(acc: _Acc, prefix: str, prob: torch.Tensor, target: torch.Tensor, stock: torch.Tensor | None) -> None:
    """The bounding-box-fill baseline's IoU and, given the stock, the feature IoU of model and baseline."""
    part = target.bool().cpu()
    box = torch.from_numpy(bbox_fill(part.numpy()))
    acc.add(f"{prefix}bbox_iou", iou(box.float(), part))
    if stock is not None:
        acc.add(f"{prefix}feat_iou", feature_iou(prob.cpu() >= THRESHOLD, part, stock))
        acc.add(f"{prefix}bbox_feat_iou", feature_iou(box, part, stock))


def _feature_keys(acc: _Acc, prefix: str, out: str = "") -> dict[str, float]:
    d = {f"{out}bbox_fill_iou": acc.mean(f"{prefix}bbox_iou")}
    d[f"{out}iou_above_bbox_fill"] = acc.mean(f"{prefix}iou") - d[f"{out}bbox_fill_iou"]
    if f"{prefix}feat_iou" in acc.values:
        feat = np.concatenate(acc.values[f"{prefix}feat_iou"])
        d[f"{out}feature_iou"] = nanmean([feat])
        d[f"{out}bbox_fill_feature_iou"] = nanmean(acc.values[f"{prefix}bbox_feat_iou"])
        d[f"{out}feature_samples"] = int(np.isfinite(feat).sum())
    return d


def _dev(model: torch.nn.Module, *xs: torch.Tensor) -> list[torch.Tensor]:
    d = next(model.buffers()).device
    return [x.to(d) for x in xs]


@torch.no_grad()
def evaluate_ae1(model: TargetAE, voxels: torch.Tensor, physical: torch.Tensor, environment: torch.Tensor,
                 batch_size: int = 256, stock: torch.Tensor | None = None) -> dict[str, float]:
    """Reconstruction metrics of AE1 over (N, n, n, n) uint8 voxels and their vectors, with the
    bounding-box-fill baseline; given each sample's stock ((N, n, n, n) bool), the feature IoU too."""
    model.eval()
    acc = _Acc()
    for s in _batches(len(voxels), batch_size):
        v, p, e = _dev(model, voxels[s], physical[s], environment[s])
        prob, p_hat, e_hat = model.decode(model.encode(v, p, e))
        _voxels(acc, "", prob, v)
        _feature(acc, "", prob, v, None if stock is None else stock[s])
        _vector(acc, "", p_hat, e_hat, p, e, model.vector_scale)
    return {"accuracy": acc.share("voxel", "vector"), "voxel_accuracy": acc.share("voxel"),
            "iou": acc.mean("iou"), **_feature_keys(acc, ""), "vector_accuracy": acc.share("vector"),
            **_vector_keys(acc, ""), "n_samples": len(voxels), "tolerance_rel": TOLERANCE}


@torch.no_grad()
def evaluate_ae2(model: FingertipAE, voxels: torch.Tensor, pose: torch.Tensor,
                 batch_size: int = 256) -> dict[str, float]:
    """Reconstruction metrics of AE2 over (N, n, n, n) uint8 fingertip voxels and (N, 7) poses."""
    model.eval()
    acc = _Acc()
    for s in _batches(len(voxels), batch_size):
        v, p = _dev(model, voxels[s], pose[s])
        prob, p_hat = model.decode(model.encode(v, p))
        _voxels(acc, "", prob, v)
        _pose(acc, "", p_hat, p, model.position_std)
    return {"accuracy": acc.share("voxel", "pose"), "voxel_accuracy": acc.share("voxel"), "iou": acc.mean("iou"),
            "pose_accuracy": acc.share("pose"), "pose_error_mm": acc.mean("mm"),
            "pose_error_mm_median": acc.median("mm"), "pose_error_deg": acc.mean("deg"),
            "pose_error_deg_median": acc.median("deg"), "n_samples": len(voxels), "tolerance_rel": TOLERANCE}


@torch.no_grad()
def evaluate_ae3(gz: Grammarizer, target_voxels: torch.Tensor, physical: torch.Tensor,
                 environment: torch.Tensor, fingertip_voxels: torch.Tensor, pose: torch.Tensor,
                 batch_size: int = 256, stock: torch.Tensor | None = None) -> dict[str, float]:
    """Latent accuracy of AE3 on z_GT and end-to-end metrics after z_C -> AE1/AE2 decoders; given each
    pair's target stock ((N, n, n, n) bool), the end-to-end feature IoU too."""
    gz.eval()
    acc = _Acc()
    m_t = gz.ae3.config.target_latent
    for s in _batches(len(pose), batch_size):
        tv, p, e, gv, q = _dev(gz, target_voxels[s], physical[s], environment[s], fingertip_voxels[s], pose[s])
        z_t, z_g = gz.encode_parts(tv, p, e, gv, q)
        z_gt = torch.cat([z_t, z_g], 1)  # (B, m_T + m_G)
        z_hat = gz.ae3.decode(gz.ae3.encode(z_gt))
        ok = within(z_hat, z_gt, gz.ae3.z_std)
        acc.count("lat_t", ok[:, :m_t])
        acc.count("lat_g", ok[:, m_t:])
        acc.add("lat_mse", gz.ae3.normalise(z_hat).sub(gz.ae3.normalise(z_gt)).square().mean(1))
        t_prob, p_hat, e_hat = gz.ae1.decode(z_hat[:, :m_t])
        g_prob, q_hat = gz.ae2.decode(z_hat[:, m_t:])
        _voxels(acc, "t_", t_prob, tv)
        _feature(acc, "t_", t_prob, tv, None if stock is None else stock[s])
        _voxels(acc, "g_", g_prob, gv)
        _vector(acc, "t_", p_hat, e_hat, p, e, gz.ae1.vector_scale)
        _pose(acc, "", q_hat, q, gz.ae2.position_std)
    return {"latent_accuracy": acc.share("lat_t", "lat_g"), "latent_t_accuracy": acc.share("lat_t"),
            "latent_g_accuracy": acc.share("lat_g"), "latent_mse": acc.mean("lat_mse"),
            "target_voxel_accuracy": acc.share("t_voxel"), "target_iou": acc.mean("t_iou"),
            **_feature_keys(acc, "t_", "target_"),
            "target_vector_accuracy": acc.share("t_vector"), **_vector_keys(acc, "t_", "target_"),
            "fingertip_voxel_accuracy": acc.share("g_voxel"), "fingertip_iou": acc.mean("g_iou"),
            "pose_accuracy": acc.share("pose"), "pose_error_mm": acc.mean("mm"),
            "pose_error_deg": acc.mean("deg"), "n_pairs": len(pose), "tolerance_rel": TOLERANCE}


# --- pictures --------------------------------------------------------------------------------------


def plot_reconstructions(rows: list[tuple[str, np.ndarray, np.ndarray, str]], path: str | Path,
                         title: str) -> Path:
    """One row per sample: input voxels | reconstruction (p >= 0.5), with a caption each.
    ``rows``: (label, input (n, n, n) 0/1, reconstruction probability (n, n, n), caption)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .output import save_figure
    from .plots import add_voxels

    fig = plt.figure(figsize=(6.4, 3.0 * len(rows)))
    for r, (label, x, prob, caption) in enumerate(rows):
        for c, (vox, name, color) in enumerate([(x > 0, "input", "tab:blue"),
                                                (prob >= THRESHOLD, "reconstruction", "tab:orange")]):
            ax = fig.add_subplot(len(rows), 2, 2 * r + c + 1, projection="3d")
            n = vox.shape[0]
            add_voxels(ax, vox, (np.arange(n + 1),) * 3, color, edgecolor="k", linewidth=0.1)
            ax.set(xlim=(0, n), ylim=(0, n), zlim=(0, n), xticks=[], yticks=[], zticks=[])
            ax.set_title(f"{label} {name}", fontsize=8)
            if c == 1:
                ax.text2D(0.0, -0.08, caption, transform=ax.transAxes, fontsize=6)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.1 / len(rows)))
    return save_figure(fig, path)


def caption_pose(true: np.ndarray, pred: np.ndarray) -> str:
    mm = 1000.0 * float(np.linalg.norm(pred[:3] - true[:3]))
    deg = math.degrees(2 * math.acos(min(1.0, abs(float(np.dot(pred[3:], true[3:]))))))
    return f"pose error {mm:.1f} mm, {deg:.1f} deg"


def caption_iou(x: np.ndarray, prob: np.ndarray) -> str:
    return f"IoU {float(iou(torch.from_numpy(prob[None]), torch.from_numpy(x[None]))[0]):.3f}"


# --- a checkpoint on a dataset split ---------------------------------------------------------------

STOCK_EXACT = "exact (stored stock edge and augmentation)"
STOCK_BBOX = "input's voxel bounding box (no stock stored)"


def sample_stock(extras, rows: np.ndarray, voxels: torch.Tensor, n: int) -> tuple[torch.Tensor, str]:
    """(R, n, n, n) bool stock of dataset rows ``rows`` (their ``voxels`` given) and where it came from:
    exact where the dataset stores it, else the input's occupied bounding box."""
    from .feature_metrics import stock_voxels

    has = extras.has_stock[rows] if len(extras.has_stock) else np.zeros(len(rows), dtype=bool)
    out = torch.from_numpy(bbox_fill(voxels.numpy()))
    if has.any():
        k = rows[has]
        out[torch.from_numpy(np.flatnonzero(has))] = torch.from_numpy(stock_voxels(
            extras.stock_edge[k], extras.rotation[k], extras.scale[k], extras.translation[k], n, extras.extent))
    if has.all():
        return out, STOCK_EXACT
    if not has.any():
        return out, STOCK_BBOX
    return out, f"mixed: {int((~has).sum())} of {len(rows)} samples from the input's voxel bounding box"


def _latents(encode, rows: np.ndarray, batch_size: int) -> torch.Tensor:
    return torch.cat([encode(torch.from_numpy(rows[s])).cpu() for s in _batches(len(rows), batch_size)])


def _probe(encode, labels: np.ndarray | None, train: np.ndarray, test: np.ndarray, seed: int,
           batch_size: int, prefix: str = "") -> dict[str, float]:
    """Linear probe of the class from latents: ``encode`` maps index rows to (B, m) latents; ``labels[i]`` is
    the class of index row i. Rows labelled -1 (imported meshes) are left out; no probe without two
    classes in the training rows."""
    from .feature_metrics import linear_probe, probe_rows
    from .features import CLASS_NAMES

    if labels is None:
        return {}
    train, test = train[labels[train] >= 0], test[labels[test] >= 0]
    train = probe_rows(train, seed)
    if len(test) == 0 or len(np.unique(labels[train])) < 2:
        return {}
    r = linear_probe(_latents(encode, train, batch_size), labels[train], _latents(encode, test, batch_size),
                     labels[test], len(CLASS_NAMES))
    return {f"{prefix}{k}": v for k, v in r.items()}


LINEAR_CODE_FIT_ROWS = 20_000
"""Training pairs the linear code of :func:`linear_code_bound` is fitted on (the first of the seeded pairs)."""


@torch.no_grad()
def linear_code_bound(train_z: torch.Tensor, z: torch.Tensor, mean: torch.Tensor, std: torch.Tensor, size: int,
                      sizes: tuple[int, ...] = (16, 32, 48, 64)) -> dict:
    """What a linear code of z_GT keeps, beside AE3's: principal components of the standardised z_GT of
    training pairs (``train_z``, AE3's own ``mean``/``std``), the held-out ``z`` projected on the first k
    and back, scored as :func:`evaluate_ae3` scores AE3 (the latent accuracy within tolerance, the
    standardised squared error). ``size``: AE3's m_C (the flat keys); ``sizes``: more k, by size. Also how
    many components hold 99 % and 99.9 % of the training variance."""
    a = ((train_z - mean) / std).double()
    b = ((z - mean) / std).double()
    centre = a.mean(0)
    _, sv, vt = torch.linalg.svd(a - centre, full_matrices=False)
    share = (sv.square() / sv.square().sum()).cumsum(0)

    def code(k: int) -> tuple[float, float]:
        v = vt[:k].T
        back = (b - centre) @ v @ v.T + centre
        z_hat = (back * std.double() + mean.double()).to(z.dtype)
        return float(within(z_hat, z, std).double().mean()), float((back - b).square().mean())

    acc, mse = code(size)
    by_size = {str(k): code(k)[0] for k in sizes if k <= z.shape[1]}
    return {"linear_latent_accuracy": acc, "linear_latent_mse": mse, "linear_latent_accuracy_by_size": by_size,
            "z_gt_components_99": int(torch.searchsorted(share, torch.tensor(0.99, dtype=share.dtype)) + 1),
            "z_gt_components_999": int(torch.searchsorted(share, torch.tensor(0.999, dtype=share.dtype)) + 1),
            "linear_fit_pairs": len(train_z)}


def _z_gt(gz: Grammarizer, arrays: tuple[torch.Tensor, ...], batch_size: int = 1024) -> torch.Tensor:
    """(target voxels, physical, environment, fingertip voxels, pose) of N pairs -> z_GT (N, m_T + m_G)."""
    out = []
    for s in _batches(len(arrays[-1]), batch_size):
        z_t, z_g = gz.encode_parts(*_dev(gz, *(a[s] for a in arrays)))
        out.append(torch.cat([z_t, z_g], 1).cpu())
    return torch.cat(out)


@torch.no_grad()
def class_head_accuracy(model, tg, labels: np.ndarray, rows: np.ndarray, batch_size: int = 256) -> dict:
    """Accuracy of AE1's own linear class head (``train ae1 --class-weight`` or ``--class-only``) on the
    labelled ``rows`` of target arrays ``tg``, over all and by class (the classes present)."""
    from .features import CLASS_NAMES

    model.eval()
    rows = rows[labels[rows] >= 0]
    if len(rows) == 0:
        return {}
    dev = next(model.parameters()).device
    pred = torch.cat([model.class_logits(model.encode(*(a[k].to(dev) for a in (tg.voxels, tg.physical,
                                                                               tg.environment)))).argmax(1).cpu()
                      for k in (torch.from_numpy(rows[s]) for s in _batches(len(rows), batch_size))]).numpy()
    y = labels[rows]
    by_class = {CLASS_NAMES[c]: float((pred[y == c] == c).mean()) for c in np.unique(y)}
    return {"class_head_accuracy": float((pred == y).mean()), "class_head_accuracy_by_class": by_class}


@torch.no_grad()
def evaluate_checkpoint(kind: str, checkpoint: str | Path, data: str | Path, fingertips: str | Path | None = None,
                        split: str = "test", plot: str | Path | None = None, plot_samples: int = 3,
                        batch_size: int = 256) -> dict:
    """Metrics of a saved model on a split of its dataset(s), re-made from the training config in the
    sidecar (same split seed and fractions), optionally with a PNG of inputs beside reconstructions."""
    from .checkpoint import component_weights, load_component, read_sidecar
    from .errors import InputError
    from .train.data import fixed_pairs, load_fingertips, load_target_extras, load_targets, paired, split_by_group
    from .weights import NAMED, resolve

    if split not in SPLITS:
        raise InputError(f"split must be {', '.join(SPLITS[:-1])} or {SPLITS[-1]}, got {split!r}")
    if str(checkpoint) in NAMED:  # a shipped name: the AE3 checkpoint holds AE1 and AE2 too
        checkpoint = resolve(str(checkpoint))
    t = read_sidecar(component_weights(checkpoint, kind)).get("training", {})  # a run folder of any model

    def rows(groups: np.ndarray, what: str, which: str = split) -> torch.Tensor:
        if which == "all":
            r = np.arange(len(groups))
        else:
            r = split_by_group(groups, t.get("val_fraction", 0.1), t.get("test_fraction", 0.1),
                               t.get("split_seed", 0), what)[which]
        if len(r) == 0:
            raise InputError(f"the {which} split of {what} is empty (test_fraction 0?); pass --split val")
        return torch.from_numpy(r)

    held_out = split in ("val", "test")  # the probe fits on train and scores a held-out split

    pics: list[tuple[str, np.ndarray, np.ndarray, str]] = []

    def spread(r: torch.Tensor) -> torch.Tensor:  # plot samples spread over the split, not neighbours
        return r[torch.from_numpy(np.unique(np.linspace(0, len(r) - 1, plot_samples).round().astype(np.int64)))]

    notes: dict[str, str] = {}
    if kind in ("ae1", "ae3"):
        tg = load_targets(data)
        extras = load_target_extras(data)
    if kind == "ae1":
        model, _ = load_component(checkpoint, kind, {"target": tg.grid_n})
        r = rows(tg.part_index, "parts")
        if t.get("class_only"):  # a classifier (train ae1 --class-only): its decoder was never trained
            if plot:
                raise InputError(f"{checkpoint}: trained --class-only, it reconstructs nothing to draw; "
                                 "leave out --plot")
            out = {"n_samples": len(r), "class_only": True}
        else:
            stock, notes["feature_stock"] = sample_stock(extras, r.numpy(), tg.voxels[r], tg.grid_n)
            out = evaluate_ae1(model, tg.voxels[r], tg.physical[r], tg.environment[r], batch_size, stock)
        if held_out:
            out |= _probe(lambda k: model.encode(tg.voxels[k], tg.physical[k], tg.environment[k]), extras.label,
                          rows(tg.part_index, "parts", "train").numpy(), r.numpy(), t.get("split_seed", 0),
                          batch_size)
        if model.config.classes and extras.label is not None:
            out |= class_head_accuracy(model, tg, extras.label, r.numpy(), batch_size)
        if plot:
            k = spread(r)
            prob, phys, _ = model.decode(model.encode(tg.voxels[k], tg.physical[k], tg.environment[k]))
            for i in range(len(k)):
                x, p = tg.voxels[k[i]].numpy(), prob[i].numpy()
                m, mh = float(tg.physical[k[i], PHYS_MASS]), float(phys[i, PHYS_MASS])
                cap = f"{caption_iou(x, p)}; mass {m * 1e3:.1f} -> {mh * 1e3:.1f} g"
                pics.append((f"sample {int(k[i])}", x, p, cap))
    elif kind == "ae2":
        ft = load_fingertips(data)
        model, _ = load_component(checkpoint, kind, {"fingertip": ft.grid_n})
        r = rows(ft.design_index, "designs")
        out = evaluate_ae2(model, ft.voxels(r), ft.pose[r], batch_size)
        if plot:
            k = spread(r)
            prob, pose = model.decode(model.encode(ft.voxels(k), ft.pose[k]))
            for i in range(len(k)):
                x, p = ft.voxels(k[i : i + 1])[0].numpy(), prob[i].numpy()
                cap = f"{caption_iou(x, p)}; {caption_pose(ft.pose[k[i]].numpy(), pose[i].double().numpy())}"
                pics.append((f"sample {int(k[i])}", x, p, cap))
    elif kind == "ae3":
        if fingertips is None:
            raise InputError("evaluate ae3 needs --fingertips (the fingertip dataset)")
        ft = load_fingertips(fingertips)
        model, _ = load_component(checkpoint, kind, {"target": tg.grid_n, "fingertip": ft.grid_n})
        pairs = fixed_pairs(rows(tg.part_index, "parts"), rows(ft.design_index, "designs"), t.get("seed", 0))
        tr = pairs[:, 0].numpy()
        stock, notes["feature_stock"] = sample_stock(extras, tr, tg.voxels[pairs[:, 0]], tg.grid_n)
        out = evaluate_ae3(model, *paired(tg, ft, pairs), batch_size=batch_size, stock=stock)
        if held_out:
            train_pairs = fixed_pairs(rows(tg.part_index, "parts", "train"), rows(ft.design_index, "designs", "train"),
                                      t.get("seed", 0))
            both = torch.cat([train_pairs, pairs])  # probe rows index this table of pairs
            labels = None if extras.label is None else extras.label[both[:, 0].numpy()]
            out |= _probe(lambda k: model.encode(*paired(tg, ft, both[k])), labels, np.arange(len(train_pairs)),
                          len(train_pairs) + np.arange(len(pairs)), t.get("split_seed", 0), batch_size, "z_c_")
            fit = train_pairs[:LINEAR_CODE_FIT_ROWS]  # the pairs are drawn in a seeded order: the first are a sample
            out |= linear_code_bound(_z_gt(model, paired(tg, ft, fit)), _z_gt(model, paired(tg, ft, pairs)),
                                     model.ae3.z_mean, model.ae3.z_std, model.ae3.config.latent)
        if plot:
            tv, p, e, gv, q = paired(tg, ft, spread(pairs))
            dec = model.decode(model.encode(tv, p, e, gv, q))
            for i in range(len(tv)):
                x, y = tv[i].numpy(), dec.target_voxels[i].numpy()
                pics.append((f"pair {i} target", x, y, caption_iou(x, y)))
                x, y = gv[i].numpy(), dec.fingertip_voxels[i].numpy()
                cap = f"{caption_iou(x, y)}; {caption_pose(q[i].numpy(), dec.pose[i].double().numpy())}"
                pics.append((f"pair {i} fingertip", x, y, cap))
    else:
        raise InputError(f"unknown model {kind!r}; expected ae1, ae2 or ae3")
    if plot:
        plot_reconstructions(pics, plot, f"{kind} on the {split} split: input | reconstruction")
    return {**out, **notes, "split": split}
