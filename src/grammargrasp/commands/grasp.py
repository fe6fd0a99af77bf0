"""``grammargrasp grasp``: run one grasp in the simulator, print the outcome, optionally render it.

Rendering is offscreen through an explicit EGL context (``sim/render.py``; ``MUJOCO_GL=osmesa`` for
OSMesa), so it works headless whatever ``MUJOCO_GL`` was when mujoco was first imported.
"""

from __future__ import annotations

from ..environment import Environment
from ..errors import InputError
from ..output import write_json


def parse_pose(text: str) -> list[float]:
    """``x,y,z,qw,qx,qy,qz`` -> 7 floats (validated later by the simulator)."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise InputError(f"bad pose {text!r}: use x,y,z,qw,qx,qy,qz (metres, unit quaternion)") from None
    if len(values) != 7:
        raise InputError(f"pose needs 7 numbers x,y,z,qw,qx,qy,qz, got {len(values)}")
    return values


def grasp(target: str, fingertip: str, pose: str, environment: str | None = None, units: str | None = None,
          render: str | None = None, json_path: str | None = None) -> dict[str, object]:
    """Run one grasp from CLI-style arguments; returns the outcome dict (plus the inputs)."""
    from ..fingertips import resolve_fingertip
    from ..sim import Scene, SimTarget, run_episode
    from ..training_range import shipped_sidecar, target_size, warn_outside
    from ..userparts import resolve_target
    from ..weights import DEFAULT

    sample = resolve_target(target, units)
    warn_outside(sample.physical, shipped_sidecar(), f"the {DEFAULT} weights", target_size(sample), DEFAULT)
    tgt = SimTarget.from_sample(sample, name=sample.source)
    env = Environment.parse(environment) if environment is not None else Environment.from_vector(sample.environment)
    p = parse_pose(pose)
    scene = Scene(tgt, resolve_fingertip(fingertip), env)
    if render:
        from ..sim.render import render_episode

        outcome = render_episode(scene, p, render)
    else:
        outcome = run_episode(scene, p)
    result = {"target": tgt.name, "fingertip": fingertip, "pose": p, "target_boxes": scene.n_boxes,
              "pad_friction": scene.pad_friction, **env.to_dict(), **outcome.to_dict()}
    if json_path:
        write_json(json_path, result)
    return result


def summary(r: dict[str, object]) -> str:
    """Human lines of a grasp result."""
    verdict = "HELD" if r["success"] else f"FAILED ({r['failure_reason']})"
    force = r["least_holding_force_N"]
    lines = [
        f"grasp {verdict}: quality {r['quality']:.3f} = success {r['quality_success']:.3f} + stability "
        f"{r['quality_stability']:.3f} + force {r['quality_force']:.3f}",
        f"  lifted {r['lifted_height_m'] * 1000:.1f} mm, slip {r['slip_mm']:.2f} mm, rotation "
        f"{r['rotation_deg']:.2f} deg, least holding force "
        + (f"{force:.2f} N" if force is not None else "n/a")
        + f", peak penetration {r['peak_penetration_mm']:.2f} mm",
        f"  {r['n_steps']} steps = {r['sim_time_s']:.2f} s simulated in {r['wall_time_s'] * 1000:.0f} ms; "
        f"pad friction {r['pad_friction']:.3f} (environment factor {r['friction_factor']:.3f})"
        + ("; UNSTABLE" if r["unstable"] else ""),
    ]
    return "\n".join(lines)


def register(subparsers) -> None:
    from ..io import UNITS
    from ..userparts import TARGET_HELP

    p = subparsers.add_parser("grasp", help="run one grasp in the MuJoCo simulator and print its outcome",
                              description="Run one grasp: approach, close, lift 10 cm, shake, then decay the "
                              "grip to find the least holding force (docs/simulator.md).")
    p.add_argument("--target", required=True, help=TARGET_HELP)
    p.add_argument("--units", choices=tuple(UNITS), help="units of a mesh file target")
    p.add_argument("--fingertip", default="flat", help="DATASET.h5:INDEX, a fingertip family (default flat), or a "
                   "fingertip mesh in mm in the fingertip frame, e.g. the design.stl of `grammargrasp design`")
    p.add_argument("--pose", required=True, help="TCP pose in the target frame: x,y,z,qw,qx,qy,qz (m)")
    p.add_argument("--environment", help="rh=50,t=20,irr=0,g=9.81 (default: the dataset sample's, else these)")
    p.add_argument("--render", metavar="OUT.png|OUT.gif", help="a picture of the grasp or an animation")
    p.add_argument("--json", metavar="OUT.json", help="write the outcome as JSON")
    p.set_defaults(func=_main)


def _main(args) -> int:
    result = grasp(args.target, args.fingertip, args.pose, args.environment, args.units, args.render, args.json)
    print(summary(result))
    if args.render:
        print(f"  rendered {args.render}")
    return 0
