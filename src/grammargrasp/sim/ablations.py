"""Ablations: each setting docs/simulator.md justifies, changed, with the figures the doc quotes for it.

One plain seeded function per setting, each rebuilding scenes with that one setting changed (through
:class:`EpisodeConfig` or the :class:`SceneOverrides` hook) and returning a flat dict whose keys carry
their units (``_mm``, ``_rad_s``, ``_N``, ``_s``; counts and ratios are dimensionless).
:func:`run_ablations` runs them all from one seed; ``grammargrasp bench physics --ablations`` is its CLI.

- :func:`impratio_ablation`: tilted top grasps of a light block at each impratio: ejections, creep.
- :func:`armature_ablation`: finger armature 0.01 kg and MuJoCo's default limit softness: instability,
  penetration, how far a miss overshoots the closed stop.
- :func:`contact_ablation`: a 70 N squeeze with MuJoCo's default contact solref/solimp: how deep the
  hand sinks into the part and the part into the table.
- :func:`fingertip_grid_ablation`: ridged and knurled pads at 16^3 and 32^3: boxes and episode cost.
- :func:`voxel_box_ablation`: a block as one box per voxel instead of merged boxes: cost, holding force.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, replace

import mujoco
import numpy as np
from tqdm import tqdm

from ..fingertips import default_fingertip
from ..output import config_json
from .checks import TOP_DOWN, coulomb_ratio, near_top_poses, run_timed
from .config import DEFAULT_CONFIG
from .episode import run_episode
from .hand import MUJOCO_SOLIMP, MUJOCO_SOLREF
from .outcome import GraspOutcome
from .scene import DEFAULT_OVERRIDES, Scene, SimTarget, box_mesh

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class AblationsConfig:
    """Sizes of the ablations; the defaults are the full run (minutes), :data:`QUICK_ABLATIONS` a smoke test."""

    block_m: tuple[float, float, float] = (0.05, 0.04, 0.03)
    """Edges of the light block (74 g of PLA) of the impratio and armature ablations, m."""
    impratios: tuple[float, ...] = (1.0, 2.0, 3.0, 5.0, 10.0)
    """impratio values compared (2 is the simulator's)."""
    impratio_poses: int = 200
    """Tilted top grasps (``checks.near_top_poses``) per impratio value; the same poses for every value."""
    eject_speed_rad_s: float = 100.0
    """A part spinning faster than this counts as ejected, rad/s."""
    armature_kg: float = 0.01
    """Finger armature of the armature ablation, kg (the simulator's is hand.FINGER_ARMATURE)."""
    armature_poses: int = 300
    """Tilted top grasps of the block per armature/limit variant; the same poses for every variant."""
    squeeze_edge_m: float = 0.05
    """Edge of the cubic block of the contact ablation's centred top grasp, m."""
    squeeze_max_penetration_m: float = 0.02
    """Tunnelling limit (``EpisodeConfig.max_penetration``) while the contact ablation measures depths, m:
    the simulator's 3 mm would end a soft-contact episode before its deepest penetration."""
    contact_poses: int = 200
    """Tilted top grasps of the light block per contact variant (depths over episodes that ran physics)."""
    grid_families: tuple[str, ...] = ("ridged", "knurled")
    """Fingertip families (their default designs) of the fingertip-grid ablation."""
    grid_poses: int = 100
    """Top grasps of the 50 mm block per family and grid, timed alternately at 16^3 and 32^3."""
    voxel_edge_m: float = 0.05
    """Edge of the cubic block of the one-box-per-voxel ablation, m."""
    voxel_episodes: int = 3
    """Episodes with one box per voxel (each takes seconds); the merged block runs the same poses."""

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict (tuples as lists)."""
        return config_json(self)


QUICK_ABLATIONS = AblationsConfig(impratios=(2.0, 10.0), impratio_poses=12, armature_poses=12,
                                  contact_poses=6, grid_families=("ridged",), grid_poses=2, voxel_edge_m=0.03,
                                  voxel_episodes=1)
"""A few seconds of the same ablations, for the smoke test (a 30 mm block: 512 voxel boxes)."""

VARIANTS = {
    "default": DEFAULT_OVERRIDES,
    "soft_limits": replace(DEFAULT_OVERRIDES, limit_solref=MUJOCO_SOLREF, limit_solimp=MUJOCO_SOLIMP),
    "default_contacts": replace(DEFAULT_OVERRIDES, contact_solref=MUJOCO_SOLREF, contact_solimp=MUJOCO_SOLIMP),
    "one_box_per_voxel": replace(DEFAULT_OVERRIDES, merge_target_boxes=False),
}
"""Named scene overrides of the ablations (the armature variant is built from the config's armature_kg)."""


class _Probe:
    """Episode recorder: peak part spin, finger overshoot past the closed stop, creep in the hold,
    and (optionally, slower) peak penetrations by phase."""

    def __init__(self, scene: Scene, penetrations: bool = False) -> None:
        m = scene.model
        self.dof = int(m.jnt_dofadr[m.joint("part_free").id])
        self.penetrations = penetrations
        self.spin, self.overshoot, self.hold = 0.0, 0.0, []
        self.pen: dict[str, list[float]] = {}  # phase -> [hand-part, hand-table, part-table] peaks, m

    def __call__(self, phase: str, scene: Scene) -> None:
        d = scene.data
        self.spin = max(self.spin, float(np.linalg.norm(d.qvel[self.dof + 3 : self.dof + 6])))
        self.overshoot = max(self.overshoot, -float(d.qpos[scene.finger_qadr].min()))
        if phase == "hold":
            r = d.xmat[scene.hand_body].reshape(3, 3)
            rel = r.T @ (d.xpos[scene.part_body] - d.xpos[scene.hand_body])
            self.hold = [self.hold[0] if self.hold else rel, rel]
        if self.penetrations:
            peak = self.pen.setdefault(phase, [0.0, 0.0, 0.0])
            peak[:] = np.maximum(peak, scene.penetrations())

    @property
    def creep_m(self) -> float:
        """Part motion in the hand over the hold phase, m (NaN if the episode never held)."""
        return float(np.linalg.norm(self.hold[1] - self.hold[0])) if self.hold else math.nan


def _probed(scene: Scene, pose: np.ndarray, penetrations: bool = False) -> tuple[GraspOutcome, _Probe]:
    probe = _Probe(scene, penetrations)
    return run_episode(scene, pose, recorder=probe), probe


def _centred(scene: Scene) -> np.ndarray:
    return np.r_[scene.mass_properties.com, TOP_DOWN]


def _miss_overshoot_mm(scene: Scene) -> float:
    """Fingers closed on nothing (TCP 60 mm above the part's top): how far they pass the closed stop, mm."""
    top = float((scene.box_centres[:, 2] + scene.box_halves[:, 2]).max())
    o, probe = _probed(scene, np.r_[0.0, 0.0, top + 0.06, TOP_DOWN])
    if o.failure_reason != "missed":
        log.warning("the deliberate miss ended %r, not 'missed'", o.failure_reason or "held")
    return 1e3 * probe.overshoot


def _pose_batch(scene: Scene, poses: np.ndarray, eject: float, desc: str, progress: bool) -> dict[str, float]:
    """Run ``poses`` on ``scene``: counts, peak spin, ejections, creep, penetration, overshoot of misses."""
    ran = unstable = held = ejected = missed = 0
    spin, pen, creep, miss_over = 0.0, 0.0, [], 0.0
    for pose in tqdm(poses, desc=desc, disable=not progress, leave=False):
        o, probe = _probed(scene, pose)
        if o.n_steps == 0:
            continue
        ran += 1
        unstable += o.unstable
        held += o.success
        ejected += probe.spin > eject
        spin, pen = max(spin, probe.spin), max(pen, o.peak_penetration_mm)
        if o.success:
            creep.append(probe.creep_m)
        if o.failure_reason == "missed":
            missed += 1
            miss_over = max(miss_over, 1e3 * probe.overshoot)
    c = np.asarray(creep) * 1e3
    return {"poses": len(poses), "ran_physics": ran, "unstable": unstable, "held": held, "ejected": ejected,
            "missed": missed, "part_spin_max_rad_s": spin, "penetration_max_mm": pen,
            "miss_overshoot_max_mm": miss_over if missed else None,
            "hold_creep_p50_mm": float(np.median(c)) if len(c) else None,
            "hold_creep_max_mm": float(c.max()) if len(c) else None}


def _prefixed(prefix: str, figures: dict[str, object]) -> dict[str, object]:
    return {f"{prefix}_{k}": v for k, v in figures.items()}


def impratio_ablation(rng: np.random.Generator, config: AblationsConfig = AblationsConfig(),
                      progress: bool = False) -> dict[str, object]:
    """The same tilted top grasps of the light block at every impratio: ejections (part spin above
    ``eject_speed_rad_s``), unstable outcomes, creep in the hold, and a centred grasp's least holding force."""
    target = SimTarget(box_mesh(config.block_m), name="block")
    com = Scene(target, default_fingertip("flat")).mass_properties.com
    poses = near_top_poses(rng, config.impratio_poses, com)
    out: dict[str, object] = {"impratio_poses": config.impratio_poses}
    for imp in config.impratios:
        scene = Scene(target, default_fingertip("flat"), config=replace(DEFAULT_CONFIG, impratio=imp))
        figures = _pose_batch(scene, poses, config.eject_speed_rad_s, f"impratio {imp:g}", progress)
        centred = run_episode(scene, _centred(scene))
        figures["centred_force_N"] = centred.least_holding_force_N
        figures["centred_coulomb_ratio"] = coulomb_ratio(scene, centred)
        out.update(_prefixed(f"impratio_{imp:g}", figures))
        log.info("impratio %g: %s", imp, figures)
    return out


def armature_ablation(rng: np.random.Generator, config: AblationsConfig = AblationsConfig(),
                      progress: bool = False) -> dict[str, object]:
    """The same tilted top grasps of the light block with the simulator's finger settings, with
    ``armature_kg``, and with MuJoCo's default joint-limit softness; and how far a miss overshoots."""
    target = SimTarget(box_mesh(config.block_m), name="block")
    variants = {"default": DEFAULT_OVERRIDES, "light_armature": replace(DEFAULT_OVERRIDES,
                                                                        finger_armature=config.armature_kg),
                "soft_limits": VARIANTS["soft_limits"]}
    poses = None
    out: dict[str, object] = {"armature_poses": config.armature_poses, "armature_light_kg": config.armature_kg}
    for name, overrides in variants.items():
        scene = Scene(target, default_fingertip("flat"), overrides=overrides)
        if poses is None:
            poses = near_top_poses(rng, config.armature_poses, scene.mass_properties.com)
        figures = _pose_batch(scene, poses, config.eject_speed_rad_s, f"armature {name}", progress)
        figures["miss_overshoot_mm"] = _miss_overshoot_mm(scene)
        out.update(_prefixed(f"armature_{name}", figures))
        log.info("armature %s: %s", name, figures)
    return out


def contact_ablation(rng: np.random.Generator, config: AblationsConfig = AblationsConfig(),
                     progress: bool = False) -> dict[str, object]:
    """Stiff contacts vs MuJoCo's defaults, with the tunnelling limit lifted to ``squeeze_max_penetration_m``:
    in a centred top grasp of a cubic block, the deepest hand-part and part-table penetration while the
    fingers squeeze at 70 N on the table (the close phase) and over the episode, and its outcome with the
    simulator's own limit; over tilted top grasps of the light block, the deepest penetrations."""
    target = SimTarget(box_mesh(config.squeeze_edge_m), name="block")
    light = SimTarget(box_mesh(config.block_m), name="light block")
    poses = near_top_poses(rng, config.contact_poses, Scene(light, default_fingertip("flat")).mass_properties.com)
    lifted = replace(DEFAULT_CONFIG, max_penetration=config.squeeze_max_penetration_m)
    out: dict[str, object] = {"contacts_edge_m": config.squeeze_edge_m,
                              "contacts_grip_force_N": DEFAULT_CONFIG.grip_force,
                              "contacts_depth_limit_mm": 1e3 * config.squeeze_max_penetration_m}
    for name, key in (("default", "stiff"), ("default_contacts", "mujoco_default")):
        scene = Scene(target, default_fingertip("flat"), config=lifted, overrides=VARIANTS[name])
        o, probe = _probed(scene, _centred(scene), penetrations=True)
        close = probe.pen.get("close", [math.nan] * 3)
        whole = np.max(list(probe.pen.values()), axis=0) if probe.pen else [math.nan] * 3
        plain = run_episode(Scene(target, default_fingertip("flat"), overrides=VARIANTS[name]), _centred(scene))
        out.update({f"contacts_{key}_close_hand_part_mm": 1e3 * close[0],
                    f"contacts_{key}_close_part_table_mm": 1e3 * close[2],
                    f"contacts_{key}_peak_hand_part_mm": 1e3 * whole[0],
                    f"contacts_{key}_peak_hand_table_mm": 1e3 * whole[1],
                    f"contacts_{key}_peak_part_table_mm": 1e3 * whole[2],
                    f"contacts_{key}_lifted_limit_outcome": _reason(o),
                    f"contacts_{key}_lifted_limit_force_N": o.least_holding_force_N,
                    f"contacts_{key}_outcome": _reason(plain)})
        tilted = Scene(light, default_fingertip("flat"), config=lifted, overrides=VARIANTS[name])
        peaks = []  # (hand-part, part-table) per episode that ran, m
        for pose in tqdm(poses, desc=f"contacts {key}", disable=not progress, leave=False):
            o, probe = _probed(tilted, pose, penetrations=True)
            if o.n_steps > 0:
                peaks.append(np.max(list(probe.pen.values()), axis=0)[[0, 2]])
        pk = 1e3 * np.asarray(peaks).reshape(-1, 2)
        out.update({f"contacts_{key}_tilted_ran_physics": len(pk),
                    f"contacts_{key}_tilted_hand_part_max_mm": float(pk[:, 0].max()) if len(pk) else None,
                    f"contacts_{key}_tilted_part_table_max_mm": float(pk[:, 1].max()) if len(pk) else None,
                    f"contacts_{key}_tilted_part_table_p50_mm": float(np.median(pk[:, 1])) if len(pk) else None})
    out["contacts_tilted_poses"] = config.contact_poses
    return out


def _reason(o: GraspOutcome) -> str:
    return "unstable" if o.unstable else (o.failure_reason or "held")


def _timed(scene: Scene, pose: np.ndarray) -> tuple[GraspOutcome, float]:
    t0 = time.perf_counter()
    o = run_episode(scene, pose)
    return o, time.perf_counter() - t0


def fingertip_grid_ablation(rng: np.random.Generator, config: AblationsConfig = AblationsConfig(),
                            progress: bool = False) -> dict[str, object]:
    """Each family's default design at 16^3 and 32^3: collision boxes per pad and the episode cost ratio over
    the same top grasps (random yaw, a few mm of offset) of the 50 mm block, timed alternately."""
    from ..fingertips import default_fingertip

    target = SimTarget(box_mesh(0.05), name="block")
    out: dict[str, object] = {"grid_poses": config.grid_poses}
    for family in config.grid_families:
        tip = default_fingertip(family)
        scenes = {n: Scene(target, tip, config=replace(DEFAULT_CONFIG, fingertip_grid=n)) for n in (16, 32)}
        yaw = rng.uniform(-np.pi, np.pi, config.grid_poses)
        offset = rng.normal(0.0, 0.003, (config.grid_poses, 3))
        wall, held = {16: 0.0, 32: 0.0}, {16: 0, 32: 0}
        for k in tqdm(range(config.grid_poses), desc=f"grid {family}", disable=not progress, leave=False):
            q = np.array([np.cos(yaw[k] / 2), 0.0, 0.0, np.sin(yaw[k] / 2)])
            quat = np.empty(4)
            mujoco.mju_mulQuat(quat, q, TOP_DOWN)
            pose = np.r_[scenes[16].mass_properties.com + offset[k], quat]
            for n in (16, 32) if k % 2 == 0 else (32, 16):
                o, t = _timed(scenes[n], pose)
                wall[n] += t
                held[n] += o.success
        for n, scene in scenes.items():
            out[f"grid_{family}_{n}_boxes"] = len(scene.tip.centres)
            out[f"grid_{family}_{n}_held"] = held[n]
            out[f"grid_{family}_{n}_episode_ms"] = 1e3 * wall[n] / max(config.grid_poses, 1)
        out[f"grid_{family}_cost_ratio"] = wall[32] / wall[16] if wall[16] > 0 else None
    return out


def voxel_box_ablation(rng: np.random.Generator, config: AblationsConfig = AblationsConfig(),
                       progress: bool = False) -> dict[str, object]:
    """A cubic block as merged boxes and as one box per voxel: boxes, compile and episode time, least
    holding force, over the same top grasps (the first through the centre, the rest a few mm off)."""
    target = SimTarget(box_mesh(config.voxel_edge_m), name="block")
    offsets = np.vstack([np.zeros(3), rng.normal(0.0, 0.003, (max(config.voxel_episodes - 1, 0), 3))])
    out: dict[str, object] = {"voxel_edge_m": config.voxel_edge_m, "voxel_episodes": config.voxel_episodes}
    for name in ("default", "one_box_per_voxel"):
        t0 = time.perf_counter()
        scene = Scene(target, default_fingertip("flat"), overrides=VARIANTS[name])
        compile_s = time.perf_counter() - t0
        wall, forces, reasons = 0.0, [], []
        for off in tqdm(offsets, desc=f"voxel boxes {name}", disable=not progress, leave=False):
            o, t = _timed(scene, np.r_[scene.mass_properties.com + off, TOP_DOWN])
            wall += t
            forces.append(math.nan if o.least_holding_force_N is None else o.least_holding_force_N)
            reasons.append(_reason(o))
        key = "merged" if name == "default" else "per_voxel"
        f = np.asarray(forces)
        out.update({f"voxel_{key}_boxes": scene.n_boxes, f"voxel_{key}_compile_s": compile_s,
                    f"voxel_{key}_episode_s": wall / len(offsets), f"voxel_{key}_outcomes": ", ".join(reasons),
                    f"voxel_{key}_forces_N": ", ".join(f"{v:.2f}" for v in forces),
                    f"voxel_{key}_force_N_min": float(np.nanmin(f)) if np.isfinite(f).any() else None,
                    f"voxel_{key}_force_N_max": float(np.nanmax(f)) if np.isfinite(f).any() else None})
        log.info("voxel boxes %s: %d boxes, %.3f s per episode, forces %s", name, scene.n_boxes,
                 wall / len(offsets), forces)
    out["voxel_cost_ratio"] = out["voxel_per_voxel_episode_s"] / out["voxel_merged_episode_s"]
    return out


def run_ablations(config: AblationsConfig = AblationsConfig(), seed: int = 0,
                  progress: bool = False) -> dict[str, object]:
    """Every ablation, in order, the seeded ones on children of ``SeedSequence(seed)``. Flat dict of figures."""
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(5)]
    steps = [("impratio", lambda: impratio_ablation(rngs[0], config, progress)),
             ("armature", lambda: armature_ablation(rngs[1], config, progress)),
             ("contacts", lambda: contact_ablation(rngs[2], config, progress)),
             ("grid", lambda: fingertip_grid_ablation(rngs[3], config, progress)),
             ("voxel", lambda: voxel_box_ablation(rngs[4], config, progress))]
    return run_timed(steps)
