"""Building blocks shared by the three autoencoders: voxel CNN encoder/decoder, MLPs, seeded init.

Normalisation constants live in module buffers, so they travel inside the safetensors weights and the
models take and return physical units (SI) at their public methods.
"""

from __future__ import annotations

import torch
from torch import nn

from ..registry import check_arch

N_POOL = 3  # three Conv3d + ReLU + MaxPool stages (paper section III-A)
# channels-last 3D layout: about 2x faster Conv3d on CPU (oneDNN) for these small channel counts
LAYOUT = torch.channels_last_3d


def check_grid(n: int) -> None:
    if n < 2**N_POOL or n % 2**N_POOL:
        raise ValueError(f"grid_n must be a multiple of {2**N_POOL} (16 or 32), got {n}")


def _norm(kind: str, c: int) -> list[nn.Module]:
    if kind == "none":
        return []
    groups = max(1, c // 8)
    return [nn.GroupNorm(groups if c % groups == 0 else 1, c)]


class ResidualUnit(nn.Module):
    """x + conv(relu(norm(conv(x)))), both convs 3x3x3 with padding 1 and the channel count kept, then ReLU."""

    def __init__(self, c: int, norm: str) -> None:
        super().__init__()
        self.body = nn.Sequential(nn.Conv3d(c, c, 3, padding=1), *_norm(norm, c), nn.ReLU(),
                                  nn.Conv3d(c, c, 3, padding=1), *_norm(norm, c))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(x + self.body(x))


class VoxelEncoder(nn.Module):
    """Three Conv3d(3x3x3, padding 1) + ReLU + MaxPool3d(2) stages, then flatten.

    (B, n, n, n) occupancy in [0, 1] -> (B, channels[-1] * (n / 8)^3). The options (``NORMS``, ``BLOCKS``,
    ``DOWNSAMPLES``) add a GroupNorm after each conv, a residual unit after each stage's ReLU, or halve
    the grid by a stride-2 conv instead of the pool; at their defaults the layers, their order and their
    parameter names are the paper's (and those of every checkpoint made before the options existed).
    """

    def __init__(self, n: int, channels: tuple[int, ...], norm: str = "none", block: str = "plain",
                 downsample: str = "maxpool") -> None:
        super().__init__()
        check_grid(n)
        check_arch(norm, block, downsample)
        layers: list[nn.Module] = []
        c_in = 1
        for c in channels:
            stride = 2 if downsample == "strided" else 1
            layers += [nn.Conv3d(c_in, c, 3, stride=stride, padding=1), *_norm(norm, c), nn.ReLU()]
            if block == "residual":
                layers.append(ResidualUnit(c, norm))
            if downsample == "maxpool":
                layers.append(nn.MaxPool3d(2))
            c_in = c
        self.net = nn.Sequential(*layers)
        self.out_dim = c_in * (n // 2 ** len(channels)) ** 3
        self.to(memory_format=LAYOUT)

    def forward(self, voxels: torch.Tensor) -> torch.Tensor:
        x = voxels.to(torch.float32).unsqueeze(1).contiguous(memory_format=LAYOUT)  # (B, 1, n, n, n)
        return self.net(x).contiguous().flatten(1)  # (B, C3 * (n/8)^3), (C, D, H, W) order


class VoxelDecoder(nn.Module):
    """The encoder inverted: Linear -> (B, C3, n/8, n/8, n/8) -> three ConvTranspose3d(2, stride 2)
    + ReLU (each undoes one MaxPool) -> Conv3d(3x3x3) to one channel of logits (B, n, n, n).
    ``norm`` and ``block`` add the encoder's GroupNorm and residual unit to each upsampling stage."""

    def __init__(self, n: int, channels: tuple[int, ...], in_dim: int, norm: str = "none",
                 block: str = "plain") -> None:
        super().__init__()
        check_grid(n)
        check_arch(norm, block, "maxpool")
        self.s = n // 2 ** len(channels)
        rev = tuple(reversed(channels))  # e.g. (64, 32, 16)
        self.c0 = rev[0]
        self.fc = nn.Linear(in_dim, rev[0] * self.s**3)
        layers: list[nn.Module] = []
        for c_in, c_out in zip(rev, rev[1:] + rev[-1:], strict=True):
            layers += [nn.ConvTranspose3d(c_in, c_out, 2, stride=2), *_norm(norm, c_out), nn.ReLU()]
            if block == "residual":
                layers.append(ResidualUnit(c_out, norm))
        layers.append(nn.Conv3d(rev[-1], 1, 3, padding=1))
        self.net = nn.Sequential(*layers)
        self.to(memory_format=LAYOUT)

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        x = torch.relu(self.fc(h)).view(-1, self.c0, self.s, self.s, self.s)  # (B, C3, s, s, s)
        x = x.contiguous(memory_format=LAYOUT)
        return self.net(x).squeeze(1).contiguous()  # (B, n, n, n) logits


def mlp(sizes: list[int]) -> nn.Sequential:
    """Linear layers with ReLU between them (none after the last)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def init_parameters(module: nn.Module, generator: torch.Generator) -> None:
    """Re-initialise every Linear / Conv weight with Kaiming-uniform (ReLU gain) drawn from
    ``generator`` and zero the biases, so weights depend on the seed only, not the global RNG."""
    with torch.no_grad():
        for m in module.modules():
            if isinstance(m, nn.Linear | nn.Conv3d | nn.ConvTranspose3d):
                nn.init.kaiming_uniform_(m.weight, nonlinearity="relu", generator=generator)
                if m.bias is not None:
                    m.bias.zero_()


def standardiser(values: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-column mean and std of (N, K) values in float64 -> float32; a constant column gets std 1."""
    v = values.to(torch.float64)
    mean = v.mean(dim=0)
    std = v.std(dim=0, correction=0) if len(v) > 1 else torch.ones_like(mean)
    std = torch.where(std > 1e-12 * (1.0 + mean.abs()), std, torch.ones_like(std))
    return mean.to(torch.float32), std.to(torch.float32)


def quat_canonical(q: torch.Tensor) -> torch.Tensor:
    """(..., 4) -> unit quaternions (w, x, y, z) with w >= 0."""
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(1e-8)
    sign = torch.where(q[..., :1] < 0, -1.0, 1.0)
    return q * sign


def rot6d_matrix(x: torch.Tensor) -> torch.Tensor:
    """(..., 6) two 3-vectors a1, a2 -> (..., 3, 3) the rotation matrix whose first two columns are
    Gram-Schmidt of them: b1 = a1 / |a1|, b2 = the unit part of a2 orthogonal to b1, b3 = b1 x b2.
    Every rotation is reached, and the map from a rotation to its 6 numbers is continuous."""
    a1, a2 = x[..., :3], x[..., 3:6]
    b1 = a1 / a1.norm(dim=-1, keepdim=True).clamp_min(1e-8)
    a2 = a2 - (b1 * a2).sum(dim=-1, keepdim=True) * b1
    b2 = a2 / a2.norm(dim=-1, keepdim=True).clamp_min(1e-8)
    return torch.stack([b1, b2, torch.linalg.cross(b1, b2, dim=-1)], dim=-1)


def matrix_quat(m: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions (w, x, y, z), w >= 0; differentiable.

    Shepperd's method: of the four ways to read q off m, the one whose divisor (4 |w|, 4 |x|, ...) is
    largest, so none divides by a small number. The square roots' arguments are clamped, so the branches
    not taken stay finite and pass no NaN into the gradient."""
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    def s(v: torch.Tensor) -> torch.Tensor:
        return 2 * torch.sqrt(v.clamp_min(1e-12))
    sw, sx, sy, sz = s(1 + m00 + m11 + m22), s(1 + m00 - m11 - m22), s(1 - m00 + m11 - m22), s(1 - m00 - m11 + m22)
    d21, d02, d10 = m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]
    a01, a02, a12 = m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1]
    cands = torch.stack([
        torch.stack([sw / 4, d21 / sw, d02 / sw, d10 / sw], dim=-1),
        torch.stack([d21 / sx, sx / 4, a01 / sx, a02 / sx], dim=-1),
        torch.stack([d02 / sy, a01 / sy, sy / 4, a12 / sy], dim=-1),
        torch.stack([d10 / sz, a02 / sz, a12 / sz, sz / 4], dim=-1),
    ], dim=-2)  # (..., 4 ways, 4)
    way = torch.stack([sw, sx, sy, sz], dim=-1).argmax(dim=-1)  # (...,)
    q = torch.take_along_dim(cands, way[..., None, None].expand(*way.shape, 1, 4), dim=-2).squeeze(-2)
    return quat_canonical(q)


def quat_matrix_features(q: torch.Tensor) -> torch.Tensor:
    """(..., 4) unit quaternions (w, x, y, z) -> (..., 9) rotation matrix entries, row-major.

    Continuous and the same for q and -q, unlike the canonical quaternion, whose sign flips where
    w crosses 0 (top-down grasps lie right there)."""
    w, x, y, z = q.unbind(-1)
    return torch.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ], dim=-1)
