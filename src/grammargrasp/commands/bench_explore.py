"""``grammargrasp bench explore``: explorer episodes/s beside the bare evaluator on the same poses.

Each explorer runs a fixed budget on one generated part with the flat fingertip; then the very poses it
chose are evaluated again with no explorer at all. ``overhead_ratio = bare time / explorer time`` over
the batches (set-up, such as compiling the scene or anchoring z_C, excluded) shows what asking,
decoding, rewards and the policy update cost (1.0: nothing; goal >= 0.9). With 1 and 2 workers.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np


def register_bench(bsub: argparse._SubParsersAction) -> None:
    p = bsub.add_parser("explore", help="explorer episodes/s vs the bare evaluator (overhead ratio)",
                        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--budget", type=int, default=200, help="episodes per explorer run (default 200)")
    p.add_argument("--weights", default=None, help="AE3 checkpoint for the latent runs (default: shipped)")
    p.add_argument("--out", type=Path, default=Path("bench_explore.json"), help="JSON output")
    p.set_defaults(func=_run)


def bench_explore(budget: int = 200, weights: str | None = None) -> dict:
    """Figures of :mod:`bench explore` as a flat dict."""
    from .. import weights as shipped
    from ..errors import InputError
    from ..experiments import explore_part
    from ..fingertips import default_fingertip
    from ..io import TargetSample
    from ..sim import GraspEvaluator, SimTarget
    from ..targets import Augmentation, TargetConfig, class_id, sample_part, voxelize_part
    from ..voxels import mass_properties

    config = TargetConfig(parts=1, samples=1)
    spec = sample_part(np.random.default_rng(0), class_id("blind_hole"), config)
    part, mesh = spec.part(), spec.mesh()
    vox, _ = voxelize_part(part, Augmentation(np.array([1.0, 0, 0, 0]), 1.0), 16, config.extent)
    mp = mass_properties(mesh, config.density)
    physical = np.concatenate([[mp.mass], mp.com, mp.principal_moments, [spec.friction]])
    sample = TargetSample(vox.astype(bool), physical, np.array([50.0, 20.0, 0.0]), mesh, spec.class_id, "blind_hole",
                          config.density)
    tip = default_fingertip("flat")
    try:
        grammarizer, _ = shipped.load(weights)
    except InputError:
        if weights is not None:  # weights the user named must load: never skip their runs silently
            raise
        grammarizer = None
    result: dict = {"budget": budget, "target": "blind_hole (seed 0)", "fingertip": "flat"}
    runs = [(s, e) for s in ("pose", "latent") for e in ("power", "cmaes") if s == "pose" or grammarizer]
    for workers in (1, 2):
        backend = "process" if workers > 1 else "serial"
        for space, explorer in runs:
            with tempfile.TemporaryDirectory() as tmp:
                log = Path(tmp) / "e.jsonl"
                r = explore_part(sample, tip, grammarizer, space, explorer, budget, 0, log_path=log,
                                 backend=backend, workers=workers, stop=None, progress=False)
                t_explore = r.wall_time_s  # the batches: ask, decode, simulate, reward, tell (no set-up)
                lines = [json.loads(x) for x in log.read_text().splitlines()]
            poses = np.array([x["pose"] for x in lines])
            batches = [np.array([x["pose"] for x in lines if x["batch"] == b]) for b in sorted({x["batch"]
                                                                                                  for x in lines})]
            with GraspEvaluator(SimTarget(mesh, friction=spec.friction), tip, backend=backend,
                                workers=workers) as ev:
                t0 = time.perf_counter()
                for b in batches:
                    ev.evaluate(b)
                t_bare = time.perf_counter() - t0
            key = f"{space}_{explorer}_w{workers}"
            result[f"{key}_episodes_per_s"] = round(len(poses) / t_explore, 1)
            result[f"{key}_bare_episodes_per_s"] = round(len(poses) / t_bare, 1)
            result[f"{key}_overhead_ratio"] = round(t_bare / t_explore, 3)
            result[f"{key}_success_rate"] = round(r.success_rate, 3)
    if grammarizer is None:
        result["note"] = "no weights: latent runs skipped"
    return result


def _run(args: argparse.Namespace) -> int:
    from ..output import write_json
    from .bench import machine, weights_flag

    result = {**machine(), "command": f"grammargrasp bench explore --budget {args.budget}{weights_flag(args.weights)}",
              **bench_explore(args.budget, args.weights)}
    for k, v in result.items():
        if k.endswith("_overhead_ratio"):
            base = k[: -len("_overhead_ratio")]
            rate, bare = result[base + "_episodes_per_s"], result[base + "_bare_episodes_per_s"]
            print(f"{base:22s} {rate:7.1f} ep/s, bare {bare:7.1f} ep/s, ratio {v:.3f}")
    write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0
