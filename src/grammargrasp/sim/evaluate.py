"""Batch grasp evaluation: many poses for one (target, fingertip), serially, on local processes or Ray.

Every backend runs the same :func:`~grammargrasp.sim.episode.run_episode` on a scene compiled once per
worker, with the same per-pose random stream (``SeedSequence(seed).spawn``), so all backends give
identical outcomes for the same inputs and seed (``wall_time_s`` aside).
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from ..environment import Environment
from ..errors import InputError
from ..parallel import BACKENDS, watch_parent
from .config import DEFAULT_CONFIG, EpisodeConfig
from .episode import run_episode, validate_pose
from .hand import FingertipGeometry, fingertip_geometry
from .outcome import GraspOutcome
from .scene import Scene, SimTarget, as_target

log = logging.getLogger(__name__)

_WORKER_SCENE: Scene | None = None  # the worker process's scene, set by its pool initializer


class GraspEvaluator:
    """A reusable batch evaluator: the scene (and worker pool) are made once, then any number of batches.

    Use as a context manager, or call :meth:`close`. The explorers evaluate small batches many times;
    this keeps the pool and the compiled scenes alive between them.
    """

    def __init__(self, target: SimTarget | object, fingertip: object, environment: Environment | None = None,
                 backend: str = "process", workers: int | None = None,
                 config: EpisodeConfig = DEFAULT_CONFIG, start_method: str | None = None) -> None:
        """``start_method``: multiprocessing start method of the process backend (default fork on Linux,
        which shares the compiled scene; pass "spawn" from a parent with live torch/OpenMP threads)."""
        if backend not in BACKENDS:
            raise InputError(f"unknown backend {backend!r}: choose one of {', '.join(BACKENDS)}")
        self.config, self.backend = config, backend
        self.environment = environment or Environment()
        self.target, self.tip = as_target(target), fingertip_geometry(fingertip, config.fingertip_grid)
        self.workers = max(1, workers or os.cpu_count() or 1)
        if backend == "process" and self.workers == 1:
            self.backend = "serial"
        recipe = (self.target, self.tip, self.environment, config)
        self._scene = self._pool = self._actors = None
        if self.backend == "serial":
            self._scene = Scene(*recipe)
        elif self.backend == "process":
            ctx = _context(start_method)
            if ctx.get_start_method() == "fork":  # compile here; forked workers inherit it unpickled
                init, args = _adopt_scene, (os.getpid(), Scene(*recipe))
            else:
                init, args = _init_worker, (os.getpid(), *recipe)
            self._pool = ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=init, initargs=args)
        else:
            self._actors = _ray_actors(recipe, self.workers)

    def evaluate(self, poses: Sequence | np.ndarray, seed: int | None = None) -> list[GraspOutcome]:
        """Outcomes of grasps at ``poses`` ((N, 7) TCP poses in the target frame), in pose order."""
        cfg = self.config
        arr = _as_poses(poses, cfg)
        if len(arr) == 0:
            return []
        if cfg.pose_noise > 0 and seed is None:
            raise InputError("EpisodeConfig.pose_noise > 0 needs a seed")
        seeds = _pose_seeds(seed, len(arr))
        if self._scene is not None:
            return _run_chunk(self._scene, arr, seeds)
        chunks = _chunks(len(arr), self.workers)
        if self._pool is not None:
            futures = [self._pool.submit(_worker_chunk, arr[c], seeds[c]) for c in chunks]
            return [o for f in futures for o in f.result()]
        import ray

        refs = [self._actors[i % self.workers].run.remote(arr[c], seeds[c]) for i, c in enumerate(chunks)]
        return [o for r in ray.get(refs) for o in r]

    def starts_in_collision(self, poses: Sequence | np.ndarray) -> np.ndarray:
        """(N,) bool: which poses would fail at once as start_in_collision (no physics; serial backend)."""
        from .episode import start_collides

        if self._scene is None:
            raise InputError("starts_in_collision needs the serial backend")
        return np.array([start_collides(self._scene, p) for p in _as_poses(poses, self.config)], dtype=bool)

    def close(self) -> None:
        """Stop the workers."""
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
        self._actors = None

    def __enter__(self) -> GraspEvaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def evaluate(target: SimTarget | object, fingertip: object, poses: Sequence | np.ndarray,
             environment: Environment | None = None, backend: str = "process", workers: int | None = None,
             config: EpisodeConfig = DEFAULT_CONFIG, seed: int | None = None) -> list[GraspOutcome]:
    """Outcomes of grasps at ``poses`` ((N, 7) TCP poses in the target frame), in pose order.

    Poses are validated (InputError) before any worker starts; ``workers`` defaults to the CPU count and
    is capped at the number of poses.
    """
    arr = _as_poses(poses, config)  # bad input fails here, before any worker starts
    if len(arr) == 0:
        return []
    if config.pose_noise > 0 and seed is None:
        raise InputError("EpisodeConfig.pose_noise > 0 needs a seed")
    workers = max(1, min(workers or os.cpu_count() or 1, len(arr)))
    with GraspEvaluator(target, fingertip, environment, backend, workers, config) as ev:
        return ev.evaluate(arr, seed)


def _as_poses(poses: Sequence | np.ndarray, config: EpisodeConfig) -> np.ndarray:
    """(N, 7) validated poses (unit quaternions, w >= 0); InputError naming the problem otherwise."""
    try:
        arr = np.asarray(poses, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("poses must be an (N, 7) array of numbers [x, y, z, qw, qx, qy, qz]") from None
    if arr.ndim == 1:
        arr = arr.reshape(1, -1)
    if arr.ndim != 2 or arr.shape[1] != 7:
        raise InputError(f"poses must have shape (N, 7) [x, y, z, qw, qx, qy, qz], got {arr.shape}")
    if len(arr) == 0:
        return arr
    return np.stack([validate_pose(p, config.workspace, config.quat_tolerance) for p in arr])


def _pose_seeds(seed: int | None, n: int) -> list[np.random.SeedSequence | None]:
    if seed is None:
        return [None] * n
    return list(np.random.SeedSequence(seed).spawn(n))


def _chunks(n: int, workers: int) -> list[slice]:
    """About four contiguous chunks per worker, for load balance."""
    k = min(n, workers * 4)
    edges = np.linspace(0, n, k + 1).round().astype(int)
    return [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


def _run_chunk(scene: Scene, poses: np.ndarray, seeds: Sequence) -> list[GraspOutcome]:
    out = []
    for p, s in zip(poses, seeds, strict=True):
        rng = None if s is None else np.random.default_rng(s)
        out.append(run_episode(scene, p, rng=rng))
    return out


def _init_worker(parent: int, target: SimTarget, tip: FingertipGeometry, env: Environment,
                 config: EpisodeConfig) -> None:
    global _WORKER_SCENE
    watch_parent(parent)
    _WORKER_SCENE = Scene(target, tip, env, config)


def _adopt_scene(parent: int, scene: Scene) -> None:
    global _WORKER_SCENE
    watch_parent(parent)  # a worker exits when its parent dies: no orphans after a kill -9
    _WORKER_SCENE = scene


def _worker_chunk(poses: np.ndarray, seeds: list) -> list[GraspOutcome]:
    assert _WORKER_SCENE is not None, "worker scene was not initialised"
    return _run_chunk(_WORKER_SCENE, poses, seeds)


def _context(method: str | None) -> mp.context.BaseContext:
    if method is None:
        method = "fork" if sys.platform.startswith("linux") else "spawn"
    if method not in mp.get_all_start_methods():
        raise InputError(f"unknown start method {method!r}: choose one of {', '.join(mp.get_all_start_methods())}")
    return mp.get_context(method)


class _RayWorker:
    """A Ray actor holding one compiled scene."""

    def __init__(self, target, tip, env, config) -> None:
        self.scene = Scene(target, tip, env, config)

    def run(self, poses, seeds):
        return _run_chunk(self.scene, poses, seeds)


def _ray_actors(recipe: tuple, workers: int) -> list:
    try:
        import ray
    except ImportError:
        raise InputError("the ray backend needs Ray: pip install 'grammargrasp[ray]' "
                         "(or use backend='process')") from None
    if not ray.is_initialized():
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    actor = ray.remote(_RayWorker)
    return [actor.remote(*recipe) for _ in range(workers)]
