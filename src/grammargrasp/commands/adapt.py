"""``grammargrasp adapt``: the headline experiment: how fast each agent re-learns after a change."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "adapt", help="the adaptation experiment: latent vs raw-pose agent after a gripper or target change",
        description="Phase 1: each agent learns a (target, fingertip) task until 80% of the last M episodes "
        "succeed. Phase 2: the fingertip (gripper change) or the target (target change) changes, the policy is "
        "kept, and the episodes until 80% again are counted; runs that reach the budget are censored. Only "
        "pairs whose tasks a pre-search found feasible are used. Writes OUT/records.jsonl (resumable: rerun "
        "the same command), OUT/summary.json, OUT/curves.png and OUT/adapt.md.")
    p.add_argument("--targets", required=True, type=Path, help="target dataset (.h5)")
    p.add_argument("--fingertips", required=True, type=Path, help="fingertip dataset (.h5)")
    p.add_argument("--weights", default=None, help="AE3 checkpoint or run folder (default: the shipped weights)")
    p.add_argument("--pairs", type=int, default=20, help="change pairs of each kind (default 20)")
    p.add_argument("--seeds", type=int, default=5, help="seeds per pair (default 5)")
    p.add_argument("--budget", type=int, default=400, help="episode cap of each phase (default 400)")
    p.add_argument("--window", type=int, default=20, help="M of eq. (28) (default 20)")
    p.add_argument("--threshold", type=float, default=0.8, help="R_success of eq. (28) (default 0.8)")
    p.add_argument("--changes", default="gripper,target", help="gripper, target or both (default both)")
    p.add_argument("--explorer", choices=("power", "power_paper", "cmaes"), default="power",
                   help="explorer of both agents (default power: episodic PoWER)")
    p.add_argument("--presearch", type=int, default=24, help="poses of the feasibility pre-search (default 24)")
    p.add_argument("--seed", type=int, default=0, help="seed of the pair selection (default 0)")
    p.add_argument("--out", type=Path, default=Path("runs/adapt"), help="run folder (default runs/adapt)")
    p.add_argument("--json", type=Path, default=None, help="also write the summary as JSON here")
    p.set_defaults(func=_adapt)


def adapt_command(args: argparse.Namespace) -> dict:
    from .. import weights
    from ..dataset import open_dataset
    from ..errors import InputError
    from ..experiments import AdaptExperiment, TaskWorld, run_experiment
    from ..explore import plot_curves, summarize
    from ..report import adaptation_table, write_text

    for name in ("pairs", "seeds", "budget", "window", "presearch"):
        if getattr(args, name) <= 0:
            raise InputError(f"--{name} must be positive, got {getattr(args, name)}")
    kinds = tuple(k.strip() for k in args.changes.split(",") if k.strip())
    if not kinds or any(k not in ("gripper", "target") for k in kinds):
        raise InputError(f"--changes {args.changes!r}: use gripper, target or gripper,target")
    with open_dataset(args.targets, "targets", ("samples/voxels",)) as f:
        n_targets, grid_t = f["samples/voxels"].shape[0], int(f.attrs["grid_n"])
    with open_dataset(args.fingertips, "fingertips", ("designs/voxels",)) as f:
        n_tips = f["designs/voxels"].shape[0]
    grammarizer, _ = weights.load(args.weights)
    if grammarizer.ae1.config.grid_n != grid_t:
        raise InputError(f"the weights are for a {grammarizer.ae1.config.grid_n}^3 target grid, {args.targets} is "
                         f"{grid_t}^3: use matching weights or data")
    config = AdaptExperiment(pairs_per_kind=args.pairs, seeds=args.seeds, budget=args.budget, window=args.window,
                             threshold=args.threshold, presearch=args.presearch, explorer=args.explorer,
                             kinds=kinds, seed=args.seed)
    with TaskWorld(args.targets, args.fingertips, grammarizer) as world:
        records = run_experiment(world, config, args.out, n_targets, n_tips)
    summary = summarize(records)
    summary["config"] = {**config.__dict__, "kinds": list(kinds)}
    write_text(args.out / "summary.json", json.dumps(summary, indent=2))
    plot_curves(records, args.out / "curves.png", window=args.window, threshold=args.threshold)
    table = adaptation_table(summary)
    write_text(args.out / "adapt.md", f"# Adaptation experiment\n\n{table}\n")
    if args.json is not None:
        write_text(args.json, json.dumps(summary, indent=2))
    return {"summary": summary, "table": table}


def _adapt(args: argparse.Namespace) -> int:
    r = adapt_command(args)
    print(r["table"])
    print(f"wrote {args.out / 'records.jsonl'}, summary.json, curves.png, adapt.md")
    return 0
