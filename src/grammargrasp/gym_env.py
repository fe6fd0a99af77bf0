"""``GraspEnv``: one grasp per episode as a Gymnasium environment, for agents from the RL ecosystem.

The task is the adaptation experiment's: a target sample and a fingertip design (each given, or drawn
from a dataset with the environment's seed at every reset). One step executes one grasp in MuJoCo on
the task's true geometry (:mod:`.sim`), and the episode ends (``terminated=True``). The reward is
eq. (23) (:mod:`.explore.reward`): the grasp quality in [0, 1] less the latent reconstruction terms.

Two modes, the two search spaces of the project's agents (``docs/api.md``):

- ``pose``, the raw-pose baseline. Action (6,) in [-1, 1]: a position offset ``a[:3] * position_range``
  (m, target frame) and a rotation vector ``a[3:] * (tilt_range, tilt_range, yaw_range)`` (rad, about the
  TCP's own axes, composed on the prior's rotation) from the task's prior pose, the top-down grasp through
  the centre of mass (:func:`.experiments.start_pose`); the zero action executes the prior. Observation:
  a Dict of the target's voxels, the fingertip's voxels, the physical vector, the environment vector and
  the prior pose. Both reconstruction terms are zero, so the reward is the quality.
- ``latent``, the latent agent's space (:func:`.experiments.latent_space`, unscreened: each step is one
  executed grasp). Action (m_C,) in [-1, 1]: a perturbation ``delta = a * latent_range * s`` of the
  anchor ``z_C``, with ``s`` the task's matched exploration std (the latent agent's initial spread); the
  pose is ``z_C + delta`` decoded through AE3 and AE2. Observation: the anchor ``z_C``.

The grasp itself is deterministic, so the same seed and actions give the same bytes.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError

try:
    import gymnasium as gym
    from gymnasium import spaces
except ImportError:  # an optional extra
    raise InputError("grammargrasp.GraspEnv needs Gymnasium: pip install 'grammargrasp[gym]'") from None

from .environment import _RANGES, Environment
from .explore import RewardConfig, SpaceSample, compute_rewards
from .fingertips import DEFAULT_GRID, Fingertip
from .io import TargetSample
from .targets import N_PHYSICAL, PHYS_COM

MODES = ("pose", "latent")
"""The action spaces: the raw pose about the prior, or a perturbation of z_C."""
ENV_ID = "grammargrasp/Grasp-v0"
"""Gymnasium id: ``gymnasium.make("grammargrasp.gym_env:grammargrasp/Grasp-v0", ...)``."""


@dataclass(frozen=True)
class GraspEnvConfig:
    """How actions map to grasps, the reward, and the rendering of :class:`GraspEnv`."""

    position_range: float = 0.02
    """Pose mode: the position offset at a = +-1, per axis, m."""
    tilt_range: float = math.pi / 6
    """Pose mode: the rotation about the TCP's x and y axes (tilting the approach) at a = +-1, rad."""
    yaw_range: float = math.pi / 2
    """Pose mode: the rotation about the approach (TCP z) axis at a = +-1, rad; with the jaws' 180-degree
    symmetry, +-90 degrees reaches every yaw."""
    latent_range: float = 2.0
    """Latent mode: the perturbation at a = +-1, per component, in units of the task's matched
    exploration std (the latent agent's initial spread)."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """The weights of eq. (23)."""
    max_tasks: int = 8
    """Tasks kept built (compiled scene; latent anchor) for later resets."""
    width: int = 640
    """Width of a rendered frame, pixels."""
    height: int = 480
    """Height of a rendered frame, pixels."""

    def __post_init__(self) -> None:
        for name in ("position_range", "tilt_range", "yaw_range", "latent_range"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise InputError(f"GraspEnvConfig.{name} must be a positive number, got {v!r}")
        for name in ("max_tasks", "width", "height"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) > 0):
                raise InputError(f"GraspEnvConfig.{name} must be a positive integer, got {getattr(self, name)!r}")


@dataclass
class _Task:
    """One built task: what every step and observation on it needs."""

    indices: tuple[int | None, int | None]
    """(target sample, fingertip design) dataset indices; None where the part or design was given."""
    scene: Any
    """The compiled :class:`~grammargrasp.sim.Scene`."""
    prior: np.ndarray
    """(7,) the pose the action is relative to (the latent anchor's pose in latent mode)."""
    space: Any
    """The search space turning parameters into executable poses and eq. (23) penalties."""
    observation: dict[str, np.ndarray] | np.ndarray
    """The observation (copied on every return)."""
    scale: float = 1.0
    """Latent mode: the perturbation at a = 1."""


class _Source:
    """A given target sample or fingertip design, or a dataset to draw them from."""

    def __init__(self, fixed: Any, path: str | Path | None, indices: Any, what: str) -> None:
        if (fixed is None) == (path is None):
            raise InputError(f"GraspEnv needs one {what} source: give {what}= or {what}s=, not both or neither")
        self.fixed, self.path, self.what = fixed, None if path is None else str(path), what
        self.pool = None
        if path is not None:
            from .dataset import open_dataset

            key = "samples/voxels" if what == "target" else "designs/voxels"
            with open_dataset(path, f"{what}s", (key,)) as f:
                n, self.grid = f[key].shape[0], int(f.attrs["grid_n"])
            pool = np.arange(n) if indices is None else np.asarray(indices, dtype=np.int64).reshape(-1)
            if pool.size == 0 or pool.min() < 0 or pool.max() >= n:
                raise InputError(f"{what}_indices must be non-empty and within the {n} entries of {path}")
            self.pool = pool
        elif indices is not None:
            raise InputError(f"{what}_indices need a dataset: pass {what}s=, or leave them out")

    def draw(self, rng: np.random.Generator, chosen: int | None) -> int | None:
        if self.pool is None:
            if chosen is not None:
                raise InputError(f"reset(options={{'{self.what}': ...}}) needs a {self.what} dataset")
            return None
        if chosen is None:
            return int(self.pool[rng.integers(len(self.pool))])
        if int(chosen) not in set(self.pool.tolist()):
            raise InputError(f"{self.what} index {chosen} is not in this environment's pool")
        return int(chosen)


class GraspEnv(gym.Env):
    """A one-step grasping environment on the MuJoCo simulator (see the module docstring).

    ``target``: a :class:`~grammargrasp.io.TargetSample` or ``DATASET.h5:INDEX``; or ``targets``: a target
    dataset, drawn from (``target_indices`` restricts the pool). Likewise ``fingertip`` (a
    :class:`~grammargrasp.fingertips.Fingertip`, a family name or ``DATASET.h5:INDEX``; default ``flat``
    when no ``fingertips`` dataset is given) or ``fingertips``. ``reset(options={"target": i,
    "fingertip": j})`` picks dataset indices instead of drawing them. ``weights`` (latent mode): a loaded
    Grammarizer, a checkpoint path or a shipped name (default: the shipped every-size weights).
    ``environment``: the ambient conditions of every grasp (default: each target sample's own).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, target: TargetSample | str | None = None, fingertip: Fingertip | str | None = None, *,
                 targets: str | Path | None = None, fingertips: str | Path | None = None,
                 target_indices: Any = None, fingertip_indices: Any = None, mode: str = "pose",
                 weights: Any = None, environment: Environment | None = None,
                 config: GraspEnvConfig | None = None, render_mode: str | None = None) -> None:
        if mode not in MODES:
            raise InputError(f"GraspEnv mode {mode!r}: choose one of {', '.join(MODES)}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise InputError(f"GraspEnv render_mode {render_mode!r}: use None or 'rgb_array'")
        if environment is not None and not isinstance(environment, Environment):
            raise InputError(f"GraspEnv environment must be an Environment, got {type(environment).__name__}")
        self.mode, self.render_mode, self.environment = mode, render_mode, environment
        self.config = config or GraspEnvConfig()
        self.grammarizer = _grammarizer(weights) if mode == "latent" else None
        grid = 16 if self.grammarizer is None else self.grammarizer.ae1.config.grid_n
        if fingertip is None and fingertips is None:
            fingertip = "flat"
        self._targets = _Source(_target(target, grid), targets, target_indices, "target")
        self._tips = _Source(_fingertip(fingertip), fingertips, fingertip_indices, "fingertip")
        n_t = self._targets.fixed.voxels.shape[0] if self._targets.fixed is not None else self._targets.grid
        if self.grammarizer is not None and n_t != grid:
            raise InputError(f"the weights are for a {grid}^3 target grid, the targets are {n_t}^3: use "
                             "matching weights or data")
        self._tip_grid = DEFAULT_GRID if self._tips.fixed is not None else self._tips.grid
        if self.grammarizer is not None:
            self._tip_grid = self.grammarizer.ae2.config.grid_n
            m = self.grammarizer.latent
            self.observation_space = spaces.Box(-np.inf, np.inf, (m,), np.float32)
            self.action_space = spaces.Box(-1.0, 1.0, (m,), np.float32)
        else:
            lo_env, hi_env = (np.array(v, dtype=np.float32) for v in zip(*(_RANGES[k] for k in (
                "relative_humidity", "temperature", "irradiance")), strict=True))
            lo_phys = np.zeros(N_PHYSICAL, dtype=np.float32)  # mass, moments and mu are >= 0
            lo_phys[PHYS_COM] = -np.inf
            self.observation_space = spaces.Dict({
                "target_voxels": spaces.MultiBinary([n_t] * 3),
                "fingertip_voxels": spaces.MultiBinary([self._tip_grid] * 3),
                "physical": spaces.Box(lo_phys, np.inf, (N_PHYSICAL,), np.float32),
                "environment": spaces.Box(lo_env, hi_env, (3,), np.float32),
                "prior_pose": spaces.Box(-1.0, 1.0, (7,), np.float32),
            })
            self.action_space = spaces.Box(-1.0, 1.0, (6,), np.float32)
        self._built: OrderedDict[tuple, _Task] = OrderedDict()
        self._task: _Task | None = None
        self._done = True
        self._shown: tuple[str, Any] | None = None  # ("pose", pose) or ("state", recorded state)

    # --- the task ---------------------------------------------------------------------------------

    def _build(self, ti: int | None, gi: int | None) -> _Task:
        from .experiments import encode_task, latent_space, learnt_start, start_pose
        from .explore import ReanchoredPoseSpace
        from .fingertips import load_fingertip
        from .io import read_target
        from .sim import Scene, SimTarget
        from .sim.episode import start_collides, validate_pose

        sample = self._targets.fixed if ti is None else read_target(self._targets.path, ti)
        tip = self._tips.fixed if gi is None else load_fingertip(self._tips.path, gi)
        env = self.environment or Environment.from_vector(sample.environment)
        scene = Scene(SimTarget.from_sample(sample, name=sample.source), tip, env)
        prior = start_pose(sample)
        g = self.grammarizer
        if g is None:
            obs = {"target_voxels": sample.voxels.astype(np.int8), "fingertip_voxels":
                   tip.voxels(self._tip_grid).astype(np.int8), "physical": sample.physical.astype(np.float32),
                   "environment": env.vector.astype(np.float32), "prior_pose": prior.astype(np.float32)}
            return _Task((ti, gi), scene, prior, ReanchoredPoseSpace(prior), obs)
        if g.grasp_aware:  # the latent agent's learnt start, skipping starts inside the part or the table
            cfg = scene.config

            def collides(poses: np.ndarray) -> np.ndarray:
                return np.array([start_collides(scene, validate_pose(p, cfg.workspace, cfg.quat_tolerance))
                                 for p in poses], dtype=bool)

            prior = learnt_start(g, sample, tip, env.vector, collides)[0]
        space = latent_space(g, *encode_task(g, sample, tip, env.vector, prior), prior, screen="none")
        return _Task((ti, gi), scene, prior, space, space.z_c.astype(np.float32),
                     scale=self.config.latent_range * space.config.std)

    def _get(self, ti: int | None, gi: int | None) -> _Task:
        key = (ti, gi)
        if key in self._built:
            self._built.move_to_end(key)
        else:
            while len(self._built) >= self.config.max_tasks:
                self._built.popitem(last=False)
            self._built[key] = self._build(ti, gi)
        return self._built[key]

    def _observation(self) -> dict[str, np.ndarray] | np.ndarray:
        obs = self._task.observation
        return {k: v.copy() for k, v in obs.items()} if isinstance(obs, dict) else obs.copy()

    def _info(self) -> dict[str, Any]:
        ti, gi = self._task.indices
        return {"target_index": ti, "fingertip_index": gi, "prior_pose": self._task.prior.tolist()}

    # --- the Gymnasium API ------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Pick the task (drawn with the seeded generator, or ``options`` target / fingertip indices)."""
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - {"target", "fingertip"})
        if unknown:
            raise InputError(f"unknown reset option(s) {', '.join(unknown)}: use target and fingertip")
        ti = self._targets.draw(self.np_random, options.get("target"))
        gi = self._tips.draw(self.np_random, options.get("fingertip"))
        self._task, self._done = self._get(ti, gi), False
        self._shown = ("pose", self._task.prior)
        return self._observation(), self._info()

    def step(self, action):
        """Execute one grasp; the episode ends with it."""
        if self._task is None or self._done:
            raise InputError("GraspEnv.step: call reset() first (one grasp per episode)")
        a = self._action(action)
        task = self._task
        params = a * task.scale if self.mode == "latent" else _pose_offset(a, self.config)
        sample: SpaceSample = task.space.to_poses(params[None])
        pose = sample.poses[0]
        if self.render_mode == "rgb_array":  # keep the states for render(), at no extra episode
            from .sim.render import picture_state, record_episode

            outcome, states = record_episode(task.scene, pose)
            self._shown = ("state", picture_state(states))
        else:
            from .sim import run_episode

            outcome = run_episode(task.scene, pose)
        rewards = compute_rewards([outcome], sample, self.config.reward)
        self._done = True
        o = {k: v for k, v in outcome.to_dict().items() if k != "wall_time_s"}  # same seed, same info
        info = {**self._info(), "pose": pose.tolist(), "success": bool(outcome.success), "outcome": o,
                "reward_parts": rewards.parts(0)}
        return self._observation(), float(rewards.total[0]), True, False, info

    def _action(self, action) -> np.ndarray:
        try:
            a = np.asarray(action, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise InputError(f"GraspEnv action must be {self.action_space.shape[0]} numbers") from None
        if a.shape != self.action_space.shape:
            raise InputError(f"GraspEnv action must have shape {self.action_space.shape}, got {a.shape}")
        if not np.isfinite(a).all() or np.abs(a).max() > 1 + 1e-6:
            raise InputError(f"GraspEnv action must be finite and within [-1, 1], got max |a| = "
                             f"{np.abs(a).max():.4g}: clip it (np.clip(a, -1, 1))")
        return np.clip(a, -1.0, 1.0)

    def render(self) -> np.ndarray | None:
        """rgb_array: (height, width, 3) uint8, the last grasp at the end of its hold (after a step) or the
        open hand at the prior pose (after a reset). None without a render mode."""
        if self.render_mode is None:
            return None
        if self._task is None:
            raise InputError("GraspEnv.render: call reset() first")
        from .sim.render import placed_state, render_states

        kind, what = self._shown
        state = placed_state(self._task.scene, what) if kind == "pose" else what
        return render_states(self._task.scene, [state], self.config.width, self.config.height)[0]

    def close(self) -> None:
        self._built.clear()
        self._task = None


def _pose_offset(a: np.ndarray, config: GraspEnvConfig) -> np.ndarray:
    """(6,) action -> (7,) ReanchoredPoseSpace parameters [dr, q_rel]: the rotation vector as a quaternion."""
    w = a[3:] * np.array([config.tilt_range, config.tilt_range, config.yaw_range])
    angle = float(np.linalg.norm(w))
    axis = w / angle if angle > 0 else np.zeros(3)
    return np.concatenate([a[:3] * config.position_range, [math.cos(angle / 2)], math.sin(angle / 2) * axis])


def _grammarizer(weights: Any):
    if hasattr(weights, "encode") and hasattr(weights, "ae3"):  # already loaded
        return weights
    from . import weights as shipped

    return shipped.load(weights)[0]


def _target(target: TargetSample | str | None, grid: int) -> TargetSample | None:
    if target is None or isinstance(target, TargetSample):
        return target
    if isinstance(target, str | Path):
        from .userparts import resolve_target

        return resolve_target(str(target), grid=grid)
    raise InputError(f"GraspEnv target must be a TargetSample or DATASET.h5:INDEX, got {type(target).__name__}")


def _fingertip(fingertip: Fingertip | str | None) -> Fingertip | None:
    if fingertip is None or isinstance(fingertip, Fingertip):
        return fingertip
    if isinstance(fingertip, str):
        from .fingertips import resolve_fingertip

        return resolve_fingertip(fingertip)
    raise InputError(f"GraspEnv fingertip must be a Fingertip, a family name or DATASET.h5:INDEX, got "
                     f"{type(fingertip).__name__}")


if ENV_ID not in gym.registry:
    gym.register(ENV_ID, entry_point=f"{__name__}:GraspEnv")  # no TimeLimit: every episode terminates at once
