"""``grammargrasp explore``: search grasps of your part with the shipped weights, in the simulator."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..output import write_json

HELP_TIP = "DATASET.h5:INDEX (a design of a fingertip dataset) or a family name such as flat, v_groove"


def register(sub: argparse._SubParsersAction) -> None:
    from ..explore import EXPLORERS
    from ..io import UNITS
    from ..registry import DEFAULT_LATENT_BASIS, DEFAULT_PENALTY_ON, LATENT_BASES, PART_SPACES, PENALTY_RULES
    from ..userparts import TARGET_HELP
    from ..weights import names_help

    p = sub.add_parser(
        "explore", help="find a grasp of a part: PoWER in AE3's latent space (or the raw pose), in MuJoCo",
        description="Encode the part and the fingertip into z_C with the Grammarizer, start from the grasp head's "
        "learnt start (grasp-aware weights; a top-down prior pose with the random-pairing ones), then let PoWER "
        "perturb z_C; every decoded pose is executed in MuJoCo on the true part and fingertip. "
        "Stops when 80% of the last 20 episodes succeed (eq. 28) or the budget is spent; prints and writes "
        "the best grasp. Every episode is logged (OUT/episodes.jsonl); --resume continues a killed run.")
    p.add_argument("--target", required=True, help=TARGET_HELP)
    p.add_argument("--units", choices=tuple(UNITS), default=None, help="units of a mesh file target")
    p.add_argument("--fingertip", default="flat", help=HELP_TIP + " (default flat)")
    p.add_argument("--weights", default=None,
                   help=f"AE3 checkpoint or run folder, or a shipped name ({names_help()})")
    p.add_argument("--space", choices=PART_SPACES, default="latent",
                   help="search AE3's latent space (default) or the raw pose (the paper's baseline)")
    p.add_argument("--explorer", choices=tuple(EXPLORERS), default="power",
                   help="episodic PoWER (default), the paper's eq. (24) update, or CMA-ES")
    p.add_argument("--penalty-on", choices=PENALTY_RULES, default=DEFAULT_PENALTY_ON,
                   help="latent space: charge eq. (23)'s reconstruction terms on every episode (the paper) or "
                   f"only on grasps that held (success; docs/exploration.md) (default {DEFAULT_PENALTY_ON})")
    p.add_argument("--latent-basis", choices=LATENT_BASES, default=DEFAULT_LATENT_BASIS,
                   help="latent space: the axes along which PoWER adapts its spread: the latent coordinates (axes) or "
                   "the decoder's pose-sensitive directions at the start (decoder; docs/exploration.md) "
                   f"(default {DEFAULT_LATENT_BASIS})")
    p.add_argument("--budget", type=int, default=200, help="most episodes (default 200)")
    p.add_argument("--environment", default=None, help="rh=50,t=20,irr=0,g=9.81 (default: the target's)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--workers", type=int, default=1, help="simulator processes (default 1)")
    p.add_argument("--out", type=Path, default=Path("runs/explore"), help="run folder (default runs/explore)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--render", type=Path, default=None, help="render the best grasp (.png or .gif)")
    p.add_argument("--json", type=Path, default=None, help="also write the result as JSON here")
    p.set_defaults(func=_explore)


def explore_command(args: argparse.Namespace) -> dict:
    """The plain function behind the command; returns the result dict."""
    from .. import weights
    from ..environment import Environment
    from ..errors import InputError
    from ..experiments import check_graspable, explore_part
    from ..fingertips import resolve_fingertip
    from ..runfolder import check_same_settings
    from ..training_range import target_size, warn_outside
    from ..userparts import resolve_target

    if args.budget <= 0:
        raise InputError(f"--budget must be positive, got {args.budget}")
    grammarizer, side = None, None
    grid = 16
    if args.space == "latent":
        grammarizer, side = weights.load(args.weights)
        grid = grammarizer.ae1.config.grid_n
    sample = resolve_target(args.target, args.units, grid)
    check_graspable(sample)  # a refused part gets its one-line error, not a range warning before it
    used = None if args.space != "latent" else args.weights or weights.DEFAULT  # what settings.json records
    named = used in weights.NAMED
    warn_outside(sample.physical, side, f"the {used} weights" if named else f"the weights {used}",
                 target_size(sample), used if named else None)
    tip = resolve_fingertip(args.fingertip)
    env = Environment.parse(args.environment) if args.environment else None
    log = args.out / "episodes.jsonl"
    if log.exists() and not args.resume:
        raise InputError(f"{args.out} already holds a run: pass --resume to continue it, or choose another --out")
    settings = {"target": args.target, "units": args.units, "fingertip": args.fingertip, "space": args.space,
                "weights": used, "explorer": args.explorer, "budget": args.budget, "seed": args.seed,
                "penalty_on": args.penalty_on, "latent_basis": args.latent_basis,
                "environment": None if env is None else list(env.vector) + [env.gravity]}
    settings_file = args.out / "settings.json"
    if args.resume and settings_file.exists():
        stored = {"latent_basis": "axes", **json.loads(settings_file.read_text())}
        if stored.get("weights") is None and used is not None:  # a run from before the settings named the default
            if args.weights is None:
                raise InputError(f"{args.out} holds a run whose settings.json does not name its weights (it ran with "
                                 f"the default of its day; the default is now {weights.DEFAULT}): resume it with "
                                 "--weights NAME, the weights it ran with (tuned-pose before 2026-12-22)")
            stored["weights"] = used
        check_same_settings(stored, settings, args.out, "a run",
                            "resume with the same settings, or choose another --out")
    args.out.mkdir(parents=True, exist_ok=True)
    if not settings_file.exists() or not args.resume:
        write_json(settings_file, settings, indent=1)
    r = explore_part(sample, tip, grammarizer, args.space, args.explorer, args.budget, args.seed, env, log,
                     resume=args.resume, backend="process" if args.workers > 1 else "serial", workers=args.workers,
                     penalty_on=args.penalty_on, basis=args.latent_basis)
    result = {"target": sample.source, "fingertip": args.fingertip, "space": args.space, "weights": used,
              "explorer": args.explorer,
              "budget": args.budget, "seed": args.seed, "episodes": r.episodes, "success_rate": r.success_rate,
              "reached_80pct_at_episode": r.reached_at, "wall_time_s": r.wall_time_s,
              "best_pose": [float(v) for v in r.best_pose], "best_quality": r.best_reward,
              "best_outcome": r.best_outcome}
    write_json(args.out / "best.json", result)
    if args.json is not None:
        write_json(args.json, result)
    if args.render is not None:
        from ..sim import Scene, SimTarget
        from ..sim.render import render_episode

        scene = Scene(SimTarget.from_sample(sample), tip,
                      env or Environment.from_vector(sample.environment))
        render_episode(scene, r.best_pose, args.render)
    return result


def _explore(args: argparse.Namespace) -> int:
    r = explore_command(args)
    o = r["best_outcome"]
    pose = ", ".join(f"{v:.4f}" for v in r["best_pose"])
    reached = (f"80% success reached at episode {r['reached_80pct_at_episode']}" if r["reached_80pct_at_episode"]
               else "80% success not reached")
    how = f"{r['space']} space, {r['explorer']}" + (f", weights {r['weights']}" if r["weights"] else "")
    print(f"{r['episodes']} episodes in {r['wall_time_s']:.1f} s ({how}): "
          f"{r['success_rate']:.0%} succeeded; {reached}")
    verdict = "HELD" if o["success"] else f"FAILED ({o['failure_reason']})"
    force = o["least_holding_force_N"]
    print(f"best grasp: {verdict}, quality {o['quality']:.3f} at pose [{pose}]")
    print(f"  lifted {o['lifted_height_m'] * 1000:.1f} mm, slip {o['slip_mm']:.2f} mm, rotation "
          f"{o['rotation_deg']:.2f} deg, least holding force " + (f"{force:.2f} N" if force else "n/a"))
    print(f"wrote {args.out / 'best.json'}, {args.out / 'episodes.jsonl'}"
          + (f", {args.render}" if args.render else ""))
    return 0
