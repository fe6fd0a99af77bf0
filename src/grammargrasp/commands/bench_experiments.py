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

Where a speedup short of 2 comes from, the JSON says too (:func:`pass_figures`): the seconds the runs
themselves took (summed from timings.jsonl), the workers' busy share of each pass (the rest is start-up,
scheduling and the idle tail), and how much longer the same runs take when two run at once than when
one runs alone (``run_seconds_2_over_1``: the machine's own cost of running two, caches, memory and
the host, which no scheduling removes).
"""

from __future__ import annotations

import argparse
import json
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


def run_seconds(records_file: Path) -> float:
    """Seconds the runs of an adapt folder took, both phases, summed from its timings.jsonl."""
    from ..explore.adapt import timings_path

    total = 0.0
    for line in timings_path(records_file).read_text().splitlines():
        t = json.loads(line)
        total += t["phase1"]["wall_time_s"] + t["phase2"]["wall_time_s"]
    return total


def pass_figures(runs: int, seconds: dict[int, list[float]], run_secs: dict[int, list[float]]) -> dict:
    """The bench's figures from each pass's wall seconds and summed run seconds, by worker count (1, 2):
    runs/s, the speedup (ratio of the summed wall seconds), each worker count's busy share (run seconds
    over workers x wall seconds) and the ratio of the runs' own seconds on 2 workers to 1."""
    out: dict = {}
    for w in (1, 2):
        out[f"w{w}_pass_seconds"] = seconds[w]
        out[f"w{w}_seconds"] = round(sum(seconds[w]) / len(seconds[w]), 2)
        out[f"w{w}_runs_per_s"] = round(runs * len(seconds[w]) / sum(seconds[w]), 3)
        out[f"w{w}_run_seconds"] = [round(v, 2) for v in run_secs[w]]
        out[f"w{w}_busy_share"] = round(sum(run_secs[w]) / (w * sum(seconds[w])), 3)
    out["speedup_2_processes"] = round(sum(seconds[1]) / sum(seconds[2]), 3)
    out["run_seconds_2_over_1"] = round(sum(run_secs[2]) / sum(run_secs[1]), 3)
    return out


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
        run_secs: dict[int, list[float]] = {1: [], 2: []}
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
            run_secs[workers].append(run_seconds(out / "records.jsonl"))
        result["repeats"] = repeats
        result["pass_order"] = pass_order(repeats)
        result.update(pass_figures(result["runs"], seconds, run_secs))
        result["records_identical"] = all(r == records[0] for r in records)
    return result


def _run(args: argparse.Namespace) -> int:
    from ..output import write_json
    from .bench import machine, weights_flag

    result = {**machine(), "command": f"grammargrasp bench experiments --pairs {args.pairs} --seeds {args.seeds} "
              f"--budget {args.budget} --repeats {args.repeats}{weights_flag(args.weights)}",
              **bench_experiments(args.pairs, args.seeds, args.budget, args.weights, args.repeats)}
    print(f"{result['runs']} adapt runs x {args.repeats} repeat(s) (passes {result['pass_order']}): "
          f"1 process {result['w1_runs_per_s']:.3f} runs/s, 2 processes "
          f"{result['w2_runs_per_s']:.3f} runs/s, speedup x{result['speedup_2_processes']:.2f} (workers busy "
          f"{result['w2_busy_share']:.0%} of the 2-process passes; the same runs took "
          f"x{result['run_seconds_2_over_1']:.2f} their 1-process seconds); "
          f"records identical: {result['records_identical']}")
    write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0
