"""AE1, AE2, AE3 training jobs and the public ``train_ae1/ae2/ae3`` functions."""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from .. import checkpoint as ckpt
from ..errors import InputError
from ..metrics import class_head_accuracy, evaluate_ae1, evaluate_ae2, evaluate_ae3
from ..models import (
    LOG_COLUMNS,
    FingertipAEConfig,
    FusionAEConfig,
    Grammarizer,
    TargetAEConfig,
    ae1_loss,
    ae2_loss,
    ae3_loss,
    fresh_model,
    standardiser,
)
from ..training_range import dataset_generator, sample_sizes, training_range
from . import augment
from .augment import symmetry_set
from .config import AE1Config, AE2Config, AE3Config, TrainConfig, TrainResult
from .data import FingertipArrays, TargetArrays, fixed_pairs, load_fingertips, load_targets, paired, split_by_group
from .loop import Job, fit, seeds, setup

log = logging.getLogger(__name__)


def _pos_weight(given: float | None, voxels: torch.Tensor, rows: torch.Tensor) -> float:
    """sqrt(empty / occupied) over ``voxels[rows]``, counted in chunks (no float copy of the data)."""
    if given is not None:
        return float(given)
    filled = sum(int(voxels[rows[i : i + 4096]].sum(dtype=torch.int64)) for i in range(0, len(rows), 4096))
    occ = filled / (len(rows) * voxels[0].numel())
    if occ <= 0.0:
        raise InputError("the training split has no occupied voxels")
    return math.sqrt((1.0 - occ) / occ)


def _splits(groups: np.ndarray, cfg: TrainConfig, what: str) -> dict[str, torch.Tensor]:
    s = split_by_group(groups, cfg.val_fraction, cfg.test_fraction, cfg.split_seed, what)
    return {k: torch.from_numpy(v) for k, v in s.items()}


def target_range(data: TargetArrays, train_rows: torch.Tensor, ae1_side: dict | None = None) -> dict | None:
    """The sidecar's ``training_range``: AE1's own where its sidecar has one (what the target latent saw),
    else measured on ``train_rows`` of the target data; None for data held only in memory (no file to
    read the sizes from: the synthetic batches of ``bench train``)."""
    if ae1_side and ae1_side.get("training_range"):
        return ae1_side["training_range"]
    if not Path(data.path).is_file():
        return None
    rows = train_rows.numpy()
    return training_range(data.physical[rows].numpy(), sample_sizes(data.path)[rows], dataset_generator(data.path),
                          Path(data.path).name)


def removed_material(data: TargetArrays, chunk: int = 4096) -> torch.Tensor:
    """(S, n, n, n) uint8: each sample's removed material, the cells of its exact stock that its part leaves
    empty (the machined feature, :func:`..feature_metrics.stock_voxels`); all 0 for a sample whose
    dataset stores no stock (an imported mesh). A clear error when no sample has a stock."""
    from ..feature_metrics import stock_voxels
    from .data import load_target_extras

    ex = load_target_extras(data.path)
    has = ex.has_stock
    if len(has) != len(data) or not has.any():
        raise InputError(f"{data.path}: no sample stores its stock, so the feature weighting (--feature-weight) "
                         "has no feature to weigh; train without it, or on a dataset of `data targets`")
    out = torch.zeros(data.voxels.shape, dtype=torch.uint8)
    rows = np.flatnonzero(has)
    for i in range(0, len(rows), chunk):
        k = rows[i : i + chunk]
        stock = torch.from_numpy(stock_voxels(ex.stock_edge[k], ex.rotation[k], ex.scale[k], ex.translation[k],
                                              data.grid_n, ex.extent))
        out[torch.from_numpy(k)] = (stock & (data.voxels[torch.from_numpy(k)] == 0)).to(torch.uint8)
    return out


def refuse_classifier(side: dict, path: str) -> None:
    """A clear error when AE1's sidecar ``side`` says it was trained ``--class-only``: a classifier, whose
    decoder was never trained, cannot be AE3's target autoencoder."""
    if side.get("training", {}).get("class_only"):
        raise InputError(f"{path}: an AE1 trained with --class-only is a classifier, not an autoencoder "
                         "(its decoder was never trained); give train ae3 an AE1 trained to reconstruct")


def class_labels(data: TargetArrays) -> torch.Tensor:
    """(S,) int64 feature class of each sample (-1: unknown, an imported mesh); a clear error when the
    dataset stores no labels, or none is known."""
    from .data import load_target_extras

    label = load_target_extras(data.path).label
    if label is None or len(label) != len(data) or not (label >= 0).any():
        raise InputError(f"{data.path}: no sample stores its feature class, so the class term (--class-weight) "
                         "has nothing to learn; train without it, or on a dataset of `data targets`")
    return torch.from_numpy(label)


def warm_start(model: torch.nn.Module, kind: str, path: str) -> dict:
    """``--init-from``: copy the weights and normalisation of checkpoint ``path`` into the fresh ``model`` of
    ``kind`` ("ae1" or "ae2"), refused unless the architectures agree. -> what the sidecar records of it
    ({} without ``path``)."""
    if not path:
        return {}
    if not Path(path).exists():
        raise InputError(f"--init-from {path}: no such checkpoint; give a run folder or weights file of {kind} "
                         "(or of an AE3, which holds AE1 and AE2)")
    source, side = ckpt.load_component(path, kind)
    have, want = ckpt.architecture_of(kind, source), ckpt.architecture_of(kind, model)
    differ = sorted(k for k in set(have) | set(want) if have.get(k) != want.get(k))
    if differ:
        raise InputError(f"--init-from {path}: its {kind} differs from this run's in "
                         + ", ".join(f"{k} ({have.get(k)} there, {want.get(k)} here)" for k in differ)
                         + "; give the flags it was trained with (its config.json)")
    model.load_state_dict(source.state_dict(), strict=True)
    return {"init_from": {"path": str(path), "weights_sha256": side["weights_sha256"],
                          "epoch": side.get("epoch")}}


def _ae1_job(cfg: AE1Config, data: TargetArrays, dev: torch.device, g_init: torch.Generator) -> Job:
    from ..features import CLASS_NAMES

    sp = _splits(data.part_index, cfg, "parts")
    tr, va = sp["train"], sp["val"]
    labels = class_labels(data) if cfg.class_weight > 0 or cfg.class_only else None
    model = fresh_model(TargetAEConfig(grid_n=data.grid_n, latent=cfg.latent or 32, channels=cfg.channels,
                                       hidden=cfg.hidden, norm=cfg.norm, block=cfg.block,
                                       downsample=cfg.downsample, log_scales=cfg.log_scales,
                                       classes=len(CLASS_NAMES) if labels is not None else 0), g_init)
    p_tr, e_tr = data.physical[tr], data.environment[tr]
    if cfg.log_scales and not bool((p_tr[:, list(LOG_COLUMNS)] > 0).all()):
        raise InputError(f"{data.path}: a training sample has a mass or principal moment <= 0, which has no "
                         "logarithm: train without --log-scales, or rebuild the set with `grammargrasp data targets`")
    mean, std = standardiser(model.vector_features(p_tr, e_tr))
    model.set_normalisation(mean, std, standardiser(torch.cat([p_tr, e_tr], dim=1))[1])
    start = warm_start(model, "ae1", cfg.init_from)
    mean, std = model.vector_mean.clone(), model.vector_std.clone()  # the checkpoint's after a warm start
    model.to(dev)
    pw = _pos_weight(cfg.pos_weight, data.voxels, tr)
    removed = removed_material(data) if cfg.feature_weight > 0 else None

    syms = symmetry_set(cfg.augment)

    def draw(g: torch.Generator, _: np.random.Generator) -> torch.Tensor:
        order = tr[torch.randperm(len(tr), generator=g)]
        if len(syms) == 1:
            return order
        return torch.stack([order, torch.randint(len(syms), (len(order),), generator=g)], dim=1)

    def loss(items: torch.Tensor) -> tuple[torch.Tensor, dict]:
        rows = items if items.ndim == 1 else items[:, 0]  # (B,) rows, or (B, 2) rows and symmetries
        v, p, e = data.voxels[rows], data.physical[rows], data.environment[rows]
        r = None if removed is None else removed[rows]
        if items.ndim == 2:
            v, com, *turned = augment.apply(v, p[:, 1:4], items[:, 1], syms, *(() if r is None else (r,)))
            p = torch.cat([p[:, :1], com, p[:, 4:]], dim=1)
            r = turned[0] if turned else None
        v, p, e = (a.to(dev, non_blocking=True) for a in (v, p, e))
        r = None if r is None else r.to(dev, non_blocking=True)
        y = None if labels is None else labels[rows].to(dev, non_blocking=True)
        return ae1_loss(model, v, p, e, vector_weight=cfg.vector_weight, pos_weight=pw, removed=r,
                        feature_weight=cfg.feature_weight, labels=y,
                        class_weight=1.0 if cfg.class_only else cfg.class_weight, reconstruct=not cfg.class_only)

    def metrics(m: torch.nn.Module) -> dict:
        if cfg.class_only:  # a classifier: its reconstruction was never trained, so only the class is scored
            return class_head_accuracy(m, data, labels.numpy(), va.numpy())
        return evaluate_ae1(m, data.voxels[va], data.physical[va], data.environment[va])

    return Job("ae1", model, model, draw, loss, va,
                {"normalisation": {"vector_mean": mean.tolist(), "vector_std": std.tolist(),
                                   "log_columns": list(LOG_COLUMNS) if cfg.log_scales else []},
                 "pos_weight": pw, "split_sizes": {k: len(v) for k, v in sp.items()},
                 "training_range": target_range(data, tr), **start},
                metrics)


def _ae2_job(cfg: AE2Config, data: FingertipArrays, dev: torch.device, g_init: torch.Generator) -> Job:
    sp = _splits(data.design_index, cfg, "designs")
    tr, va = sp["train"], sp["val"]
    model = fresh_model(FingertipAEConfig(grid_n=data.grid_n, latent=cfg.latent or 48, pose_latent=cfg.pose_latent,
                                          channels=cfg.channels, hidden=cfg.hidden, norm=cfg.norm,
                                          block=cfg.block, downsample=cfg.downsample, rotation=cfg.rotation),
                         g_init)
    model.set_normalisation(*standardiser(data.pose[tr, :3]))
    start = warm_start(model, "ae2", cfg.init_from)
    mean, std = model.position_mean.clone(), model.position_std.clone()  # the checkpoint's after a warm start
    model.to(dev)
    pw = _pos_weight(cfg.pos_weight, data.design_voxels, torch.unique(data.design_index_t[tr]))

    def loss(rows: torch.Tensor) -> tuple[torch.Tensor, dict]:
        v = data.voxels(rows).to(dev, non_blocking=True)
        return ae2_loss(model, v, data.pose[rows].to(dev), pose_weight=cfg.pose_weight, pos_weight=pw)

    return Job("ae2", model, model, lambda g, _: tr[torch.randperm(len(tr), generator=g)], loss, va,
                {"normalisation": {"position_mean": mean.tolist(), "position_std": std.tolist()},
                 "pos_weight": pw, "split_sizes": {k: len(v) for k, v in sp.items()}, **start},
                lambda m: evaluate_ae2(m, data.voxels(va), data.pose[va]))


@torch.no_grad()
def _encode_all(fn: Callable[[torch.Tensor], torch.Tensor], n: int, dev: torch.device, bs: int = 512) -> torch.Tensor:
    return torch.cat([fn(torch.arange(i, min(i + bs, n))).to(dev) for i in range(0, n, bs)])


def _ae3_job(cfg: AE3Config, targets: TargetArrays, tips: FingertipArrays, dev: torch.device,
             g_init: torch.Generator) -> Job:
    ae1, side1 = ckpt.load_component(cfg.ae1, "ae1", {"target": targets.grid_n})
    ae2, side2 = ckpt.load_component(cfg.ae2, "ae2", {"fingertip": tips.grid_n})
    for side in (side1, side2):
        t = side.get("training", {})
        if (t.get("split_seed"), t.get("val_fraction"), t.get("test_fraction")) != (
                cfg.split_seed, cfg.val_fraction, cfg.test_fraction):
            log.warning("%s was trained with another split; AE3's held-out pairs may be seen by it", side["kind"])
    refuse_classifier(side1, cfg.ae1)
    ae1.to(dev).requires_grad_(False)
    ae2.to(dev).requires_grad_(False)
    st, sg = _splits(targets.part_index, cfg, "parts"), _splits(tips.design_index, cfg, "designs")
    log.info("encoding %d targets and %d fingertip samples with the frozen AE1 / AE2", len(targets), len(tips))
    z_t = _encode_all(lambda r: ae1.encode(*(a[r].to(dev) for a in (targets.voxels, targets.physical,
                                                                       targets.environment))), len(targets), dev)
    z_g = _encode_all(lambda r: ae2.encode(tips.voxels(r).to(dev), tips.pose[r].to(dev)), len(tips), dev)
    ae3 = fresh_model(FusionAEConfig(target_latent=ae1.config.latent, fingertip_latent=ae2.config.latent,
                                     latent=cfg.latent or 32, hidden=cfg.hidden, skip=cfg.skip), g_init)
    m_t, s_t = standardiser(z_t[st["train"]].cpu())
    m_g, s_g = standardiser(z_g[sg["train"]].cpu())
    mean, std = torch.cat([m_t, m_g]), torch.cat([s_t, s_g])
    ae3.set_normalisation(mean, std)
    ae3.to(dev)
    model = Grammarizer(ae1, ae2, ae3)
    ntr_t, ntr_g = len(st["train"]), len(sg["train"])
    n_pairs = cfg.pairs_per_epoch or max(ntr_t, ntr_g)

    def draw(_: torch.Generator, rng: np.random.Generator) -> torch.Tensor:
        pairs = np.stack([st["train"].numpy()[rng.integers(0, ntr_t, n_pairs)],
                          sg["train"].numpy()[rng.integers(0, ntr_g, n_pairs)]], axis=1)
        return torch.from_numpy(pairs)  # (N, 2) rows of (target sample, fingertip sample)

    def loss(pairs: torch.Tensor) -> tuple[torch.Tensor, dict]:
        zgt = torch.cat([z_t[pairs[:, 0]], z_g[pairs[:, 1]]], dim=1)
        return ae3_loss(ae3, ae2, zgt, tips.pose[pairs[:, 1]].to(dev), alpha=cfg.alpha, beta=cfg.beta)

    val_pairs = fixed_pairs(st["val"], sg["val"], cfg.seed)
    return Job("ae3", model, ae3, draw, loss, val_pairs,
                {"normalisation": {"z_mean": mean.tolist(), "z_std": std.tolist()},
                 "ae1_sha256": side1["weights_sha256"], "ae2_sha256": side2["weights_sha256"],
                 "training_range": target_range(targets, st["train"], side1),
                 "split_sizes": {f"targets_{k}": len(v) for k, v in st.items()}
                 | {f"fingertips_{k}": len(v) for k, v in sg.items()}},
                lambda m: evaluate_ae3(m, *paired(targets, tips, val_pairs)))


def train_ae1(config: AE1Config, resume: bool = False) -> TrainResult:
    """Train AE1 on a target dataset; see AE1Config."""
    dev = setup(config)
    g_init, g_order, rng = seeds(config.seed)
    job = _ae1_job(config, load_targets(config.data), dev, g_init)
    return fit(job, config, g_order, rng, resume)


def train_ae2(config: AE2Config, resume: bool = False) -> TrainResult:
    """Train AE2 on a fingertip dataset; see AE2Config."""
    dev = setup(config)
    g_init, g_order, rng = seeds(config.seed)
    job = _ae2_job(config, load_fingertips(config.data), dev, g_init)
    return fit(job, config, g_order, rng, resume)


def train_ae3(config: AE3Config, resume: bool = False) -> TrainResult:
    """Train AE3 with frozen AE1 / AE2; see AE3Config. With ``config.grasps``, grasp-aware
    (:mod:`.grasp`: AE2's pose path refitted, AE3 on successful grasps, the grasp-quality head);
    without, on seeded random (target, fingertip) pairs, the paper's pairing (the ablation)."""
    from .grasp import grasp_job

    dev = setup(config)
    g_init, g_order, rng = seeds(config.seed)
    make = grasp_job if config.grasps else _ae3_job
    job = make(config, load_targets(config.data), load_fingertips(config.fingertips), dev, g_init)
    return fit(job, config, g_order, rng, resume)
