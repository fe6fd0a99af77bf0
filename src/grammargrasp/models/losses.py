"""Training losses of AE1 (eq. 1 + vector term), AE2 (eq. 7) and AE3 (eq. 15-18).

Every squared norm of the paper is taken as a mean over its elements (and over the batch), so terms of
different sizes are comparable and the weights below mean what they say. See docs/autoencoders.md.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from .autoencoders import FingertipAE, FusionAE, TargetAE
from .layers import quat_matrix_features, rot6d_matrix

Parts = dict[str, torch.Tensor]


def voxel_loss(logits: torch.Tensor, voxels: torch.Tensor, pos_weight: float = 1.0,
               cell_weight: torch.Tensor | None = None) -> torch.Tensor:
    """Binary cross-entropy on logits (B, n, n, n) against 0/1 occupancy; ``pos_weight`` scales the
    occupied cells' term (class imbalance: most cells are empty); ``cell_weight`` (B, n, n, n), where
    given, multiplies each cell's term (the feature weighting of AE1)."""
    w = torch.tensor(pos_weight, dtype=logits.dtype, device=logits.device)
    weight = None if cell_weight is None else cell_weight.to(logits.dtype)
    return F.binary_cross_entropy_with_logits(logits, voxels.to(logits.dtype), weight=weight, pos_weight=w)


def pose_loss(raw: torch.Tensor, pose_n: torch.Tensor, rotation: str = "quat") -> torch.Tensor:
    """||p - p^||^2 / 7 per sample, batch mean. ``raw`` (B, 3 + 4 or 6): standardised position and the
    pose decoder's raw rotation (``rotation``: "quat" an unnormalised quaternion, "6d" two columns of the
    matrix); ``pose_n`` (B, 7): standardised position and unit quaternion.
    "quat": the decoded quaternion is normalised and compared with the sign nearest to q (q and -q are
    one rotation), so the loss has no discontinuity at w = 0. "6d": the orthonormalised matrix is compared
    with q's, ||R - R^||_F^2 / 8, which is (like the quaternion term) about theta^2 / 4 for a small angle
    theta between them, so the weights of the two outputs mean the same."""
    r_err = (raw[:, :3] - pose_n[:, :3]).square().sum(dim=1)  # (B,)
    q = pose_n[:, 3:]
    if rotation == "6d":
        m_hat = rot6d_matrix(raw[:, 3:]).flatten(-2)  # (B, 9) row-major
        q_err = (m_hat - quat_matrix_features(q)).square().sum(dim=1) / 8.0
    else:
        q_hat = raw[:, 3:] / raw[:, 3:].norm(dim=1, keepdim=True).clamp_min(1e-8)  # (B, 4)
        q_err = torch.minimum((q - q_hat).square().sum(dim=1), (q + q_hat).square().sum(dim=1))
    return ((r_err + q_err) / 7.0).mean()


def ae1_loss(model: TargetAE, voxels: torch.Tensor, physical: torch.Tensor, environment: torch.Tensor, *,
             vector_weight: float = 1.0, pos_weight: float = 1.0,
             removed: torch.Tensor | None = None, feature_weight: float = 0.0,
             labels: torch.Tensor | None = None, class_weight: float = 0.0,
             reconstruct: bool = True) -> tuple[torch.Tensor, Parts]:
    """L = BCE(X, X^) + vector_weight * MSE(v, v^) on the standardised [physical, environment] vector.
    With ``removed`` (B, n, n, n) 0/1, the cells of each sample's removed material (stock minus part), and
    ``feature_weight`` w > 0, those cells' BCE terms weigh 1 + w (the feature-weighted reconstruction).
    With ``labels`` (B,) int64 feature classes (-1: unknown, left out) and ``class_weight`` c > 0, plus
    c * cross-entropy of the model's linear class head on z_T. With ``reconstruct`` False the loss is that
    cross-entropy alone (``class_weight`` must be > 0): the supervised class ceiling, no decoder run."""
    voxels = voxels.to(torch.float32)  # (B, n, n, n), converted once for encoder and loss
    z = model.encode(voxels, physical, environment)  # (B, m_T)
    if not reconstruct:
        if labels is None or not class_weight > 0:
            raise ValueError("ae1_loss without reconstruction needs labels and class_weight > 0")
        known = labels >= 0
        l_cls = F.cross_entropy(model.class_logits(z[known]), labels[known]) if bool(known.any()) else z.sum() * 0
        return class_weight * l_cls, {"class": l_cls}
    logits, v_hat = model.decode_parts(z)
    weight = None if removed is None or feature_weight == 0 else 1.0 + feature_weight * removed.to(torch.float32)
    l_vox = voxel_loss(logits, voxels, pos_weight, weight)
    l_vec = (v_hat - model.normalise_vector(physical, environment)).square().mean()
    total, parts = l_vox + vector_weight * l_vec, {"voxel": l_vox, "vector": l_vec}
    if labels is not None and class_weight > 0:
        known = labels >= 0
        l_cls = (F.cross_entropy(model.class_logits(z[known]), labels[known])
                 if bool(known.any()) else z.new_zeros(()))
        total, parts["class"] = total + class_weight * l_cls, l_cls
    return total, parts


def ae2_loss(model: FingertipAE, voxels: torch.Tensor, pose: torch.Tensor, *, pose_weight: float = 1.0,
             pos_weight: float = 1.0) -> tuple[torch.Tensor, Parts]:
    """Eq. (7): L = BCE(G, G^) + pose_weight * ||p - p^||^2 (standardised position, unit quaternion)."""
    voxels = voxels.to(torch.float32)  # (B, n, n, n)
    z = model.encode(voxels, pose)  # (B, m_G)
    logits, raw = model.decode_parts(z)
    l_vox = voxel_loss(logits, voxels, pos_weight)
    l_pose = pose_loss(raw, model.normalise_pose(pose), model.config.rotation)
    return l_vox + pose_weight * l_pose, {"voxel": l_vox, "pose": l_pose}


def ae3_loss(ae3: FusionAE, ae2: FingertipAE, z_gt: torch.Tensor, pose: torch.Tensor, *, alpha: float = 1.0,
             beta: float = 1.0) -> tuple[torch.Tensor, Parts]:
    """Eq. (18): L_recon + alpha (L_G + L_T) + beta L_pose, latents compared standardised.

    ``z_gt`` (B, m_T + m_G) comes from the frozen AE1/AE2 encoders; L_pose decodes z^_G through the
    frozen AE2 pose decoder (gradients flow through it into AE3 only)."""
    m_t = ae3.config.target_latent
    zn = ae3.normalise(z_gt)  # (B, m_T + m_G)
    zn_hat = ae3.decode_normalised(ae3.encode(z_gt))
    err = (zn - zn_hat).square()
    l_recon = err.mean()  # eq. (15)
    l_t = err[:, :m_t].mean()  # eq. (16)
    l_g = err[:, m_t:].mean()
    z_g_hat = (zn_hat * ae3.z_std + ae3.z_mean)[:, m_t:]  # (B, m_G), AE2 units
    raw = ae2.pose_decoder(z_g_hat[:, ae2.config.shape_latent :])
    l_pose = pose_loss(raw, ae2.normalise_pose(pose), ae2.config.rotation)  # eq. (17)
    total = l_recon + alpha * (l_g + l_t) + beta * l_pose
    return total, {"recon": l_recon, "latent_t": l_t, "latent_g": l_g, "pose": l_pose}
