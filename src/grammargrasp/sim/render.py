"""Offscreen pictures and animations of a grasp episode, through an explicit EGL context (headless).

The context is made here rather than by ``mujoco.Renderer`` so that rendering works whatever
``MUJOCO_GL`` was when mujoco was first imported; ``MUJOCO_GL=osmesa`` selects OSMesa instead.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from ..errors import InputError
from ..output import atomic_output
from .episode import run_episode
from .outcome import GraspOutcome
from .scene import Scene


class Offscreen:
    """A headless OpenGL context with a MuJoCo scene, rendering RGB frames of one model."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int) -> None:
        import os

        if os.environ.get("MUJOCO_GL", "egl").lower() == "osmesa":
            from mujoco.osmesa import GLContext
        else:
            from mujoco.egl import GLContext
        self.model, self.width, self.height = model, width, height
        try:
            self.gl = GLContext(width, height)
            self.gl.make_current()
            self.context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        except Exception as exc:  # no GPU/EGL driver: a clear message, not a traceback
            raise InputError(f"offscreen rendering is unavailable ({exc.__class__.__name__}: {exc}); "
                             "install EGL or set MUJOCO_GL=osmesa") from None
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.context)
        self.scene = mujoco.MjvScene(model, maxgeom=2000)
        self.option, self.perturb = mujoco.MjvOption(), mujoco.MjvPerturb()
        self.viewport = mujoco.MjrRect(0, 0, width, height)

    def render(self, data: mujoco.MjData, camera: mujoco.MjvCamera) -> np.ndarray:
        """(height, width, 3) uint8 image of ``data`` seen from ``camera``."""
        self.gl.make_current()
        mujoco.mjv_updateScene(self.model, data, self.option, self.perturb, camera,
                               mujoco.mjtCatBit.mjCAT_ALL, self.scene)
        mujoco.mjr_render(self.viewport, self.scene, self.context)
        rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(rgb, None, self.viewport, self.context)
        return np.flipud(rgb).copy()

    def close(self) -> None:
        self.context.free()
        self.gl.free()


class StateRecorder:
    """Episode recorder that keeps the positions every ``every`` steps; frames are rendered afterwards."""

    def __init__(self, every: int = 20) -> None:
        self.every = every
        self.states: list[tuple[str, np.ndarray, np.ndarray]] = []
        self._count = 0

    def snapshot(self, phase: str, scene: Scene) -> None:
        """Keep the current state now."""
        self.states.append((phase, scene.data.qpos.copy(), scene.data.mocap_pos.copy()))

    def __call__(self, phase: str, scene: Scene) -> None:
        self._count += 1
        if self._count % self.every == 0:
            self.snapshot(phase, scene)


def render_states(scene: Scene, states: list, width: int = 640, height: int = 480) -> list[np.ndarray]:
    """RGB frames of recorded states, from a camera that follows the part and the hand."""
    m = scene.model
    d = mujoco.MjData(m)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.distance, cam.azimuth, cam.elevation = 0.45, 135.0, -25.0
    off = Offscreen(m, width, height)
    frames = []
    try:
        for _, qpos, mocap in states:
            d.qpos[:], d.mocap_pos[:] = qpos, mocap
            mujoco.mj_forward(m, d)
            cam.lookat[:] = 0.5 * (d.xpos[scene.part_body] + d.xpos[scene.hand_body])
            cam.lookat[2] = max(cam.lookat[2], 0.04)
            frames.append(off.render(d, cam))
    finally:
        off.close()
    return frames


def placed_state(scene: Scene, pose: object) -> tuple[str, np.ndarray, np.ndarray]:
    """A recorded state with the open hand at the grasp pose and the part at rest: no physics is run."""
    from .episode import validate_pose

    p = validate_pose(pose, scene.config.workspace, scene.config.quat_tolerance)
    scene.reset(np.array([0.0, 0.0, scene.rest_height]) + p[:3], p[3:])
    return ("start", scene.data.qpos.copy(), scene.data.mocap_pos.copy())


def record_episode(scene: Scene, pose: object, every: int = 1) -> tuple[GraspOutcome, list]:
    """Run one episode keeping its states every ``every`` steps; (outcome, states). An episode that runs no
    physics (start in collision) keeps one state: the hand at the grasp pose."""
    rec = StateRecorder(every=every)
    outcome = run_episode(scene, pose, recorder=rec)
    return outcome, rec.states or [placed_state(scene, pose)]


def picture_state(states: list) -> tuple[str, np.ndarray, np.ndarray]:
    """The state a picture of a grasp shows: the last of the hold, else the last one."""
    held = [st for st in states if st[0] == "hold"]
    return held[-1] if held else states[-1]


def grasp_picture(scene: Scene, pose: object, width: int = 640, height: int = 480) -> tuple[GraspOutcome, np.ndarray]:
    """Run one episode; (outcome, (height, width, 3) uint8 picture of the grasp at the end of the hold)."""
    outcome, states = record_episode(scene, pose)
    return outcome, render_states(scene, [picture_state(states)], width, height)[0]


def render_episode(scene: Scene, pose: object, out: str | Path, width: int = 640,
                   height: int = 480) -> GraspOutcome:
    """Run one episode and write a PNG (the grasp at the end of the hold) or a GIF (the whole episode)."""
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".png", ".gif"):
        raise InputError(f"render output {out} must end in .png or .gif")
    if suffix == ".png":
        outcome, frame = grasp_picture(scene, pose, width, height)
        frames = [frame]
    else:
        outcome, states = record_episode(scene, pose, every=20)
        frames = render_states(scene, states, width, height)
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    with atomic_output(out) as tmp:
        if suffix == ".png":
            images[0].save(tmp)
        else:
            images[0].save(tmp, save_all=True, append_images=images[1:], duration=40, loop=0)
    return outcome
