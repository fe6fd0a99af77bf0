"""``grammargrasp design``: a printable fingertip for one part (docs/design.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..registry import DESIGN_BUDGET, DESIGN_START, DESIGN_STARTS, DESIGN_WEIGHTS
from ..registry import DESIGN_STARTS_HELP as STARTS_HELP
from .argtypes import positive_int


def register(subparsers: argparse._SubParsersAction) -> None:
    from ..io import UNITS
    from ..userparts import TARGET_HELP

    p = subparsers.add_parser(
        "design", help="design a printable fingertip pad for a part (masked AE3 + exploration + simulation)",
        description="The masked AE3 proposes a fingertip for the part; the explorer perturbs z_C, each candidate is "
                    "decoded to fingertip voxels and a pose, fitted to the Franka finger's pad mount, mirrored on "
                    "both fingers and simulated under four conditions (the environment given, pad friction -30 %, "
                    "part mass +50 %, humidity 90 %). The best design is written as a watertight STL in mm with "
                    "its scores and two pictures. See docs/design.md.")
    p.add_argument("--target", required=True, help=TARGET_HELP)
    p.add_argument("--units", choices=tuple(UNITS), help="units of a mesh file target")
    p.add_argument("--environment", help="rh=50,t=20,irr=0,g=9.81 (default: the dataset sample's, else these)")
    p.add_argument("--budget", type=positive_int, default=DESIGN_BUDGET,
                   help=f"candidates to simulate, AE3's proposal included; each is 4 episodes (default "
                        f"{DESIGN_BUDGET}: 1-1.5 min a part on one core; 40 is a 15-second quick look)")
    p.add_argument("--explorer", choices=("power", "cmaes"), default="power",
                   help="explorer over z_C (default power: episodic PoWER; cmaes: CMA-ES)")
    p.add_argument("--seed", type=int, default=0, help="seed of the explorer (default 0)")
    p.add_argument("--starts", choices=DESIGN_STARTS, default=DESIGN_START,
                   help=f"{STARTS_HELP} (default {DESIGN_START})")
    p.add_argument("--weights", default=DESIGN_WEIGHTS,
                   help=f"an AE3 checkpoint with a mask token (default: the shipped `{DESIGN_WEIGHTS}`; `masked` "
                        "for the earlier one)")
    p.add_argument("--threads", type=positive_int, default=1, help="torch threads (default 1: one core)")
    p.add_argument("--out", type=Path, default=Path("runs/design"), help="output folder (default runs/design)")
    p.add_argument("--no-render", action="store_true", help="skip grasp.png (needs EGL or OSMesa)")
    p.add_argument("--json", type=Path, help="also write design.json's figures here")
    p.set_defaults(func=_main)


def design_command(args: argparse.Namespace) -> dict:
    """The plain function behind the command; returns design.json's content."""
    import torch

    from .. import weights
    from ..design.files import write_design
    from ..design.search import DesignConfig, config_dict, design_part, require_masked
    from ..environment import Environment
    from ..experiments import check_graspable
    from ..output import write_json
    from ..userparts import resolve_target

    torch.set_num_threads(args.threads)
    config = DesignConfig(budget=args.budget, explorer=args.explorer, seed=args.seed, starts=args.starts)
    grammarizer, _ = weights.load(args.weights)
    require_masked(grammarizer)  # before anything is written
    sample = resolve_target(args.target, args.units, grammarizer.ae1.config.grid_n)
    check_graspable(sample)
    env = Environment.parse(args.environment) if args.environment else Environment.from_vector(sample.environment)
    args.out.mkdir(parents=True, exist_ok=True)
    result = design_part(sample, grammarizer, env, config, log_path=args.out / "candidates.jsonl")
    settings = {"target": args.target, "units": args.units, "environment": args.environment,
                "weights": args.weights, **config_dict(config)}
    record = write_design(args.out, sample, result, env, settings, render=not args.no_render)
    if args.json:
        write_json(args.json, record)
    return record


def _line(name: str, c: dict) -> str:
    if not c["success"]:
        return f"{name} FAILED ({c['failure_reason']})"
    return f"{name} HELD {c['least_holding_force_N']:.2f} N"


def _main(args: argparse.Namespace) -> int:
    r = design_command(args)
    print(f"design for {r['target']}: {r['candidates']} candidates, {r['episodes']} episodes in "
          f"{r['wall_time_s']:.1f} s ({r['settings']['explorer']})")
    print(f"  AE3's proposal: objective {r['proposal_objective']:.3f} (held in {r['proposal_success_rate']:.0%} "
          f"of the conditions, worst least holding force {r['proposal_holding_force_N']:.2f} N)")
    print(f"  best design:    objective {r['objective']:.3f} (held in {r['success_rate']:.0%}, worst least "
          f"holding force {r['holding_force_N']:.2f} N), candidate {r['best_candidate']}")
    print("    " + " | ".join(_line(k, c) for k, c in r["conditions"].items()))
    chk = r["print_check"]
    print(f"  wrote {args.out / r['stl']} ({chk['volume_mm3']:.0f} mm^3, watertight, mount face flat, "
          f"{len(r['mount_holes_mm'])} screw hole(s)), design.json, " + ", ".join(r["pictures"])
          + ", candidates.jsonl")
    print(f"  grasp with it: {r['reload']}")
    return 0
