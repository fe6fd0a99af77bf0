"""The Grammarizer: AE1 + AE2 + AE3 composed (eq. 8-14), the one object the explorer needs.

Batch-first; accepts torch tensors or numpy arrays and answers in the same kind (numpy in -> numpy
out, float32). Always runs without gradients, in eval mode, on the device of its parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..targets import PHYS_COM
from .autoencoders import FingertipAE, FusionAE, TargetAE
from .head import GraspHead

Array = np.ndarray | torch.Tensor


@dataclass(frozen=True)
class Decoded:
    """What decode(z_C) reconstructs; arrays are torch or numpy like the input."""

    target_voxels: Array | None
    """(B, n, n, n) occupancy probability of the target (None with ``voxels=False``)."""
    physical: Array
    """(B, 8) [mass, com(3), I1, I2, I3, mu], SI."""
    environment: Array
    """(B, 3) [RH %, T degC, irradiance W/m^2]."""
    fingertip_voxels: Array | None
    """(B, n_f, n_f, n_f) occupancy probability of the fingertip (None with ``voxels=False``)."""
    pose: Array
    """(B, 7) [x, y, z, qw, qx, qy, qz], unit quaternion with w >= 0."""
    z_t: Array
    """(B, m_T) decoded target latent z^_T."""
    z_g: Array
    """(B, m_G) decoded gripper latent z^_G."""


class Grammarizer(torch.nn.Module):
    """Encode a (target, fingertip, pose) triple to z_C and decode z_C back to all of them.

    A grasp-aware Grammarizer also has a ``head`` (:class:`GraspHead`): the grasp quality of a z_C and
    the bank of training grasps the learnt start is chosen from.
    """

    def __init__(self, ae1: TargetAE, ae2: FingertipAE, ae3: FusionAE, head: GraspHead | None = None) -> None:
        super().__init__()
        if ae3.config.target_latent != ae1.config.latent or ae3.config.fingertip_latent != ae2.config.latent:
            raise ValueError("AE3's m_T / m_G do not match AE1's / AE2's latent sizes")
        if head is not None and head.config.latent != ae3.config.latent:
            raise ValueError("the grasp head's input size does not match AE3's m_C")
        self.ae1, self.ae2, self.ae3 = ae1, ae2, ae3
        self.head = head
        self.eval()

    @property
    def grasp_aware(self) -> bool:
        """True when the model has a grasp-quality head (trained on the grasp dataset)."""
        return self.head is not None

    @property
    def latent(self) -> int:
        """m_C, the size of z_C."""
        return self.ae3.config.latent

    def _t(self, x: Array) -> torch.Tensor:
        device = self.ae3.z_mean.device
        if isinstance(x, np.ndarray):
            if x.dtype == np.uint8:
                return torch.from_numpy(np.ascontiguousarray(x)).to(device)
            return torch.from_numpy(np.asarray(x, dtype=np.float32)).to(device)
        return x.to(device)

    @staticmethod
    def _out(x: torch.Tensor, numpy: bool) -> Array:
        return x.detach().cpu().numpy() if numpy else x

    def _encode_parts(
        self, target_voxels: Array, physical: Array, environment: Array, fingertip_voxels: Array, pose: Array
    ) -> tuple[torch.Tensor, torch.Tensor]:
        z_t = self.ae1.encode(self._t(target_voxels), self._t(physical), self._t(environment))
        z_g = self.ae2.encode(self._t(fingertip_voxels), self._t(pose))
        return z_t, z_g

    @torch.no_grad()
    def encode_parts(
        self, target_voxels: Array, physical: Array, environment: Array, fingertip_voxels: Array, pose: Array
    ) -> tuple[Array, Array]:
        """-> (z_T (B, m_T), z_G (B, m_G)): the true encodings, e.g. for the explorer's penalty."""
        z_t, z_g = self._encode_parts(target_voxels, physical, environment, fingertip_voxels, pose)
        numpy = isinstance(pose, np.ndarray)
        return self._out(z_t, numpy), self._out(z_g, numpy)

    @torch.no_grad()
    def encode(
        self, target_voxels: Array, physical: Array, environment: Array, fingertip_voxels: Array, pose: Array
    ) -> Array:
        """(B, n, n, n), (B, 8), (B, 3), (B, n_f, n_f, n_f), (B, 7) -> z_C (B, m_C)."""
        z_t, z_g = self._encode_parts(target_voxels, physical, environment, fingertip_voxels, pose)
        z_c = self.ae3.encode(torch.cat([z_t, z_g], dim=1))  # eq. (8-9)
        return self._out(z_c, isinstance(pose, np.ndarray))

    @torch.no_grad()
    def decode(self, z_c: Array, voxels: bool = True) -> Decoded:
        """z_C (B, m_C) -> everything (eq. 13-14). ``voxels=False`` skips the two voxel decoders (the
        costly part) and leaves ``target_voxels`` and ``fingertip_voxels`` None."""
        numpy = isinstance(z_c, np.ndarray)
        z_t, z_g = self.ae3.split(self.ae3.decode(self._t(z_c)))
        if voxels:
            t_vox, phys, env = self.ae1.decode(z_t)
            g_vox, pose = self.ae2.decode(z_g)
        else:
            t_vox = g_vox = None
            phys, env = self.ae1.decode_vector(z_t)
            pose = self.ae2.decode_pose(z_g)
        parts = (t_vox, phys, env, g_vox, pose, z_t, z_g)
        return Decoded(*(None if p is None else self._out(p, numpy) for p in parts))

    def _need_head(self) -> GraspHead:
        if self.head is None:
            from ..errors import InputError

            raise InputError("these weights have no grasp-quality head: train them with "
                             "`grammargrasp train ae3 --grasps GRASPS.h5` or use the shipped weights")
        return self.head

    @torch.no_grad()
    def grasp_score(self, z_c: Array) -> Array:
        """z_C (B, m_C) -> (B,) expected grasp quality, P(success) x quality, from the head."""
        return self._out(self._need_head().score(self._t(z_c)), isinstance(z_c, np.ndarray))

    @torch.no_grad()
    def pose_scores(self, z_t: Array, z_g: Array, poses: Array) -> Array:
        """The head's score of each pose (B, 7) on one pair, given as its true z_T (1, m_T) and z_G (1, m_G)
        (only z_G's F_G slots are used): z_C = E([z_T, F_G, f_FC(pose)]), then the head. -> (B,)"""
        head = self._need_head()
        return self._out(head.score(self._t(self.pose_codes(z_t, z_g, poses))), isinstance(poses, np.ndarray))

    @torch.no_grad()
    def pose_codes(self, z_t: Array, z_g: Array, poses: Array) -> Array:
        """z_C = E([z_T, F_G, f_FC(pose)]) of each pose (B, 7) on one pair (z_T (1, m_T), z_G (1, m_G); only
        z_G's F_G slots are used). -> (B, m_C)"""
        numpy = isinstance(poses, np.ndarray)
        p = self._t(poses).to(torch.float32)
        k = self.ae2.config.shape_latent
        zt, zg = self._t(z_t).to(torch.float32).reshape(1, -1), self._t(z_g).to(torch.float32).reshape(1, -1)
        f_p = self.ae2.pose_encoder(self.ae2.pose_features(p))
        z_gt = torch.cat([zt.expand(len(p), -1), zg[:, :k].expand(len(p), -1), f_p], dim=1)
        return self._out(self.ae3.encode(z_gt), numpy)

    @torch.no_grad()
    def start_candidates(self, target_voxels: Array, physical: Array, environment: Array,
                         fingertip_voxels: Array) -> tuple[Array, Array, Array]:
        """One pair (each input with a batch of 1) -> the head's bank placed on it: poses (K, 7) (bank
        offsets + the part's centre of mass), their z_C (K, m_C) and scores (K,). No episode is run."""
        head = self._need_head()
        numpy = isinstance(physical, np.ndarray)
        phys = self._t(physical).to(torch.float32)
        bank = head.bank.clone()
        bank[:, :3] = bank[:, :3] + phys[:, PHYS_COM]  # (K, 7) in the target frame
        k = len(bank)
        z_t = self.ae1.encode(self._t(target_voxels), phys, self._t(environment))  # (1, m_T)
        f_g = self.ae2.encode(self._t(fingertip_voxels), bank[:1])[:, : self.ae2.config.shape_latent]
        f_p = self.ae2.pose_encoder(self.ae2.pose_features(bank))  # (K, m_p)
        z_gt = torch.cat([z_t.expand(k, -1), f_g.expand(k, -1), f_p], dim=1)
        z_c = self.ae3.encode(z_gt)  # (K, m_C)
        scores = head.score(z_c)
        return self._out(bank, numpy), self._out(z_c, numpy), self._out(scores, numpy)

    @property
    def masked(self) -> bool:
        """True when AE3 has a learned mask token (``train ae3 --mask``): it can propose a fingertip."""
        return bool(self.ae3.config.mask_token)

    @torch.no_grad()
    def encode_without_fingertip(self, target_voxels: Array, physical: Array, environment: Array,
                                 pose: Array | None) -> Array:
        """z_C (B, m_C) of a target with its fingertip unknown: F_G hidden behind the mask token, and F_p
        too when ``pose`` is None (the target alone). Needs a masked AE3 (:attr:`masked`)."""
        from ..train.mask import fingertip_mask

        numpy = isinstance(physical, np.ndarray)
        z_t = self.ae1.encode(self._t(target_voxels), self._t(physical), self._t(environment))  # (B, m_T)
        k, m_g, m_t = self.ae2.config.shape_latent, self.ae2.config.latent, self.ae3.config.target_latent
        z_g = self.ae3.z_mean[None, m_t:].expand(len(z_t), m_g).clone()  # hidden slots: any value, masked
        if pose is not None:
            z_g[:, k:] = self.ae2.pose_encoder(self.ae2.pose_features(self._t(pose)))
        mask = fingertip_mask(m_t, k, m_g, with_pose=pose is None)
        return self._out(self.ae3.encode(torch.cat([z_t, z_g], dim=1), mask), numpy)

    @torch.no_grad()
    def decode_fingertip(self, z_c: Array) -> tuple[Array, Array]:
        """z_C (B, m_C) -> (fingertip occupancy probability (B, n_f, n_f, n_f), pose (B, 7)): AE3's decoder,
        then AE2's voxel and pose decoders; the target is not decoded."""
        numpy = isinstance(z_c, np.ndarray)
        _, z_g = self.ae3.split(self.ae3.decode(self._t(z_c)))
        vox, pose = self.ae2.decode(z_g)
        return self._out(vox, numpy), self._out(pose, numpy)

    @torch.no_grad()
    def decode_pose(self, z_c: Array) -> Array:
        """z_C (B, m_C) -> pose (B, 7) only: AE3 decoder, then AE2's pose decoder on the F_p slots."""
        _, z_g = self.ae3.split(self.ae3.decode(self._t(z_c)))
        return self._out(self.ae2.decode_pose(z_g), isinstance(z_c, np.ndarray))
