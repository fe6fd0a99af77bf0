"""``grammargrasp bench experiments``: adaptation runs per second on 1 and 2 processes, and the speedup.

Generates a small target and fingertip dataset, selects the change pairs once, then runs the same
adapt job (every pair x seed x agent, the shipped weights) serially and on 2 processes, timing the
runs (worker start-up included, pair selection excluded), and checks that both wrote the same
records.jsonl bytes.

The machine's speed drifts over minutes (by up to a third here), so one serial pass followed by one
parallel pass credits or charges the drift to the speedup. With ``--repeats R`` (default 2) the passes
run in the balanced order 1, 2, 2, 1, 1, 2, ... (each pair of repeats is A B B A), which cancels a
drift that is linear in time; the speedup is the ratio of the summed seconds, and every pass's seconds
are in the JSON.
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
    p.add_argument("--repeats", type=int, default=2,
                   help="passes of each worker count, in the order 1 2 2 1 ... (default 2; 1 = one of each)")
    p.add_argument("--weights", default=None, help="AE3 checkpoint (default: the shipped weights)")
    p.add_argument("--out", type=Path, default=Path("bench_experiments.json"), help="JSON output")
    p.set_defaults(func=_run)


def pass_order(repeats: int) -> list[int]:
    """Worker counts of the timed passes: A B B A per two repeats (1 2 2 1 1 2 2 1 ...), then A B if odd."""
    block = [1, 2, 2, 1]
    order = block * (repeats // 2)
    return order + ([1, 2] if repeats % 2 else [])


def bench_experiments(pairs: int = 3, seeds: int = 2, budget: int = 100, weights: str | None = None,
                      repeats: int = 2) -> dict:
    """Figures of `bench experiments` as a flat dict."""
    from .. import adaptation
    from .. import weights as shipped
    from ..adaptation import AdaptExperiment, WorldSpec, run_experiment, select_pairs
    from ..errors import InputError
    from ..experiments import TaskWorld
    from ..fingertips.data import FingertipDataConfig, generate_fingertips
    from ..targets import TargetConfig, generate_targets

    if min(pairs, seeds, budget, repeats) <= 0:
        raise InputError("--pairs, --seeds, --budget and --repeats must be positive")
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
        records: list[bytes] = []
        seconds: dict[int, list[float]] = {1: [], 2: []}
        for k, workers in enumerate(pass_order(repeats)):
            out = d / f"pass{k}-w{workers}"
            out.mkdir()
            shutil.copy(d / "pairs" / "pairs.json", out / "pairs.json")
            adaptation._WORLDS.clear()  # each serial pass builds its world anew, as each worker does
            t0 = time.perf_counter()
            run_experiment(spec, config, out, side.get("training"), side.get("weights_sha256", ""),
                           backend="serial" if workers == 1 else "process", workers=workers, progress=False,
                           episode_logs=False)
            seconds[workers].append(round(time.perf_counter() - t0, 2))
            records.append((out / "records.jsonl").read_bytes())
        result["repeats"] = repeats
        result["pass_order"] = pass_order(repeats)
        for workers in (1, 2):
            total = sum(seconds[workers])
            result[f"w{workers}_pass_seconds"] = seconds[workers]
            result[f"w{workers}_seconds"] = round(total / repeats, 2)
            result[f"w{workers}_runs_per_s"] = round(result["runs"] * repeats / total, 3)
        result["speedup_2_processes"] = round(sum(seconds[1]) / sum(seconds[2]), 3)
        result["records_identical"] = all(r == records[0] for r in records)
    return result


def _run(args: argparse.Namespace) -> int:
    from ..output import write_json
    from .bench import machine

    result = {**machine(), "command": f"grammargrasp bench experiments --pairs {args.pairs} --seeds {args.seeds} "
              f"--budget {args.budget} --repeats {args.repeats}",
              **bench_experiments(args.pairs, args.seeds, args.budget, args.weights, args.repeats)}
    print(f"{result['runs']} adapt runs x {args.repeats} repeat(s) (passes {result['pass_order']}): "
          f"1 process {result['w1_runs_per_s']:.3f} runs/s, 2 processes "
          f"{result['w2_runs_per_s']:.3f} runs/s, speedup x{result['speedup_2_processes']:.2f}; "
          f"records identical: {result['records_identical']}")
    write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0
