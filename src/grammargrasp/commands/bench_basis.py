"""``grammargrasp bench basis``: how unequally the latent agent's decoded pose moves along z_C's directions.

Draws feasible tasks (a pre-search found a grasp) from the weights' training split and, at each task's
anchored latent space (the latent agent's start and matched initial spread), takes the Jacobian of the
decoded pose by central differences. Reported per task and as medians: its singular values (pose-agent
stds per matched-spread step), those of the position in mm and of the rotation in degrees, and the ratios
of the strongest direction to the weakest. A diagonal explorer over the latent axes cannot narrow a
strong direction alone; ``explore --latent-basis decoder`` adapts along these directions instead
(docs/exploration.md, "The basis of the latent search"). No grasp episode is run beyond the pre-search.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .bench_penalty import add_task_args


def register_bench(bsub: argparse._SubParsersAction) -> None:
    p = bsub.add_parser("basis", help="the decoded pose's sensitivity per latent direction (training split)",
                        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_task_args(p, Path("bench_basis.json"))
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    import numpy as np
    from tqdm import tqdm

    from .. import weights
    from ..adaptation import task_pools
    from ..calibration import decoder_sensitivity, summarize_sensitivity
    from ..errors import InputError
    from ..experiments import Task, TaskWorld
    from ..output import write_json
    from .bench import machine, weights_flag

    if args.tasks <= 0:
        raise InputError(f"--tasks must be positive, got {args.tasks}")
    grammarizer, side = weights.load(args.weights)
    if not grammarizer.grasp_aware:
        raise InputError("bench basis measures the latent agent's learnt start: give grasp-aware weights")
    pool_t, pool_g = task_pools(args.targets, args.fingertips, side.get("training"), args.split)
    rng = np.random.default_rng(np.random.SeedSequence(args.seed))
    rows, tries = [], 0
    with TaskWorld(args.targets, args.fingertips, grammarizer) as world:
        with tqdm(total=args.tasks, desc="decoder sensitivity", unit="task") as bar:
            while len(rows) < args.tasks and tries < 20 * args.tasks:
                tries += 1
                task = Task(int(rng.choice(pool_t)), int(rng.choice(pool_g)))
                if world.presearch(task, 24, rng) > 0:
                    rows.append(decoder_sensitivity(world, task))
                    bar.update(1)
    if not rows:
        raise InputError(f"no feasible task in {tries} tries: check the datasets")
    s = summarize_sensitivity(rows)
    result = {**machine(), "command": f"grammargrasp bench basis --targets {args.targets} --fingertips "
              f"{args.fingertips} --tasks {args.tasks} --split {args.split} --seed {args.seed}"
              f"{weights_flag(args.weights)}", **s, "per_task": rows}

    def show(v: list[float]) -> str:
        return ", ".join(f"{x:.2f}" for x in v)

    print(f"{s['tasks']} tasks; medians per matched-spread step of z_C, strongest direction first:")
    print(f"  pose (pose-agent stds): {show(s['pose_std_per_step_median'])}")
    print(f"  position (mm): {show(s['mm_per_step_median'])}; rotation (deg): {show(s['deg_per_step_median'])}")
    print(f"  strongest / sixth pose direction {s['pose_ratio_1_to_6_median']:.1f}; strongest / weakest rotation "
          f"{s['rotation_ratio_median']:.1f}, position {s['position_ratio_median']:.1f}")
    write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0
