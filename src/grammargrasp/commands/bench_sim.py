"""``grammargrasp bench sim``: episodes per second on 1 and 2 workers, and the raw stepping they need.

``grammargrasp bench`` picks up :func:`register_bench`; :func:`bench_sim` is the plain function.
The raw cost is MuJoCo's own timer of ``mj_step`` (``mjTIMER_STEP``) over
the same episodes, so ``episode_to_raw_ratio`` is the overhead of the episode logic in Python.
"""

from __future__ import annotations

import logging
import os
import platform
import time
from pathlib import Path

import mujoco
import numpy as np

from ..output import write_json
from ..sim import EpisodeConfig, GraspEvaluator, Scene, SimTarget, run_episode

log = logging.getLogger(__name__)


def bench_target(seed: int = 0) -> SimTarget:
    """A FeatureNet part of 10-30 boxes at 32^3 (blind hole)."""
    from .. import targets

    spec = targets.sample_part(np.random.default_rng(seed), targets.class_id("blind_hole"),
                               targets.TargetConfig(parts=1, samples=1))
    return SimTarget(spec.mesh(), friction=0.4, name=f"blind_hole edge {spec.edge:.3f} m")


def bench_poses(n: int, rng: np.random.Generator) -> np.ndarray:
    """Top-down grasps with yaw anywhere and a few millimetres of offset: mostly full episodes."""
    yaw = rng.uniform(-np.pi, np.pi, n)
    q = np.stack([np.zeros(n), np.cos(yaw / 2), np.sin(yaw / 2), np.zeros(n)], axis=1)  # z down
    r = np.column_stack([rng.normal(0, 0.004, (n, 2)), rng.uniform(0.0, 0.01, n)])
    return np.concatenate([r, q], axis=1)


def bench_sim(out: str | Path | None = None, episodes: int = 200, seed: int = 0,
              fingertip: str = "flat") -> dict[str, object]:
    """Measure the simulator; write the figures as JSON to ``out`` when given and return them."""
    from ..fingertips import resolve_fingertip

    config = EpisodeConfig()
    target, tip = bench_target(seed), resolve_fingertip(fingertip)
    poses = bench_poses(episodes, np.random.default_rng(seed))
    t0 = time.perf_counter()
    scene = Scene(target, tip, config=config)
    compile_s = time.perf_counter() - t0
    run_episode(scene, poses[0])  # warm-up
    wall = raw = 0.0
    steps = successes = 0
    t0 = time.perf_counter()
    for p in poses:
        o = run_episode(scene, p)
        timer = scene.data.timer[mujoco.mjtTimer.mjTIMER_STEP]
        wall += o.wall_time_s
        raw += timer.duration
        steps += o.n_steps
        successes += o.success
    serial_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    with GraspEvaluator(target, tip, backend="process", workers=2, config=config) as ev:
        ev.evaluate(poses[:2])  # start both workers
        startup_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        ev.evaluate(poses)
        two_s = time.perf_counter() - t0
    eps1, eps2 = episodes / serial_s, episodes / two_s
    result: dict[str, object] = {
        "target": target.name, "fingertip": fingertip, "target_boxes": scene.n_boxes,
        "episodes": episodes, "success_rate": successes / episodes,
        "steps_per_episode": steps / episodes, "scene_compile_s": compile_s, "pool_startup_s": startup_s,
        "episodes_per_s_1_worker": eps1, "episodes_per_s_2_workers": eps2,
        "speedup_2_workers": eps2 / eps1, "episode_ms": 1e3 * wall / episodes,
        "raw_step_us": 1e6 * raw / max(steps, 1), "raw_stepping_ms_per_episode": 1e3 * raw / episodes,
        "episode_to_raw_ratio": wall / raw if raw > 0 else None,
        "cpu_count": os.cpu_count(), "machine": platform.processor() or platform.machine(),
        "mujoco_version": mujoco.__version__,
    }
    if out is not None:
        write_json(out, result)
    return result


def summary(result: dict[str, object]) -> str:
    """The human lines of a bench result."""
    return (f"sim: {result['episodes_per_s_1_worker']:.1f} episodes/s on 1 worker, "
            f"{result['episodes_per_s_2_workers']:.1f} on 2 (x{result['speedup_2_workers']:.2f}); "
            f"{result['episode_ms']:.1f} ms per episode of {result['steps_per_episode']:.0f} steps, raw "
            f"mj_step {result['raw_stepping_ms_per_episode']:.1f} ms (ratio "
            f"{result['episode_to_raw_ratio']:.2f}); {result['target_boxes']} target boxes")


def register_bench(bsub) -> None:
    """Add ``grammargrasp bench sim`` to the lead's ``bench`` subparsers."""
    p = bsub.add_parser("sim", help="grasp simulator episodes/s on 1 and 2 workers, and the raw mj_step cost",
                        description="Time grasp episodes (top-down grasps of a FeatureNet part) serially and "
                        "on 2 worker processes, and compare an episode with the mj_step time it needs.")
    p.add_argument("--episodes", type=int, default=200, help="episodes per measurement (default 200)")
    p.add_argument("--seed", type=int, default=0, help="seed of the benchmark poses")
    p.add_argument("--out", type=Path, default=Path("bench_sim.json"), help="JSON output")
    p.set_defaults(func=_main)


def _main(args) -> int:
    from .bench import machine

    if args.episodes < 2:
        from ..errors import InputError

        raise InputError(f"--episodes must be at least 2, got {args.episodes}")
    result = {**machine(), "command": f"grammargrasp bench sim --episodes {args.episodes}",
              **bench_sim(None, episodes=args.episodes, seed=args.seed)}
    print(summary(result))
    write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0
