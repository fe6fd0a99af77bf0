"""``grammargrasp bench penalty``: the eq. (23) penalty's scale beside the grasp quality's spread.

Draws feasible tasks (a pre-search found a grasp) from the weights' training split, perturbs each
task's z_C at the latent agent's matched initial spread, runs the batch in MuJoCo, and reports the mean
standardised penalties, the quality's standard deviation and the largest alpha = beta for which the
mean penalty stays within 10 % of that deviation (docs/exploration.md explains the choice of the
defaults from these figures).

It also measures, on the same tasks and with no further simulation, what the penalty does while no
episode has held: every episode is taken to fail and PoWER runs 20 batches of the task's latent space
with eq. (23)'s terms charged on every episode and on held grasps only (``--penalty-on``), the pose agent
from the same start beside them; reported is the share of the initial spread the policy keeps.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register_bench(bsub: argparse._SubParsersAction) -> None:
    p = bsub.add_parser("penalty", help="eq. (23) penalty scale vs the quality's spread (training split)",
                        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_task_args(p, Path("bench_penalty.json"))
    p.add_argument("--batch", type=int, default=40, help="perturbations per task (default 40)")
    p.set_defaults(func=_run)


def add_task_args(p: argparse.ArgumentParser, out: Path) -> None:
    """The options of a bench over feasible tasks of a split that may choose a method (not the test split)."""
    p.add_argument("--targets", required=True, type=Path, help="target dataset (.h5)")
    p.add_argument("--fingertips", required=True, type=Path, help="fingertip dataset (.h5)")
    p.add_argument("--weights", default=None, help="AE3 checkpoint (default: the shipped weights)")
    p.add_argument("--tasks", type=int, default=24, help="feasible tasks to measure (default 24)")
    p.add_argument("--split", default="train", choices=("train", "val"),
                   help="task pool (default train; the test split is never used to choose a method)")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    p.add_argument("--out", type=Path, default=out, help=f"JSON output (default {out})")


def _run(args: argparse.Namespace) -> int:
    import numpy as np
    from tqdm import tqdm

    from .. import weights
    from ..adaptation import task_pools
    from ..calibration import (
        FAILING_BATCHES,
        RULE,
        penalty_scale,
        spread_without_success,
        summarize_failing,
        summarize_scale,
    )
    from ..errors import InputError
    from ..experiments import Task, TaskWorld
    from ..output import write_json
    from .bench import machine, weights_flag

    if args.tasks <= 0 or args.batch < 2:
        raise InputError("--tasks must be positive and --batch at least 2")
    grammarizer, side = weights.load(args.weights)
    pool_t, pool_g = task_pools(args.targets, args.fingertips, side.get("training"), args.split)
    rng = np.random.default_rng(np.random.SeedSequence(args.seed))
    rows, failing = [], []
    with TaskWorld(args.targets, args.fingertips, grammarizer) as world:
        bar = tqdm(total=args.tasks, desc="penalty scale", unit="task")
        tries = 0
        while len(rows) < args.tasks and tries < 20 * args.tasks:
            tries += 1
            task = Task(int(rng.choice(pool_t)), int(rng.choice(pool_g)))
            if world.presearch(task, 24, rng) > 0:
                rows += penalty_scale(world, [task], args.batch, rng)
                failing.append(spread_without_success(world, task, args.seed + len(failing)))
                bar.update(1)
        bar.close()
    s = summarize_scale(rows)
    result = {**machine(), "command": f"grammargrasp bench penalty --targets {args.targets} --fingertips "
              f"{args.fingertips} --tasks {args.tasks} --batch {args.batch} --split {args.split} --seed {args.seed}"
              f"{weights_flag(args.weights)}",
              "rule": RULE, **s, "per_task": rows,
              "without_success": {**summarize_failing(failing), "per_task": failing}}
    print(f"{s['tasks']} tasks ({s['tasks_with_quality_spread']} with quality spread): mean P_T "
          f"{s['penalty_target_mean']:.3f}, mean P_G {s['penalty_gripper_mean']:.3f}, mean quality std "
          f"{s['quality_std_mean']:.3f}")
    print(f"largest alpha = beta within {RULE:.0%} of the quality std: min {s['max_weight_min']:.4f}, "
          f"10th percentile {s['max_weight_p10']:.4f}, median {s['max_weight_median']:.4f}")
    f = result["without_success"]
    after = ", ".join(map(str, FAILING_BATCHES))
    print(f"while every episode fails, the policy keeps of its initial spread after {after} batches:")
    for name in ("every", "success", "pose-learned-start"):
        kept = ", ".join(f"{v:.2f}" for v in f[name]["std_kept"].values())
        label = {"every": "latent, penalty on every episode", "success": "latent, penalty on held grasps only",
                 "pose-learned-start": "pose from the same start"}[name]
        print(f"  {label}: {kept}")
    write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0
