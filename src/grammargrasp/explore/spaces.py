"""Search spaces: what the explorer's parameter vectors mean (paper eq. 21-27).

- :class:`PoseSpace`, the "observable environment" baseline: a parameter vector is the raw pose
  ``[x, y, z, qw, qx, qy, qz]`` (7 numbers). Before execution the quaternion is re-normalised and made
  canonical (``qw >= 0``) and the position is clipped to the workspace box; the parameters themselves
  are never canonicalised, so the policy sees no discontinuity. Penalties are zero.
- :class:`ReanchoredPoseSpace`: the same pose, relative to the task's prior pose (position offset,
  rotation composed on the prior's); rebuilt at a change, so the learned offset moves with the task.
- :class:`LatentSpace`: a parameter vector is a perturbation ``delta`` of the anchor ``z_C`` (eq. 21);
  ``z_C + delta`` is decoded to a pose by a callable from outside (the Grammarizer: AE3 then AE2,
  eq. 26-27) and the eq. (23) reconstruction terms come from a second callable. A task change
  re-anchors the space on the new pair's ``z_C`` (:meth:`LatentSpace.reanchored`); the policy over
  ``delta`` carries over.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np

from ..errors import InputError
from ..rotations import canonical, quat_multiply
from .base import PENALTY_ON, SpaceSample


class PoseDecoder(Protocol):
    """``(B, k)`` z_C -> ``(B, 7)`` poses: ``Grammarizer.decode_pose`` on numpy input satisfies it."""

    def __call__(self, z_c: np.ndarray) -> np.ndarray: ...


class LatentPenalty(Protocol):
    """``(B, k)`` z_C -> ``(|z^_T - z_T|^2, |z^_G - z_G|^2)``, two ``(B,)`` arrays, for the anchored pair."""

    def __call__(self, z_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


def finalize_poses(poses: np.ndarray, workspace: float) -> np.ndarray:
    """(B, 7) executable poses: quaternion re-normalised, canonical (w >= 0), position clipped to the box.

    A quaternion of (near) zero norm, which has no direction, becomes the identity. Returns a new array.
    """
    p = np.array(poses, dtype=np.float64, copy=True).reshape(-1, 7)
    q = p[:, 3:]
    bad = ~(np.linalg.norm(q, axis=1) > 1e-9)
    q[bad] = (1.0, 0.0, 0.0, 0.0)
    p[:, 3:] = canonical(q)
    p[:, :3] = np.clip(p[:, :3], -workspace, workspace)
    return p


def _as_batch(params: np.ndarray, dim: int) -> np.ndarray:
    a = np.asarray(params, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != dim:
        raise InputError(f"parameters must have shape (B, {dim}), got {a.shape}")
    return a


@dataclass(frozen=True)
class PoseSpaceConfig:
    """The raw-pose search space of the baseline agent."""

    start: tuple[float, ...] = (0.0, 0.0, 0.06, 0.0, 1.0, 0.0, 0.0)
    """Initial policy mean [x, y, z, qw, qx, qy, qz]: default 6 cm above the grid centre, approaching down."""
    position_std: float = 0.01
    """Initial policy std of each position coordinate, m."""
    quaternion_std: float = 0.1
    """Initial policy std of each quaternion component (of a unit quaternion)."""
    workspace: float = 0.2
    """Executed positions are clipped to |x|, |y|, |z| <= workspace, m (the simulator refuses beyond 0.25)."""

    def __post_init__(self) -> None:
        if len(self.start) != 7 or not np.isfinite(self.start).all():
            raise InputError(f"PoseSpaceConfig.start must be 7 finite numbers, got {self.start!r}")
        if np.linalg.norm(self.start[3:]) < 1e-9:
            raise InputError("PoseSpaceConfig.start has a zero quaternion")
        if not (self.position_std > 0 and self.quaternion_std > 0):
            raise InputError("PoseSpaceConfig.position_std and quaternion_std must be positive")
        if not self.workspace > 0:
            raise InputError(f"PoseSpaceConfig.workspace must be positive, got {self.workspace}")


@dataclass(frozen=True)
class PoseSpace:
    """Parameters = the raw pose; see the module docstring."""

    config: PoseSpaceConfig = PoseSpaceConfig()
    """The space's settings."""
    name: str = "pose"
    """Registry name."""

    @property
    def dim(self) -> int:
        return 7

    def initial_mean(self) -> np.ndarray:
        return np.array(self.config.start, dtype=np.float64)

    def initial_std(self) -> np.ndarray:
        c = self.config
        return np.array([c.position_std] * 3 + [c.quaternion_std] * 4)

    def to_poses(self, params: np.ndarray) -> SpaceSample:
        p = _as_batch(params, 7)
        zeros = np.zeros(len(p))
        return SpaceSample(finalize_poses(p, self.config.workspace), zeros, zeros.copy())


@dataclass(frozen=True, eq=False)
class ReanchoredPoseSpace:
    """Parameters = the pose relative to a task's prior pose: ``[dr, q_rel]``; see the module docstring.

    Executed pose: position ``anchor_r + dr`` (target frame), rotation ``anchor_q * q_rel``. The initial
    policy is centred on no offset (``[0, 0, 0, 1, 0, 0, 0]``) with the pose agent's spread. Left
    multiplication by a unit quaternion is an isometry of R^4, so the first batch spreads in pose
    space exactly as the pose agent's does. At a task change the space is rebuilt on the new prior
    pose and the policy over the offset carries over: the relative transfer the latent agent gets.
    """

    anchor: np.ndarray
    """(7,) the task's prior pose [x, y, z, qw, qx, qy, qz]."""
    config: PoseSpaceConfig = PoseSpaceConfig()
    """Spread and workspace (``start`` is not used: the mean starts at no offset)."""
    name: str = "pose-reanchored"
    """Registry name."""
    std: np.ndarray | None = None
    """(7,) initial spread [position (m) x 3, quaternion x 4]; None = the pose agent's (``config``)."""

    def __post_init__(self) -> None:
        a = np.array(self.anchor, dtype=np.float64).reshape(-1)
        if a.size != 7 or not np.isfinite(a).all() or np.linalg.norm(a[3:]) < 1e-9:
            raise InputError("ReanchoredPoseSpace.anchor must be a finite pose with a non-zero quaternion")
        a[3:] /= np.linalg.norm(a[3:])
        a.setflags(write=False)
        object.__setattr__(self, "anchor", a)
        if self.std is not None:
            sd = np.array(self.std, dtype=np.float64).reshape(-1)
            if sd.size != 7 or not (np.isfinite(sd).all() and (sd > 0).all()):
                raise InputError("ReanchoredPoseSpace.std must be 7 positive finite numbers")
            sd.setflags(write=False)
            object.__setattr__(self, "std", sd)

    @property
    def dim(self) -> int:
        return 7

    def initial_mean(self) -> np.ndarray:
        return np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])

    def initial_std(self) -> np.ndarray:
        return PoseSpace(self.config).initial_std() if self.std is None else self.std.copy()

    def absolute(self, params: np.ndarray) -> np.ndarray:
        """(B, 7) relative parameters -> (B, 7) absolute parameters (before normalisation)."""
        p = _as_batch(params, 7)
        q = quat_multiply(np.broadcast_to(self.anchor[3:], (len(p), 4)), p[:, 3:])
        return np.concatenate([self.anchor[None, :3] + p[:, :3], q], axis=1)

    def to_poses(self, params: np.ndarray) -> SpaceSample:
        p = self.absolute(params)
        zeros = np.zeros(len(p))
        return SpaceSample(finalize_poses(p, self.config.workspace), zeros, zeros.copy())


@dataclass(frozen=True)
class LatentSpaceConfig:
    """The z_C perturbation search space of the latent agent."""

    std: float = 0.3
    """Initial policy std of each component of delta, in z_C units."""
    workspace: float = 0.2
    """Decoded positions are clipped to |x|, |y|, |z| <= workspace, m."""
    penalty_on: str = "every"
    """Which episodes eq. (23)'s reconstruction terms are charged on: every (the paper) or success (only
    grasps that held; :data:`~grammargrasp.explore.base.PENALTY_ON`)."""

    def __post_init__(self) -> None:
        if self.penalty_on not in PENALTY_ON:
            raise InputError(f"LatentSpaceConfig.penalty_on {self.penalty_on!r}: choose one of "
                             f"{', '.join(PENALTY_ON)}")
        if not self.std > 0:
            raise InputError(f"LatentSpaceConfig.std must be positive, got {self.std}")
        if not self.workspace > 0:
            raise InputError(f"LatentSpaceConfig.workspace must be positive, got {self.workspace}")


@dataclass(frozen=True, eq=False)
class LatentSpace:
    """Parameters = delta; pose = decode(z_C + delta); see the module docstring."""

    z_c: np.ndarray
    """(k,) the anchor: z_C of the current (target, fingertip, pose) triple."""
    decode: PoseDecoder
    """z_C' -> pose (the Grammarizer's AE3 + AE2 pose decoder)."""
    penalty: LatentPenalty | None = None
    """z_C' -> the two eq. (23) reconstruction terms for the anchored pair; None = zeros."""
    config: LatentSpaceConfig = field(default_factory=LatentSpaceConfig)
    """The space's settings."""
    name: str = "latent"
    """Registry name."""
    screen: Callable[[np.ndarray], np.ndarray] | None = None
    """z_C' (B, k) -> (B,) predicted grasp score (the grasp head); None = no screening."""
    std: np.ndarray | None = None
    """(k,) initial policy std per component of delta; None = ``config.std`` for every component."""
    oversample: int = 1
    """With a screen: candidates drawn per executed one; the explorer's loop keeps the best-scored."""
    screen_batches: int | None = None
    """With a screen: how many batches of each phase are screened, from its start (None = every batch).
    Screening biases the executed rollouts towards what the head likes, and PoWER's update then follows
    the head instead of the rewards: on the validation split, screening every batch stalled 25-35 % of
    phase-1 runs below the success threshold, so the default agent screens only its first batch."""
    basis: np.ndarray | None = None
    """(k, k) orthonormal columns, or None (the latent axes). With a basis the explorer's parameters are
    coordinates in it: ``delta = basis @ u``. The search is still over z_C, and an isotropic policy spreads
    exactly as without it; what changes is the axes along which a diagonal explorer (PoWER) adapts its
    spread. :func:`~grammargrasp.experiments.decoder_basis` aligns them with the decoded pose's
    sensitivity (docs/exploration.md, "The basis of the latent search")."""

    def __post_init__(self) -> None:
        if self.oversample < 1 or (self.oversample > 1 and self.screen is None):
            raise InputError("LatentSpace.oversample must be >= 1, and above 1 only with a screen")
        if self.screen_batches is not None and self.screen_batches < 0:
            raise InputError(f"LatentSpace.screen_batches must be >= 0 or None, got {self.screen_batches}")
        z = np.array(self.z_c, dtype=np.float64).reshape(-1)
        if z.size == 0 or not np.isfinite(z).all():
            raise InputError("LatentSpace.z_c must be a non-empty finite vector")
        z.setflags(write=False)
        object.__setattr__(self, "z_c", z)
        if self.std is not None:
            sd = np.array(self.std, dtype=np.float64).reshape(-1)
            if sd.shape != z.shape or not (np.isfinite(sd).all() and (sd > 0).all()):
                raise InputError(f"LatentSpace.std must be {z.size} positive finite numbers")
            sd.setflags(write=False)
            object.__setattr__(self, "std", sd)
        if self.basis is not None:
            b = np.array(self.basis, dtype=np.float64)
            if b.shape != (z.size, z.size) or not np.isfinite(b).all() or \
                    not np.allclose(b.T @ b, np.eye(z.size), atol=1e-6):
                raise InputError(f"LatentSpace.basis must be a {z.size} x {z.size} matrix with orthonormal columns")
            b.setflags(write=False)
            object.__setattr__(self, "basis", b)

    @property
    def dim(self) -> int:
        return int(self.z_c.size)

    def delta(self, params: np.ndarray) -> np.ndarray:
        """(B, k) explorer parameters -> (B, k) perturbations of z_C (``basis @ u`` per row; the same
        without a basis)."""
        u = _as_batch(params, self.dim)
        return u if self.basis is None else u @ self.basis.T

    def initial_mean(self) -> np.ndarray:
        return np.zeros(self.dim)

    def initial_std(self) -> np.ndarray:
        return np.full(self.dim, self.config.std) if self.std is None else self.std.copy()

    def screens(self, batch: int) -> bool:
        """Whether batch ``batch`` (0 = the phase's first) is drawn ``oversample`` times and screened."""
        return self.oversample > 1 and (self.screen_batches is None or batch < self.screen_batches)

    def select(self, params: np.ndarray, n: int) -> np.ndarray:
        """Indices (ascending) of the ``n`` rows of ``params`` (B, k) whose z_C + delta the screen scores
        highest (ties to the earlier row); all rows, in order, without a screen. No episode is run."""
        delta = self.delta(params)
        if self.screen is None or n >= len(delta):
            return np.arange(min(n, len(delta)))
        scores = np.asarray(self.screen(self.z_c[None, :] + delta), dtype=np.float64).reshape(len(delta))
        return np.sort(np.argsort(-scores, kind="stable")[:n])

    def reanchored(self, z_c: np.ndarray, penalty: LatentPenalty | None = None) -> LatentSpace:
        """The same space around a new pair's z_C (and its penalty); the policy over delta carries over."""
        z = np.asarray(z_c, dtype=np.float64).reshape(-1)
        if z.size != self.dim:
            raise InputError(f"new z_C has {z.size} components, the space has {self.dim}")
        return replace(self, z_c=z, penalty=penalty)

    def to_poses(self, params: np.ndarray) -> SpaceSample:
        delta = self.delta(params)
        z = self.z_c[None, :] + delta  # (B, k), eq. (21)
        poses = np.asarray(self.decode(z), dtype=np.float64).reshape(len(z), 7)
        if self.penalty is None:
            pt, pg = np.zeros(len(z)), np.zeros(len(z))
        else:
            pt, pg = (np.asarray(a, dtype=np.float64).reshape(len(z)) for a in self.penalty(z))
        return SpaceSample(finalize_poses(poses, self.config.workspace), pt, pg, self.config.penalty_on)


class _GrammarizerDecoding:
    """Decodes each batch once and answers both the pose and the penalty from it.

    The eq. (23) terms are taken in the standardised units AE3 trains in, as a per-element mean of
    squares: ``mean_i ((z^_i - z_i) / s_i)^2`` with ``s`` AE3's training-split spread of each element of
    ``z_GT``. In raw units the fingertip slots (spread ~37 per entry) outweighed the grasp quality
    (at most 1) about 16:1; standardised, a term is about 1 when the decoded latent is one training
    spread away, whatever the slot sizes.
    """

    def __init__(self, grammarizer: Any, z_t: np.ndarray, z_g: np.ndarray) -> None:
        self.g = grammarizer
        self.z_t = np.asarray(z_t, dtype=np.float64).reshape(1, -1)
        self.z_g = np.asarray(z_g, dtype=np.float64).reshape(1, -1)
        std = np.asarray(grammarizer.ae3.z_std.detach().cpu().numpy(), dtype=np.float64).reshape(-1)
        m_t = self.z_t.shape[1]
        if std.size != m_t + self.z_g.shape[1]:
            raise InputError(f"AE3 standardises {std.size} latent elements, the pair has {m_t + self.z_g.shape[1]}")
        self.std_t, self.std_g = std[None, :m_t], std[None, m_t:]
        self._key: bytes | None = None
        self._out: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def _decoded(self, z_c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        z = np.ascontiguousarray(z_c, dtype=np.float32)
        key = z.tobytes() + bytes(str(z.shape), "ascii")
        if key != self._key:
            d = self.g.decode(z, voxels=False)  # the pose and latents only: skips both voxel decoders
            pose = np.asarray(d.pose, dtype=np.float64)
            pt = np.mean(((np.asarray(d.z_t, dtype=np.float64) - self.z_t) / self.std_t) ** 2, axis=1)
            pg = np.mean(((np.asarray(d.z_g, dtype=np.float64) - self.z_g) / self.std_g) ** 2, axis=1)
            self._key, self._out = key, (pose, pt, pg)
        assert self._out is not None
        return self._out

    def pose(self, z_c: np.ndarray) -> np.ndarray:
        return self._decoded(z_c)[0]

    def screen(self, z_c: np.ndarray) -> np.ndarray:
        """(B,) the grasp head's score of the pose each z_C decodes to, re-encoded with the anchored pair's
        true z_T and F_G: the head judges the grasp that would be executed, on this pair."""
        return self.g.pose_scores(self.z_t, self.z_g, self.pose(z_c))

    def penalties(self, z_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        _, pt, pg = self._decoded(z_c)
        return pt, pg


def grammarizer_screen(grammarizer: Any, z_t: np.ndarray, z_g: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """The LatentSpace screen of a grasp-aware Grammarizer for the pair encoded as (z_t, z_g)."""
    return _GrammarizerDecoding(grammarizer, z_t, z_g).screen


def grammarizer_callables(grammarizer: Any, z_t: np.ndarray, z_g: np.ndarray) -> tuple[PoseDecoder, LatentPenalty]:
    """(decode, penalty) for a LatentSpace from an object whose ``decode(z_C)`` on numpy input returns
    ``.pose`` (B, 7), ``.z_t`` (B, m_T) and ``.z_g`` (B, m_G) and whose ``ae3.z_std`` holds AE3's per-element
    spread of ``z_GT`` -- the Grammarizer does; ``z_t``, ``z_g`` are the true encodings of the anchored
    pair. Each batch is decoded once; the penalty is in standardised units (see _GrammarizerDecoding)."""
    d = _GrammarizerDecoding(grammarizer, z_t, z_g)
    return d.pose, d.penalties


SPACES: dict[str, Callable[..., Any]] = {"pose": PoseSpace, "pose-reanchored": ReanchoredPoseSpace,
                                         "latent": LatentSpace}
"""Search spaces by name."""
