"""Synthetic grasp objectives for testing and benchmarking the exploration core without a simulator.

:class:`BumpObjective` scores a pose by a smooth Gaussian bump around a known optimal pose:
``quality = exp(-(|dr|^2 / s_r^2 + angle^2 / s_q^2) / 2)`` with ``angle`` the rotation angle between
the pose's and the optimum's quaternions, optionally plus Gaussian noise (clipped to [0, 1]) whose draw
is a function of the pose's bytes, so the objective stays a pure function of the poses (as resume
needs); success = ``quality >= success_quality``.

:class:`SyntheticLatent` stands in for the Grammarizer: a fixed affine decoder ``pose = A z + b`` of a
``k``-dimensional z_C, and an "encoder" of a task's optimum that is off by a bias shared by all tasks
(the autoencoders' systematic error, which a learned delta can absorb and carry to the next task)
plus a small per-task error. Run ``python -m grammargrasp.explore.synthetic --help`` for the benchmark.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass

import numpy as np

from ..rotations import canonical
from .spaces import LatentSpace, LatentSpaceConfig


@dataclass(frozen=True)
class SyntheticOutcome:
    """The outcome of one synthetic episode (satisfies the Outcome protocol)."""

    success: bool
    """quality >= the objective's success_quality."""
    quality: float
    """Bump height in [0, 1]."""
    position_error_m: float
    """Distance from the optimal TCP position, m."""
    rotation_error_rad: float
    """Rotation angle from the optimal orientation, rad."""

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def rotation_angle(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """(...,) angle of the rotation between unit quaternions (q and -q are one rotation)."""
    dot = np.abs(np.sum(np.asarray(q1) * np.asarray(q2), axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


@dataclass(frozen=True)
class BumpObjective:
    """A smooth synthetic objective with a known optimum (see the module docstring)."""

    optimum: tuple[float, ...]
    """The optimal pose [x, y, z, qw, qx, qy, qz]."""
    position_scale: float = 0.01
    """s_r, m."""
    rotation_scale: float = 0.3
    """s_q, rad."""
    success_quality: float = 0.5
    """Least quality that counts as success."""
    noise: float = 0.0
    """Std of the additive quality noise (0 = deterministic bump)."""

    def __call__(self, poses: np.ndarray) -> list[SyntheticOutcome]:
        p = np.asarray(poses, dtype=np.float64).reshape(-1, 7)
        opt = np.asarray(self.optimum, dtype=np.float64)
        dr = np.linalg.norm(p[:, :3] - opt[:3], axis=1)
        ang = rotation_angle(p[:, 3:], canonical(opt[3:]))
        quality = np.exp(-0.5 * ((dr / self.position_scale) ** 2 + (ang / self.rotation_scale) ** 2))
        if self.noise > 0:
            draws = [np.random.default_rng(int.from_bytes(hashlib.blake2b(row.tobytes(), digest_size=8).digest()))
                     .standard_normal() for row in p]
            quality = np.clip(quality + self.noise * np.array(draws), 0.0, 1.0)
        return [SyntheticOutcome(bool(q >= self.success_quality), float(q), float(d), float(a))
                for q, d, a in zip(quality, dr, ang, strict=True)]


@dataclass(frozen=True)
class ScriptedOutcome:
    """An outcome whose success is dictated by a script."""

    success: bool
    """As scripted."""
    quality: float
    """1.0 on success, else 0.0."""

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


class ScriptedObjective:
    """Ignores the poses: episode ``i`` (0-based, counted over calls) succeeds iff ``script(i)``."""

    def __init__(self, script) -> None:
        self.script = script
        self.calls = 0

    def __call__(self, poses: np.ndarray) -> list[ScriptedOutcome]:
        out = []
        for _ in range(len(np.asarray(poses).reshape(-1, 7))):
            s = bool(self.script(self.calls))
            out.append(ScriptedOutcome(s, 1.0 if s else 0.0))
            self.calls += 1
        return out


class SyntheticLatent:
    """An affine stand-in for the Grammarizer's z_C -> pose decoder and its encoder (module docstring)."""

    def __init__(self, rng: np.random.Generator, k: int = 6, bias: float = 1.0, task_noise: float = 0.1) -> None:
        self.k = k
        scale = np.array([0.01] * 3 + [0.1] * 4)  # one z unit ~ 1 cm, 0.1 in a quaternion component
        self.A = scale[:, None] * rng.standard_normal((7, k)) / np.sqrt(k)  # (7, k)
        self.b = np.array([0.0, 0.0, 0.06, 0.0, 1.0, 0.0, 0.0])
        self.pinv = np.linalg.pinv(self.A)  # (k, 7)
        self.bias = bias * rng.standard_normal(k) / np.sqrt(k)
        self.task_noise = task_noise
        self._rng = rng

    def decode(self, z_c: np.ndarray) -> np.ndarray:
        """(B, k) -> (B, 7) poses (the space re-normalises the quaternion)."""
        return np.asarray(z_c, dtype=np.float64) @ self.A.T + self.b

    def task_optimum(self, z_star: np.ndarray) -> tuple[float, ...]:
        """The optimal pose of a task whose true latent is ``z_star`` (on the decoder's image)."""
        p = self.decode(np.asarray(z_star)[None, :])[0]
        return tuple(np.concatenate([p[:3], canonical(p[3:])]).tolist())

    def encode(self, z_star: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """z_C as the autoencoders would give it: the true latent, the shared bias, a small task error."""
        return np.asarray(z_star) + self.bias + self.task_noise * rng.standard_normal(self.k)

    def space(self, z_c: np.ndarray, std: float = 0.3) -> LatentSpace:
        """A LatentSpace anchored at ``z_c`` with this decoder and no reconstruction penalty."""
        return LatentSpace(z_c=z_c, decode=self.decode, config=LatentSpaceConfig(std=std))
