"""Keep the memory a training step frees for the next one (glibc's allocator only).

glibc's ``malloc`` serves every block above its mmap threshold (at most 32 MiB) with a fresh ``mmap``
and hands it back to the kernel on ``free``. A 32^3 voxel autoencoder allocates activations of hundreds
of MiB at every step, so each step maps, zero-fills and unmaps them again: about 200,000 page faults a
second, a third of the process's CPU time spent in the kernel (measured here, docs/benchmarks.md).

:func:`keep_freed_memory` tells the allocator to serve large blocks from its heap as well and to keep
freed memory mapped, so the next step reuses the pages it has already touched. It changes where tensors
live, never what is computed: a run trains to the same bytes either way (tested). The process then
keeps its peak memory until it ends, which a training process does anyway.

``GRAMMARGRASP_MALLOC=system`` leaves the allocator as it is.
"""

from __future__ import annotations

import ctypes
import logging
import os
import sys

log = logging.getLogger(__name__)

ENV = "GRAMMARGRASP_MALLOC"
# glibc's mallopt parameters (malloc.h)
M_TRIM_THRESHOLD = -1
M_MMAP_MAX = -4
TRIM_THRESHOLD = 2**31 - 1  # the largest the int parameter takes: the heap is trimmed only past 2 GiB free

_applied: bool | None = None


def keep_freed_memory() -> bool:
    """Ask glibc to serve large blocks from its heap and keep freed memory mapped; -> whether it is in
    effect. Idempotent; does nothing (False) off glibc or with ``GRAMMARGRASP_MALLOC=system``."""
    global _applied
    if _applied is not None:
        return _applied
    setting = os.environ.get(ENV, "keep")
    if setting not in ("keep", "system"):
        log.warning("%s=%s is neither keep nor system; using keep", ENV, setting)
    if setting == "system" or not sys.platform.startswith("linux"):
        _applied = False
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        _applied = False
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    # mallopt returns 1 on success; musl's stub returns 0 for everything
    _applied = mallopt(M_MMAP_MAX, 0) == 1 and mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
    return _applied


def allocator() -> str:
    """What a benchmark or a sidecar records: "keep" where :func:`keep_freed_memory` is in effect, else
    "system"."""
    return "keep" if _applied else "system"
