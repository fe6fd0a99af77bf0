"""Checks of the simulator's physics against closed-form expectations, with the figures docs/simulator.md quotes.

One plain function per check, each returning a flat dict of figures whose keys carry their units
(``_N``, ``_mm``, ``_m_s2``; ratios and counts are dimensionless). :func:`run_checks` runs them all
from one seed (children from ``SeedSequence.spawn``); ``grammargrasp bench physics`` is its CLI.

- :func:`coulomb_blocks`: least holding force of blocks vs Coulomb ``m g / (2 mu)``.
- :func:`featurenet_classes`: one centred top grasp of a part of every FeatureNet class, same test.
- :func:`humidity_response`: the force ratio dry/humid vs the friction-factor ratio humid/dry.
- :func:`gravity_response`: the Coulomb ratio from lunar to twice Earth's gravity.
- :func:`random_poses`: random poses over FeatureNet parts and every fingertip family: no NaN, no
  exception, few unstable outcomes, small hand-part penetration.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, replace

import numpy as np
from tqdm import tqdm

from .. import voxels
from ..environment import Environment
from ..features import CLASS_NAMES
from ..fingertips import default_fingertip
from ..output import config_json
from ..rotations import canonical, quat_multiply, random_quaternion
from .episode import run_episode
from .evaluate import GraspEvaluator
from .outcome import GraspOutcome
from .scene import Scene, SimTarget, box_mesh

log = logging.getLogger(__name__)

TOP_DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # TCP +z along world -z, fingers closing along world y


@dataclass(frozen=True)
class ChecksConfig:
    """Sizes of the physics checks; the defaults are the full run, :data:`QUICK` the smoke-test run."""

    block_edges_m: tuple[float, ...] = (0.030, 0.045, 0.060)
    """Edges of the cubic blocks of the Coulomb check, m."""
    block_frictions: tuple[float, ...] = (0.2, 0.5, 1.0)
    """Part friction coefficients of the Coulomb check (every edge with every coefficient)."""
    pad_friction: float = 0.8
    """Friction coefficient of the flat pad in the block, humidity and gravity checks."""
    classes: tuple[str, ...] = tuple(CLASS_NAMES)
    """FeatureNet classes of the class check, one part each."""
    class_friction: float = 0.4
    """Part friction coefficient of the class check."""
    humidities_pct: tuple[float, float] = (0.0, 60.0)
    """Dry and humid relative humidity of the humidity check, %."""
    humidity_frictions: tuple[float, ...] = (0.3, 0.6, 1.0)
    """Part friction coefficients of the humidity check (a 50 mm block each)."""
    gravities_m_s2: tuple[float, ...] = (1.6, 3.7, 9.81, 20.0)
    """Gravities of the gravity check (Moon, Mars, Earth, ~2 g), m/s^2."""
    pose_parts: int = 30
    """FeatureNet parts of the random-pose check (classes round-robin; fingertip families round-robin)."""
    poses_per_set: int = 1000
    """Random poses in each of the two sets (anywhere; tilted top grasps near the part)."""

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict (tuples as lists)."""
        return config_json(self)


QUICK = ChecksConfig(block_edges_m=(0.045,), block_frictions=(0.3, 1.0), classes=("o_ring", "blind_hole"),
                     humidity_frictions=(0.4,), gravities_m_s2=(1.6, 20.0), pose_parts=3, poses_per_set=30)
"""A few seconds of the same checks, for the CLI smoke test."""


def coulomb_force(scene: Scene) -> float:
    """Coulomb's least holding force per pad, ``m g / (2 mu_pad)``, N, in the scene's environment."""
    return scene.mass_properties.mass * scene.environment.gravity / (2.0 * scene.pad_friction)


def coulomb_ratio(scene: Scene, outcome: GraspOutcome) -> float:
    """Least holding force over Coulomb's; NaN without a measured force or when Coulomb's force is under
    the grip decay's floor (the part then holds at the floor, and there is nothing to compare)."""
    if outcome.least_holding_force_N is None or coulomb_force(scene) < scene.config.force_floor:
        return math.nan
    return outcome.least_holding_force_N / coulomb_force(scene)


def _flat_pad(friction: float):
    return replace(default_fingertip("flat"), friction=friction)


def _centred(scene: Scene) -> np.ndarray:
    """A top grasp through the centre of mass (the grid centre for a block)."""
    return np.r_[scene.mass_properties.com, TOP_DOWN]


def _span(prefix: str, values: dict[str, float]) -> dict[str, object]:
    """Least and greatest of the finite ``values`` ({case: value}; None if none), how many, and which cases."""
    finite = {k: v for k, v in values.items() if math.isfinite(v)}
    lo, hi = min(finite, key=finite.__getitem__, default=""), max(finite, key=finite.__getitem__, default="")
    return {f"{prefix}_compared": len(finite), f"{prefix}_min": finite.get(lo), f"{prefix}_max": finite.get(hi),
            f"{prefix}_min_case": lo, f"{prefix}_max_case": hi}


def coulomb_blocks(config: ChecksConfig = ChecksConfig(), progress: bool = False) -> dict[str, object]:
    """Centred top grasps of cubic blocks: least holding force / Coulomb for every edge and part friction."""
    tip = _flat_pad(config.pad_friction)
    cases = [(e, mu) for e in config.block_edges_m for mu in config.block_frictions]
    ratios, forces, coulomb, held, floor = {}, {}, {}, 0, 0
    for edge, mu in tqdm(cases, desc="coulomb blocks", disable=not progress, leave=False):
        case = f"{edge * 1e3:.0f} mm, mu {mu:g}"
        scene = Scene(SimTarget(box_mesh(edge), friction=mu, name=f"block {case}"), tip)
        o = run_episode(scene, _centred(scene))
        held += o.success
        floor += coulomb_force(scene) < scene.config.force_floor
        ratios[case], coulomb[case] = coulomb_ratio(scene, o), coulomb_force(scene)
        forces[case] = math.nan if o.least_holding_force_N is None else o.least_holding_force_N
        log.info("block %s: %s, F %.3f N, Coulomb %.3f N, ratio %.3f", case, o.failure_reason or "held",
                 forces[case], coulomb[case], ratios[case])
    return {"coulomb_blocks_cases": len(cases), "coulomb_blocks_held": held, "coulomb_blocks_floor_limited": floor,
            **_span("coulomb_blocks_ratio", ratios), **_span("coulomb_blocks_force_N", forces),
            **_span("coulomb_blocks_coulomb_force_N", coulomb)}


def featurenet_classes(rng: np.random.Generator, config: ChecksConfig = ChecksConfig(),
                       progress: bool = False) -> dict[str, object]:
    """One part of each class (``targets.sample_part``), one top grasp through its centre of mass, flat pad."""
    from .. import targets

    tconf = targets.TargetConfig(parts=1, samples=1)
    ratios, boxes, missed = {}, {}, []
    for name in tqdm(config.classes, desc="featurenet classes", disable=not progress, leave=False):
        spec = targets.sample_part(rng, targets.class_id(name), tconf)
        scene = Scene(SimTarget(spec.mesh(), friction=config.class_friction, name=name), default_fingertip("flat"))
        boxes[name] = scene.n_boxes
        o = run_episode(scene, _centred(scene))
        ratios[name] = coulomb_ratio(scene, o)
        if not o.success:
            missed.append(f"{name} ({o.failure_reason}, edge {spec.edge * 1e3:.0f} mm)")
        log.info("%s: %d boxes, %s, ratio %.3f", name, scene.n_boxes, o.failure_reason or "held", ratios[name])
    return {"featurenet_classes": len(config.classes), "featurenet_held": len(config.classes) - len(missed),
            "featurenet_not_held": "; ".join(missed), "featurenet_boxes_min": min(boxes.values()),
            "featurenet_boxes_max": max(boxes.values()), **_span("featurenet_ratio", ratios)}


def humidity_response(config: ChecksConfig = ChecksConfig(), progress: bool = False) -> dict[str, object]:
    """50 mm blocks dry and humid: Coulomb says F_dry / F_humid = k_humid / k_dry (friction factors)."""
    dry, humid = (Environment(relative_humidity=rh) for rh in config.humidities_pct)
    expected = humid.friction_factor / dry.friction_factor
    tip = _flat_pad(config.pad_friction)
    ratios, deviation, held = {}, {}, 0
    for mu in tqdm(config.humidity_frictions, desc="humidity", disable=not progress, leave=False):
        case = f"mu {mu:g}"
        scene = Scene(SimTarget(box_mesh(0.05), friction=mu), tip)
        f_dry = run_episode(scene, _centred(scene), dry).least_holding_force_N
        f_humid = run_episode(scene, _centred(scene), humid).least_holding_force_N
        held += bool(f_dry and f_humid)
        ratios[case] = f_dry / f_humid if f_dry and f_humid else math.nan
        deviation[case] = 100.0 * abs(ratios[case] / expected - 1.0)
    return {"humidity_cases": len(ratios), "humidity_held": held, "humidity_friction_factor_ratio": expected,
            **_span("humidity_force_ratio", ratios), **_span("humidity_deviation_pct", deviation)}


def gravity_response(config: ChecksConfig = ChecksConfig(), progress: bool = False) -> dict[str, object]:
    """A 50 mm block (part friction 0.4) under each gravity: least holding force / ``m g / (2 mu)``."""
    scene = Scene(SimTarget(box_mesh(0.05)), _flat_pad(config.pad_friction))
    ratios, held = {}, 0
    for g in tqdm(config.gravities_m_s2, desc="gravity", disable=not progress, leave=False):
        o = run_episode(scene, _centred(scene), Environment(gravity=g))
        held += o.success
        ratios[f"{g:g} m/s^2"] = coulomb_ratio(scene, o)
        log.info("gravity %.2f m/s^2: Coulomb %.3f N, ratio %.3f", g, coulomb_force(scene), ratios[f"{g:g} m/s^2"])
    return {"gravity_cases": len(ratios), "gravity_held": held, **_span("gravity_ratio", ratios)}


def anywhere_poses(rng: np.random.Generator, n: int, com: np.ndarray) -> np.ndarray:
    """(n, 7) positions uniform within 80 mm of the centre of mass on each axis, rotations uniform."""
    pos = com + rng.uniform(-0.08, 0.08, (n, 3))
    return np.concatenate([pos, np.stack([random_quaternion(rng) for _ in range(n)])], axis=1)


def near_top_poses(rng: np.random.Generator, n: int, com: np.ndarray) -> np.ndarray:
    """(n, 7) top grasps near the centre of mass: any yaw, tilt ~ N(0, 0.3 rad) toward the closing axis,
    10 mm of lateral scatter, TCP from 10 mm below to 35 mm above the centre of mass (edge squeezes: the
    hard cases)."""
    yaw, tilt = rng.uniform(-np.pi, np.pi, n), rng.normal(0.0, 0.3, n)
    q_yaw = np.stack([np.cos(yaw / 2), np.zeros(n), np.zeros(n), np.sin(yaw / 2)], axis=1)  # about world z
    q_tilt = np.stack([np.cos(tilt / 2), np.sin(tilt / 2), np.zeros(n), np.zeros(n)], axis=1)  # about TCP x
    q = canonical(quat_multiply(quat_multiply(q_yaw, TOP_DOWN), q_tilt))
    pos = com + np.column_stack([rng.normal(0.0, 0.01, (n, 2)), rng.uniform(-0.01, 0.035, n)])
    return np.concatenate([pos, q], axis=1)


def _finite(o: GraspOutcome) -> bool:
    return all(math.isfinite(v) for v in o.to_dict().values() if isinstance(v, float)) and 0 <= o.quality <= 1


def random_poses(rng: np.random.Generator, config: ChecksConfig = ChecksConfig(),
                 progress: bool = False) -> dict[str, object]:
    """Two sets of random poses spread over FeatureNet parts, each with a random design of one family.

    Part ``i`` is of class ``i mod 24`` with a random fingertip (``sample_fingertip``) of family ``i mod 8``;
    poses are drawn per part. Counts non-finite outcomes, exceptions and unstable outcomes; penetration
    percentiles are over the episodes that ran physics (not start-in-collision rejections).
    """
    from .. import targets
    from ..fingertips import FAMILY_NAMES, sample_fingertip

    sets = {"anywhere": anywhere_poses, "near": near_top_poses}
    tconf = targets.TargetConfig()
    counts = {s: np.array_split(np.arange(config.poses_per_set), config.pose_parts) for s in sets}
    stats = {s: dict(n=0, nonfinite=0, exceptions=0, unstable=0, success=0, pen=[], cases=[]) for s in sets}
    timing = {k: [] for k in ("success", "missed", "start_in_collision")}  # (wall s, steps) per outcome kind
    bar = tqdm(total=len(sets) * config.poses_per_set, desc="random poses", unit="episode", disable=not progress,
               leave=False)
    t0 = time.perf_counter()
    for i in range(config.pose_parts):
        cname, family = CLASS_NAMES[i % len(CLASS_NAMES)], FAMILY_NAMES[i % len(FAMILY_NAMES)]
        spec = targets.sample_part(rng, targets.class_id(cname), tconf)
        tip = sample_fingertip(rng, family)
        target = SimTarget(spec.mesh(), friction=spec.friction, name=cname)
        com = voxels.mass_properties(target.mesh, target.density).com
        with GraspEvaluator(target, tip, backend="serial") as ev:
            for s, draw in sets.items():
                st = stats[s]
                for pose in draw(rng, len(counts[s][i]), com):
                    st["n"] += 1
                    bar.update()
                    try:
                        (o,) = ev.evaluate(pose[None])
                    except Exception as exc:  # counted, never hidden: the check reports it
                        log.warning("%s/%s pose %s raised %r", cname, family, pose.round(4).tolist(), exc)
                        st["exceptions"] += 1
                        continue
                    st["nonfinite"] += not _finite(o)
                    st["success"] += o.success
                    if o.unstable:
                        st["unstable"] += 1
                        st["cases"].append(f"{cname}/{family}")
                        log.info("unstable: %s with %s at %s", cname, family, pose.round(4).tolist())
                    if o.n_steps > 0:
                        st["pen"].append(o.peak_penetration_mm)
                    kind = "success" if o.success else o.failure_reason
                    if kind in timing:
                        timing[kind].append((o.wall_time_s, o.n_steps))
    bar.close()
    wall = time.perf_counter() - t0
    out: dict[str, object] = {"poses_parts": config.pose_parts,
                              "poses_families": min(config.pose_parts, len(FAMILY_NAMES)),
                              "poses_classes": min(config.pose_parts, len(CLASS_NAMES))}
    for s, st in stats.items():
        pen = np.asarray(st["pen"])
        out.update({f"poses_{s}_n": st["n"], f"poses_{s}_nonfinite": st["nonfinite"],
                    f"poses_{s}_exceptions": st["exceptions"], f"poses_{s}_unstable": st["unstable"],
                    f"poses_{s}_unstable_cases": "; ".join(st["cases"]), f"poses_{s}_success": st["success"],
                    f"poses_{s}_ran_physics": len(st["pen"]),
                    f"poses_{s}_penetration_p50_mm": float(np.percentile(pen, 50)) if len(pen) else None,
                    f"poses_{s}_penetration_p99_mm": float(np.percentile(pen, 99)) if len(pen) else None,
                    f"poses_{s}_penetration_max_mm": float(pen.max()) if len(pen) else None})
    out["poses_episodes_per_s"] = (out["poses_anywhere_n"] + out["poses_near_n"]) / wall
    for kind, rows in timing.items():  # both sets together
        t = np.asarray(rows).reshape(-1, 2)
        out[f"poses_{kind}_count"] = len(t)
        out[f"poses_{kind}_ms_mean"] = 1e3 * float(t[:, 0].mean()) if len(t) else None
        out[f"poses_{kind}_steps_mean"] = float(t[:, 1].mean()) if len(t) else None
    return out


def run_checks(config: ChecksConfig = ChecksConfig(), seed: int = 0, progress: bool = False) -> dict[str, object]:
    """Every check, in order; the seeded ones get children of ``SeedSequence(seed)``. Flat dict of figures."""
    rng_classes, rng_poses = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    steps = [("coulomb_blocks", lambda: coulomb_blocks(config, progress)),
             ("featurenet", lambda: featurenet_classes(rng_classes, config, progress)),
             ("humidity", lambda: humidity_response(config, progress)),
             ("gravity", lambda: gravity_response(config, progress)),
             ("poses", lambda: random_poses(rng_poses, config, progress))]
    return run_timed(steps)


def run_timed(steps) -> dict[str, object]:
    """Run named steps in order, merging their figure dicts and adding each one's ``NAME_wall_s``."""
    out: dict[str, object] = {}
    for name, step in steps:
        t0 = time.perf_counter()
        out.update(step())
        out[f"{name}_wall_s"] = time.perf_counter() - t0
    return out
