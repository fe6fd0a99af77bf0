"""Whole runs in parallel: on this process, on local processes, or on a Ray cluster, with the same results.

:func:`map_unordered` runs ``fn(item)`` for every item and yields ``(item, result)`` as each finishes.
Each item is one whole, self-contained run (for ``adapt``: one (pair, seed, agent) run, serial inside),
so results never depend on scheduling; the caller writes them in a fixed order.

- ``serial``: one after another in this process.
- ``process``: ``workers`` processes, forked on Linux (a worker starts at once, with the modules this
  process has imported; spawned elsewhere). A forked worker of a process that imported torch sets torch
  to one thread before anything else: torch's OpenMP pool does not survive a fork, and a child that
  asks it for two threads deadlocks, while one thread never touches it (tested). Each
  worker holds one item at a time, chosen here (by ``affinity`` where given), so when a worker dies the
  item it held is known: it is retried once on a fresh worker, then reported failed. A worker exits
  when its parent dies (it polls its parent's pid), so a ``kill -9`` of the command leaves no orphans.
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
from collections.abc import Callable, Hashable, Iterable, Iterator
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
    import sys

    if "torch" in sys.modules:  # first, before any torch op (module docstring)
        sys.modules["torch"].set_num_threads(1)
    watch_parent(parent)
    if initializer is not None:
        initializer()


def _named(exc: BaseException, name: str) -> InputError:
    return InputError(f"run {name}: {exc}")


def map_unordered(fn: Callable[[Any], Any], items: Iterable[Any], backend: str = "serial", workers: int = 1,
                  describe: Callable[[Any], str] = str, address: str | None = None,
                  initializer: Callable[[], None] | None = None,
                  affinity: Callable[[Any], Hashable] | None = None) -> Iterator[tuple[Any, Any]]:
    """Yield ``(item, fn(item))`` for every item as it finishes (module docstring). ``fn`` and the items
    must pickle for the process and ray backends; ``initializer`` runs once in each worker process.

    ``affinity(item)`` (process backend): items with the same key go, where possible, to the worker that
    already ran one of them, so what a worker caches for that key (for ``adapt``: a pair's anchored latent
    spaces and compiled scenes) is built once. A free worker takes the first item in ``items`` order whose
    key it has seen, else the first whose key no worker has met, else the first item left; so no worker
    idles while items are left."""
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
        yield from _process_map(fn, items, workers, describe, initializer, affinity)
    else:
        yield from _ray_map(fn, items, describe, address, initializer)


def next_item(queue: list[int], keys: list, seen: set, claimed: set = frozenset()) -> int:
    """Pop and return the first index of ``queue`` whose key a worker has ``seen``; else the first whose
    key no worker has met yet (not in ``claimed``), so two workers do not build the same key's cache;
    else the first index (a free worker helps with another worker's key rather than idle)."""
    for pos, i in enumerate(queue):
        if keys[i] in seen:
            return queue.pop(pos)
    for pos, i in enumerate(queue):
        if keys[i] not in claimed:
            return queue.pop(pos)
    return queue.pop(0)


def _process_map(fn, items, workers, describe, initializer, affinity):
    """One single-process pool per worker slot, so each item's worker is chosen here (for ``affinity``)
    and a worker that dies takes down only its own item, which is retried once on a fresh worker."""
    import multiprocessing as mp
    import sys
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    ctx = mp.get_context("fork" if sys.platform.startswith("linux") else "spawn")
    keys = [affinity(it) for it in items] if affinity is not None else [None] * len(items)
    attempts = [0] * len(items)
    queue = list(range(len(items)))
    pools: list[ProcessPoolExecutor | None] = [None] * workers
    seen: list[set] = [set() for _ in range(workers)]
    running: dict = {}
    failed: list[str] = []
    closing: list[ProcessPoolExecutor] = []

    try:
        while queue or running:
            busy = {slot for slot, _ in running.values()}
            for slot in range(workers):
                if not queue:
                    if slot not in busy and pools[slot] is not None:  # nothing left for it: let it exit now,
                        pools[slot].shutdown(wait=False)            # beside the runs still going
                        closing.append(pools[slot])
                        pools[slot] = None
                    continue
                if slot in busy:
                    continue
                if pools[slot] is None:
                    pools[slot] = ProcessPoolExecutor(1, mp_context=ctx, initializer=_worker_init,
                                                      initargs=(os.getpid(), initializer))
                    seen[slot] = set()
                claimed = set().union(*seen)
                i = next_item(queue, keys, seen[slot], claimed) if affinity is not None else queue.pop(0)
                attempts[i] += 1
                seen[slot].add(keys[i])
                running[pools[slot].submit(fn, items[i])] = (slot, i)
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in done:
                slot, i = running.pop(fut)
                try:
                    result = fut.result()
                except BrokenProcessPool:
                    pools[slot].shutdown(wait=False)
                    pools[slot] = None
                    if attempts[i] >= 2:
                        failed.append(describe(items[i]))
                    else:
                        log.warning("a worker died during run %s: retrying it once", describe(items[i]))
                        queue.insert(0, i)
                    continue
                except InputError as exc:
                    raise _named(exc, describe(items[i])) from None
                yield items[i], result
    finally:
        live = [p for p in pools if p is not None] + closing
        for pool in live:  # every worker is told to stop before any is waited for, so they exit together
            pool.shutdown(wait=False, cancel_futures=True)
        for pool in live:
            pool.shutdown(wait=True)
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
