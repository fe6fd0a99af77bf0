"""``grammargrasp bench design``: seconds per part of ``design`` at its default budget and start, on one core.

The first parts of a split of a target dataset (one sample per part, classes in turn, as
``design-compare`` orders them) are designed one after another in this process with one torch thread
and the serial simulator: the whole of ``design_part`` (learnt start, masked encoding, pose anchor,
spread matching, every candidate decoded, fitted and simulated under each condition), without the
files. The goal of issue 12: under 120 s per part.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ..registry import DESIGN_BUDGET, DESIGN_START, DESIGN_STARTS, DESIGN_WEIGHTS, SPLITS
from .argtypes import positive_int


def register_bench(bsub: argparse._SubParsersAction) -> None:
    p = bsub.add_parser("design", help="seconds per part of `design` at the default budget on one core",
                        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--targets", required=True, help="target dataset (the weights' own)")
    p.add_argument("--fingertips", required=True, help="fingertip dataset (for the split)")
    p.add_argument("--weights", default=DESIGN_WEIGHTS,
                   help=f"masked AE3 checkpoint (default: the shipped `{DESIGN_WEIGHTS}`; `masked`: the earlier)")
    p.add_argument("--split", default="val", choices=SPLITS, help="split of the parts (default val)")
    p.add_argument("--parts", type=positive_int, default=3, help="parts to design (default 3)")
    p.add_argument("--budget", type=positive_int, default=DESIGN_BUDGET,
                   help=f"candidates a part (default {DESIGN_BUDGET}, design's)")
    p.add_argument("--starts", choices=DESIGN_STARTS, default=DESIGN_START,
                   help=f"where the search starts (default {DESIGN_START}, design's)")
    p.add_argument("--out", type=Path, default=Path("bench_design.json"), help="JSON output")
    p.set_defaults(func=_run)


def bench_design(targets: str, fingertips: str, weights: str = DESIGN_WEIGHTS, split: str = "val", parts: int = 3,
                 budget: int = DESIGN_BUDGET, starts: str = DESIGN_START) -> dict:
    """Figures of ``bench design`` as a flat dict."""
    import numpy as np
    import torch

    from .. import weights as shipped
    from ..checkpoint import read_sidecar
    from ..design.compare import part_order
    from ..design.search import DesignConfig, design_part
    from ..experiments import min_width
    from ..io import read_target
    from ..sim.hand import HAND_OPENING

    torch.set_num_threads(1)
    gz, _ = shipped.load(weights)
    order, _ = part_order(targets, fingertips, read_sidecar(shipped.resolve(weights), "ae3").get("training", {}), split)
    cfg = DesignConfig(budget=budget, starts=starts)
    times, episodes, samples = [], 0, []
    for index in order:
        if len(times) >= parts:
            break
        sample = read_target(targets, index)
        if min_width(sample.mesh) > HAND_OPENING:
            continue
        t0 = time.perf_counter()
        r = design_part(sample, gz, config=cfg, progress=False)
        times.append(time.perf_counter() - t0)
        episodes += r.episodes
        samples.append(index)
    return {"budget": cfg.budget, "starts": cfg.starts, "conditions": len(cfg.conditions), "split": split,
            "samples": samples,
            "torch_threads": 1, "seconds_per_part": [round(t, 2) for t in times],
            "mean_seconds_per_part": round(float(np.mean(times)), 2), "max_seconds_per_part": round(max(times), 2),
            "episodes_per_s": round(episodes / sum(times), 1), "goal_seconds_per_part": 120}


def _run(args: argparse.Namespace) -> int:
    from ..output import write_json
    from .bench import machine

    command = (f"grammargrasp bench design --targets {args.targets} --fingertips {args.fingertips} "
               f"--weights {args.weights} --split {args.split} --parts {args.parts} --budget {args.budget} "
               f"--starts {args.starts}")
    result = {**machine(), "command": command,
              **bench_design(args.targets, args.fingertips, args.weights, args.split, args.parts, args.budget,
                             args.starts)}
    print(f"design at budget {result['budget']} from {result['starts']} on one core: "
          f"{result['mean_seconds_per_part']:.1f} s per part "
          f"(max {result['max_seconds_per_part']:.1f} s over {len(result['samples'])} parts; "
          f"{result['episodes_per_s']:.1f} episodes/s); goal < 120 s")
    write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0
