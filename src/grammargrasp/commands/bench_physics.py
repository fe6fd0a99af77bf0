"""``grammargrasp bench physics``: the physics checks of docs/simulator.md, as figures in a table and JSON.

``grammargrasp bench`` picks up :func:`register_bench`; :func:`grammargrasp.sim.checks.run_checks` is the
plain function. ``--quick`` runs a few cases of each check (seconds); the full run is what the doc quotes.
``--ablations`` runs :func:`grammargrasp.sim.ablations.run_ablations` instead: each justified setting changed.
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
    p.add_argument("--ablations", action="store_true",
                   help="instead of the checks, rebuild scenes with each setting docs/simulator.md justifies "
                   "changed (impratio, finger armature and limits, contact softness, fingertip grid, merged "
                   "boxes) and print what changes (minutes; with --quick, seconds)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sampled parts, fingertips and poses")
    p.add_argument("--out", type=Path, default=None,
                   help="JSON output (default physics.json, or physics_ablations.json with --ablations)")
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


def ablation_table(r: dict[str, object]) -> str:
    """The human lines of an ablation result."""
    def num(value: object, fmt: str = ".2f") -> str:
        return "n/a" if value is None else f"{value:{fmt}}"

    def batch(p: str) -> str:
        return (f"{r[p + '_ran_physics']} of {r[p + '_poses']} ran physics: {r[p + '_unstable']} unstable, "
                f"{r[p + '_ejected']} spun > {r['config']['eject_speed_rad_s']:g} rad/s (max "
                f"{num(r[p + '_part_spin_max_rad_s'], '.1f')}), {r[p + '_held']} held, hold creep p50/max "
                f"{num(r[p + '_hold_creep_p50_mm'], '.3f')}/{num(r[p + '_hold_creep_max_mm'], '.3f')} mm, "
                f"penetration max {num(r[p + '_penetration_max_mm'])} mm")

    c = r["config"]
    block = " x ".join(f"{e * 1e3:g}" for e in c["block_m"]) + " mm block"
    lines = [f"ablation (tilted top grasps of a {block} unless said)"]
    for imp in c["impratios"]:
        p = f"impratio_{imp:g}"
        lines.append(f"{f'impratio {imp:g}':<34} {batch(p)}; centred grasp F {num(r[p + '_centred_force_N'], '.3f')}"
                     f" N ({num(r[p + '_centred_coulomb_ratio'], '.3f')} of Coulomb)")
    for name, what in (("default", "finger armature, limits as built"),
                       ("light_armature", f"finger armature {r['armature_light_kg']:g} kg"),
                       ("soft_limits", "MuJoCo default limit softness")):
        p = f"armature_{name}"
        lines.append(f"{what:<34} {batch(p)}; misses {r[p + '_missed']}, overshoot max "
                     f"{num(r[p + '_miss_overshoot_max_mm'])} mm; a deliberate miss overshoots "
                     f"{num(r[p + '_miss_overshoot_mm'])} mm")
    for key, what in (("stiff", "contacts as built"), ("mujoco_default", "MuJoCo default contacts")):
        p = f"contacts_{key}"
        lines.append(f"{what:<34} {r['contacts_grip_force_N']:g} N centred squeeze of a "
                     f"{r['contacts_edge_m'] * 1e3:g} mm block: hand-part {num(r[p + '_close_hand_part_mm'])} mm, "
                     f"part-table {num(r[p + '_close_part_table_mm'])} mm while closing; episode peaks "
                     f"{num(r[p + '_peak_hand_part_mm'])} / {num(r[p + '_peak_part_table_mm'])} mm (limit "
                     f"{r['contacts_depth_limit_mm']:g} mm: {r[p + '_lifted_limit_outcome']}, F "
                     f"{num(r[p + '_lifted_limit_force_N'], '.3f')} N); with the 3 mm limit: {r[p + '_outcome']}")
        lines.append(f"{'  tilted top grasps':<34} {r[p + '_tilted_ran_physics']} of "
                     f"{r['contacts_tilted_poses']} ran physics: hand-part max {num(r[p + '_tilted_hand_part_max_mm'])}"
                     f" mm, part-table p50/max {num(r[p + '_tilted_part_table_p50_mm'])}/"
                     f"{num(r[p + '_tilted_part_table_max_mm'])} mm")
    for fam in c["grid_families"]:
        p = f"grid_{fam}"
        lines.append(f"{f'fingertip grid, {fam}':<34} boxes {r[p + '_16_boxes']} at 16^3, {r[p + '_32_boxes']} at "
                     f"32^3; episode {num(r[p + '_16_episode_ms'], '.1f')} / {num(r[p + '_32_episode_ms'], '.1f')}"
                     f" ms (x{num(r[p + '_cost_ratio'])}); held {r[p + '_16_held']} / {r[p + '_32_held']} of "
                     f"{r['grid_poses']}")
    for key, what in (("merged", "target boxes merged"), ("per_voxel", "one box per voxel")):
        p = f"voxel_{key}"
        lines.append(f"{what:<34} {r['voxel_edge_m'] * 1e3:g} mm block, {r[p + '_boxes']} boxes: "
                     f"{num(r[p + '_episode_s'], '.3f')} s per episode over {r['voxel_episodes']} "
                     f"({r[p + '_outcomes']}), compile {num(r[p + '_compile_s'], '.3f')} s; least holding forces "
                     f"{r[p + '_forces_N']} N")
    lines.append(f"{'  one box per voxel / merged':<34} x{r['voxel_cost_ratio']:.0f} episode time")
    return "\n".join(lines)


def _main(args: argparse.Namespace) -> int:
    import time

    import mujoco
    import numpy as np

    from ..output import git_revision, write_json
    from ..sim.checks import QUICK, ChecksConfig, run_checks
    from .bench import machine

    if args.ablations:
        from ..sim.ablations import QUICK_ABLATIONS, AblationsConfig, run_ablations

        config, run, show = (QUICK_ABLATIONS if args.quick else AblationsConfig()), run_ablations, ablation_table
    else:
        config, run, show = (QUICK if args.quick else ChecksConfig()), run_checks, table
    out = args.out or Path("physics_ablations.json" if args.ablations else "physics.json")
    command = (f"grammargrasp bench physics{' --ablations' if args.ablations else ''}"
               f"{' --quick' if args.quick else ''} --seed {args.seed}")
    t0 = time.perf_counter()
    figures = run(config, seed=args.seed, progress=True)
    result = {**machine(), "command": command, "seed": args.seed, "quick": bool(args.quick),
              "ablations": bool(args.ablations), "git_revision": git_revision(),
              "mujoco_version": mujoco.__version__, "numpy_version": np.__version__,
              "config": config.to_dict(), **figures, "total_wall_s": time.perf_counter() - t0}
    print(show(result))
    print(f"total {result['total_wall_s']:.1f} s")
    write_json(out, result)
    print(f"wrote {out}")
    return 0
