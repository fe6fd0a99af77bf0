"""``grammargrasp bench train``: samples/s of the full training loop beside the bare model step."""

from __future__ import annotations

import argparse
from pathlib import Path

from .argtypes import positive_int


def register_bench(bsub: argparse._SubParsersAction) -> None:
    p = bsub.add_parser("train", help="training samples/s: full loop vs bare model step (AE1, AE2)",
                        description="Time the whole training loop (batching from the in-memory dataset, "
                        "loss, optimiser) and the bare model step on one fixed batch; the ratio shows "
                        "whether the input pipeline costs anything (goal: at least 90%).")
    p.add_argument("--grid", type=int, default=16, choices=(16, 32), help="target grid (default 16)")
    p.add_argument("--batch-size", type=positive_int, default=256, help="batch size (default 256)")
    p.add_argument("--steps", type=positive_int, default=8, help="optimiser steps per timed run (default 8)")
    p.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    p.add_argument("--out", type=Path, default=Path("bench_train.json"), help="JSON output")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from ..output import write_json
    from ..train import bench_train
    from .bench import machine

    result = {**machine(), "command": f"grammargrasp bench train --grid {args.grid} --batch-size "
              f"{args.batch_size} --steps {args.steps} --threads {args.threads}"}
    for kind in ("ae1", "ae2"):
        r = bench_train(kind=kind, grid_n=args.grid, batch_size=args.batch_size, steps=args.steps,
                        threads=args.threads)
        for k, v in r.items():
            result[f"{kind}_{k}"] = v
        print(f"{kind}: " + ", ".join(f"{k} {v}" for k, v in r.items() if isinstance(v, int | float)))
    write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0
