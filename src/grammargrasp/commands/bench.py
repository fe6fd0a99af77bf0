"""grammargrasp bench data|sim|physics|train|explore|experiments|penalty|design: benchmarks that write JSON.

Benchmarks measure; tests never time anything. Each benchmark prints a short table and writes its
figures with flat, unit-named keys to ``--out``.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

from ..output import write_json

BENCHES = ("sim", "train", "explore", "physics", "penalty", "basis", "experiments", "design", "scenes")
"""The benchmarks besides ``data``, each ``commands/bench_NAME.py`` with ``register_bench``."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="speed benchmarks (JSON)", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    bsub = p.add_subparsers(dest="bench_command", metavar="STAGE", required=True)
    d = bsub.add_parser("data", help="target generation samples/s at 16^3 and 32^3 on 1 and 2 workers",
                        description="Time `data targets` at 16^3 and 32^3 with 1 and 2 worker processes and "
                        "project the paper-size dataset (140,000 samples).")
    d.add_argument("--count", type=int, default=4800, help="samples per 16^3 run (default 4800; 32^3 uses half)")
    d.add_argument("--out", type=Path, default=Path("bench_data.json"), help="JSON output")
    d.set_defaults(func=_bench_data)
    import importlib

    for name in BENCHES:
        importlib.import_module(f"grammargrasp.commands.bench_{name}").register_bench(bsub)


def machine() -> dict:
    return {"machine": platform.machine(), "cpus": os.cpu_count(), "python": platform.python_version()}


def weights_flag(weights: str | None) -> str:
    """`` --weights NAME`` for a bench's recorded command, the default named, so that the command reruns
    with the weights it ran with after the default changes."""
    from ..weights import DEFAULT

    return f" --weights {weights or DEFAULT}"


def _bench_data(args: argparse.Namespace) -> int:
    from ..targets import TargetConfig, generate_targets

    result = {**machine(), "command": f"grammargrasp bench data --count {args.count}"}
    with tempfile.TemporaryDirectory() as tmp:
        for grid in (16, 32):
            count = args.count if grid == 16 else args.count // 2
            parts = max(24, round(count * 24 / 140))
            config = TargetConfig(parts=parts, samples=count, grid=grid)
            for workers in (1, 2):
                out = Path(tmp) / f"t{grid}_{workers}.h5"
                t0 = time.perf_counter()
                generate_targets(out, config, seed=0, workers=workers, progress=False)
                rate = count / (time.perf_counter() - t0)
                result[f"samples_per_s_{grid}_w{workers}"] = round(rate, 1)
                print(f"grid {grid}^3, {workers} worker(s): {rate:8.1f} samples/s")
    result["paper_size_minutes_16_w2"] = round(140_000 / result["samples_per_s_16_w2"] / 60, 2)
    result["speedup_16_w2"] = round(result["samples_per_s_16_w2"] / result["samples_per_s_16_w1"], 2)
    print(f"paper size (140,000 samples at 16^3) on 2 workers: {result['paper_size_minutes_16_w2']} min")
    write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0
