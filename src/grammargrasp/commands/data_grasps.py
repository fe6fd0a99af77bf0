"""``grammargrasp data grasps``: the simulated grasp dataset (docs/grasps.md)."""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from .argtypes import positive_int


def register_grasps(dsub: argparse._SubParsersAction) -> None:
    from ..parallel import BACKENDS

    g = dsub.add_parser(
        "grasps", help="candidate grasps of (target, fingertip) pairs, each run in MuJoCo",
        description="Draw (target sample, fingertip design) pairs within the autoencoders' train/val/test split "
        "(test parts and designs never mix with training ones), propose candidate TCP poses on each part's "
        "exact mesh (antipodal closing axes with approaches from above and the sides, top-down grasps about "
        "the centre of mass, and random poses as negatives), run every candidate in the simulator, and store "
        "the pose, success, quality and its parts, least holding force, failure reason and environment. "
        "Pairs the hand cannot open around are recorded as such. Parallel over chunks of pairs, resumable "
        "after a kill (rerun the same command), deterministic for a seed.")
    g.add_argument("--targets", required=True, type=Path, help="target dataset (.h5)")
    g.add_argument("--fingertips", required=True, type=Path, help="fingertip dataset (.h5)")
    g.add_argument("--pairs", type=positive_int, default=4000, help="pairs (default 4000: about an hour on 2 cores)")
    g.add_argument("--candidates", type=positive_int, default=64, help="candidate poses per pair (default 64)")
    g.add_argument("--mix", default="0.5,0.3,0.2",
                   help="shares of antipodal, top-down and random candidates (default 0.5,0.3,0.2)")
    g.add_argument("--split-seed", type=int, default=0, help="the autoencoders' split seed (default 0)")
    g.add_argument("--val-fraction", type=float, default=0.1, help="the autoencoders' val share (default 0.1)")
    g.add_argument("--test-fraction", type=float, default=0.1, help="the autoencoders' test share (default 0.1)")
    g.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    g.add_argument("--workers", type=positive_int, default=os.cpu_count() or 1, help="processes (default: all cores)")
    g.add_argument("--backend", choices=BACKENDS, default="process", help="process (default) or ray")
    g.add_argument("--chunk-size", type=positive_int, default=8, help="pairs per task (default 8)")
    g.add_argument("--out", type=Path, default=Path("grasps.h5"), help="output HDF5 (default grasps.h5)")
    g.add_argument("--overwrite", action="store_true", help="replace an existing output")
    g.add_argument("--json", type=Path, default=None, help="also write the summary (rates, coverage) as JSON")
    g.set_defaults(func=_grasps)


def _grasps(args: argparse.Namespace) -> int:
    from ..errors import InputError
    from ..grasps import GraspDataConfig, SamplerConfig, generate_grasps, grasp_summary
    from ..output import strict_json, write_text

    if args.chunk_size <= 0:
        raise InputError(f"--chunk-size must be positive, got {args.chunk_size}")
    try:
        mix = tuple(float(v) for v in args.mix.split(","))
    except ValueError:
        raise InputError(f"--mix {args.mix!r}: give three shares, e.g. 0.5,0.3,0.2") from None
    if len(mix) != 3:
        raise InputError(f"--mix {args.mix!r}: give three shares (antipodal, top-down, random)")
    config = GraspDataConfig(targets=str(args.targets.resolve()), fingertips=str(args.fingertips.resolve()),
                             pairs=args.pairs, candidates=args.candidates, split_seed=args.split_seed,
                             val_fraction=args.val_fraction, test_fraction=args.test_fraction,
                             sampler=SamplerConfig(mix=mix))
    t0 = time.perf_counter()
    out = generate_grasps(args.out, config, args.seed, workers=args.workers, backend=args.backend,
                          chunk_size=args.chunk_size, overwrite=args.overwrite)
    dt = time.perf_counter() - t0
    s = grasp_summary(out)
    s.update(out=str(out), seconds=round(dt, 1), episodes_per_s=round(s["episodes"] / dt, 1))
    print(f"wrote {out}: {s['pairs']} pairs ({s['ungraspable_pairs']} too wide for the hand), {s['episodes']} "
          f"episodes in {dt:.0f} s ({s['episodes_per_s']} episodes/s)")
    print(f"positive rate {s['all']['positive_rate']:.3f}; pairs with a success {s['all']['pairs_with_a_success']} "
          f"of {s['all']['pairs']}; by sampler: " + ", ".join(f"{k} {v['positive_rate']:.3f}"
                                                              for k, v in s["by_sampler"].items()))
    if args.json is not None:
        write_text(args.json, strict_json(s))
    return 0
