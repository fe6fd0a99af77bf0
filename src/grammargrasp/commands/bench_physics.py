"""``grammargrasp bench physics``: the physics checks of docs/simulator.md, as figures in a table and JSON.

``grammargrasp bench`` picks up :func:`register_bench`; :func:`grammargrasp.sim.checks.run_checks` is the
plain function. ``--quick`` runs a few cases of each check (seconds); the full run is what the doc quotes.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register_bench(bsub) -> None:
    """Add ``grammargrasp bench physics`` to the ``bench`` subparsers."""
    p = bsub.add_parser("physics", help="physics checks: Coulomb holding force, humidity, gravity, random poses",
                        description="Check the grasp simulator against Coulomb's m g / (2 mu) on blocks and on "
                        "every FeatureNet class, the humidity and gravity responses, and random poses over "
                        "FeatureNet parts and every fingertip family (NaN, exceptions, instability, "
                        "penetration). Prints a table and writes the figures as JSON.")
    p.add_argument("--quick", action="store_true", help="a few cases of each check (seconds), for smoke tests")
    p.add_argument("--seed", type=int, default=0, help="seed of the sampled parts, fingertips and poses")
    p.add_argument("--out", type=Path, default=Path("physics.json"), help="JSON output (default physics.json)")
    p.set_defaults(func=_main)


def table(r: dict[str, object]) -> str:
    """The human lines of a physics-check result."""
    def num(value: object, fmt: str = ".2f") -> str:
        return "n/a" if value is None else f"{value:{fmt}}"

    def span(key: str, fmt: str = ".2f") -> str:
        return f"{num(r[key + '_min'], fmt)}-{num(r[key + '_max'], fmt)}"

    lines = [
        f"{'check':<46} result",
        f"{'Coulomb, blocks (F_hold / (m g / 2 mu))':<46} {span('coulomb_blocks_ratio')} over "
        f"{r['coulomb_blocks_ratio_compared']} of {r['coulomb_blocks_cases']} ({r['coulomb_blocks_held']} held, "
        f"{r['coulomb_blocks_floor_limited']} under the force floor); min {r['coulomb_blocks_ratio_min_case']}, "
        f"max {r['coulomb_blocks_ratio_max_case']}; F {span('coulomb_blocks_force_N')} N",
        f"{'Coulomb, FeatureNet classes':<46} {span('featurenet_ratio')} ({r['featurenet_held']}/"
        f"{r['featurenet_classes']} held, {r['featurenet_boxes_min']}-{r['featurenet_boxes_max']} boxes); "
        f"min {r['featurenet_ratio_min_case']}, max {r['featurenet_ratio_max_case']}",
        f"{'humidity 0 % vs 60 %: |F ratio / k ratio - 1|':<46} {span('humidity_deviation_pct', '.1f')} % "
        f"(k ratio {r['humidity_friction_factor_ratio']:.3f}, F ratio {span('humidity_force_ratio', '.3f')}; "
        f"{r['humidity_held']}/{r['humidity_cases']} held)",
        f"{'gravity (F_hold / (m g / 2 mu))':<46} {span('gravity_ratio')} ({r['gravity_held']}/"
        f"{r['gravity_cases']} held); min {r['gravity_ratio_min_case']}, max {r['gravity_ratio_max_case']}",
    ]
    for s, what in (("anywhere", "anywhere"), ("near", "tilted top grasps near the part")):
        def f(key: str, s: str = s) -> object:
            return r[f"poses_{s}_{key}"]

        lines.append(f"{f'random poses, {what}':<46} {f('n')} poses, {f('ran_physics')} ran physics, "
                     f"{f('success')} held: {f('nonfinite')} non-finite, {f('exceptions')} exceptions, "
                     f"{f('unstable')} unstable")
        lines.append(f"{'  hand-part penetration (episodes that ran)':<46} p50 {num(f('penetration_p50_mm'))}, "
                     f"p99 {num(f('penetration_p99_mm'))}, max {num(f('penetration_max_mm'))} mm")
    lines.append(f"{'  random poses over':<46} {r['poses_parts']} parts ({r['poses_classes']} classes, "
                 f"{r['poses_families']} fingertip families), {r['poses_episodes_per_s']:.0f} episodes/s")
    lines.append(f"{'  time per episode (both sets)':<46} " + ", ".join(
        f"{k.replace('_', ' ')} {num(r[f'poses_{k}_ms_mean'])} ms ({r[f'poses_{k}_count']}, "
        f"{num(r[f'poses_{k}_steps_mean'], '.0f')} steps)" for k in ("success", "missed", "start_in_collision")))
    for key in ("featurenet_not_held", "poses_anywhere_unstable_cases", "poses_near_unstable_cases"):
        if r[key]:
            lines.append(f"  {key}: {r[key]}")
    return "\n".join(lines)


def _main(args: argparse.Namespace) -> int:
    import time

    import mujoco
    import numpy as np

    from ..dataset import git_revision
    from ..sim.checks import QUICK, ChecksConfig, run_checks
    from .bench import machine, write_json

    config = QUICK if args.quick else ChecksConfig()
    command = f"grammargrasp bench physics{' --quick' if args.quick else ''} --seed {args.seed}"
    t0 = time.perf_counter()
    figures = run_checks(config, seed=args.seed, progress=True)
    result = {**machine(), "command": command, "seed": args.seed, "quick": bool(args.quick),
              "git_revision": git_revision(), "mujoco_version": mujoco.__version__, "numpy_version": np.__version__,
              "config": config.to_dict(), **figures, "total_wall_s": time.perf_counter() - t0}
    print(table(result))
    print(f"total {result['total_wall_s']:.1f} s")
    write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0
