"""The Grammarizer: AE1 + AE2 + AE3 composed (eq. 8-14), the one object the explorer needs.

Batch-first; accepts torch tensors or numpy arrays and answers in the same kind (numpy in -> numpy
out, float32). Always runs without gradients, in eval mode, on the device of its parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .autoencoders import FingertipAE, FusionAE, TargetAE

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
    """Encode a (target, fingertip, pose) triple to z_C and decode z_C back to all of them."""

    def __init__(self, ae1: TargetAE, ae2: FingertipAE, ae3: FusionAE) -> None:
        super().__init__()
        if ae3.config.target_latent != ae1.config.latent or ae3.config.fingertip_latent != ae2.config.latent:
            raise ValueError("AE3's m_T / m_G do not match AE1's / AE2's latent sizes")
        self.ae1, self.ae2, self.ae3 = ae1, ae2, ae3
        self.eval()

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

    @torch.no_grad()
    def decode_pose(self, z_c: Array) -> Array:
        """z_C (B, m_C) -> pose (B, 7) only: AE3 decoder, then AE2's pose decoder on the F_p slots."""
        _, z_g = self.ae3.split(self.ae3.decode(self._t(z_c)))
        return self._out(self.ae2.decode_pose(z_g), isinstance(z_c, np.ndarray))
