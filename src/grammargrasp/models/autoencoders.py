"""The three autoencoders of paper section III: AE1 (target), AE2 (fingertip + pose), AE3 (fusion).

Public methods take and return SI units; normalisation constants (computed on the training split) are
buffers, so they are part of the saved weights. ``decode_parts`` returns what the losses compare:
voxel logits and normalised vectors.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from ..output import config_json
from ..registry import POSE_ROTATIONS, check_arch
from ..targets import N_PHYSICAL  # [mass, com_x, com_y, com_z, I1, I2, I3, mu]
from .layers import (
    VoxelDecoder,
    VoxelEncoder,
    check_grid,
    matrix_quat,
    mlp,
    quat_canonical,
    quat_matrix_features,
    rot6d_matrix,
)

N_ENVIRONMENT = 3  # [RH %, T degC, irradiance W/m^2]
N_POSE = 7  # [x, y, z, qw, qx, qy, qz]


@dataclass(frozen=True)
class TargetAEConfig:
    """Architecture of AE1 (stored in the checkpoint sidecar)."""

    grid_n: int = 16
    """Voxels per side of the target grid (16 or 32)."""
    latent: int = 32
    """m_T, size of z_T."""
    channels: tuple[int, int, int] = (8, 32, 64)
    """Output channels of the three Conv3d stages."""
    hidden: int = 256
    """Width of the fully connected layer between the CNN features and z_T (and back)."""
    vector_hidden: int = 64
    """Width of the MLP that decodes the physical + environment vector from z_T."""
    norm: str = "none"
    """Normalisation after each voxel conv stage: "none" (the paper's) or "group" (GroupNorm)."""
    block: str = "plain"
    """Voxel stages: "plain" (the paper's) or "residual" (a residual unit of two convs after each)."""
    downsample: str = "maxpool"
    """How the voxel encoder halves the grid: "maxpool" (the paper's) or "strided" (a stride-2 conv)."""
    classes: int = 0
    """Feature classes of the linear class head on z_T (``train ae1 --class-weight``); 0: no head (the
    paper's)."""
    log_scales: bool = False
    """Standardise the mass and the three principal moments as logarithms (``train ae1 --log-scales``), so
    that a relative error costs the same on a 20 g part as on a 1.5 kg one, and decode them through exp.
    False: every column standardised in SI units (the paper's)."""

    def __post_init__(self) -> None:
        check_grid(self.grid_n)
        check_arch(self.norm, self.block, self.downsample)
        if self.latent < 1:
            raise ValueError(f"latent must be >= 1, got {self.latent}")
        if self.classes < 0:
            raise ValueError(f"classes must be >= 0, got {self.classes}")

    def to_json(self) -> dict:
        return config_json(self)


@dataclass(frozen=True)
class FingertipAEConfig:
    """Architecture of AE2: z_G = [F_G, F_p] with F_p in the last ``pose_latent`` slots."""

    grid_n: int = 16
    """Voxels per side of the fingertip grid."""
    latent: int = 48
    """m_G, size of z_G = [F_G, F_p]."""
    pose_latent: int = 16
    """Size of F_p (the pose part, fixed in the last slots of z_G)."""
    channels: tuple[int, int, int] = (8, 32, 64)
    """Output channels of the three Conv3d stages."""
    hidden: int = 256
    """Width of the fully connected layer between the CNN features and F_G (and back)."""
    pose_hidden: int = 128
    """Width of the fully connected pose encoder f_FC and of the pose decoder."""
    norm: str = "none"
    """Normalisation after each voxel conv stage: "none" (the paper's) or "group" (GroupNorm)."""
    block: str = "plain"
    """Voxel stages: "plain" (the paper's) or "residual" (a residual unit of two convs after each)."""
    downsample: str = "maxpool"
    """How the voxel encoder halves the grid: "maxpool" (the paper's) or "strided" (a stride-2 conv)."""
    rotation: str = "quat"
    """What the pose decoder outputs for the rotation: "quat" (a quaternion, the paper's) or "6d" (two
    columns of the rotation matrix, made orthonormal; :data:`..registry.POSE_ROTATIONS`)."""

    def __post_init__(self) -> None:
        check_grid(self.grid_n)
        check_arch(self.norm, self.block, self.downsample)
        if self.rotation not in POSE_ROTATIONS:
            raise ValueError(f"rotation {self.rotation!r} (--rotation): choose one of {', '.join(POSE_ROTATIONS)}")
        if not 1 <= self.pose_latent < self.latent:
            raise ValueError(f"pose_latent must be in [1, latent), got {self.pose_latent}/{self.latent}")

    @property
    def shape_latent(self) -> int:
        """Size of F_G."""
        return self.latent - self.pose_latent

    def to_json(self) -> dict:
        return config_json(self)


@dataclass(frozen=True)
class FusionAEConfig:
    """Architecture of AE3: z_GT = [z_T, z_G] (m_T + m_G) -> z_C (m_C) -> z^_GT."""

    target_latent: int = 32
    """m_T (must equal AE1's latent)."""
    fingertip_latent: int = 48
    """m_G (must equal AE2's latent)."""
    latent: int = 32
    """m_C, size of z_C; must be < m_T + m_G."""
    hidden: tuple[int, ...] = (128, 128)
    """Hidden widths of the encoder MLP (the decoder mirrors them)."""
    mask_token: bool = False
    """A learned mask token: one value per z_GT slot, in standardised units, that stands in for the
    slots a mask hides (the masked AE3 of docs/design.md, ``train ae3 --mask``). False: no token, and
    the weights are exactly those of an AE3 without the option."""
    skip: bool = False
    """A linear path beside each MLP (``train ae3 --fusion-skip``): z_C = MLP(z) + W z and z^ = MLP'(z_C) +
    W' z_C, so that AE3 holds at least what a linear code of its width holds. False: the paper's MLPs alone,
    the weights exactly those of an AE3 without the option."""

    mask_encoder: bool = False
    """With ``mask_token``: a second encoder, of the first one's shape, for masked inputs only
    (``train ae3 --mask-from ... --mask-encoder``): ``encode(z, mask)`` uses it, ``encode(z)`` the first, so a
    masked AE3 made on a trained one keeps that one's unmasked outputs exactly. False: one encoder for both."""

    def __post_init__(self) -> None:
        if not 1 <= self.latent < self.target_latent + self.fingertip_latent:
            raise ValueError(f"latent (m_C) must be in [1, m_T + m_G), got {self.latent}")
        if self.mask_encoder and not self.mask_token:
            raise ValueError("mask_encoder encodes masked inputs: it needs mask_token")

    def to_json(self) -> dict:
        return config_json(self)


LOG_COLUMNS = (0, 4, 5, 6)
"""Columns of the [physical, environment] vector that ``log_scales`` takes as logarithms: the mass and the
principal moments I1-I3 (positive for any solid, and spread over orders of magnitude across part sizes)."""


def _buffers(module: nn.Module, name: str, k: int) -> None:
    module.register_buffer(f"{name}_mean", torch.zeros(k))
    module.register_buffer(f"{name}_std", torch.ones(k))


class TargetAE(nn.Module):
    """AE1. encode(voxels, physical, environment) -> z_T: CNN features -> FC(hidden) -> ReLU, then
    concatenated with the standardised [physical, environment] vector (11) and mapped by one Linear
    layer to z_T. Decoder: z_T -> FC -> voxel decoder (logits); z_T -> MLP -> the 11-vector."""

    def __init__(self, config: TargetAEConfig) -> None:
        super().__init__()
        self.config = c = config
        self.encoder = VoxelEncoder(c.grid_n, c.channels, c.norm, c.block, c.downsample)
        self.enc_fc = nn.Linear(self.encoder.out_dim, c.hidden)
        self.to_latent = nn.Linear(c.hidden + N_PHYSICAL + N_ENVIRONMENT, c.latent)
        self.from_latent = nn.Linear(c.latent, c.hidden)
        self.decoder = VoxelDecoder(c.grid_n, c.channels, c.hidden, c.norm, c.block)
        self.vector_head = mlp([c.latent, c.vector_hidden, N_PHYSICAL + N_ENVIRONMENT])
        if c.classes:
            self.class_head = nn.Linear(c.latent, c.classes)  # linear: the class must be linear in z_T
        _buffers(self, "vector", N_PHYSICAL + N_ENVIRONMENT)
        if c.log_scales:  # the SI spread, for the vector tolerance, which vector_std no longer is
            self.register_buffer("vector_si_std", torch.ones(N_PHYSICAL + N_ENVIRONMENT))

    def set_normalisation(self, mean: torch.Tensor, std: torch.Tensor, si_std: torch.Tensor | None = None) -> None:
        """mean, std: of ``vector_features`` over the training rows; si_std: the SI std of the raw vector
        (needed with ``log_scales``, where it differs from std)."""
        self.vector_mean.copy_(mean)
        self.vector_std.copy_(std)
        if self.config.log_scales:
            if si_std is None:
                raise ValueError("an AE1 with log_scales needs the SI std of the vector (si_std)")
            self.vector_si_std.copy_(si_std)

    @property
    def vector_scale(self) -> torch.Tensor:
        """Per-column spread of the [physical, environment] vector in SI units over the training rows (the
        scale of the vector-accuracy tolerance)."""
        return self.vector_si_std if self.config.log_scales else self.vector_std

    def vector_features(self, physical: torch.Tensor, environment: torch.Tensor) -> torch.Tensor:
        """The (B, 11) vector as standardised: SI, with LOG_COLUMNS as logarithms under ``log_scales``."""
        v = torch.cat([physical, environment], dim=1).to(torch.float32)  # (B, 11)
        if self.config.log_scales:
            v = v.clone()
            v[:, LOG_COLUMNS] = v[:, LOG_COLUMNS].clamp_min(1e-30).log()
        return v

    def normalise_vector(self, physical: torch.Tensor, environment: torch.Tensor) -> torch.Tensor:
        return (self.vector_features(physical, environment) - self.vector_mean) / self.vector_std

    def _from_standard(self, v: torch.Tensor) -> torch.Tensor:
        """Standardised (B, 11) -> SI (the inverse of normalise_vector)."""
        v = v * self.vector_std + self.vector_mean
        if self.config.log_scales:
            v = v.clone()
            v[:, LOG_COLUMNS] = v[:, LOG_COLUMNS].exp()
        return v

    def encode(self, voxels: torch.Tensor, physical: torch.Tensor, environment: torch.Tensor) -> torch.Tensor:
        h = torch.relu(self.enc_fc(self.encoder(voxels)))  # (B, hidden)
        v = self.normalise_vector(physical, environment)  # (B, 11)
        return self.to_latent(torch.cat([h, v], dim=1))  # (B, m_T)

    def decode_parts(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """z_T (B, m_T) -> voxel logits (B, n, n, n), standardised vector (B, 11)."""
        logits = self.decoder(torch.relu(self.from_latent(z)))
        return logits, self.vector_head(z)

    def class_logits(self, z: torch.Tensor) -> torch.Tensor:
        """z_T (B, m_T) -> feature-class logits (B, classes); only for a model trained with a class head."""
        if not self.config.classes:
            raise ValueError("this AE1 has no class head (train it with --class-weight)")
        return self.class_head(z)

    def decode_vector(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """z_T -> physical (B, 8), environment (B, 3) in SI, without the voxel decoder."""
        v = self._from_standard(self.vector_head(z))
        return v[:, :N_PHYSICAL], v[:, N_PHYSICAL:]

    def decode(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """z_T -> occupancy probability (B, n, n, n), physical (B, 8), environment (B, 3) in SI."""
        logits, v = self.decode_parts(z)
        v = self._from_standard(v)
        return torch.sigmoid(logits), v[:, :N_PHYSICAL], v[:, N_PHYSICAL:]


def raw_rotation_size(rotation: str) -> int:
    """Numbers the pose decoder outputs for the rotation: 4 (quaternion) or 6 (two matrix columns)."""
    return 4 if rotation == "quat" else 6


def raw_quaternion(raw: torch.Tensor, rotation: str) -> torch.Tensor:
    """The rotation of a raw pose output (B, 3 + 4 or 6) as unit quaternions (B, 4), w >= 0."""
    return quat_canonical(raw[:, 3:]) if rotation == "quat" else matrix_quat(rot6d_matrix(raw[:, 3:]))


class FingertipAE(nn.Module):
    """AE2. F_G = f_CNN(G) (eq. 3), F_p = f_FC(p) (eq. 4), z_G = [F_G, F_p] (eq. 5). The voxel decoder
    reads the F_G slots and the pose decoder the F_p slots, so the pose keeps a fixed place in z_G.
    f_FC sees the position and the rotation matrix of q; the decoder outputs the position and a quaternion
    (``rotation`` "quat") or two columns of the rotation matrix ("6d")."""

    def __init__(self, config: FingertipAEConfig) -> None:
        super().__init__()
        self.config = c = config
        self.encoder = VoxelEncoder(c.grid_n, c.channels, c.norm, c.block, c.downsample)
        self.enc_fc = mlp([self.encoder.out_dim, c.hidden, c.shape_latent])
        self.pose_encoder = mlp([3 + 9, c.pose_hidden, c.pose_hidden, c.pose_latent])
        self.from_latent = nn.Linear(c.shape_latent, c.hidden)
        self.decoder = VoxelDecoder(c.grid_n, c.channels, c.hidden, c.norm, c.block)
        self.pose_decoder = mlp([c.pose_latent, c.pose_hidden, c.pose_hidden, 3 + raw_rotation_size(c.rotation)])
        _buffers(self, "position", 3)

    def set_normalisation(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        self.position_mean.copy_(mean)
        self.position_std.copy_(std)

    def normalise_pose(self, pose: torch.Tensor) -> torch.Tensor:
        """(B, 7) SI pose -> standardised position, quaternion unchanged."""
        pose = pose.to(torch.float32)
        return torch.cat([(pose[:, :3] - self.position_mean) / self.position_std, pose[:, 3:]], dim=1)

    def pose_features(self, pose: torch.Tensor) -> torch.Tensor:
        """(B, 7) SI pose -> (B, 12) encoder input: standardised position and the rotation matrix of q
        (continuous, the same for q and -q)."""
        p = self.normalise_pose(pose)
        return torch.cat([p[:, :3], quat_matrix_features(p[:, 3:])], dim=1)

    def encode(self, voxels: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
        f_g = self.enc_fc(self.encoder(voxels))  # (B, m_G - m_p)
        f_p = self.pose_encoder(self.pose_features(pose))  # (B, m_p)
        return torch.cat([f_g, f_p], dim=1)  # (B, m_G)

    def decode_parts(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """z_G -> voxel logits (B, n, n, n), raw pose output (B, 3 + 4 or 6): standardised position and an
        unnormalised quaternion, or two unnormalised columns of the rotation matrix ("6d")."""
        k = self.config.shape_latent
        logits = self.decoder(torch.relu(self.from_latent(z[:, :k])))
        return logits, self.pose_decoder(z[:, k:])

    def pose_from_raw(self, raw: torch.Tensor) -> torch.Tensor:
        """Raw pose output (B, 3 + 4 or 6) -> SI pose (B, 7) with a unit quaternion, w >= 0."""
        r = raw[:, :3] * self.position_std + self.position_mean
        return torch.cat([r, raw_quaternion(raw, self.config.rotation)], dim=1)

    def decode_pose(self, z: torch.Tensor) -> torch.Tensor:
        """z_G (B, m_G) -> pose (B, 7); reads only the F_p slots (fast path for the explorer)."""
        return self.pose_from_raw(self.pose_decoder(z[:, self.config.shape_latent :]))

    def decode(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """z_G -> occupancy probability (B, n, n, n), pose (B, 7)."""
        logits, raw = self.decode_parts(z)
        return torch.sigmoid(logits), self.pose_from_raw(raw)


class FusionAE(nn.Module):
    """AE3. z_GT = [z_T, z_G] is standardised per element (training-split constants), encoded by an
    MLP to z_C (eq. 9) and decoded back (eq. 13); z^_T and z^_G are the fixed slices [:m_T], [m_T:].

    With ``config.mask_token`` the encoder also takes a mask: the hidden slots of the standardised
    z_GT are replaced by the learned ``mask`` parameter (m_T + m_G values, zero at init), so that a
    z_C can be made from a target and a pose with the fingertip unknown."""

    def __init__(self, config: FusionAEConfig) -> None:
        super().__init__()
        self.config = c = config
        m = c.target_latent + c.fingertip_latent
        self.encoder = mlp([m, *c.hidden, c.latent])
        self.decoder = mlp([c.latent, *reversed(c.hidden), m])
        _buffers(self, "z", m)
        if c.mask_token:  # registered last, and only then: an unmasked AE3 keeps its state dict and init
            self.mask = nn.Parameter(torch.zeros(m))
        if c.skip:  # after everything else, for the same reason
            self.encoder_skip = nn.Linear(m, c.latent, bias=False)
            self.decoder_skip = nn.Linear(c.latent, m, bias=False)
        if c.mask_encoder:  # last of all
            self.masked_encoder = mlp([m, *c.hidden, c.latent])
            if c.skip:
                self.masked_encoder_skip = nn.Linear(m, c.latent, bias=False)

    def set_normalisation(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        self.z_mean.copy_(mean)
        self.z_std.copy_(std)

    def normalise(self, z_gt: torch.Tensor) -> torch.Tensor:
        return (z_gt - self.z_mean) / self.z_std

    def encode(self, z_gt: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """z_GT (B, m_T + m_G) -> z_C (B, m_C). ``mask`` (B or 1, m_T + m_G) bool: slots to hide behind
        the mask token (only with ``config.mask_token``); the values of z_GT there are ignored."""
        z = self.normalise(z_gt)
        if mask is not None:
            if not self.config.mask_token:
                raise ValueError("this AE3 has no mask token: train it with `train ae3 --mask`")
            z = torch.where(mask.to(z.device), self.mask.expand_as(z), z)
            if self.config.mask_encoder:
                if self.config.skip:
                    return self.masked_encoder(z) + self.masked_encoder_skip(z)
                return self.masked_encoder(z)
        if self.config.skip:
            return self.encoder(z) + self.encoder_skip(z)
        return self.encoder(z)

    def decode_normalised(self, z_c: torch.Tensor) -> torch.Tensor:
        if self.config.skip:
            return self.decoder(z_c) + self.decoder_skip(z_c)
        return self.decoder(z_c)  # (B, m_T + m_G), standardised

    def decode(self, z_c: torch.Tensor) -> torch.Tensor:
        """z_C -> z^_GT (B, m_T + m_G) in the units of AE1's and AE2's latents."""
        return self.decode_normalised(z_c) * self.z_std + self.z_mean

    def split(self, z_gt: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Positional constraint (eq. 10-11): z_T is always [:m_T], z_G always [m_T:]."""
        m_t = self.config.target_latent
        return z_gt[:, :m_t], z_gt[:, m_t:]
