"""``grammargrasp bench experiments``: adaptation runs per second on 1 and 2 processes, and the speedup.

Generates a small target and fingertip dataset, selects the change pairs once, then runs the same
adapt job (every pair x seed x agent, the shipped weights) serially and on 2 processes, timing the
runs (worker start-up included, pair selection excluded), and checks that both wrote the same
records.jsonl bytes.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path


def register_bench(bsub: argparse._SubParsersAction) -> None:
    p = bsub.add_parser("experiments", help="adapt runs/s on 1 and 2 processes, and the speedup",
                        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--pairs", type=int, default=3, help="change pairs of each kind (default 3)")
    p.add_argument("--seeds", type=int, default=2, help="seeds per pair (default 2)")
    p.add_argument("--budget", type=int, default=100, help="episode cap of each phase (default 100)")
    p.add_argument("--weights", default=None, help="AE3 checkpoint (default: the shipped weights)")
    p.add_argument("--out", type=Path, default=Path("bench_experiments.json"), help="JSON output")
    p.set_defaults(func=_run)


def bench_experiments(pairs: int = 3, seeds: int = 2, budget: int = 100, weights: str | None = None) -> dict:
    """Figures of `bench experiments` as a flat dict."""
    from .. import weights as shipped
    from ..adaptation import AdaptExperiment, WorldSpec, run_experiment, select_pairs
    from ..errors import InputError
    from ..experiments import TaskWorld
    from ..fingertips.data import FingertipDataConfig, generate_fingertips
    from ..targets import TargetConfig, generate_targets

    if min(pairs, seeds, budget) <= 0:
        raise InputError("--pairs, --seeds and --budget must be positive")
    _, side = shipped.load(weights)
    config = AdaptExperiment(pairs_per_kind=pairs, seeds=seeds, budget=budget, split="all")
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        t = generate_targets(d / "t.h5", TargetConfig(parts=48, samples=240), seed=0, progress=False)
        f = generate_fingertips(d / "f.h5", FingertipDataConfig(count=16), seed=0, progress=False)
        spec = WorldSpec(str(t), str(f), weights)
        (d / "pairs").mkdir()
        with TaskWorld(spec.targets, spec.fingertips) as world:
            select_pairs(world, config, d / "pairs", side.get("training"), side.get("weights_sha256", ""))
        result: dict = {"pairs_per_kind": pairs, "seeds": seeds, "budget": budget,
                        "runs": 2 * pairs * seeds * len(config.agents)}
        records = {}
        for workers in (1, 2):
            out = d / f"w{workers}"
            out.mkdir()
            shutil.copy(d / "pairs" / "pairs.json", out / "pairs.json")
            t0 = time.perf_counter()
            run_experiment(spec, config, out, side.get("training"), side.get("weights_sha256", ""),
                           backend="serial" if workers == 1 else "process", workers=workers, progress=False,
                           episode_logs=False)
            seconds = time.perf_counter() - t0
            result[f"w{workers}_seconds"] = round(seconds, 2)
            result[f"w{workers}_runs_per_s"] = round(result["runs"] / seconds, 3)
            records[workers] = (out / "records.jsonl").read_bytes()
        result["speedup_2_processes"] = round(result["w1_seconds"] / result["w2_seconds"], 3)
        result["records_identical"] = records[1] == records[2]
    return result


def _run(args: argparse.Namespace) -> int:
    from ..output import write_json
    from .bench import machine

    result = {**machine(), "command": f"grammargrasp bench experiments --pairs {args.pairs} --seeds {args.seeds} "
              f"--budget {args.budget}", **bench_experiments(args.pairs, args.seeds, args.budget, args.weights)}
    print(f"{result['runs']} adapt runs: 1 process {result['w1_runs_per_s']:.3f} runs/s, 2 processes "
          f"{result['w2_runs_per_s']:.3f} runs/s, speedup x{result['speedup_2_processes']:.2f}; "
          f"records identical: {result['records_identical']}")
    write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0
