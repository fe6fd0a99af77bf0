"""grammargrasp bench scenes: seconds to build the design objective's condition scenes, per pad.

A design search builds, for every distinct pad, one scene per condition of the robust objective (four by
default) on the same part. Two ways are timed in turn, on the same part and the same pads (the first
--pads designs of the fingertip dataset, fitted as a decoded pad is), --repeats times each:

- each: every scene compiled on its own, the part voxelized and merged into boxes for each (how design
  built them before);
- shared: as design builds them now, the part's boxes kept by content and the conditions that change only
  friction or the environment copying one compiled model.

Both must give the same models (friction, masses, geometry; checked on every pad) before a time is reported.
One process, one thread. The figures: docs/benchmarks.md, "Fingertip design".
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from .argtypes import positive_int


def register_bench(bsub: argparse._SubParsersAction) -> None:
    p = bsub.add_parser("scenes", help="seconds per pad to build the design objective's condition scenes",
                        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--targets", required=True, help="target dataset")
    p.add_argument("--fingertips", required=True, help="fingertip dataset (its first designs are the pads)")
    p.add_argument("--sample", type=int, default=144, help="target sample (default 144, the slowest part of "
                                                           "`bench design`)")
    p.add_argument("--pads", type=positive_int, default=40, help="pads (default 40)")
    p.add_argument("--repeats", type=positive_int, default=3, help="timings of each way, in turn (default 3)")
    p.add_argument("--out", type=Path, default=Path("bench_scenes.json"),
                   help="JSON output (default bench_scenes.json)")
    p.set_defaults(func=_run)


def bench_scenes(targets: str, fingertips: str, sample: int = 144, pads: int = 40, repeats: int = 3) -> dict:
    """Figures of ``bench scenes`` as a flat dict."""
    import h5py
    import numpy as np

    from ..design.objective import CONDITIONS, RobustObjective
    from ..environment import Environment
    from ..errors import InputError
    from ..io import read_target
    from ..sim import Scene, SimTarget
    from ..sim import scene as scene_mod
    from ..sim.hand import fingertip_from_voxels

    part = SimTarget.from_sample(read_target(targets, sample))
    if not Path(fingertips).is_file():
        raise InputError(f"{fingertips} does not exist: give a fingertip dataset (`grammargrasp data fingertips`)")
    with h5py.File(fingertips, "r") as f:
        if "designs/voxels" not in f:
            raise InputError(f"{fingertips} has no designs/voxels: give a fingertip dataset (`data fingertips`)")
        occ = np.asarray(f["designs/voxels"][:pads], dtype=bool)
    geoms = [fingertip_from_voxels(o, 0.8, "dataset") for o in occ if o.any()]
    env = Environment()

    def each() -> list[dict[str, Scene]]:
        out = []
        for g in geoms:
            scenes = {}
            for name, cond in CONDITIONS.items():
                scene_mod._BOXES.clear()
                scenes[name] = Scene(*cond(part, g, env))
            out.append(scenes)
        return out

    def shared() -> list[dict[str, Scene]]:
        scene_mod._BOXES.clear()
        objective = RobustObjective(part, env, max_pads=len(geoms) + 1)
        return [objective.scenes(g) for g in geoms]

    times: dict[str, list[float]] = {"each": [], "shared": []}
    built = {}
    for _ in range(repeats):
        for name, way in (("each", each), ("shared", shared)):
            t0 = time.perf_counter()
            built[name] = way()
            times[name].append(time.perf_counter() - t0)
    for a, b in zip(built["each"], built["shared"], strict=True):
        for name in CONDITIONS:
            ma, mb = a[name].model, b[name].model
            for field in ("geom_friction", "geom_size", "geom_pos", "body_mass", "body_inertia", "body_ipos"):
                if not np.array_equal(getattr(ma, field), getattr(mb, field)):
                    raise RuntimeError(f"the two ways built different models ({field}, condition {name})")
    per = {k: [round(t / len(geoms), 5) for t in v] for k, v in times.items()}
    med = {k: float(np.median(v)) for k, v in per.items()}
    return {"sample": sample, "pads": len(geoms), "conditions": len(CONDITIONS), "repeats": repeats,
            "seconds_per_pad": per, "median_seconds_per_pad": {k: round(v, 5) for k, v in med.items()},
            "speedup": round(med["each"] / med["shared"], 2)}


def _run(args: argparse.Namespace) -> int:
    from ..output import write_json
    from .bench import machine

    command = (f"grammargrasp bench scenes --targets {args.targets} --fingertips {args.fingertips} "
               f"--sample {args.sample} --pads {args.pads} --repeats {args.repeats}")
    r = {**machine(), "command": command,
         **bench_scenes(args.targets, args.fingertips, args.sample, args.pads, args.repeats)}
    m = r["median_seconds_per_pad"]
    print(f"{r['conditions']} condition scenes of {r['pads']} pads on sample {r['sample']}: "
          f"{1e3 * m['each']:.1f} ms a pad compiled each, {1e3 * m['shared']:.1f} ms shared ({r['speedup']:.2f}x)")
    write_json(args.out, r)
    print(f"wrote {args.out}")
    return 0
