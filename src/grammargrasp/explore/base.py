"""The small interfaces the exploration core is built against (see docs/exploration.md).

The simulator, the Grammarizer and the explorers meet here, as Protocols, so that the core can be
tested on synthetic objectives and integrated later without importing MuJoCo or torch:

- an :class:`Outcome` is what one grasp episode returns (``grammargrasp.sim.GraspOutcome`` is one);
- an :class:`Objective` turns a batch of TCP poses into outcomes (``sim.evaluate`` with the target,
  fingertip and environment bound);
- a :class:`SearchSpace` turns a batch of parameter vectors into poses and eq. (23) penalty terms;
- an :class:`Explorer` proposes parameter vectors and learns from their rewards.

Poses are ``[x, y, z, qw, qx, qy, qz]`` in the target frame, unit quaternion with ``qw >= 0``.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..errors import InputError


@runtime_checkable
class Outcome(Protocol):
    """One episode's result: ``sim.GraspOutcome`` satisfies it."""

    success: bool
    quality: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready flat dict of the outcome."""
        ...


class Objective(Protocol):
    """``(B, 7)`` poses -> ``B`` outcomes, in pose order.

    For resumed runs to match uninterrupted ones the outcomes must be a function of the poses alone
    (a simulator with pose noise must derive its seed from the poses, see :func:`pose_seed`, or be
    noise-free). Binding the simulator::

        objective = lambda poses: sim.evaluate(target, fingertip, poses, environment,
                                               seed=pose_seed(poses, base_seed))
    """

    def __call__(self, poses: np.ndarray) -> Sequence[Outcome]: ...


PENALTY_ON = {
    "every": "the reconstruction terms of eq. (23) are charged on every episode, as the paper writes it",
    "success": "they are charged only on episodes whose grasp held: a failed grasp's reward is 0 whatever it "
               "decoded from, so a run with no success yet explores as the pose agent does",
}
"""The rules for which episodes the eq. (23) reconstruction terms are charged on (docs/exploration.md)."""


@dataclass(frozen=True)
class SpaceSample:
    """What a search space makes of a batch of parameter vectors."""

    poses: np.ndarray
    """(B, 7) poses to execute, unit canonical quaternions, positions inside the workspace."""
    target_penalty: np.ndarray
    """(B,) |z^_T - z_T|^2 of eq. (23); zeros in the pose space."""
    gripper_penalty: np.ndarray
    """(B,) |z^_G - z_G|^2 of eq. (23); zeros in the pose space."""
    penalty_on: str = "every"
    """Which episodes the two terms are charged on (a key of :data:`PENALTY_ON`): ``every`` (eq. 23 as the
    paper writes it) or ``success`` (only episodes whose grasp held)."""

    def __post_init__(self) -> None:
        if self.penalty_on not in PENALTY_ON:
            raise InputError(f"penalty_on {self.penalty_on!r}: choose one of {', '.join(PENALTY_ON)}")


class SearchSpace(Protocol):
    """A parametrisation the explorer searches over."""

    name: str

    @property
    def dim(self) -> int:
        """Length of a parameter vector."""
        ...

    def initial_mean(self) -> np.ndarray:
        """(dim,) the policy mean to start from."""
        ...

    def initial_std(self) -> np.ndarray:
        """(dim,) the policy spread to start from."""
        ...

    def to_poses(self, params: np.ndarray) -> SpaceSample:
        """(B, dim) parameters -> poses and penalty terms; never mutates ``params``."""
        ...


class Explorer(Protocol):
    """A search distribution over parameter vectors, updated batch by batch."""

    name: str

    @property
    def batch_size(self) -> int:
        """Parameter vectors per :meth:`ask`."""
        ...

    @property
    def mean(self) -> np.ndarray:
        """(dim,) current policy mean."""
        ...

    @property
    def std(self) -> np.ndarray:
        """(dim,) current per-dimension spread."""
        ...

    def ask(self, rng: np.random.Generator) -> np.ndarray:
        """(batch_size, dim) parameter vectors drawn with ``rng``."""
        ...

    def tell(self, params: np.ndarray, rewards: np.ndarray) -> None:
        """Update from the rewards (higher is better) of a full batch from :meth:`ask`."""
        ...

    def on_change(self) -> None:
        """The task changed (new gripper or target): forget rewards that no longer hold, keep the policy."""
        ...

    def reset_spread(self) -> None:
        """Put the spread back to its initial value, keeping the mean (re-opens exploration)."""
        ...

    def recenter(self, mean: np.ndarray) -> None:
        """Move the policy mean to ``mean``, keeping the spread (a space re-anchored on what was learned)."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """The whole state as JSON-ready data (no pickles); :meth:`load_state_dict` restores it exactly."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict`."""
        ...


def as_float_list(a: np.ndarray) -> list[float]:
    """A 1-D float array as a list of Python floats (JSON keeps float64 exactly via repr)."""
    return [float(v) for v in np.asarray(a, dtype=np.float64).reshape(-1)]


def rng_state(rng: np.random.Generator) -> dict[str, Any]:
    """JSON-ready bit-generator state of ``rng`` (large integers are exact in JSON)."""
    return rng.bit_generator.state


def rng_from_state(state: dict[str, Any]) -> np.random.Generator:
    """A Generator whose bit generator is restored from :func:`rng_state`."""
    bg_cls = getattr(np.random, state["bit_generator"])
    bg = bg_cls()
    bg.state = state
    return np.random.Generator(bg)


def pose_seed(poses: np.ndarray, base_seed: int = 0) -> int:
    """A 63-bit seed that is a function of the batch of poses (and ``base_seed``) alone.

    For an objective with noise (e.g. the simulator's pose noise): equal poses get equal noise, so a
    resumed run sees the outcomes of an uninterrupted one.
    """
    data = np.ascontiguousarray(poses, dtype=np.float64).tobytes() + int(base_seed).to_bytes(8, "little", signed=True)
    return int.from_bytes(hashlib.blake2b(data, digest_size=8).digest(), "little") >> 1
