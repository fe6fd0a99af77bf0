"""The adaptation experiment on the real simulator: tasks, feasible change pairs, the agents.

A *task* is a (target sample, fingertip design) pair from the two datasets. :class:`TaskWorld`
loads each task's true geometry once, runs its grasps in MuJoCo under the environment stored with
the target sample, and encodes it through the Grammarizer for the latent agent. The pose agents
start from a hand-coded prior pose, a top-down grasp through the part's centre of mass (known from
the physical vector). With grasp-aware weights (a grasp-quality head) the latent agent starts from
the *learnt start*, the head's best-scored grasp proposal on the pair's exact mesh
(:func:`learnt_start`, no episode run), explores a perturbation of ``z_C = E(target, fingertip, start)``
and executes the head-screened candidates; ``pose-learned-start`` is the pose agent from that same
start. Without a head every agent starts from the top-down prior.
"""

from __future__ import annotations

import json
import logging
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

import numpy as np

from .environment import Environment
from .errors import InputError
from .explore import (
    PENALTY_ON,
    Agent,
    ChangePair,
    LatentSpace,
    LatentSpaceConfig,
    PoseSpace,
    PoseSpaceConfig,
    ReanchoredPoseSpace,
    SearchSpace,
    finalize_poses,
    grammarizer_callables,
    grammarizer_screen,
)
from .fingertips import Fingertip, load_fingertip
from .io import TargetSample, read_target
from .registry import DEFAULT_LATENT_BASIS, DEFAULT_PENALTY_ON, LATENT_BASES, PART_SPACES
from .rotations import canonical, quat_multiply
from .sim import GraspEvaluator, SimTarget
from .sim.hand import HAND_OPENING
from .targets import PHYS_COM

log = logging.getLogger(__name__)

TOP_DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # TCP +z (approach) pointing down the world z axis


@dataclass(frozen=True)
class Task:
    """One grasping task: a target sample and a fingertip design, by dataset index."""

    target: int
    """Sample index in the target dataset."""
    fingertip: int
    """Design index in the fingertip dataset."""


def start_pose(sample: TargetSample) -> np.ndarray:
    """The prior pose both agents start from: top-down, TCP at the part's centre of mass."""
    return np.concatenate([sample.physical[PHYS_COM], TOP_DOWN])


def perturbed_poses(p0: np.ndarray, n: int, rng: np.random.Generator, position_std: float = 0.01,
                    max_tilt: float = np.deg2rad(20)) -> np.ndarray:
    """(n, 7) poses around ``p0``: Gaussian shift, a yaw uniform about the approach axis, a small tilt."""
    yaw = rng.uniform(0, 2 * np.pi, n)
    tilt = rng.uniform(0, max_tilt, n)
    axis_angle = rng.uniform(0, 2 * np.pi, n)
    q_yaw = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], 1)  # about TCP z
    q_tilt = np.stack([np.cos(tilt / 2), np.sin(tilt / 2) * np.cos(axis_angle), np.sin(tilt / 2) * np.sin(axis_angle),
                       0 * tilt], 1)
    q = canonical(quat_multiply(quat_multiply(np.broadcast_to(p0[3:], (n, 4)), q_tilt), q_yaw))
    return np.concatenate([p0[:3] + rng.normal(0, position_std, (n, 3)), q], axis=1)


class TaskWorld:
    """Loads, simulates and encodes tasks; caches what is costly (geometry, compiled scenes, z_C)."""

    def __init__(self, targets: str | Path, fingertips: str | Path, grammarizer=None, backend: str = "serial",
                 workers: int = 1, episode_config=None, max_scenes: int = 2, grasps: str | Path | None = None) -> None:
        self.targets_path, self.fingertips_path = str(targets), str(fingertips)
        self.grasps_path = None if grasps is None else str(grasps)
        self._prior = None
        self.grammarizer = grammarizer
        self.backend, self.workers, self.episode_config = backend, workers, episode_config
        self.max_scenes = max_scenes
        self._targets: dict[int, TargetSample] = {}
        self._tips: dict[int, Fingertip] = {}
        self._scenes: OrderedDict[Task, GraspEvaluator] = OrderedDict()
        self._codes: dict[Task, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._spaces: dict[tuple[Task, str, str], LatentSpace] = {}
        self._bases: dict[tuple, np.ndarray] = {}
        self._whitened: dict[tuple, np.ndarray] = {}
        self._learnt: dict[Task, np.ndarray] = {}

    def target(self, i: int) -> TargetSample:
        if i not in self._targets:
            self._targets[i] = read_target(self.targets_path, i)
        return self._targets[i]

    def fingertip(self, j: int) -> Fingertip:
        if j not in self._tips:
            self._tips[j] = load_fingertip(self.fingertips_path, j)
        return self._tips[j]

    def environment(self, task: Task) -> Environment:
        """The environment stored with the target sample, at Earth gravity."""
        return Environment.from_vector(self.target(task.target).environment)

    def evaluator(self, task: Task) -> GraspEvaluator:
        if task in self._scenes:
            self._scenes.move_to_end(task)
            return self._scenes[task]
        while len(self._scenes) >= self.max_scenes:
            _, old = self._scenes.popitem(last=False)
            old.close()
        s = self.target(task.target)
        kw = {} if self.episode_config is None else {"config": self.episode_config}
        ev = GraspEvaluator(SimTarget.from_sample(s), self.fingertip(task.fingertip),
                            self.environment(task), backend=self.backend, workers=self.workers, **kw)
        self._scenes[task] = ev
        return ev

    def objective(self, task: Task) -> Callable[[np.ndarray], list]:
        """Poses (B, 7) -> outcomes, on the task's true target and fingertip."""
        return lambda poses: self.evaluator(task).evaluate(poses)

    def start_pose(self, task: Task) -> np.ndarray:
        return start_pose(self.target(task.target))

    def _need_weights(self) -> None:
        if self.grammarizer is None:
            raise InputError("the latent agent needs autoencoder weights: pass --weights or train them first")

    def latent_start(self, task: Task) -> np.ndarray:
        """The latent agent's start: the learnt start with grasp-aware weights, else the top-down prior."""
        self._need_weights()
        return self.learnt_start(task) if self.grammarizer.grasp_aware else self.start_pose(task)

    def learnt_start(self, task: Task) -> np.ndarray:
        """The learnt start pose of the task (:func:`learnt_start`), computed once."""
        self._need_weights()
        if not self.grammarizer.grasp_aware:
            raise InputError("the learnt start (agent pose-learned-start) needs grasp-aware weights with a grasp "
                             "head: train them with `grammargrasp train ae3 --grasps ...` or use the shipped ones")
        return self.ranked_starts(task)[0]

    def ranked_starts(self, task: Task) -> np.ndarray:
        """(m, 7) the task's :data:`SPREAD_CANDIDATES` best-scored collision-free start candidates
        (:func:`ranked_starts`), the learnt start first; computed once."""
        if task not in self._learnt:
            s = self.target(task.target)
            ev = self.evaluator(task)
            collides = ev.starts_in_collision if self.backend == "serial" else None
            self._learnt[task] = ranked_starts(self.grammarizer, s, self.fingertip(task.fingertip), s.environment,
                                               collides, top=SPREAD_CANDIDATES)[0]
        return self._learnt[task]

    def encode(self, task: Task) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(z_C, z_T, z_G) of the task with the latent agent's start pose."""
        self._need_weights()
        if task not in self._codes:
            self._codes[task] = encode_task(self.grammarizer, self.target(task.target), self.fingertip(task.fingertip),
                                            self.target(task.target).environment, self.latent_start(task))
        return self._codes[task]

    def latent_space(self, task: Task, screen: str = "first", spread: str = "matched",
                     penalty_on: str = "every", basis: str = "axes") -> LatentSpace:
        """The task's latent space (anchored; spread ``matched`` to the pose agent's or ``learnt`` from the
        head, :func:`learnt_spread`; head-screened per ``screen``, a key of :data:`SCREEN_BATCHES`, when the
        weights have a head; eq. (23)'s terms charged per ``penalty_on``, a key of :data:`PENALTY_ON`; the
        explorer's axes per ``basis``, a key of :data:`LATENT_BASES`), built once: anchoring costs ~0.4 s a
        task."""
        if spread not in SPREADS:
            raise InputError(f"unknown spread {spread!r}: choose one of {', '.join(SPREADS)}")
        check_basis(basis)
        if spread == "whitened":
            if basis == "axes":
                raise InputError("the whitened spread is set along the decoder's directions: use it with the "
                                 "decoder basis")
            space = self.latent_space(task, screen, "matched", penalty_on, basis)
            key = (task, screen, basis)
            if key not in self._whitened:
                self._whitened[key] = whitened_std(space.decode, space.z_c, space.basis, space.initial_std()[0])
            return replace(space, std=self._whitened[key])
        if (task, "none", spread) not in self._spaces:
            poses = self.ranked_starts(task) if spread == "learnt" else None
            self._spaces[(task, "none", spread)] = latent_space(self.grammarizer, *self.encode(task),
                                                                self.latent_start(task), screen="none",
                                                                spread_poses=poses, pose_like=spread == "pose-like")
        if (task, screen, spread) not in self._spaces:
            plain = self._spaces[(task, "none", spread)]
            self._spaces[(task, screen, spread)] = screened_space(self.grammarizer, plain, *self.encode(task)[1:],
                                                                  screen)
        space = with_penalty_on(self._spaces[(task, screen, spread)], penalty_on)
        if basis == "axes":
            return space
        if (task, screen, spread, basis) not in self._bases:
            self._bases[(task, screen, spread, basis)] = decoder_basis(space.decode, space.z_c)
        return replace(space, basis=self._bases[(task, screen, spread, basis)])

    def transferred_latent_space(self, before: Task, after: Task, space: LatentSpace, mean: np.ndarray,
                                 screen: str = "first", rebase: tuple[str, ...] = ()) -> tuple[LatentSpace, np.ndarray]:
        """Phase 2's latent space for agent ``latent-transfer``: (space, the policy mean to move to).

        When the part stays (a gripper change), the grasp the policy learned on it (its mean, decoded)
        is kept: the new pair is encoded with that pose, the space anchored on it, and the policy mean
        goes to the anchor (zero); the spread carries over. When the part changes, a grasp learned on
        the old part says little about the new one, so the new pair is re-encoded on its own learnt
        start with the policy carried over, as the ``latent`` agent does. The rule was chosen on the
        validation split (docs/grasp-aware.md, third version): keeping the grasp helped after gripper
        changes and hurt after target changes.

        A space with a basis (``latent-aligned``) keeps it with the policy, unless the change's kind
        (``"target"``, ``"gripper"``) is in ``rebase``: then the new space takes the decoder basis at its
        own anchor (:func:`decoder_basis`), the policy's spread stays with the direction of the same rank,
        and a carried mean is re-expressed so that it is the same perturbation of z_C.
        """
        kind = "target" if after.target != before.target else "gripper"
        if kind == "target":
            new = self.latent_space(after, screen, penalty_on=space.config.penalty_on)
            mean2 = np.asarray(mean, dtype=np.float64)
        else:
            learned = space.to_poses(np.asarray(mean, dtype=np.float64)[None]).poses[0]
            new, mean2 = self._anchored_on(after, learned, screen, space.config.penalty_on)
        if space.basis is None or kind not in rebase:
            return (new if new.basis is space.basis else replace(new, basis=space.basis)), mean2
        basis = decoder_basis(new.decode, new.z_c)
        return replace(new, basis=basis), basis.T @ space.delta(mean2[None])[0]

    def reanchored_latent_space(self, before: Task, after: Task, space: LatentSpace, mean: np.ndarray,
                                screen: str = "first") -> tuple[LatentSpace, np.ndarray]:
        """Phase 2's latent space for agent ``latent-reanchored``: (space, the policy mean to move to).

        The grasp the policy learned (its mean, decoded) is carried to the new task the way
        ``pose-reanchored`` carries its offset: relative to the task's top-down prior, i.e. moved with the
        part's centre of mass (the prior's rotation is the same for every part). The new pair is encoded
        with that pose, the space anchored on it, and the policy mean goes to the anchor (zero); the spread
        carries over. After a gripper change the part and its prior stay, so this is ``latent-transfer``.
        """
        learned = space.to_poses(np.asarray(mean, dtype=np.float64)[None]).poses[0].copy()
        learned[:3] += self.start_pose(after)[:3] - self.start_pose(before)[:3]
        new, mean2 = self._anchored_on(after, learned, screen, space.config.penalty_on)
        return replace(new, basis=space.basis), mean2

    def _anchored_on(self, task: Task, pose: np.ndarray, screen: str,
                     penalty_on: str = "every") -> tuple[LatentSpace, np.ndarray]:
        s = self.target(task.target)
        z_c, z_t, z_g = encode_task(self.grammarizer, s, self.fingertip(task.fingertip), s.environment, pose)
        new = with_penalty_on(latent_space(self.grammarizer, z_c, z_t, z_g, pose, screen=screen), penalty_on)
        return new, np.zeros(new.dim)

    def knn_prior_space(self, task: Task) -> ReanchoredPoseSpace:
        """The raw pose relative to the kNN grasp prior's mean, with its spread (``pose-knn-prior``;
        :mod:`grammargrasp.grasps.prior`): training grasps re-used without a latent space."""
        if self.grasps_path is None:
            raise InputError("agent pose-knn-prior needs a grasp dataset for its prior: pass --grasps GRASPS.h5")
        if self._prior is None:
            from .grasps.prior import build_prior

            self._prior = build_prior(self.grasps_path, self.targets_path)
        s = self.target(task.target)
        mean, std = self._prior.fit(s.voxels, s.physical)
        return ReanchoredPoseSpace(mean, std=std, name="pose-knn-prior")

    def learned_start_pose_space(self, task: Task) -> ReanchoredPoseSpace:
        """The pose agent re-anchored on the learnt start (``pose-learned-start``): the latent agent's start
        with the pose agent's search."""
        return ReanchoredPoseSpace(self.learnt_start(task), name="pose-learned-start")

    def pose_space(self, task: Task) -> PoseSpace:
        return PoseSpace(PoseSpaceConfig(start=tuple(float(v) for v in self.start_pose(task))))

    def reanchored_pose_space(self, task: Task) -> ReanchoredPoseSpace:
        return ReanchoredPoseSpace(self.start_pose(task))

    def presearch(self, task: Task, n: int, rng: np.random.Generator) -> float:
        """Success rate of ``n`` poses scattered around the prior pose: > 0 means the task is feasible."""
        outcomes = self.evaluator(task).evaluate(perturbed_poses(self.start_pose(task), n, rng))
        return float(np.mean([o.success for o in outcomes]))

    def close(self) -> None:
        for ev in self._scenes.values():
            ev.close()
        self._scenes.clear()

    def __enter__(self) -> TaskWorld:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def encode_task(grammarizer, sample: TargetSample, fingertip: Fingertip, environment: np.ndarray,
                p0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(z_C, z_T, z_G) of a target, fingertip and prior pose; a clear error if the weights' grid differs."""
    n_t, n_g = grammarizer.ae1.config.grid_n, grammarizer.ae2.config.grid_n
    if sample.voxels.shape[0] != n_t:
        raise InputError(f"the weights are for a {n_t}^3 target grid, the part is voxelized at "
                         f"{sample.voxels.shape[0]}^3: import it with --grid {n_t}")
    args = (sample.voxels[None].astype(np.uint8), sample.physical[None], np.asarray(environment)[None],
            fingertip.voxels(n_g)[None].astype(np.uint8), p0[None])
    z_c = np.asarray(grammarizer.encode(*args), dtype=np.float64)[0]
    z_t, z_g = (np.asarray(a, dtype=np.float64)[0] for a in grammarizer.encode_parts(*args))
    return z_c, z_t, z_g


SCREEN_OVERSAMPLE = 4
"""Candidates the screened latent agent draws per executed episode (the head keeps the best quarter)."""

SCREEN_BATCHES = {"first": 1, "every": None, "none": 0}
"""Screening modes of the latent agents: batches screened at the start of each phase (None = all)."""

SPREADS = ("matched", "learnt", "pose-like", "whitened")
"""The latent agent's initial spread: matched to the pose agent's in pose space (rotation against the
quaternion std the pose agent draws with), learnt from the head, or matched with the rotation measured
as the pose agent's own normalised draws spread (:func:`pose_agent_quaternion_spread`); or, with the
decoder basis only, ``whitened``: one pose-agent std along each pose-sensitive direction of the basis
(:func:`whitened_std`)."""

WHITEN_CLIP = 4.0
""":func:`whitened_std` never sets a direction's spread above this multiple of the matched std: the decoder
is far from linear beyond it, and a direction that barely moves the pose is not worth a wild step."""

START_PROPOSALS = 64
"""Grasp proposals on the part's exact mesh that the head ranks for the learnt start."""

def start_proposals(sample: TargetSample, n: int = START_PROPOSALS,
                    collides: Callable[[np.ndarray], np.ndarray] | None = None, seed: int = 0) -> np.ndarray:
    """(m, 7) grasp proposals for the learnt start, m <= n: the grasp dataset's antipodal and top-down
    samplers (:func:`grasps.sampler.propose` at its 5:3 mix, no random negatives) on the part's exact mesh,
    with ``collides`` screening each proposal's approach variants. Deterministic: one seed per call, so a
    pair always gets the same proposals."""
    from .grasps.sampler import SamplerConfig, propose

    cfg = SamplerConfig(mix=(0.5, 0.3, 0.0))
    poses, _ = propose(sample.mesh, sample.physical[PHYS_COM], n, np.random.default_rng(seed), cfg, collides=collides)
    return finalize_poses(np.asarray(poses, dtype=np.float64), PoseSpaceConfig().workspace)


def ranked_starts(grammarizer, sample: TargetSample, fingertip: Fingertip, environment: np.ndarray,
                  collides: Callable[[np.ndarray], np.ndarray] | None = None, proposals: int = START_PROPOSALS,
                  bank: bool = True, top: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(poses (m, 7), scores (m,)), m <= ``top``: the grasp head's best-scored start candidates for this pair,
    best first, none starting in collision; no episode is run.

    The candidates are :func:`start_proposals` (geometric grasp proposals on the exact mesh, the kind the
    head was trained to rank) followed by the head's bank of training grasps placed on the pair (offsets
    from their part's centre of mass added to this part's). Each is scored by the head on
    ``z_C = E(z_T, F_G, f_FC(pose))`` with the pair's true encodings; ``collides`` ((B, 7) poses -> (B,)
    bool, the simulator's start-collision check: geometry only, no physics step) removes those whose open
    hand starts inside the part or the table, which fail at once whatever the search does around them,
    and which the head cannot see on a 16^3 grid. If every candidate collides, the best one is returned.
    """
    n_t, n_g = grammarizer.ae1.config.grid_n, grammarizer.ae2.config.grid_n
    if sample.voxels.shape[0] != n_t:
        raise InputError(f"the weights are for a {n_t}^3 target grid, the part is voxelized at "
                         f"{sample.voxels.shape[0]}^3: import it with --grid {n_t}")
    tip = fingertip.voxels(n_g)[None].astype(np.uint8)
    pool = [start_proposals(sample, proposals, collides)] if proposals > 0 else []
    if bank:
        placed, _, _ = grammarizer.start_candidates(sample.voxels[None].astype(np.uint8), sample.physical[None],
                                                    np.asarray(environment)[None], tip)
        pool.append(finalize_poses(np.asarray(placed, dtype=np.float64), PoseSpaceConfig().workspace))
    pool = np.concatenate(pool)
    _, z_t, z_g = encode_task(grammarizer, sample, fingertip, environment, start_pose(sample))
    scores = np.asarray(grammarizer.pose_scores(z_t[None], z_g[None], pool), dtype=np.float64)
    order = np.argsort(-scores, kind="stable")  # best first, ties by pool order
    chosen = order[:top]
    if collides is not None:
        free: list[int] = []
        for start in range(0, len(order), 64):  # checked in blocks, best first
            block = order[start : start + 64]
            free += [int(i) for i, c in zip(block, collides(pool[block]), strict=True) if not c]
            if len(free) >= top:
                break
        chosen = np.array(free[:top] or order[:1], dtype=int)
    return pool[chosen], scores[chosen]


def learnt_start(grammarizer, sample: TargetSample, fingertip: Fingertip, environment: np.ndarray,
                 collides: Callable[[np.ndarray], np.ndarray] | None = None,
                 proposals: int = START_PROPOSALS, bank: bool = True) -> tuple[np.ndarray, float]:
    """(pose (7,), score): the grasp head's best-scored start candidate for this pair that does not start
    in collision (:func:`ranked_starts`); no episode is run."""
    poses, scores = ranked_starts(grammarizer, sample, fingertip, environment, collides, proposals, bank)
    return poses[0], float(scores[0])


SPREAD_CANDIDATES = 16
"""Start candidates (the head's best-scored, collision-free) whose z_C offsets set the learnt spread."""

SPREAD_RANGE = (0.25, 4.0)
"""The learnt spread per component is kept within these multiples of the matched spread."""


def learnt_spread(grammarizer, z_t: np.ndarray, z_g: np.ndarray, poses: np.ndarray, matched: float) -> np.ndarray:
    """(m_C,) per-component exploration std of agent ``latent-spread``, learnt from the head: the RMS offset
    in z_C (``E(z_T, F_G, f_FC(pose))``) of the pair's next-best start candidates ``poses[1:]`` from the best
    one ``poses[0]``, within :data:`SPREAD_RANGE` x ``matched``. Where the head sees several grasps as
    good, the search spreads along the latent directions that separate them; where they agree, it narrows.
    No episode is run; with fewer than two candidates it is ``matched`` everywhere."""
    if len(poses) < 2:
        return np.full(len(np.asarray(grammarizer.pose_codes(z_t[None], z_g[None], poses[:1]))[0]), matched)
    z = np.asarray(grammarizer.pose_codes(z_t[None], z_g[None], np.asarray(poses)), dtype=np.float64)  # (m, m_C)
    rms = np.sqrt(((z[1:] - z[0]) ** 2).mean(axis=0))
    return np.clip(rms, SPREAD_RANGE[0] * matched, SPREAD_RANGE[1] * matched)


def latent_space(grammarizer, z_c: np.ndarray, z_t: np.ndarray, z_g: np.ndarray, p0: np.ndarray,
                 screen: str = "first", spread_poses: np.ndarray | None = None, pose_like: bool = False) -> LatentSpace:
    """The latent agent's space: anchored to decode to p0, with exploration matched to the pose agent's
    (or, given ``spread_poses``, the :func:`learnt_spread` of those ranked start candidates, p0 first),
    and head-screened (:data:`SCREEN_OVERSAMPLE`, ``screen`` a key of :data:`SCREEN_BATCHES`) when the
    weights have a grasp head. ``pose_like``: the rotation is matched to the spread of the pose agent's
    own normalised draws at p0 (:func:`pose_agent_quaternion_spread`), not to the std it draws with."""
    z_c = pose_anchor(grammarizer, z_c, p0)
    decode, penalty = grammarizer_callables(grammarizer, z_t, z_g)
    matched = matched_latent_std(decode, z_c, quaternion_std=pose_agent_quaternion_spread(p0) if pose_like
                                 else PoseSpaceConfig().quaternion_std)
    std = None if spread_poses is None else learnt_spread(grammarizer, z_t, z_g, spread_poses, matched)
    space = LatentSpace(z_c=z_c, decode=decode, penalty=penalty, config=LatentSpaceConfig(std=matched), std=std)
    return screened_space(grammarizer, space, z_t, z_g, screen)


def check_basis(basis: str) -> None:
    """A clear error for a basis that is not a key of :data:`LATENT_BASES`."""
    if basis not in LATENT_BASES:
        raise InputError(f"unknown latent basis {basis!r}: choose one of {', '.join(LATENT_BASES)}")


def pose_jacobian(decode: Callable[[np.ndarray], np.ndarray], z_c: np.ndarray, step: float = 1e-2,
                  position_std: float = PoseSpaceConfig().position_std,
                  quaternion_std: float = PoseSpaceConfig().quaternion_std) -> np.ndarray:
    """(7, k) Jacobian of the decoded pose at ``z_c`` by central differences of ``step``, with the position
    in units of the pose agent's initial std ``position_std`` and the quaternion (on the hemisphere of the
    pose ``z_c`` decodes to) in units of ``quaternion_std``: one unit is one pose-agent std."""
    z = np.asarray(z_c, dtype=np.float64).reshape(-1)
    k = z.size
    eye = step * np.eye(k)
    p = np.asarray(decode(np.vstack([z[None] + eye, z[None] - eye, z[None]])), dtype=np.float64).reshape(2 * k + 1, 7)
    q = p[:, 3:] * np.where(p[:, 3:] @ p[-1, 3:] < 0, -1.0, 1.0)[:, None]  # one hemisphere: q and -q are one rotation
    scaled = np.concatenate([p[:, :3] / position_std, q / quaternion_std], axis=1)
    return (scaled[:k] - scaled[k:2 * k]).T / (2 * step)


def decoder_basis(decode: Callable[[np.ndarray], np.ndarray], z_c: np.ndarray, step: float = 1e-2) -> np.ndarray:
    """(k, k) orthonormal basis of z_C aligned with the decoded pose's sensitivity at the anchor ``z_c``.

    The columns are the right singular vectors of :func:`pose_jacobian` (each pose component in units of
    the pose agent's initial std), the most pose-sensitive direction first; the directions that leave the
    pose unchanged to first order come last. Each column's sign makes its largest-magnitude entry
    positive, so the basis is fixed by the decoder and the anchor alone. No episode is run.

    Why: the decoder mixes position and rotation in every latent coordinate, and at the learnt starts it
    turns the rotation several times faster along one direction than along another (docs/exploration.md,
    "The basis of the latent search"). A diagonal explorer over the latent axes can then narrow its spread
    only in all of them together, and the executed rotation stays spread after the position has converged.
    In this basis each coordinate moves one pose direction, so each can narrow on its own, as the pose
    agent's coordinates do.
    """
    jac = pose_jacobian(decode, z_c, step)
    k = jac.shape[1]
    basis = np.linalg.svd(jac, full_matrices=True)[2].T  # (k, k), columns by falling singular value
    sign = np.sign(basis[np.abs(basis).argmax(axis=0), np.arange(k)])
    return basis * np.where(sign == 0, 1.0, sign)[None, :]


def whitened_std(decode: Callable[[np.ndarray], np.ndarray], z_c: np.ndarray, basis: np.ndarray, matched: float,
                 clip: float = WHITEN_CLIP, step: float = 1e-2) -> np.ndarray:
    """(k,) per-coordinate initial std in ``basis`` that spreads the decoded pose one pose-agent std along
    each pose-sensitive direction (spread ``whitened``).

    With the columns' sensitivities ``s_i = |J b_i|`` (:func:`pose_jacobian`, one unit = one pose-agent
    std), coordinate i gets ``min(1 / s_i, clip * matched)``; coordinates that leave the pose unchanged to
    first order (``s_i`` under 5 % of the largest) keep ``matched``. In the decoder basis the columns are the
    Jacobian's right singular vectors, so to first order the decoded poses then spread exactly as the pose
    agent's draws do, in position and in rotation alike. The isotropic ``matched`` std stops where the most
    sensitive direction reaches one std, which leaves the position at about half the pose agent's spread
    (docs/grasp-aware.md, "Whitening the spread"). No episode is run.
    """
    jac = pose_jacobian(decode, z_c, step) @ np.asarray(basis, dtype=np.float64)
    sens = np.linalg.norm(jac, axis=0)
    std = np.full(sens.size, float(matched))
    live = sens > 0.05 * sens.max()
    std[live] = np.minimum(1.0 / sens[live], clip * matched)
    return std


def with_penalty_on(space: LatentSpace, penalty_on: str) -> LatentSpace:
    """``space`` with eq. (23)'s reconstruction terms charged per ``penalty_on`` (a key of :data:`PENALTY_ON`)."""
    if penalty_on not in PENALTY_ON:
        raise InputError(f"unknown penalty rule {penalty_on!r}: choose one of {', '.join(PENALTY_ON)}")
    if space.config.penalty_on == penalty_on:
        return space
    return replace(space, config=replace(space.config, penalty_on=penalty_on))


def screened_space(grammarizer, space: LatentSpace, z_t: np.ndarray, z_g: np.ndarray, screen: str) -> LatentSpace:
    """``space`` with the head's screen of the pair (z_t, z_g) per ``screen`` (first, every or none: the
    batches screened, :data:`SCREEN_BATCHES`); unchanged without a head or with ``none``."""
    if screen not in SCREEN_BATCHES:
        raise InputError(f"unknown screen {screen!r}: choose one of {', '.join(SCREEN_BATCHES)}")
    if not grammarizer.grasp_aware or SCREEN_BATCHES[screen] == 0:
        return space
    return replace(space, screen=grammarizer_screen(grammarizer, z_t, z_g), oversample=SCREEN_OVERSAMPLE,
                   screen_batches=SCREEN_BATCHES[screen])


def pose_anchor(grammarizer, z_c: np.ndarray, p0: np.ndarray, steps: int = 300, lr: float = 0.05) -> np.ndarray:
    """z_C moved so that it decodes to the prior pose p0: the paper's pose-integrity constraint.

    AE3 + AE2 reconstruct a pose with an error of millimetres and degrees, so the encoded z_C decodes
    near, not at, p0; without this the latent agent would start from a worse pose than the pose agent.
    Adam on delta minimises |r^ - r0|^2 / (1 cm)^2 + (1 - <q^, q0>^2) through the frozen decoders
    (deterministic: fixed steps, no noise). Returns the corrected anchor z_C + delta.
    """
    import torch

    z = torch.tensor(np.asarray(z_c, dtype=np.float32))[None]
    r0 = torch.tensor(np.asarray(p0[:3], dtype=np.float32))[None]
    q0 = torch.tensor(np.asarray(p0[3:], dtype=np.float32))[None]
    delta = torch.zeros_like(z, requires_grad=True)
    opt = Adam(delta, lr=lr)
    g = grammarizer
    for _ in range(steps):
        delta.grad = None
        _, z_g = g.ae3.split(g.ae3.decode(z + delta))
        pose = g.ae2.decode_pose(z_g)  # (1, 7), unit quaternion
        loss = ((pose[:, :3] - r0) ** 2).sum() / 1e-4 + (1 - (pose[:, 3:] * q0).sum() ** 2)
        loss.backward()
        opt.step()
    return (z + delta).detach().numpy()[0].astype(np.float64)


class Adam:
    """Adam on one CPU tensor, the arithmetic of ``torch.optim.Adam``'s single-tensor path (no weight decay,
    no amsgrad) op for op, so its steps are bit-identical to it (tested).

    Why not ``torch.optim.Adam``: constructing any ``torch.optim`` optimiser imports ``torch._dynamo`` and
    sympy, about 2 s and 800 modules, in every process that anchors a latent space (each ``adapt`` worker,
    each ``explore``), for a 300-step loop on one small tensor."""

    def __init__(self, param, lr: float, betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8) -> None:
        import torch

        self.param, self.lr, self.betas, self.eps, self.steps = param, lr, betas, eps, 0
        self.exp_avg, self.exp_avg_sq = torch.zeros_like(param), torch.zeros_like(param)

    def step(self) -> None:
        import torch

        beta1, beta2 = self.betas
        grad = self.param.grad
        self.steps += 1
        with torch.no_grad():
            self.exp_avg.lerp_(grad, 1 - beta1)
            self.exp_avg_sq.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)
            bias_correction1 = 1 - beta1 ** float(self.steps)
            bias_correction2_sqrt = (1 - beta2 ** float(self.steps)) ** 0.5
            denom = (self.exp_avg_sq.sqrt() / bias_correction2_sqrt).add_(self.eps)
            self.param.addcdiv_(self.exp_avg, denom, value=-(self.lr / bias_correction1))


def pose_agent_quaternion_spread(p0: np.ndarray, quaternion_std: float = PoseSpaceConfig().quaternion_std,
                                 draws: int = 64) -> float:
    """The rotation spread of the pose agent's initial policy at p0, in :func:`matched_latent_std`'s measure.

    The pose agent adds ``quaternion_std`` to each quaternion component and then normalises, which takes
    the radial part out: its executed quaternions spread less than ``quaternion_std`` per component
    (about 0.075 against 0.1 for a top-down grasp). Measured the same way as the latent agent's decoded
    draws (unit quaternions, one hemisphere, per-component std averaged), with fixed draws."""
    q0 = np.asarray(p0[3:], dtype=np.float64)
    q = q0[None] / np.linalg.norm(q0) + quaternion_std * np.random.default_rng(0).standard_normal((draws, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q *= np.sign(q @ q[0])[:, None]
    return float(q.std(axis=0).mean())


def matched_latent_std(decode: Callable[[np.ndarray], np.ndarray], z_c: np.ndarray,
                       position_std: float = PoseSpaceConfig().position_std,
                       quaternion_std: float = PoseSpaceConfig().quaternion_std, draws: int = 64) -> float:
    """The latent exploration std whose decoded poses spread no further than the pose agent's initial policy.

    Both agents must start with the same exploration in pose space, or the comparison measures their noise
    settings: with fixed normal draws E, find s such that the decoded poses of z_C + s E spread (std, mean
    over the components) ``position_std`` in position or ``quaternion_std`` in quaternion, whichever is
    reached first, by bisection on log s.
    """
    e = np.random.default_rng(0).standard_normal((draws, len(z_c)))

    def spread(s: float) -> float:
        p = np.asarray(decode(z_c[None] + s * e))
        q = p[:, 3:] * np.sign(p[:, 3:] @ p[0, 3:])[:, None]  # one hemisphere: q and -q are one rotation
        return max(p[:, :3].std(axis=0).mean() / position_std, q.std(axis=0).mean() / quaternion_std)

    lo, hi = 1e-3, 1e2
    if spread(hi) < 1:
        return hi
    for _ in range(30):
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if spread(mid) < 1 else (lo, mid)
    return float(np.sqrt(lo * hi))


def feasible_pairs(world: TaskWorld, kind: str, count: int, rng: np.random.Generator, targets: np.ndarray,
                   fingertips: np.ndarray, presearch: int = 24, max_tries: int | None = None,
                   progress: bool = False) -> list[ChangePair]:
    """``count`` change pairs of ``kind`` whose two tasks both have a grasp the pre-search found.

    ``targets`` and ``fingertips`` are the pools of sample and design indices to draw from (e.g. the
    autoencoders' test split, :func:`task_pools`). Gripper change: one target, two fingertip designs.
    Target change: one design, two targets. Tasks whose pre-search found no grasp are skipped (and
    counted in the log), never used.
    """
    if count <= 0:
        return []
    targets, fingertips = np.asarray(targets, dtype=np.int64), np.asarray(fingertips, dtype=np.int64)
    need_t, need_g = (1, 2) if kind == "gripper" else (2, 1)
    if len(targets) < need_t or len(fingertips) < need_g:
        raise InputError(f"a {kind} change needs {need_t} target(s) and {need_g} fingertip design(s); the pools "
                         f"hold {len(targets)} and {len(fingertips)}: use larger datasets or another --split")
    tries, pairs, seen, rejected = 0, [], set(), 0
    max_tries = max_tries or 20 * count
    feasible: dict[Task, bool] = {}

    def ok(task: Task) -> bool:
        if task not in feasible:
            feasible[task] = world.presearch(task, presearch, rng) > 0
        return feasible[task]

    from tqdm import tqdm

    bar = tqdm(total=count, desc=f"pre-search, {kind} pairs", unit="pair", disable=not progress)
    while len(pairs) < count and tries < max_tries:
        tries += 1
        bar.set_postfix(tried=tries, refresh=False)
        if kind == "gripper":
            t = int(rng.choice(targets))
            g1, g2 = (int(v) for v in rng.choice(fingertips, 2, replace=False))
            a, b = Task(t, g1), Task(t, g2)
        else:
            g = int(rng.choice(fingertips))
            t1, t2 = (int(v) for v in rng.choice(targets, 2, replace=False))
            a, b = Task(t1, g), Task(t2, g)
        if (a, b) in seen:
            continue
        seen.add((a, b))
        if ok(a) and ok(b):
            pairs.append(ChangePair(f"{kind}{len(pairs)}:T{a.target}G{a.fingertip}-T{b.target}G{b.fingertip}",
                                    kind, a, b))
            bar.update(1)
        else:
            rejected += 1
    bar.close()
    log.info("%s pairs: %d feasible of %d tried (%d rejected by the pre-search)", kind, len(pairs), tries, rejected)
    if len(pairs) < count:
        raise InputError(f"only {len(pairs)} of {count} {kind}-change pairs with feasible grasps were found in "
                         f"{tries} tries: use more targets/fingertips or fewer pairs")
    return pairs


AGENTS: dict[str, Callable[[TaskWorld], Callable[[Task], SearchSpace]]] = {
    "latent": lambda world: world.latent_space,
    "latent-screened": lambda world: lambda task: world.latent_space(task, screen="every"),
    "latent-no-screen": lambda world: lambda task: world.latent_space(task, screen="none"),
    "latent-transfer": lambda world: world.latent_space,
    "latent-reanchored": lambda world: world.latent_space,
    "latent-spread": lambda world: lambda task: world.latent_space(task, spread="learnt"),
    "latent-pose-like": lambda world: lambda task: world.latent_space(task, spread="pose-like"),
    "latent-gated": lambda world: lambda task: world.latent_space(task, penalty_on="success"),
    "latent-aligned": lambda world: lambda task: world.latent_space(task, penalty_on="success", basis="decoder"),
    "latent-aligned-carry": lambda world: lambda task: world.latent_space(task, penalty_on="success",
                                                                          basis="decoder"),
    "latent-aligned-rebased": lambda world: lambda task: world.latent_space(task, penalty_on="success",
                                                                            basis="decoder"),
    "latent-aligned-reopen": lambda world: lambda task: world.latent_space(task, penalty_on="success",
                                                                           basis="decoder"),
    "latent-whitened": lambda world: lambda task: world.latent_space(task, penalty_on="success", basis="decoder",
                                                                     spread="whitened"),
    "pose": lambda world: world.pose_space,
    "pose-reanchored": lambda world: world.reanchored_pose_space,
    "pose-learned-start": lambda world: world.learned_start_pose_space,
    "pose-knn-prior": lambda world: world.knn_prior_space,
}
"""Agents by name: ``AGENTS[name](world)`` is the agent's task -> search space. One entry adds an agent.

- ``latent``: PoWER over a perturbation of AE3's z_C, re-encoded (re-anchored) at a change; with
  grasp-aware weights from the learnt start, the first batch of each phase head-screened;
- ``latent-screened``: the same with every batch head-screened;
- ``latent-no-screen``: the same without the screen (the head used for the start only);
- ``latent-transfer``: ``latent``, except that after a gripper change its space is anchored on the
  grasp it learned on the (unchanged) part rather than on the new pair's learnt start
  (:meth:`TaskWorld.transferred_latent_space`);
- ``latent-reanchored``: ``latent-transfer``, except that after a target change too the learned grasp is
  carried over, moved with the part's centre of mass as ``pose-reanchored`` moves its offset, and the
  new pair's space anchored on it (:meth:`TaskWorld.reanchored_latent_space`);
- ``latent-spread``: ``latent-transfer`` whose initial spread is learnt from the head (:func:`learnt_spread`)
  rather than matched to the pose agent's: the one agent whose spread in pose space differs at the start;
- ``latent-pose-like``: ``latent-transfer`` whose initial spread matches the rotation the pose agent
  actually executes (:func:`pose_agent_quaternion_spread`) rather than the std it draws with;
- ``latent-gated``: ``latent-transfer`` whose eq. (23) reconstruction terms are charged only on episodes
  whose grasp held (``penalty_on="success"``), so that a run without a success yet keeps exploring
  instead of narrowing on its start (:data:`~grammargrasp.explore.base.PENALTY_ON`);
- ``latent-aligned``: ``latent-gated`` whose explorer adapts its spread along the decoder's pose-sensitive
  directions at the anchor (:func:`decoder_basis`) rather than along the latent axes, with the same initial
  spread. After a gripper change the policy keeps its basis. After a target change the new space takes
  the decoder basis at its own anchor, each direction keeping the spread of the direction of the same rank
  (chosen on the validation split, docs/grasp-aware.md, "Adapting the spread along the decoder's
  directions");
- ``latent-aligned-carry``: ``latent-aligned`` that keeps the phase-1 basis after either change;
- ``latent-aligned-rebased``: ``latent-aligned`` that takes the new anchor's basis after either change;
- ``latent-aligned-reopen``: ``latent-aligned`` whose PoWER sets its spread back to the initial one while no
  return is preferred (``PoWERConfig.reopen_without_signal``: no grasp has held in the phase yet), so a
  policy narrowed in phase 1 widens again after a change whose first grasps all fail;
- ``latent-whitened``: ``latent-aligned-reopen`` whose initial spread is one pose-agent std along each
  pose-sensitive direction of the decoder basis (:func:`whitened_std`) instead of one isotropic std that stops
  where the most sensitive direction reaches the pose agent's: its first poses spread as the pose agent's do,
  in position as well as rotation;
- ``pose``: the paper's baseline, the raw pose from the top-down prior, which keeps its absolute pose at a
  change;
- ``pose-reanchored``: the raw pose relative to the task's top-down prior; at a change its mean moves to
  the new prior pose plus the learned offset (the relative transfer the latent agent gets);
- ``pose-learned-start``: the raw pose relative to the learnt start (needs grasp-aware weights): a better
  start without a better search space;
- ``pose-knn-prior``: the raw pose relative to the mean of a kNN grasp prior (the successful training
  grasps of the 5 most similar training parts moved onto the part, :mod:`grammargrasp.grasps.prior`;
  needs ``--grasps``), with the prior's spread: training grasps re-used without a latent space.

Every agent gets the same budget, window, success rule, simulator and initial spread in pose space.
"""
DEFAULT_AGENTS = ("latent-aligned-reopen", "pose", "pose-reanchored", "pose-learned-start")
"""The agents of ``adapt`` without ``--agents``: the latent agent chosen on the validation split
(docs/grasp-aware.md, "Adapting the spread along the decoder's directions" and "Re-opening the spread") and
the three pose baselines of the issue."""

TRANSFERS: dict[str, Callable[[TaskWorld], Callable]] = {
    "latent-transfer": lambda world: world.transferred_latent_space,
    "latent-reanchored": lambda world: world.reanchored_latent_space,
    "latent-spread": lambda world: world.transferred_latent_space,
    "latent-pose-like": lambda world: world.transferred_latent_space,
    "latent-gated": lambda world: world.transferred_latent_space,
    "latent-aligned": lambda world: partial(world.transferred_latent_space, rebase=("target",)),
    "latent-aligned-carry": lambda world: world.transferred_latent_space,
    "latent-aligned-rebased": lambda world: partial(world.transferred_latent_space, rebase=("gripper", "target")),
    "latent-aligned-reopen": lambda world: partial(world.transferred_latent_space, rebase=("target",)),
    "latent-whitened": lambda world: partial(world.transferred_latent_space, rebase=("target",)),
}
"""Agents whose phase-2 space is built from what phase 1 learned (``Agent.space_after``), by name."""


POWER_OPTIONS: dict[str, dict] = {"latent-aligned-reopen": {"reopen_without_signal": True},
                                  "latent-whitened": {"reopen_without_signal": True}}
"""Agents whose PoWER differs from the registry's defaults, by name: the PoWERConfig fields they set."""


def make_agents(world: TaskWorld, names: tuple[str, ...] | list[str] = DEFAULT_AGENTS,
                explorer: str = "power") -> list[Agent]:
    """The named agents of :data:`AGENTS`, each with the same explorer (with :data:`POWER_OPTIONS` where the
    explorer is PoWER)."""
    from .explore import PoWERConfig

    unknown = [n for n in names if n not in AGENTS]
    if unknown or not names:
        raise InputError(f"unknown agent(s) {', '.join(unknown) or '(none given)'}: choose from {', '.join(AGENTS)}")

    def config(name: str) -> PoWERConfig | None:
        if name not in POWER_OPTIONS or not explorer.startswith("power"):
            return None
        return PoWERConfig(rule="paper" if explorer == "power_paper" else "episodic", **POWER_OPTIONS[name])

    return [Agent(n, AGENTS[n](world), explorer, explorer_config=config(n),
                  space_after=TRANSFERS[n](world) if n in TRANSFERS else None) for n in names]


# --- one part, one fingertip: what `grammargrasp explore` runs -----------------------------------

def min_width(mesh) -> float:
    """Smallest width of the part over the directions of its face normals and 2,000 more: the narrowest way
    the jaws could take it (a convex solid's least width lies along a face normal or between edges)."""
    n = 2000
    i = np.arange(n) + 0.5
    phi, cos_t = np.pi * (1 + 5**0.5) * i, 1 - i / n  # a Fibonacci half-sphere
    fib = np.stack([np.cos(phi) * np.sqrt(1 - cos_t**2), np.sin(phi) * np.sqrt(1 - cos_t**2), cos_t], 1)
    tri = mesh.vertices[mesh.faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals = normals[np.linalg.norm(normals, axis=1) > 0]
    normals = np.unique(np.round(normals / np.linalg.norm(normals, axis=1, keepdims=True), 6), axis=0)[:4000]
    d = np.vstack([fib, normals])
    proj = mesh.vertices @ d.T  # (V, D)
    return float((proj.max(0) - proj.min(0)).min())


def check_graspable(sample: TargetSample) -> None:
    """Refuse, before any search, a part that the Franka hand cannot open around in any direction."""
    w = min_width(sample.mesh)
    if w > HAND_OPENING:
        raise InputError(f"{sample.source}: the part is at least {w * 1000:.1f} mm wide in every direction; the "
                         f"Franka hand opens {HAND_OPENING * 1000:.0f} mm: no grasp exists")


@dataclass(frozen=True)
class ExploreResult:
    """What a single-part exploration found."""

    best_pose: np.ndarray
    """Pose of the highest-reward episode [x, y, z, qw, qx, qy, qz]."""
    best_outcome: dict
    """Its GraspOutcome, as a dict."""
    best_reward: float
    """Its grasp quality in [0, 1] (the best episode is the one of highest quality)."""
    episodes: int
    """Episodes run."""
    success_rate: float
    """Share of successful episodes."""
    reached_at: int | None
    """Episode at which eq. (28) first held; None if never."""
    wall_time_s: float
    """Wall time of the search."""




def explore_part(sample: TargetSample, fingertip: Fingertip, grammarizer, space: str = "latent",
                 explorer: str = "power", budget: int = 200, seed: int = 0, environment: Environment | None = None,
                 log_path: str | Path | None = None, resume: bool = False, backend: str = "serial",
                 workers: int = 1, stop=None, progress: bool = True,
                 penalty_on: str = DEFAULT_PENALTY_ON, basis: str = DEFAULT_LATENT_BASIS) -> ExploreResult:
    """Search grasps of one part with one fingertip; every episode runs in MuJoCo on the true geometry.
    ``penalty_on``: which episodes the latent space charges eq. (23)'s reconstruction terms on
    (:data:`PENALTY_ON`); ``basis``: the axes of the latent explorer (:data:`LATENT_BASES`,
    :func:`decoder_basis`); neither has an effect in the pose space."""
    from .explore import make_explorer, run

    if budget <= 0:
        raise InputError(f"--budget must be positive, got {budget}")
    check_graspable(sample)
    env = environment or Environment.from_vector(sample.environment)
    p0 = start_pose(sample)
    if space == "latent":
        if grammarizer is None:
            raise InputError("the latent space needs autoencoder weights (--weights)")
        if grammarizer.grasp_aware:  # the learnt start and the head's screen (module docstring)
            check = GraspEvaluator(SimTarget.from_sample(sample), fingertip, env,
                                   backend="serial")
            with check:
                p0 = learnt_start(grammarizer, sample, fingertip, env.vector, check.starts_in_collision)[0]
        check_basis(basis)
        search = with_penalty_on(latent_space(grammarizer, *encode_task(grammarizer, sample, fingertip,
                                                                         env.vector, p0), p0), penalty_on)
        if basis == "decoder":
            search = replace(search, basis=decoder_basis(search.decode, search.z_c))
    elif space == "pose":
        search = PoseSpace(PoseSpaceConfig(start=tuple(float(v) for v in p0)))
    else:
        raise InputError(f"unknown space {space!r}: use {' or '.join(PART_SPACES)}")
    target = SimTarget.from_sample(sample)
    seen: list[tuple[float, list, dict]] = []  # (quality, pose, outcome) of this process's episodes

    with GraspEvaluator(target, fingertip, env, backend=backend, workers=workers) as ev:
        def objective(poses: np.ndarray) -> list:
            outcomes = ev.evaluate(poses)
            seen.extend((o.quality, list(map(float, p)), o.to_dict()) for p, o in zip(poses, outcomes, strict=True))
            return outcomes

        kw = {} if stop is None else {"stop": stop}
        result = run(objective, search, make_explorer(explorer, search), budget, seed, log_path, resume=resume,
                     progress=progress, **kw)
    if log_path is not None:  # the log holds every episode, also those before a resume
        seen = [(e["outcome"]["quality"], e["pose"], e["outcome"]) for e in map(json.loads,
                Path(log_path).read_text().splitlines())]
    quality, pose, outcome = max(seen, key=lambda e: e[0])  # the first of the best
    return ExploreResult(best_pose=np.array(pose), best_outcome=outcome, best_reward=float(quality),
                         episodes=result.episodes, success_rate=float(np.mean(result.successes)) if result.successes
                         else 0.0, reached_at=result.reached_at, wall_time_s=result.wall_time_s)

