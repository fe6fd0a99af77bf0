"""The gripper pose distribution of the fingertips dataset (AE2's pose input).

A pose is ``[x, y, z, qw, qx, qy, qz]``: the TCP in the target frame, TCP +z = approach direction,
fingers closing along TCP y (docs/formats.md). :class:`PoseDistribution` draws, independently:

1. an aim point ``c = N(0, aim_sigma^2 I)`` per axis, clipped to ``|c_i| <= aim_clip``: near the grid
   centre, where the part is;
2. a direction ``d`` from the aim point to the TCP, uniform on the spherical cap whose polar angle
   from +z is at most ``max_polar`` (default 100 degrees: the upper hemisphere and the sides, a little
   below horizontal; never from under the table);
3. a standoff ``r ~ U(standoff_min, standoff_max)``: TCP = ``c + r d`` (0 = TCP on the aim point, a
   deep grasp; larger = shallow grasps and misses, which the dataset must cover too);
4. a roll ``psi ~ U(0, 2 pi)`` about the approach axis.

The approach axis is ``-d``, so it points at the aim point. Quaternions are unit and canonical
(``qw >= 0``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..rotations import canonical, quat_multiply


@dataclass(frozen=True)
class PoseDistribution:
    """Parameters of the TCP pose distribution (m, rad); see the module docstring."""

    aim_sigma: float = 0.01
    """Std of the aim point about the grid centre, per axis, m."""
    aim_clip: float = 0.02
    """Largest aim-point offset per axis, m."""
    max_polar: float = float(np.deg2rad(100.0))
    """Largest angle between +z and the direction from the aim point to the TCP, rad (in (0, 170 deg])."""
    standoff_min: float = 0.0
    """Least distance from the aim point to the TCP, m."""
    standoff_max: float = 0.06
    """Largest distance from the aim point to the TCP, m."""

    def __post_init__(self) -> None:
        if not (self.aim_sigma >= 0 and self.aim_clip >= 0):
            raise InputError("pose aim_sigma and aim_clip must be non-negative")
        if not 0 < self.max_polar <= np.deg2rad(170.0):
            raise InputError(f"pose max_polar {self.max_polar:g} rad must lie in (0, 170 degrees]")
        if not 0 <= self.standoff_min <= self.standoff_max:
            raise InputError(f"pose standoff range [{self.standoff_min}, {self.standoff_max}] m is invalid")


def approach_quaternion(approach: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """(..., 4) canonical rotations taking +z to the unit ``approach`` vectors, then rolled by ``roll``.

    Built as (rotation -z -> approach) o (180 deg about x) o (roll about z); well conditioned unless
    the approach points straight up, which the distribution excludes.
    """
    a = np.asarray(approach, dtype=float)
    roll = np.asarray(roll, dtype=float)
    # shortest arc from -z to a: q = normalise([1 + (-z).a, (-z) x a]) = [1 - a_z, a_y, -a_x, 0]
    arc = np.stack([1 - a[..., 2], a[..., 1], -a[..., 0], np.zeros_like(roll)], -1)
    arc = arc / np.linalg.norm(arc, axis=-1, keepdims=True)
    flip = np.broadcast_to([0.0, 1.0, 0.0, 0.0], arc.shape)
    spin = np.stack([np.cos(roll / 2), 0 * roll, 0 * roll, np.sin(roll / 2)], -1)
    return canonical(quat_multiply(quat_multiply(arc, flip), spin))


def sample_poses(rng: np.random.Generator, n: int, dist: PoseDistribution = PoseDistribution()) -> np.ndarray:
    """(n, 7) TCP poses ``[x, y, z, qw, qx, qy, qz]`` in the target frame, drawn from ``dist``."""
    aim = np.clip(rng.normal(0.0, dist.aim_sigma, (n, 3)), -dist.aim_clip, dist.aim_clip)
    cos_t = rng.uniform(np.cos(dist.max_polar), 1.0, n)  # uniform on the cap's area
    phi = rng.uniform(0.0, 2 * np.pi, n)
    sin_t = np.sqrt(1 - cos_t**2)
    d = np.stack([sin_t * np.cos(phi), sin_t * np.sin(phi), cos_t], -1)
    standoff = rng.uniform(dist.standoff_min, dist.standoff_max, n)
    roll = rng.uniform(0.0, 2 * np.pi, n)
    return np.concatenate([aim + standoff[:, None] * d, approach_quaternion(-d, roll)], axis=1)


def sample_pose(rng: np.random.Generator, dist: PoseDistribution = PoseDistribution()) -> np.ndarray:
    """(7,) one TCP pose ``[x, y, z, qw, qx, qy, qz]``; see :func:`sample_poses`."""
    return sample_poses(rng, 1, dist)[0]
