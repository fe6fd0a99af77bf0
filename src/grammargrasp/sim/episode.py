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
from collections.abc import Callable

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

    def run(self, phase: str, n: int, force: float | np.ndarray, path: np.ndarray | None = None,
            log_qpos: np.ndarray | None = None, stop: Callable[[int], bool] | None = None) -> int:
        """Advance ``n`` steps; ``path`` (n, 3) mocap positions, ``force`` scalar or (n,) per pad."""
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
                if stop is not None and stop(done - 1):
                    break
            return done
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
                if stop is not None and stop(k):
                    return k + 1
        return n


def run_episode(scene: Scene, pose: object, environment: Environment | None = None,
                rng: np.random.Generator | None = None, recorder: Recorder | None = None) -> GraspOutcome:
    """Execute one grasp at ``pose`` (TCP in the target frame) and score it. Never raises on physics."""
    cfg = scene.config
    p = validate_pose(pose, cfg.workspace, cfg.quat_tolerance)
    if environment is not None and environment != scene.environment:
        scene.apply_environment(environment)
    if cfg.pose_noise > 0:
        if rng is None:
            raise InputError("EpisodeConfig.pose_noise > 0 needs a numpy Generator (rng)")
        p[:3] += rng.normal(0.0, cfg.pose_noise, 3)
    t0 = time.perf_counter()
    stepper = _Stepper(scene, recorder)
    result: dict = dict(success=False, lifted_height_m=0.0, slip_mm=0.0, rotation_deg=0.0,
                        least_holding_force_N=None, failure_reason="", unstable=False)
    try:
        _episode(scene, p, stepper, result)
    except _Unstable as exc:
        log.debug("episode unstable at step %d: %s", stepper.steps, exc)
        result["unstable"] = True
    except mujoco.FatalError as exc:  # defensive: a MuJoCo error must not crash a batch
        log.warning("MuJoCo error during an episode: %s", exc)
        result["unstable"] = True
    return make_outcome(cfg, peak_penetration_mm=stepper.peak_pen * 1e3, n_steps=stepper.steps,
                        wall_time_s=time.perf_counter() - t0, **result)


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
    out["success"] = True
    out["least_holding_force_N"] = _holding_force(scene, st)


def _holding_force(scene: Scene, st: _Stepper) -> float:
    """Decay the grip exponentially; the force at which the part started to move in the hand."""
    cfg, d = scene.config, scene.data
    n = cfg.steps(cfg.ramp_time)
    forces = cfg.grip_force * (cfg.force_floor / cfg.grip_force) ** (np.arange(n) / (n - 1))
    qlog = np.empty((n, scene.model.nq))
    hq, pq = scene.hand_qadr, scene.part_qadr
    ref = _relative(d.qpos[hq : hq + 7], d.qpos[pq : pq + 7])[0]

    def slid(k: int) -> bool:  # from the last forward pass (one step behind qlog[k]): fine for a stop
        hand, part = d.xpos[scene.hand_body], d.xpos[scene.part_body]
        rel = d.xmat[scene.hand_body].reshape(3, 3).T @ (part - hand)
        return float(np.linalg.norm(rel - ref)) > cfg.slip_stop

    done = st.run("ramp", n, forces, None, qlog, slid)
    dist = np.linalg.norm(_in_hand(qlog[:done], hq, pq) - ref, axis=1)
    w = 5
    speed = (dist[w:] - dist[:-w]) / (w * cfg.timestep)
    moving = np.nonzero(speed > cfg.slip_speed)[0]
    if len(moving) == 0:
        return float(forces[done - 1])
    k = int(moving[0])  # back to where the slide began: speed still below a tenth of the threshold
    while k > 0 and speed[k - 1] > 0.1 * cfg.slip_speed:
        k -= 1
    return float(forces[k])


def _in_hand(rows: np.ndarray, hq: int, pq: int) -> np.ndarray:
    """(K, 3) part position in the hand frame from (K, nq) qpos rows (vectorised inverse rotation)."""
    w, u = rows[:, hq + 3 : hq + 4], -rows[:, hq + 4 : hq + 7]  # conjugate of the hand quaternion
    v = rows[:, pq : pq + 3] - rows[:, hq : hq + 3]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)
