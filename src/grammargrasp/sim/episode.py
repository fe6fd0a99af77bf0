"""One grasp episode: approach, close, lift, shake, hold, then decay the grip until the part slips.

Phases (world frame, defaults of :class:`EpisodeConfig`; docs/simulator.md):
pre-grasp 5 cm back along the approach axis -> minimum-jerk approach (0.15 s) -> close at 70 N per
pad (0.25 s) -> minimum-jerk lift of 10 cm (0.4 s) -> shake 10 mm peak-to-peak at 5 Hz along
(1, 1, 1)/sqrt(3), 2 cycles -> hold 0.1 s (success is judged here) -> exponential grip decay from
70 N to 0.2 N over at most 1.2 s, stopped once the part has slid 2 mm; the least holding force is the
force at which the part started to move (speed in the hand above 5 mm/s).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Iterator, Sequence

import mujoco
import numpy as np

from ..environment import Environment
from ..errors import InputError
from . import outcome as oc
from .hand import FINGER_STROKE
from .outcome import GraspOutcome, make_outcome
from .scene import Scene

log = logging.getLogger(__name__)

Recorder = Callable[[str, Scene], None]
"""Called after every physics step with the phase name and the scene (for rendering)."""


def validate_pose(pose: object, config_workspace: float, quat_tolerance: float) -> np.ndarray:
    """(7,) ``[x, y, z, qw, qx, qy, qz]`` with a unit, w >= 0 quaternion; InputError if unusable."""
    try:
        p = np.array(pose, dtype=np.float64).reshape(-1)  # a copy: never write into the caller's pose
    except (TypeError, ValueError):
        raise InputError(f"pose must be 7 numbers [x, y, z, qw, qx, qy, qz], got {pose!r}") from None
    if p.shape != (7,):
        raise InputError(f"pose must be 7 numbers [x, y, z, qw, qx, qy, qz], got {p.size}")
    if not np.isfinite(p).all():
        raise InputError(f"pose has NaN or infinite entries: {p.tolist()}")
    if np.abs(p[:3]).max() > config_workspace:
        raise InputError(f"pose position {p[:3].round(4).tolist()} m is outside the workspace "
                         f"(|x|, |y|, |z| <= {config_workspace} m about the target frame)")
    norm = float(np.linalg.norm(p[3:]))
    if abs(norm - 1.0) > quat_tolerance:
        raise InputError(f"pose quaternion has norm {norm:.4g}; give a unit quaternion (w, x, y, z)")
    q = p[3:] / norm
    p[3:] = -q if q[0] < 0 else q
    return p


def _rotmat(q: np.ndarray) -> np.ndarray:
    m = np.empty(9)
    mujoco.mju_quat2Mat(m, q)
    return m.reshape(3, 3)


def _min_jerk(n: int) -> np.ndarray:
    t = np.arange(1, n + 1) / n
    return t**3 * (10 - 15 * t + 6 * t * t)


def _relative(hand: np.ndarray, part: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Part pose in the hand frame from (7,) hand and part qpos rows: (position, quaternion)."""
    r = _rotmat(hand[3:7])
    pos = r.T @ (part[:3] - hand[:3])
    inv, q = np.empty(4), np.empty(4)
    mujoco.mju_negQuat(inv, hand[3:7])
    mujoco.mju_mulQuat(q, inv, part[3:7])
    return pos, q


def _angle_deg(q1: np.ndarray, q2: np.ndarray) -> float:
    c = abs(float(np.dot(q1, q2))) / (np.linalg.norm(q1) * np.linalg.norm(q2))
    return math.degrees(2.0 * math.acos(min(c, 1.0)))


class _Unstable(Exception):
    pass


class _Stepper:
    """Steps the scene, checking stability and penetration every ``check_every`` steps."""

    def __init__(self, scene: Scene, recorder: Recorder | None) -> None:
        self.scene, self.recorder = scene, recorder
        self.m, self.d = scene.model, scene.data
        self.cfg = scene.config
        self.steps = 0
        self.peak_pen = 0.0

    def check(self) -> None:
        d = self.d
        speed = float(np.abs(d.qvel).max())
        if not (speed <= self.cfg.max_speed and np.isfinite(d.qpos).all()):  # NaN fails the comparison
            raise _Unstable(f"speed {speed:.3g} (limit {self.cfg.max_speed}) or a non-finite state")
        if d.warning.number.any():  # MuJoCo warns (and resets the state) when the physics diverges
            raise _Unstable("MuJoCo warning")
        pen = self.scene.hand_part_penetration()
        self.peak_pen = max(self.peak_pen, pen)
        if pen > self.cfg.max_penetration:
            raise _Unstable(f"hand-part penetration {pen * 1e3:.1f} mm (tunnelling)")

    def chunks(self, phase: str, n: int, force: float | np.ndarray, path: np.ndarray | None = None,
               log_qpos: np.ndarray | None = None) -> Iterator[int]:
        """Advance ``n`` steps, yielding the steps done after each stability check (every ``check_every``
        steps and after the last); ``path`` (n, 3) mocap positions, ``force`` scalar or (n,) per pad."""
        m, d, every, rec = self.m, self.d, self.cfg.check_every, self.recorder
        mocap, ctrl, qpos = d.mocap_pos[0], d.ctrl, d.qpos
        step = mujoco.mj_step
        if path is None and log_qpos is None and rec is None and np.ndim(force) == 0:
            ctrl[:] = force  # constant inputs: let MuJoCo take the steps in C, a check at a time
            done = 0
            while done < n:
                chunk = min(every, n - done)
                step(m, d, chunk)
                done += chunk
                self.steps += chunk
                self.check()
                yield done
            return
        varying = np.ndim(force) > 0
        forces = np.broadcast_to(np.asarray(force, dtype=np.float64), (n,)).tolist()
        ctrl[:] = forces[0]
        for k in range(n):
            if path is not None:
                mocap[:] = path[k]
            if varying:
                ctrl[0] = ctrl[1] = forces[k]
            step(m, d)
            if log_qpos is not None:
                log_qpos[k] = qpos
            if rec is not None:
                rec(phase, self.scene)
            if (k + 1) % every == 0 or k == n - 1:
                self.steps += (k % every) + 1
                self.check()
                yield k + 1

    def run(self, phase: str, n: int, force: float | np.ndarray, path: np.ndarray | None = None,
            log_qpos: np.ndarray | None = None, stop: Callable[[int], bool] | None = None) -> int:
        """Advance ``n`` steps (:meth:`chunks`), or fewer if ``stop(index of the last step)`` is true at a check."""
        done = 0
        for done in self.chunks(phase, n, force, path, log_qpos):
            if stop is not None and stop(done - 1):
                break
        return done


class Episode:
    """One grasp episode in two parts: :meth:`hold` runs it to the success judgement (the end of the hold),
    then :meth:`decay` advances the grip decay a check (``check_every`` steps) at a time, so that several
    held episodes can decay side by side and one whose force can no longer matter can stop
    (:func:`decay_to_largest`). :func:`run_episode` runs both parts in full: the same steps either way."""

    def __init__(self, scene: Scene, pose: object, environment: Environment | None = None,
                 rng: np.random.Generator | None = None, recorder: Recorder | None = None) -> None:
        cfg = scene.config
        p = validate_pose(pose, cfg.workspace, cfg.quat_tolerance)
        if environment is not None and environment != scene.environment:
            scene.apply_environment(environment)
        if cfg.pose_noise > 0:
            if rng is None:
                raise InputError("EpisodeConfig.pose_noise > 0 needs a numpy Generator (rng)")
            p[:3] += rng.normal(0.0, cfg.pose_noise, 3)
        self.scene, self.pose = scene, p
        self.t0 = time.perf_counter()
        self.stepper = _Stepper(scene, recorder)
        self.result: dict = dict(success=False, lifted_height_m=0.0, slip_mm=0.0, rotation_deg=0.0,
                                 least_holding_force_N=None, failure_reason="", unstable=False)
        self.ramp: _Ramp | None = None

    def _guarded(self, part: Callable[[], None]) -> None:
        try:
            part()
        except _Unstable as exc:
            log.debug("episode unstable at step %d: %s", self.stepper.steps, exc)
            self.result["unstable"] = True
        except mujoco.FatalError as exc:  # defensive: a MuJoCo error must not crash a batch
            log.warning("MuJoCo error during an episode: %s", exc)
            self.result["unstable"] = True
        if self.result["unstable"]:
            self.ramp = None

    def hold(self) -> bool:
        """Approach, close, lift, shake and hold; True if the part was held (the grip decay comes next)."""
        def to_hold() -> None:
            _episode(self.scene, self.pose, self.stepper, self.result)
            if self.result["success"]:
                self.ramp = _Ramp(self.scene, self.stepper)

        self._guarded(to_hold)
        return self.ramp is not None

    def decay(self) -> bool:
        """Advance the grip decay by one check; False once it has ended (the part slid ``slip_stop``, the
        force reached its floor, or the physics went unstable, which makes the episode a failure)."""
        ramp = self.ramp
        if ramp is None or ramp.ended:
            return False
        self._guarded(ramp.advance)
        return self.ramp is not None and not self.ramp.ended

    @property
    def unstable(self) -> bool:
        return bool(self.result["unstable"])

    def holding_force(self) -> float | None:
        """The least holding force once it is known (the slide has begun, or the decay has ended), else None."""
        return None if self.ramp is None else self.ramp.value()

    def holding_force_bound(self) -> float:
        """The largest least holding force this episode's decay can still give (:meth:`_Ramp.bound`)."""
        if self.ramp is None:
            raise ValueError("no grip decay: the part was not held")
        return self.ramp.bound()

    def outcome(self) -> GraspOutcome:
        """The outcome so far: after a decay stopped early, success as judged at the hold with no least
        holding force (``least_holding_force_N`` None)."""
        if self.ramp is not None:
            self.result["least_holding_force_N"] = self.ramp.value()
        cfg = self.scene.config
        return make_outcome(cfg, peak_penetration_mm=self.stepper.peak_pen * 1e3, n_steps=self.stepper.steps,
                            wall_time_s=time.perf_counter() - self.t0, **self.result)


def run_episode(scene: Scene, pose: object, environment: Environment | None = None,
                rng: np.random.Generator | None = None, recorder: Recorder | None = None) -> GraspOutcome:
    """Execute one grasp at ``pose`` (TCP in the target frame) and score it. Never raises on physics."""
    episode = Episode(scene, pose, environment, rng, recorder)
    if episode.hold():
        while episode.decay():
            pass
    return episode.outcome()


def decay_to_largest(episodes: Sequence[Episode]) -> tuple[float, dict[int, float]]:
    """Decay held episodes side by side, a check at a time, until the largest of their least holding
    forces is known; -> (that force, {index: bound} for the episodes stopped before their own was known).

    The decays share one force schedule, so the first part to slide sets the largest force; an episode
    whose :meth:`Episode.holding_force_bound` is at most the largest force known so far stops there, as
    does one whose own force is known (its slide has begun). An episode that goes unstable is a failure,
    and the largest force is then the grip force (every other decay stops). Each episode takes exactly
    the steps it would in :func:`run_episode` until it stops; the one thing a stopped decay cannot show
    is a later instability (which in a full episode would turn the hold into a failure): none was seen in
    the 21,947 full decays of the grasp dataset (docs/design.md, "Decays that stop once they cannot matter")."""
    for e in episodes:
        if e.ramp is None:
            raise ValueError("decay_to_largest takes held episodes (Episode.hold() was True)")
    if len({id(e.scene) for e in episodes}) < len(episodes):
        raise ValueError("decay_to_largest: each episode needs its own scene (one MuJoCo state each)")
    grip = episodes[0].scene.config.grip_force if episodes else 0.0
    active = dict(enumerate(episodes))
    largest = -math.inf
    stopped: dict[int, float] = {}
    while active:
        for e in active.values():
            e.decay()
        for i, e in list(active.items()):
            if e.unstable:
                largest = grip
                del active[i]
            elif (f := e.holding_force()) is not None:
                largest = max(largest, f)
                del active[i]
        for i, e in list(active.items()):
            if (bound := e.holding_force_bound()) <= largest:
                stopped[i] = bound
                del active[i]
    return largest, stopped


def start_collides(scene: Scene, pose: np.ndarray) -> bool:
    """True if the open hand at ``pose`` (a validated 7-vector) or at its pre-grasp point penetrates the
    part or the table beyond the tolerance: the episode would fail at once as start_in_collision. Leaves
    the scene reset at the pre-grasp point (the episode's start). No physics step is taken."""
    cfg = scene.config
    grasp = np.array([0.0, 0.0, scene.rest_height]) + pose[:3]
    pre = grasp - cfg.pregrasp_distance * _rotmat(pose[3:])[:, 2]
    for where in (grasp, pre):
        scene.reset(where, pose[3:])
        hand_part, hand_table, _ = scene.penetrations()
        if max(hand_part, hand_table) > cfg.collision_tolerance:
            return True
    return False


def _episode(scene: Scene, p: np.ndarray, st: _Stepper, out: dict) -> None:
    cfg, d = scene.config, scene.data
    grasp, quat = np.array([0.0, 0.0, scene.rest_height]) + p[:3], p[3:]
    pre = grasp - cfg.pregrasp_distance * _rotmat(quat)[:, 2]
    if start_collides(scene, p):  # open fingers; the scene is left at the pre-grasp point, the start
        out["failure_reason"] = oc.START_COLLISION
        return
    com0 = d.xipos[scene.part_body].copy()
    hq, pq = scene.hand_qadr, scene.part_qadr
    # approach and close
    n = cfg.steps(cfg.approach_time)
    st.run("approach", n, 0.0, pre + _min_jerk(n)[:, None] * (grasp - pre))
    st.run("close", cfg.steps(cfg.close_time), cfg.grip_force)
    left, right = scene.fingers_touching_part()
    if not (left and right) or d.qpos[scene.finger_qadr].min() < 0.02 * FINGER_STROKE:
        out["failure_reason"] = oc.MISSED
        return
    rel0 = _relative(d.qpos[hq : hq + 7], d.qpos[pq : pq + 7])
    # lift, shake, hold
    n = cfg.steps(cfg.lift_time)
    lift = grasp + _min_jerk(n)[:, None] * np.array([0.0, 0.0, cfg.lift_height])
    st.run("lift", n, cfg.grip_force, lift)

    def rise() -> float:  # centre-of-mass height gained (xipos is from the last forward pass)
        return float(d.xipos[scene.part_body, 2] - com0[2])

    if rise() < 0.5 * cfg.lift_height:
        out.update(failure_reason=oc.NOT_LIFTED, lifted_height_m=rise())
        return
    if cfg.shake_cycles > 0 and cfg.shake_frequency > 0:
        n = cfg.steps(cfg.shake_cycles / cfg.shake_frequency)
        t = np.arange(1, n + 1) * cfg.timestep
        s = 0.5 * cfg.shake_amplitude * (1.0 - np.cos(2 * np.pi * cfg.shake_frequency * t))
        st.run("shake", n, cfg.grip_force, lift[-1] + s[:, None] * (np.ones(3) / math.sqrt(3.0)))
    st.run("hold", cfg.steps(cfg.hold_time), cfg.grip_force)
    rel1 = _relative(d.qpos[hq : hq + 7], d.qpos[pq : pq + 7])
    slip = float(np.linalg.norm(rel1[0] - rel0[0]))
    out.update(lifted_height_m=rise(), slip_mm=slip * 1e3, rotation_deg=_angle_deg(rel0[1], rel1[1]))
    left, right = scene.fingers_touching_part()
    if not (left and right) or slip > cfg.held_slip:
        out["failure_reason"] = oc.DROPPED
        return
    if rise() < cfg.lifted_fraction * cfg.lift_height:
        out["failure_reason"] = oc.NOT_LIFTED
        return
    out["success"] = True  # the grip decay (_Ramp) measures the least holding force


class _Ramp:
    """The grip decay of a held episode: exponential from the grip force to the force floor over
    ``ramp_time``, stopped once the part has slid ``slip_stop``; its value, the least holding force, is the
    force at which the part started to move in the hand (speed above ``slip_speed``), walked back to where
    its speed was still below a tenth of that."""

    W = 5
    """Steps over which the speed in the hand is taken."""

    def __init__(self, scene: Scene, st: _Stepper) -> None:
        cfg, d = scene.config, scene.data
        self.scene, self.cfg = scene, cfg
        self.n = n = cfg.steps(cfg.ramp_time)
        self.forces = cfg.grip_force * (cfg.force_floor / cfg.grip_force) ** (np.arange(n) / (n - 1))
        self.qlog = np.empty((n, scene.model.nq))
        self.hq, self.pq = scene.hand_qadr, scene.part_qadr
        self.ref = _relative(d.qpos[self.hq : self.hq + 7], d.qpos[self.pq : self.pq + 7])[0]
        self._chunks = st.chunks("ramp", n, self.forces, None, self.qlog)
        self.done = 0
        self.ended = False
        self._dist = np.empty(n)  # distance slid in the hand, row by row (filled up to _known)
        self._known = 0

    def _slid(self) -> bool:  # from the last forward pass (one step behind qlog[done - 1]): fine for a stop
        sc, d = self.scene, self.scene.data
        hand, part = d.xpos[sc.hand_body], d.xpos[sc.part_body]
        rel = d.xmat[sc.hand_body].reshape(3, 3).T @ (part - hand)
        return float(np.linalg.norm(rel - self.ref)) > self.cfg.slip_stop

    def advance(self) -> None:
        """One check's worth of steps; ``ended`` once the part slid ``slip_stop`` or the schedule ran out."""
        self.done = next(self._chunks)
        if self.done == self.n or self._slid():
            self.ended = True

    def _speed(self) -> np.ndarray:
        a, b = self._known, self.done  # rows are logged once: their distances too (row by row, the same values)
        self._dist[a:b] = np.linalg.norm(_in_hand(self.qlog[a:b], self.hq, self.pq) - self.ref, axis=1)
        self._known = b
        dist = self._dist[:b]
        return (dist[self.W :] - dist[: -self.W]) / (self.W * self.cfg.timestep)

    def value(self) -> float | None:
        """The least holding force once known (the slide has begun, or the decay ended), else None."""
        speed = self._speed()
        moving = np.nonzero(speed > self.cfg.slip_speed)[0]
        if len(moving) == 0:
            return float(self.forces[self.done - 1]) if self.ended else None
        k = int(moving[0])  # back to where the slide began: speed still below a tenth of the threshold
        while k > 0 and speed[k - 1] > 0.1 * self.cfg.slip_speed:
            k -= 1
        return float(self.forces[k])

    def bound(self) -> float:
        """The largest value this decay can still give: its value once known; else the force one step after
        the last quiet step seen (speed at most a tenth of the threshold), since a slide seen later is
        walked back no further than that and the forces only fall; the grip force before any quiet step."""
        if (v := self.value()) is not None:
            return v
        quiet = np.nonzero(self._speed() <= 0.1 * self.cfg.slip_speed)[0]
        return float(self.forces[0] if len(quiet) == 0 else self.forces[int(quiet[-1]) + 1])


def _in_hand(rows: np.ndarray, hq: int, pq: int) -> np.ndarray:
    """(K, 3) part position in the hand frame from (K, nq) qpos rows (vectorised inverse rotation)."""
    w, u = rows[:, hq + 3 : hq + 4], -rows[:, hq + 4 : hq + 7]  # conjugate of the hand quaternion
    v = rows[:, pq : pq + 3] - rows[:, hq : hq + 3]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)
