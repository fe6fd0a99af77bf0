"""grammargrasp demo: the README's first command, a short run of every stage that exists.

Generates a small target dataset, draws a gallery of the 24 FeatureNet classes and a few samples,
then runs a short latent exploration with the shipped weights on one generated part: PoWER perturbs
z_C, every decoded pose is executed in MuJoCo, and the best grasp is printed and rendered.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="a short run of the whole pipeline on built-in defaults (seconds)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("demo"), help="folder for the outputs (default ./demo)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.set_defaults(func=run_demo)


def run_demo(args: argparse.Namespace) -> int:
    from .. import plots
    from ..io import read_target
    from ..targets import CLASS_NAMES, PHYS_MASS, PHYS_MOMENTS, TargetConfig, generate_targets
    from .show import target_gallery

    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    data = out / "targets.h5"
    config = TargetConfig(parts=48, samples=240)
    if not data.exists():
        generate_targets(data, config, seed=args.seed, workers=2)
    print(f"[1] targets: {config.samples} augmented samples of {config.parts} FeatureNet parts -> {data}")
    gallery = plots.gallery_figure(target_gallery(16, args.seed), 0.12, out / "classes.png", voxels=False)
    items = []
    for i in (0, 7, 13):
        s = read_target(data, i)
        items.append((f"#{i} {CLASS_NAMES[s.label]}", s.voxels, s.mesh))
        print(f"    sample {i}: {CLASS_NAMES[s.label]:<34} mass {s.physical[PHYS_MASS] * 1000:6.1f} g, "
              f"{int(s.voxels.sum()):4d} of 4096 voxels, principal moments "
              f"{', '.join(f'{m:.2e}' for m in s.physical[PHYS_MOMENTS])} kg m^2")
    samples = plots.samples_figure(items, 0.12, out / "samples.png")
    print(f"    pictures: {gallery} (one part per class), {samples} (voxels beside exact meshes)")
    explore_demo(out, data, args.seed)
    print(f"done in {time.perf_counter() - t0:.1f} s; outputs in {out}/")
    return 0


def explore_demo(out: Path, data: Path, seed: int, index: int = 7, budget: int = 120) -> None:
    """A short latent exploration with the shipped weights on one generated part, rendered."""
    from .. import weights
    from ..errors import InputError
    from ..experiments import explore_part
    from ..fingertips import default_fingertip
    from ..io import read_target
    from ..sim import Scene, SimTarget
    from ..sim.render import render_episode
    from ..targets import CLASS_NAMES

    try:
        grammarizer, side = weights.load()
    except InputError as exc:
        print(f"[2] latent exploration skipped: {exc}")
        return
    sample = read_target(data, index)
    tip = default_fingertip("flat")
    print(f"[2] latent exploration: PoWER perturbs z_C (m_C = {grammarizer.latent}) of sample {index} "
          f"({CLASS_NAMES[sample.label]}) with the flat fingertip; every pose runs in MuJoCo")
    log = out / "explore.jsonl"
    log.unlink(missing_ok=True)
    r = explore_part(sample, tip, grammarizer, "latent", "power", budget, seed, log_path=log, progress=False)
    o = r.best_outcome
    reached = f"80% of 20 reached at episode {r.reached_at}" if r.reached_at else "80% of 20 not reached"
    print(f"    {r.episodes} episodes in {r.wall_time_s:.1f} s, {r.success_rate:.0%} succeeded; {reached}")
    pose = ", ".join(f"{v:.3f}" for v in r.best_pose)
    print(f"    best grasp: {'HELD' if o['success'] else 'FAILED (' + o['failure_reason'] + ')'}, quality "
          f"{o['quality']:.3f} (success {o['quality_success']:.2f} + stability {o['quality_stability']:.2f} + "
          f"force {o['quality_force']:.2f}) at [{pose}]")
    scene = Scene(SimTarget.from_sample(sample), tip)
    picture = out / "best_grasp.png"
    render_episode(scene, r.best_pose, picture)
    print(f"    pictures: {picture}; every episode: {log}")
