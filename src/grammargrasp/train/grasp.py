"""Grasp-aware training (``train ae3 --grasps``): AE2's pose path and AE3 on simulated grasps, plus the head.

Three steps, all on the training split of the grasp dataset (its pairs keep the autoencoders' split):

1. **AE2's pose path** (f_FC and the pose decoder) is refitted to the candidate poses of the grasp
   dataset, which is where the explorer searches; AE2's shape path and AE1 stay frozen. A fixed number of
   full-batch-order Adam steps from a seeded generator: it reruns identically on a resume.
2. **AE3** is trained on triples (z_T of the target, F_G of the design, F_p of a *successful* grasp of that
   pair), so decoding a z_C lands near a grasp that held on the encoded pair. Noise of ``latent_noise``
   is added to z_C before decoding the positives: nearby z_C decode to nearby grasps.
3. **The grasp-quality head** on z_C is trained jointly on every candidate, positives and negatives:
   cross-entropy on success and squared error on quality; its gradient reaches AE3's encoder, so z_C
   must carry what decides a grasp. With ``tune_pose`` (``--tune-pose encoder|path``) it also reaches
   AE2's pose encoder (and, for "path", its decoder), so F_p itself is shaped by success, while a term on
   AE2's own pose round trip (every candidate, ``pose_path_weight``) keeps F_p a code of the pose; the
   reconstruction targets are the detached F_p.

With ``target_rows`` (``--target-rows K``) every batch also carries K targets drawn from all the target
samples of the split, each beside the F_G and F_p of one of the batch's successful grasps; only their z_T
slots are asked back. The grasp pairs hold about a thousand training parts, the target dataset a hundred
times more samples: these rows make z_C carry any part while the triples alone say where grasps are.

The head also stores a bank of successful training grasps, relative to their part's centre of mass,
from which :meth:`Grammarizer.start_candidates` picks the learnt start of a new pair.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from .. import checkpoint as ckpt
from ..errors import InputError
from ..models import (
    FusionAEConfig,
    Grammarizer,
    GraspHeadConfig,
    fresh_model,
    init_parameters,
    pose_loss,
    standardiser,
)
from ..registry import SPLITS
from ..targets import PHYS_COM
from .config import AE3Config
from .data import FingertipArrays, TargetArrays, split_by_group
from .jobs import refuse_classifier, target_range
from .loop import Job
from .mask import draw_masks, fingertip_mask

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class GraspArrays:
    """The candidates of a grasp dataset (docs/grasps.md), one row each, with their pair's draws."""

    path: str
    """Where it was read from."""
    config: dict
    """The dataset's GraspDataConfig as JSON."""
    split: np.ndarray
    """(C,) int8 split code of the candidate's pair (0 train, 1 val, 2 test)."""
    target: np.ndarray
    """(C,) int64 target sample index."""
    design: np.ndarray
    """(C,) int64 fingertip design index."""
    pair: np.ndarray
    """(C,) int64 pair index."""
    pose: torch.Tensor
    """(C, 7) float64 candidate TCP pose."""
    success: torch.Tensor
    """(C,) float32 1 = held."""
    quality: torch.Tensor
    """(C,) float32 grasp quality in [0, 1] (0 where the episode gave none)."""

    def rows(self, split: str) -> np.ndarray:
        return np.flatnonzero(self.split == SPLITS.index(split))


def load_grasps(path: str | Path) -> GraspArrays:
    """Read a grasp dataset's candidates into memory, with their pair's split, target and design."""
    from ..dataset import open_dataset

    fields = ("pairs/split", "pairs/target", "pairs/fingertip", "candidates/pair", "candidates/pose",
              "candidates/success", "candidates/quality")
    with open_dataset(path, "grasps", fields) as f:
        cfg = json.loads(f.attrs["config"])
        a = {k: f[k][:] for k in fields}
    pair = a["candidates/pair"].astype(np.int64)
    if len(pair) == 0:
        raise InputError(f"{path}: the grasp dataset holds no candidates")
    q = np.nan_to_num(a["candidates/quality"].astype(np.float32), nan=0.0)
    return GraspArrays(str(path), cfg, a["pairs/split"][pair].astype(np.int8), a["pairs/target"][pair].astype(np.int64),
                       a["pairs/fingertip"][pair].astype(np.int64), pair, torch.from_numpy(a["candidates/pose"]),
                       torch.from_numpy(a["candidates/success"].astype(np.float32)), torch.from_numpy(q))


def check_grasps(g: GraspArrays, cfg: AE3Config, targets: TargetArrays, tips: FingertipArrays) -> None:
    """The grasp dataset must be of these datasets and split like the autoencoders, or test parts leak."""
    c = g.config
    if (c["split_seed"], c["val_fraction"], c["test_fraction"]) != (cfg.split_seed, cfg.val_fraction,
                                                                    cfg.test_fraction):
        raise InputError(f"{g.path} was split with seed {c['split_seed']} and fractions {c['val_fraction']}/"
                         f"{c['test_fraction']}, the training with {cfg.split_seed} and {cfg.val_fraction}/"
                         f"{cfg.test_fraction}: rebuild it with `data grasps --split-seed ...` or match them")
    if g.target.max() >= len(targets) or g.design.max() >= len(tips.design_voxels):
        raise InputError(f"{g.path} indexes targets or designs beyond {targets.path} / {tips.path}: it was made "
                         "from other datasets")
    for split in ("train", "val"):
        if not g.success[g.rows(split)].bool().any():
            raise InputError(f"{g.path}: no successful grasp in the {split} split: make more pairs")


def _fit_pose_path(ae2, poses: torch.Tensor, steps: int, batch: int, generator: torch.Generator,
                   keep: torch.Tensor | None = None, keep_rows: int = 0) -> dict:
    """Refit AE2's pose encoder and decoder to ``poses`` (N, 7) in place; -> the final mean pose loss.

    ``keep`` (M, 7), ``keep_rows`` > 0: every step also asks back ``keep_rows`` of these poses (AE2's own
    training poses), their mean loss added with the same weight (``AE3Config.pose_rows``). With ``steps``
    0 the pose path is left as AE2 was trained, its position standardisation included."""
    if steps == 0:
        return {"pose_path_steps": 0, "pose_path_final_loss": None}
    mean, std = standardiser(poses[:, :3])
    ae2.set_normalisation(mean, std)
    params = [*ae2.pose_encoder.parameters(), *ae2.pose_decoder.parameters()]
    for p in params:
        p.requires_grad_(True)
    opt = torch.optim.Adam(params, lr=1e-3)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, max(steps, 1))
    ae2.train()
    last = float("nan")
    for _ in range(steps):
        rows = torch.randint(0, len(poses), (batch,), generator=generator)
        loss = _round_trip(ae2, poses[rows])
        if keep is not None and keep_rows:
            loss = loss + _round_trip(ae2, keep[torch.randint(0, len(keep), (keep_rows,), generator=generator)])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        last = float(loss.detach())
    ae2.eval().requires_grad_(False)
    return {"pose_path_steps": steps, "pose_path_final_loss": last}


def _fresh_pose_path(ae2, width: int, generator: torch.Generator):
    """A copy of AE2 whose pose encoder and decoder are new MLPs of ``width`` (drawn from ``generator``), for the
    refit to train (``AE3Config.pose_hidden``); the voxel path, F_p's size and the scales are AE2's."""
    import dataclasses

    from ..models import FingertipAE
    from ..models.layers import init_parameters

    new = FingertipAE(dataclasses.replace(ae2.config, pose_hidden=width))
    for part in (new.pose_encoder, new.pose_decoder):
        init_parameters(part, generator)
    kept = {k: v for k, v in ae2.state_dict().items() if not k.startswith(("pose_encoder.", "pose_decoder."))}
    missing, unexpected = new.load_state_dict(kept, strict=False)
    assert not unexpected and all(k.startswith(("pose_encoder.", "pose_decoder.")) for k in missing)
    return new.eval().requires_grad_(False)


def _round_trip(ae2, p: torch.Tensor) -> torch.Tensor:
    """AE2's pose round trip loss on SI poses ``p`` (B, 7): encoder, decoder, against the standardised pose."""
    dev = next(ae2.pose_encoder.parameters()).device
    p = p.to(dev)
    raw = ae2.pose_decoder(ae2.pose_encoder(ae2.pose_features(p)))
    return pose_loss(raw, ae2.normalise_pose(p), ae2.config.rotation)


def _fingertip_poses(tips: FingertipArrays, cfg: AE3Config) -> dict[str, torch.Tensor]:
    """The fingertip dataset's poses of the training and the validation split (split by design, as AE2's)."""
    rows = split_by_group(tips.design_index, cfg.val_fraction, cfg.test_fraction, cfg.split_seed, "designs")
    return {split: tips.pose[torch.from_numpy(rows[split])] for split in ("train", "val")}


@torch.no_grad()
def _encode_rows(fn, n: int, bs: int = 1024) -> torch.Tensor:
    return torch.cat([fn(torch.arange(i, min(i + bs, n))) for i in range(0, n, bs)])


def auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Area under the ROC curve (Mann-Whitney, ties counted half); NaN when one class is missing."""
    s, y = np.asarray(scores, dtype=np.float64), np.asarray(labels).astype(bool)
    n_pos, n_neg = int(y.sum()), int((~y).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    order = np.argsort(s, kind="mergesort")
    ranks = np.empty(len(s))
    sorted_s = s[order]
    _, first, counts = np.unique(sorted_s, return_index=True, return_counts=True)
    avg = first + (counts + 1) / 2.0  # average 1-based rank of each tie group
    ranks[order] = np.repeat(avg, counts)
    return float((ranks[y].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def frozen_encodings(ae1, ae2, g: GraspArrays, targets: TargetArrays, tips: FingertipArrays,
                     live_pose: bool = False):
    """rows (B,) of ``g`` -> z_GT (B, m_T + m_G) = [z_T, F_G, F_p(pose)], from encodings made once: z_T per
    target sample, F_G per design, F_p per candidate (AE1 and AE2 frozen).

    ``live_pose``: F_p is encoded at each call by the pose encoder of the ``ae2`` passed to it (default the
    one given here), with gradient when enabled: for training that encoder with AE3
    (``AE3Config.tune_pose``)."""
    t_ids, t_row = np.unique(g.target, return_inverse=True)
    d_ids, d_row = np.unique(g.design, return_inverse=True)
    tt, dd = torch.from_numpy(t_ids), torch.from_numpy(d_ids)
    with torch.no_grad():
        z_t = _encode_rows(lambda r: ae1.encode(targets.voxels[tt[r]], targets.physical[tt[r]],
                                                targets.environment[tt[r]]), len(t_ids))
        f_g = _encode_rows(lambda r: ae2.enc_fc(ae2.encoder(tips.design_voxels[dd[r]].to(torch.float32))),
                           len(d_ids))
        f_p = None if live_pose else _encode_rows(lambda r: ae2.pose_encoder(ae2.pose_features(g.pose[r])),
                                                  len(g.pose))
    t_row, d_row = torch.from_numpy(t_row), torch.from_numpy(d_row)
    default_ae2 = ae2

    def z_gt(rows: torch.Tensor, ae2=None) -> torch.Tensor:
        if f_p is None:
            a = ae2 if ae2 is not None else default_ae2
            dev = next(a.pose_encoder.parameters()).device
            fp = a.pose_encoder(a.pose_features(g.pose[rows].to(dev))).cpu()
        else:
            fp = f_p[rows]
        return torch.cat([z_t[t_row[rows]], f_g[d_row[rows]], fp], dim=1)

    return z_gt


def _target_train_rows(targets: TargetArrays, cfg: AE3Config) -> torch.Tensor:
    rows = split_by_group(targets.part_index, cfg.val_fraction, cfg.test_fraction, cfg.split_seed, "parts")
    return torch.from_numpy(rows["train"])


@torch.no_grad()
def _target_pool(ae1, targets: TargetArrays, cfg: AE3Config) -> dict[str, torch.Tensor]:
    """z_T of every target sample of the training and the validation split (``AE3Config.target_rows``)."""
    rows = split_by_group(targets.part_index, cfg.val_fraction, cfg.test_fraction, cfg.split_seed, "parts")

    def encode(r: torch.Tensor) -> torch.Tensor:
        return _encode_rows(lambda i: ae1.encode(targets.voxels[r[i]], targets.physical[r[i]],
                                                 targets.environment[r[i]]), len(r))

    return {split: encode(torch.from_numpy(rows[split])) for split in ("train", "val")}


def _target_term(ae3, pool: torch.Tensor, partners: torch.Tensor, k: int, noise: float,
                 gen: torch.Generator) -> torch.Tensor:
    """``k`` targets of ``pool`` (z_T rows), each beside the [F_G, F_p] of a row of ``partners`` (successful
    grasps of the batch), through AE3 (z_C + noise) -> the standardised squared error of their z_T slots."""
    pick = torch.randint(0, len(pool), (k,), generator=gen)
    partner = torch.randint(0, len(partners), (k,), generator=gen)
    dev = partners.device
    zx = torch.cat([pool[pick].to(dev), partners[partner]], dim=1)
    z_c = ae3.encode(zx)
    if noise > 0:
        z_c = z_c + noise * torch.randn(z_c.shape, generator=gen).to(dev)
    m_t = ae3.config.target_latent
    return (ae3.normalise(zx) - ae3.decode_normalised(z_c))[:, :m_t].square().mean()


def _recon_terms(ae3, ae2, z_c: torch.Tensor, zgt: torch.Tensor, true_pose: torch.Tensor, noise: float,
                 gen: torch.Generator, k_g: int) -> dict[str, torch.Tensor]:
    """Eq. (18)'s reconstruction terms of positives: z_C (+ noise) decoded against the whole z_GT."""
    if noise > 0:
        z_c = z_c + noise * torch.randn(z_c.shape, generator=gen).to(z_c.device)
    zn_hat = ae3.decode_normalised(z_c)
    err = (ae3.normalise(zgt) - zn_hat).square()
    m_t = ae3.config.target_latent
    zg_hat = (zn_hat * ae3.z_std + ae3.z_mean)[:, m_t:]
    return {"recon": err.mean(), "latent_t": err[:, :m_t].mean(), "latent_g": err[:, m_t:].mean(),
            "pose": pose_loss(ae2.pose_decoder(zg_hat[:, k_g:]), true_pose, ae2.config.rotation)}


def _weigh(cfg: AE3Config, t: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {"recon": t["recon"], "latent": cfg.alpha * (t["latent_t"] + t["latent_g"]), "pose": cfg.beta * t["pose"]}


def grasp_job(cfg: AE3Config, targets: TargetArrays, tips: FingertipArrays, dev: torch.device,
              g_init: torch.Generator) -> Job:
    """The grasp-aware AE3 job for :func:`..train.loop.fit` (module docstring)."""
    if cfg.mask_from:
        return mask_token_job(cfg, targets, tips, dev)
    ae1, side1 = ckpt.load_component(cfg.ae1, "ae1", {"target": targets.grid_n})
    refuse_classifier(side1, cfg.ae1)
    ae2, side2 = ckpt.load_component(cfg.ae2, "ae2", {"fingertip": tips.grid_n})
    ae1.requires_grad_(False)
    ae2.requires_grad_(False)
    g = load_grasps(cfg.grasps)
    check_grasps(g, cfg, targets, tips)
    tr, va = torch.from_numpy(g.rows("train")), torch.from_numpy(g.rows("val"))
    if cfg.pose_hidden is not None:
        ae2 = _fresh_pose_path(ae2, cfg.pose_hidden, g_init)
    tip_poses = _fingertip_poses(tips, cfg) if cfg.pose_rows else None
    pose_info = _fit_pose_path(ae2, g.pose[tr], cfg.pose_steps, 1024, g_init,
                               None if tip_poses is None else tip_poses["train"], cfg.pose_rows)
    if cfg.pose_steps:
        log.info("AE2 pose path refitted on %d training grasp poses%s (loss %.5f)", len(tr),
                 f" and {cfg.pose_rows} of {len(tip_poses['train'])} fingertip poses a step" if tip_poses else "",
                 pose_info["pose_path_final_loss"])

    tune = cfg.tune_pose != "none"
    z_gt = frozen_encodings(ae1, ae2, g, targets, tips, live_pose=tune)
    k_g = ae2.config.shape_latent
    pos_tr = tr[g.success[tr].bool()]
    arch = FusionAEConfig(target_latent=ae1.config.latent, fingertip_latent=ae2.config.latent,
                          latent=cfg.latent or 32, hidden=cfg.hidden, mask_token=cfg.mask_schedule is not None,
                          skip=cfg.skip)
    ae3 = fresh_model(arch, g_init)
    head = fresh_model(GraspHeadConfig(latent=arch.latent, hidden=cfg.head_hidden, bank=cfg.bank), g_init)
    with torch.no_grad():
        mean, std = standardiser(z_gt(pos_tr))
    ae3.set_normalisation(mean, std)
    pick = pos_tr[torch.randperm(len(pos_tr), generator=g_init)[: cfg.bank]]
    bank = g.pose[pick].to(torch.float32).clone()
    bank[:, :3] -= targets.physical[torch.from_numpy(g.target[pick.numpy()]), PHYS_COM].to(torch.float32)
    if len(bank) < cfg.bank:  # fewer positives than slots: repeat them (the start takes the best anyway)
        bank = bank[torch.arange(cfg.bank) % len(bank)]
    head.bank.copy_(bank)
    parts_trained = {"ae3": ae3, "head": head}
    if tune:  # AE2's pose encoder (and decoder) learn with AE3 and the head; the round trip keeps F_p a pose code
        ae2.pose_encoder.requires_grad_(True)
        parts_trained["pose_encoder"] = ae2.pose_encoder
        if cfg.tune_pose == "path":
            ae2.pose_decoder.requires_grad_(True)
            parts_trained["pose_decoder"] = ae2.pose_decoder
    trainable = torch.nn.ModuleDict(parts_trained).to(dev)
    model = Grammarizer(ae1, ae2, ae3, head)
    pool = _target_pool(ae1, targets, cfg) if cfg.target_rows else None
    if pool is not None:
        log.info("target rows: %d a batch from %d training / %d validation target samples", cfg.target_rows,
                 len(pool["train"]), len(pool["val"]))

    def loss(rows: torch.Tensor) -> tuple[torch.Tensor, dict]:
        zgt = z_gt(rows).to(dev)  # with tune_pose: F_p carries the encoder's gradient
        succ, qual = g.success[rows].to(dev), g.quality[rows].to(dev)
        z_c = ae3.encode(zgt)  # (B, m_C)
        logit, q_hat = head(z_c)
        l_head = F.binary_cross_entropy_with_logits(logit, succ)
        l_qual = (q_hat - qual).square().mean()
        pos = succ > 0.5
        parts = {}
        if pos.any():
            gen = torch.Generator().manual_seed(int(rows.sum()) * 1_000_003 + len(rows))  # from the batch's rows:
            true_pose = ae2.normalise_pose(g.pose[rows][pos.cpu()].to(dev))               # a resume sees the same draws
            parts = _recon_terms(ae3, ae2, z_c[pos], zgt[pos].detach(), true_pose, cfg.latent_noise, gen, k_g)
            total = sum(_weigh(cfg, parts).values())
            if cfg.mask_schedule is not None:  # the masked copies (train/mask.py), drawn after the noise
                mask = draw_masks(int(pos.sum()), arch.target_latent, k_g, arch.fingertip_latent,
                                  tuple(cfg.mask_schedule), gen).to(dev)
                masked = _recon_terms(ae3, ae2, ae3.encode(zgt[pos], mask), zgt[pos].detach(), true_pose,
                                      cfg.latent_noise, gen, k_g)
                if ae3.training:  # validation (eval mode) scores the unmasked loss only: early stopping and
                    total = total + cfg.mask_weight * sum(_weigh(cfg, masked).values())  # the best epoch follow
                    # the recipe's own criterion; the masked terms are still logged (val_masked_*)
                parts |= {f"masked_{k}": v for k, v in masked.items()}
            if pool is not None:  # drawn after the noise and the masks: without target rows nothing moves
                m_t = ae3.config.target_latent
                parts["target_rows"] = _target_term(ae3, pool["train" if ae3.training else "val"],
                                                    zgt[pos].detach()[:, m_t:], cfg.target_rows,
                                                    cfg.latent_noise, gen)
                total = total + cfg.target_weight * parts["target_rows"]
        else:
            zero = z_c.sum() * 0.0
            parts = {"recon": zero, "latent_t": zero, "latent_g": zero, "pose": zero}
            total = zero
            if cfg.mask_schedule is not None:
                parts |= {f"masked_{k}": zero for k in ("recon", "latent_t", "latent_g", "pose")}
            if pool is not None:
                parts["target_rows"] = zero
        total = total + cfg.head_weight * l_head + cfg.quality_weight * l_qual
        extra = {}
        if tune:  # AE2's own pose round trip stays exact: F_p must still decode to the pose without AE3
            m_t = ae3.config.target_latent
            p_all = g.pose[rows].to(dev)
            extra["pose_path"] = pose_loss(ae2.pose_decoder(zgt[:, m_t + k_g:]), ae2.normalise_pose(p_all),
                                           ae2.config.rotation)
            total = total + cfg.pose_path_weight * extra["pose_path"]
            if tip_poses is not None:  # and on AE2's own poses, from a generator of the batch's rows of its own
                g_pose = torch.Generator().manual_seed(int(rows.sum()) * 1_000_033 + len(rows) + 7)
                keep = tip_poses["train" if ae3.training else "val"]
                extra["pose_rows"] = _round_trip(ae2, keep[torch.randint(0, len(keep), (cfg.pose_rows,),
                                                                          generator=g_pose)])
                w = cfg.pose_path_weight if cfg.pose_rows_weight is None else cfg.pose_rows_weight
                total = total + w * extra["pose_rows"]
        return total, {**parts, "head": l_head, "quality": l_qual, **extra}

    val_tip_poses = (tip_poses or _fingertip_poses(tips, cfg))["val"]

    @torch.no_grad()
    def metrics(m: Grammarizer) -> dict:
        zg = (lambda r: z_gt(r, m.ae2)) if tune else z_gt  # the model's own pose encoder when it was trained
        out = grasp_metrics(m, zg, g, va) | random_pose_metrics(m.ae2, val_tip_poses)
        if cfg.mask_schedule is not None:
            out |= masked_metrics(m, zg, g, va)
        return out

    info = {"normalisation": {"z_mean": mean.tolist(), "z_std": std.tolist()},
            "ae1_sha256": side1["weights_sha256"], "ae2_sha256": side2["weights_sha256"],
            "grasp_aware": True, "grasps": str(Path(cfg.grasps).name), **pose_info,
            "training_range": target_range(targets, _target_train_rows(targets, cfg), side1),
            "split_sizes": {f"candidates_{s}": int(len(g.rows(s))) for s in SPLITS}
            | {"positives_train": int(len(pos_tr))}}
    return Job("ae3", model, trainable, lambda gen, _: tr[torch.randperm(len(tr), generator=gen)], loss, va, info,
               metrics)


_KEPT = ("normalisation", "ae1_sha256", "ae2_sha256", "grasp_aware", "grasps", "pose_path_final_loss",
         "pose_path_steps", "training_range", "split_sizes")
"""Sidecar entries a mask token on a trained AE3 (``AE3Config.mask_from``) keeps from that checkpoint."""


def mask_token_job(cfg: AE3Config, targets: TargetArrays, tips: FingertipArrays, dev: torch.device) -> Job:
    """The masked AE3 as a mask token on a trained grasp-aware AE3 (``AE3Config.mask_from``): AE1, AE2, AE3 and
    the head are the checkpoint's, frozen; only the token (m_T + m_G values, zero at the start) is learnt, on
    the masked copies' reconstruction and pose terms of the successful triples, the same terms and masks as
    the whole recipe's. Those terms are also the validation loss (the unmasked loss cannot move)."""
    from dataclasses import replace

    from ..models import FusionAE

    base, side = ckpt.load_grammarizer(cfg.mask_from)
    if base.head is None or not side.get("grasp_aware"):
        raise InputError(f"--mask-from {cfg.mask_from}: not a grasp-aware AE3 (train ae3 --grasps ...)")
    if base.ae3.config.mask_token:
        raise InputError(f"--mask-from {cfg.mask_from}: it has a mask token already; give the unmasked AE3")
    trained = side.get("training", {})
    for key in ("split_seed", "val_fraction", "test_fraction"):
        if trained.get(key) != getattr(cfg, key):
            raise InputError(f"--mask-from {cfg.mask_from} was trained with {key} {trained.get(key)}, this run "
                             f"has {getattr(cfg, key)}: match it, or the checkpoint's test parts leak")
    if side.get("grasps") != Path(cfg.grasps).name:
        raise InputError(f"--mask-from {cfg.mask_from} was trained on {side.get('grasps')}, not "
                         f"{Path(cfg.grasps).name}: give its grasp dataset (--grasps)")
    ae1, ae2, head = base.ae1, base.ae2, base.head
    if ae1.config.grid_n != targets.grid_n or ae2.config.grid_n != tips.grid_n:
        raise InputError(f"--mask-from {cfg.mask_from} is for {ae1.config.grid_n}^3 targets and "
                         f"{ae2.config.grid_n}^3 fingertips; the datasets are {targets.grid_n}^3 and {tips.grid_n}^3")
    ae3 = FusionAE(replace(base.ae3.config, mask_token=True, mask_encoder=cfg.mask_encoder))
    missing, unexpected = ae3.load_state_dict(base.ae3.state_dict(), strict=False)
    assert not unexpected and missing[0] == "mask" and all(k.startswith("masked_encoder") for k in missing[1:])
    for net in (ae1, ae2, ae3, head):
        net.requires_grad_(False)
    ae3.mask.requires_grad_(True)
    if cfg.mask_encoder:  # started where the unmasked encoder is
        ae3.masked_encoder.load_state_dict(ae3.encoder.state_dict())
        ae3.masked_encoder.requires_grad_(True)
        if ae3.config.skip:
            ae3.masked_encoder_skip.load_state_dict(ae3.encoder_skip.state_dict())
            ae3.masked_encoder_skip.requires_grad_(True)
    g = load_grasps(cfg.grasps)
    check_grasps(g, cfg, targets, tips)
    va = torch.from_numpy(g.rows("val"))
    tr = torch.from_numpy(g.rows("train"))
    z_gt = frozen_encodings(ae1, ae2, g, targets, tips)
    arch, k_g = ae3.config, ae2.config.shape_latent
    model = Grammarizer(ae1, ae2, ae3, head)
    if cfg.mask_distil > 0:
        return _distil_job(cfg, model, g, z_gt, tr, va, tips, side, dev)
    tr = tr[g.success[tr].bool()]  # only the positives carry a masked term
    trainable = torch.nn.ModuleDict({"ae3": ae3}).to(dev)
    log.info("mask token%s on %s: %d values learnt, %d training positives; everything else frozen",
             " and masked encoder" if cfg.mask_encoder else "", cfg.mask_from,
             sum(p.numel() for p in ae3.parameters() if p.requires_grad), len(tr))

    def loss(rows: torch.Tensor) -> tuple[torch.Tensor, dict]:
        pos = g.success[rows] > 0.5
        rows = rows[pos]
        if not len(rows):
            zero = ae3.mask.sum() * 0.0
            return zero, {f"masked_{k}": zero for k in ("recon", "latent_t", "latent_g", "pose")}
        zgt = z_gt(rows).to(dev)
        gen = torch.Generator().manual_seed(int(rows.sum()) * 1_000_003 + len(rows))  # from the batch's rows
        true_pose = ae2.normalise_pose(g.pose[rows].to(dev))
        mask = draw_masks(len(rows), arch.target_latent, k_g, arch.fingertip_latent, tuple(cfg.mask_schedule),
                          gen).to(dev)
        masked = _recon_terms(ae3, ae2, ae3.encode(zgt, mask), zgt, true_pose, cfg.latent_noise, gen, k_g)
        return sum(_weigh(cfg, masked).values()), {f"masked_{k}": v for k, v in masked.items()}

    return _on_checkpoint_job(cfg, model, trainable, loss, g, z_gt, tr, va, tips, side, {})


def _on_checkpoint_job(cfg: AE3Config, model: Grammarizer, trainable: torch.nn.Module, loss, g: GraspArrays,
                       z_gt, tr: torch.Tensor, va: torch.Tensor, tips: FingertipArrays, side: dict,
                       about: dict) -> Job:
    """The Job of a masked AE3 made on a trained one (``mask_from``): the grasp, pose and masked metrics of the
    whole recipe; the checkpoint's sidecar entries (``_KEPT``) and where it came from (``about`` added)."""
    val_tip_poses = _fingertip_poses(tips, cfg)["val"]

    @torch.no_grad()
    def metrics(m: Grammarizer) -> dict:
        return (grasp_metrics(m, z_gt, g, va) | random_pose_metrics(m.ae2, val_tip_poses)
                | masked_metrics(m, z_gt, g, va))

    info = {k: side[k] for k in _KEPT if k in side} | {
        "mask_from": {"file": Path(cfg.mask_from).name, "weights_sha256": side["weights_sha256"], **about}}
    return Job("ae3", model, trainable, lambda gen, _: tr[torch.randperm(len(tr), generator=gen)], loss, va, info,
               metrics)


def _distil_job(cfg: AE3Config, model: Grammarizer, g: GraspArrays, z_gt, tr: torch.Tensor, va: torch.Tensor,
                tips: FingertipArrays, side: dict, dev: torch.device) -> Job:
    """``mask_from`` with ``mask_distil``: the whole masked recipe (unmasked terms, the head, the masked copies),
    started from the checkpoint's AE3 and head, plus ``mask_distil`` x a term that holds the unmasked encoding
    and decoding to the checkpoint's frozen copy: the squared distance of z_C to its z_C, and of the decoding
    of its z_C to its decoding (standardised units). The validation loss is the unmasked recipe's plus that
    term: early stopping keeps the epoch that moved the unmasked model least for what it learnt."""
    import copy

    ae2, ae3, head = model.ae2, model.ae3, model.head
    ref = copy.deepcopy(ae3).requires_grad_(False)
    ae3.requires_grad_(True)
    if cfg.mask_encoder:
        raise InputError("--mask-distil trains AE3's one encoder on the masked copies: leave out --mask-encoder")
    head.requires_grad_(True)  # (its pose bank is a buffer, kept)
    arch, k_g = ae3.config, ae2.config.shape_latent
    trainable = torch.nn.ModuleDict({"ae3": ae3, "head": head}).to(dev)
    log.info("masked recipe from %s, held to it with weight %g: %d candidates", cfg.mask_from, cfg.mask_distil,
             len(tr))

    def loss(rows: torch.Tensor) -> tuple[torch.Tensor, dict]:
        zgt = z_gt(rows).to(dev)
        succ, qual = g.success[rows].to(dev), g.quality[rows].to(dev)
        z_c = ae3.encode(zgt)
        logit, q_hat = head(z_c)
        parts = {"head": F.binary_cross_entropy_with_logits(logit, succ), "quality": (q_hat - qual).square().mean()}
        with torch.no_grad():
            z_ref = ref.encode(zgt)
            dec_ref = ref.decode_normalised(z_ref)
        parts["keep"] = (z_c - z_ref).square().mean() + (ae3.decode_normalised(z_ref) - dec_ref).square().mean()
        total = (cfg.head_weight * parts["head"] + cfg.quality_weight * parts["quality"]
                 + cfg.mask_distil * parts["keep"])
        pos = succ > 0.5
        if pos.any():
            gen = torch.Generator().manual_seed(int(rows.sum()) * 1_000_003 + len(rows))  # as the whole recipe's
            true_pose = ae2.normalise_pose(g.pose[rows][pos.cpu()].to(dev))
            terms = _recon_terms(ae3, ae2, z_c[pos], zgt[pos], true_pose, cfg.latent_noise, gen, k_g)
            total = total + sum(_weigh(cfg, terms).values())
            mask = draw_masks(int(pos.sum()), arch.target_latent, k_g, arch.fingertip_latent,
                              tuple(cfg.mask_schedule), gen).to(dev)
            masked = _recon_terms(ae3, ae2, ae3.encode(zgt[pos], mask), zgt[pos], true_pose, cfg.latent_noise,
                                  gen, k_g)
            if ae3.training:  # validation: the unmasked recipe's loss and the keep term
                total = total + cfg.mask_weight * sum(_weigh(cfg, masked).values())
            parts |= terms | {f"masked_{k}": v for k, v in masked.items()}
        else:
            zero = z_c.sum() * 0.0
            parts |= {k: zero for k in ("recon", "latent_t", "latent_g", "pose")}
            parts |= {f"masked_{k}": zero for k in ("recon", "latent_t", "latent_g", "pose")}
        return total, parts

    return _on_checkpoint_job(cfg, model, trainable, loss, g, z_gt, tr, va, tips, side, {"distil": cfg.mask_distil})


@torch.no_grad()
def grasp_metrics(m: Grammarizer, z_gt, g: GraspArrays, rows: torch.Tensor) -> dict:
    """Head AUC and quality error on ``rows``; pose and latent reconstruction on their positives."""
    from ..metrics import pose_errors

    assert m.head is not None
    zgt = z_gt(rows)
    z_c = m.ae3.encode(zgt)
    logit, q_hat = m.head(z_c)
    succ = g.success[rows].numpy()
    pos = torch.from_numpy(succ > 0.5)
    z_hat = m.ae3.decode(z_c[pos])
    _, zg_hat = m.ae3.split(z_hat)
    pose_hat = m.ae2.decode_pose(zg_hat)
    mm, deg = pose_errors(pose_hat.double(), g.pose[rows][pos])
    zn_err = (m.ae3.normalise(zgt[pos]) - m.ae3.normalise(z_hat)).square().mean()
    return {"head_auc": auc(logit.numpy(), succ), "head_score_auc": auc(m.head.score(z_c).numpy(), succ),
            "quality_mae": float((q_hat - g.quality[rows]).abs().mean()),
            "pose_error_mm": float(mm.median()), "pose_error_deg": float(deg.median()),
            "latent_mse": float(zn_err), "candidates": int(len(rows)), "positives": int(pos.sum())}


@torch.no_grad()
def random_pose_metrics(ae2, poses: torch.Tensor) -> dict:
    """AE2's own pose round trip (encoder, decoder, no AE3) on ``poses`` (N, 7), the fingertip dataset's
    random poses: mean and median errors, as ``evaluate ae2`` reports them."""
    from ..metrics import pose_errors

    dev = next(ae2.pose_encoder.parameters()).device
    hat = torch.cat([ae2.pose_from_raw(ae2.pose_decoder(ae2.pose_encoder(ae2.pose_features(poses[i:i + 4096].to(dev)))))
                     .cpu() for i in range(0, len(poses), 4096)])
    mm, deg = pose_errors(hat.double(), poses)
    return {"random_pose_error_mm": float(mm.mean()), "random_pose_error_deg": float(deg.mean()),
            "random_pose_error_mm_median": float(mm.median()), "random_pose_error_deg_median": float(deg.median())}


@torch.no_grad()
def masked_metrics(m: Grammarizer, z_gt, g: GraspArrays, rows: torch.Tensor) -> dict:
    """How well the masked AE3 completes F_G on the positives of ``rows``: the standardised squared error
    of the completed F_G slots with F_G hidden (target and pose given) and with F_G and F_p hidden (the
    target alone), beside 1.0, the error of always answering the training mean."""
    pos = rows[g.success[rows].bool()]
    zgt = z_gt(pos)
    c = m.ae3.config
    k_g = m.ae2.config.shape_latent
    fg = slice(c.target_latent, c.target_latent + k_g)
    out = {}
    for key, with_pose in (("masked_fingertip_mse", False), ("masked_fingertip_pose_mse", True)):
        z_hat = m.ae3.decode(m.ae3.encode(zgt, fingertip_mask(c.target_latent, k_g, c.fingertip_latent, with_pose)))
        out[key] = float((m.ae3.normalise(z_hat) - m.ae3.normalise(zgt))[:, fg].square().mean())
    return out


def head_report(checkpoint: str | Path, grasps: str | Path, targets: str | Path, fingertips: str | Path,
                split: str = "test", epochs: int = 20, seed: int = 0, progress: bool = True) -> dict:
    """Held-out AUC of the grasp head on z_C beside a same-size classifier on the raw pose.

    The baseline sees [z_T, F_G] (the same target and fingertip features, from the same frozen AE1 and AE2)
    and the pose as AE2's pose encoder sees it (position and rotation matrix, 12 numbers), standardised; its
    MLP has AE3's encoder widths followed by the head's, so it is as large as the path from z_GT through
    z_C to the head's score. It is trained on the training split's candidates (Adam, ``epochs``, the epoch
    of best validation loss kept) and scored on ``split``, like the head.
    """
    from tqdm import tqdm

    from ..models.layers import mlp
    from .data import load_fingertips, load_targets

    if split not in SPLITS:
        raise InputError(f"split must be one of {', '.join(SPLITS)}, got {split!r}")
    gz, side = ckpt.load_grammarizer(checkpoint)
    if not gz.grasp_aware:
        raise InputError(f"{checkpoint}: no grasp head in these weights (trained without --grasps)")
    tg, ft = load_targets(targets), load_fingertips(fingertips)
    g = load_grasps(grasps)
    t = side.get("training", {})
    check_grasps(g, AE3Config(split_seed=t.get("split_seed", 0), val_fraction=t.get("val_fraction", 0.1),
                              test_fraction=t.get("test_fraction", 0.1)), tg, ft)
    z_gt = frozen_encodings(gz.ae1, gz.ae2, g, tg, ft)  # with the checkpoint's own (maybe tuned) pose encoder
    rows = {s: torch.from_numpy(g.rows(s)) for s in SPLITS}
    with torch.no_grad():
        head_scores = {s: gz.head(gz.ae3.encode(z_gt(r)))[0].numpy() for s, r in rows.items()}
    m_t, k_g = gz.ae1.config.latent, gz.ae2.config.shape_latent

    def raw(r: torch.Tensor) -> torch.Tensor:  # [z_T, F_G, position + rotation matrix]
        return torch.cat([z_gt(r)[:, : m_t + k_g], gz.ae2.pose_features(g.pose[r])], dim=1)

    with torch.no_grad():
        x = {s: raw(r) for s, r in rows.items()}
    mean, std = standardiser(x["train"])
    x = {s: (v - mean) / std for s, v in x.items()}
    y = {s: g.success[r] for s, r in rows.items()}
    gen = torch.Generator().manual_seed(seed)
    net = mlp([x["train"].shape[1], *gz.ae3.config.hidden, *gz.head.config.hidden, 1])
    init_parameters(net, gen)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    best, best_state = float("inf"), None
    for _ in tqdm(range(epochs), desc="raw-pose classifier", unit="epoch", disable=not progress, leave=False):
        order = torch.randperm(len(x["train"]), generator=gen)
        net.train()
        for i in range(0, len(order), 256):
            b = order[i : i + 256]
            loss = F.binary_cross_entropy_with_logits(net(x["train"][b])[:, 0], y["train"][b])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        net.eval()
        with torch.no_grad():
            v = float(F.binary_cross_entropy_with_logits(net(x["val"])[:, 0], y["val"]))
        if v < best:
            best, best_state = v, {k: t.clone() for k, t in net.state_dict().items()}
    assert best_state is not None
    net.load_state_dict(best_state)
    with torch.no_grad():
        base = net(x[split])[:, 0].numpy()
    labels = y[split].numpy()
    head_auc, base_auc = auc(head_scores[split], labels), auc(base, labels)
    poses = pose_fidelity(gz, z_gt, g, rows[split])
    return {"split": split, "candidates": int(len(labels)), "positive_rate": float(labels.mean()),
            "head_auc": head_auc, "raw_pose_auc": base_auc, "head_beats_raw_pose": bool(head_auc > base_auc),
            "raw_pose_hidden": [*gz.ae3.config.hidden, *gz.head.config.hidden], "raw_pose_epochs": epochs,
            "pairs": int(len(np.unique(g.pair[rows[split].numpy()]))), **poses}


@torch.no_grad()
def pose_fidelity(gz: Grammarizer, z_gt, g: GraspArrays, rows: torch.Tensor) -> dict:
    """Median pose errors on the successful grasps of ``rows``: through AE3 (z_GT -> z_C -> decoded pose)
    and through AE2's own pose path alone (F_p -> pose), in mm and degrees."""
    from ..metrics import pose_errors

    pos = rows[g.success[rows].bool()]
    zgt, true = z_gt(pos), g.pose[pos]
    _, zg_hat = gz.ae3.split(gz.ae3.decode(gz.ae3.encode(zgt)))
    m_t = gz.ae3.config.target_latent
    out = {}
    for name, pose in (("ae3", gz.ae2.decode_pose(zg_hat)), ("ae2", gz.ae2.decode_pose(zgt[:, m_t:]))):
        mm, deg = pose_errors(pose.double(), true)
        out[f"{name}_pose_mm"], out[f"{name}_pose_deg"] = float(mm.median()), float(deg.median())
    return out
