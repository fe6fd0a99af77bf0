"""Whole runs in parallel: on this process, on local processes, or on a Ray cluster, with the same results.

:func:`map_unordered` runs ``fn(item)`` for every item and yields ``(item, result)`` as each finishes.
Each item is one whole, self-contained run (for ``adapt``: one (pair, seed, agent) run, serial inside),
so results never depend on scheduling; the caller writes them in a fixed order.

- ``serial``: one after another in this process.
- ``process``: ``workers`` processes, forked on Linux while this process has not imported torch (fast
  to start), spawned otherwise (a fork of a process with live torch/OpenMP threads can deadlock). At
  most ``workers`` items are in flight, so when a worker dies the items it may have held
  are known: each is retried once on a fresh pool, then reported failed. A worker exits when its parent
  dies (it polls its parent's pid), so a ``kill -9`` of the command leaves no orphans.
- ``ray``: tasks on a Ray cluster (``address="auto"`` joins a running one, None starts a local
  instance). Ray retries a task once if its worker dies (``max_retries=1``); exceptions raised by the
  task itself are not retried.

An :class:`~grammargrasp.errors.InputError` raised inside an item comes back as an InputError that
names the item (``describe(item)``); an item that failed twice is collected in :class:`RunsFailed`.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from .errors import InputError

log = logging.getLogger(__name__)

BACKENDS = ("serial", "process", "ray")


class RunsFailed(RuntimeError):
    """Items whose worker died twice; the results of all others were delivered."""

    def __init__(self, names: list[str]) -> None:
        super().__init__(f"{len(names)} run(s) failed twice because their worker died ({', '.join(names[:5])}"
                         f"{', ...' if len(names) > 5 else ''}); the other runs are kept: rerun the same command "
                         "to retry them")
        self.names = names


def check_backend(backend: str, workers: int, address: str | None = None) -> None:
    """A clear error for a backend this install or these arguments cannot run."""
    if backend not in BACKENDS:
        raise InputError(f"unknown backend {backend!r}: choose one of {', '.join(BACKENDS)}")
    if workers < 1:
        raise InputError(f"--workers must be >= 1, got {workers}")
    if address is not None and backend != "ray":
        raise InputError("--address joins a Ray cluster: use it with --backend ray")
    if backend == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            raise InputError("the ray backend needs Ray: pip install -e '.[ray]' (or use --backend process)") from None


def watch_parent(parent: int) -> None:
    """In a worker: exit within a second of the parent process ``parent`` dying (it polls its parent pid)."""

    def loop() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(3)  # the parent died: do not outlive it

    threading.Thread(target=loop, daemon=True, name="parent-watch").start()


def _worker_init(parent: int, initializer: Callable[[], None] | None) -> None:
    watch_parent(parent)
    if initializer is not None:
        initializer()


def _named(exc: BaseException, name: str) -> InputError:
    return InputError(f"run {name}: {exc}")


def map_unordered(fn: Callable[[Any], Any], items: Iterable[Any], backend: str = "serial", workers: int = 1,
                  describe: Callable[[Any], str] = str, address: str | None = None,
                  initializer: Callable[[], None] | None = None) -> Iterator[tuple[Any, Any]]:
    """Yield ``(item, fn(item))`` for every item as it finishes (module docstring). ``fn`` and the items
    must pickle for the process and ray backends; ``initializer`` runs once in each worker process."""
    check_backend(backend, workers, address)
    items = list(items)
    if backend == "serial" or (backend == "process" and workers == 1 and initializer is None):
        for it in items:
            try:
                yield it, fn(it)
            except InputError as exc:
                raise _named(exc, describe(it)) from None
        return
    if backend == "process":
        yield from _process_map(fn, items, workers, describe, initializer)
    else:
        yield from _ray_map(fn, items, describe, address, initializer)


def _process_map(fn, items, workers, describe, initializer):
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    attempts = {i: 0 for i in range(len(items))}
    pending = list(range(len(items)))
    failed: list[str] = []
    import sys

    ctx = mp.get_context("fork" if sys.platform.startswith("linux") and "torch" not in sys.modules else "spawn")
    while pending:
        broken: list[int] = []
        with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init,
                                 initargs=(os.getpid(), initializer)) as ex:
            queue, running = list(pending), {}
            pending = []
            while queue or running:
                while queue and len(running) < workers and not broken:
                    i = queue.pop(0)
                    attempts[i] += 1
                    running[ex.submit(fn, items[i])] = i
                if not running:
                    break
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for fut in done:
                    i = running.pop(fut)
                    try:
                        result = fut.result()
                    except BrokenProcessPool:
                        broken.append(i)
                        continue
                    except InputError as exc:
                        raise _named(exc, describe(items[i])) from None
                    yield items[i], result
                if broken:  # the pool is unusable: collect what was in flight and start a fresh one
                    broken += list(running.values())
                    running.clear()
                    pending = queue
                    break
        for i in broken:
            if attempts[i] >= 2:
                failed.append(describe(items[i]))
            else:
                log.warning("a worker died during run %s: retrying it once", describe(items[i]))
                pending.insert(0, i)
    if failed:
        raise RunsFailed(failed)


_RAY_INIT: dict[str, bool] = {}


def _ray_call(fn, item, initializer):
    key = f"{os.getpid()}"
    if initializer is not None and key not in _RAY_INIT:
        initializer()
        _RAY_INIT[key] = True
    return fn(item)


def _ray_map(fn, items, describe, address, initializer):
    import ray
    from ray.exceptions import RayTaskError, WorkerCrashedError

    if not ray.is_initialized():
        ray.init(address=address, include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING)
    remote = ray.remote(max_retries=1, retry_exceptions=False)(_ray_call)
    refs = {remote.remote(fn, it, initializer): i for i, it in enumerate(items)}
    failed: list[str] = []
    while refs:
        done, _ = ray.wait(list(refs), num_returns=1)
        for ref in done:
            i = refs.pop(ref)
            try:
                result = ray.get(ref)
            except WorkerCrashedError:
                failed.append(describe(items[i]))
                continue
            except RayTaskError as exc:
                cause = exc.cause if getattr(exc, "cause", None) is not None else exc
                if isinstance(cause, InputError):
                    raise _named(cause, describe(items[i])) from None
                raise
            yield items[i], result
    if failed:
        raise RunsFailed(failed)
