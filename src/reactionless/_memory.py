"""glibc's malloc told to keep freed memory for the next walk instead of giving it back to the system.

A walk allocates its records afresh for every phase (the engine's output, the planar record, the walk's
concatenation). With glibc's defaults the large blocks are mapped with ``mmap`` and unmapped when freed, and
the heap's top is trimmed, so every phase pays the kernel again to hand out zeroed pages: about 15,000 page
faults a walk, 7 % of its time in the kernel (docs/benchmarks.md, measured on 8 normal walks: 157k page faults
and 0.61 s of system time against 40k and 0.22 s with these settings, the same peak memory, 250 MB).

The settings, the same in both places:

* ``mmap_threshold`` 32 MiB: blocks below it come from the heap (glibc's largest accepted value on 64 bits,
  ``DEFAULT_MMAP_THRESHOLD_MAX``; a walk's largest array is about 10 MB);
* ``trim_threshold`` 256 MiB: freed memory at the top of the heap is kept up to that much.

Dask's worker processes get them as the environment variables glibc reads at start
(:data:`WORKER_ENVIRONMENT`, set by ``study._local_cluster``); a process already running (the command line)
sets them with ``mallopt`` (:func:`keep_freed_memory`). Neither changes a result: only where memory comes
from. Other C libraries ignore the variables, and :func:`keep_freed_memory` does nothing there.
"""

from __future__ import annotations

import ctypes

__all__ = ["MMAP_THRESHOLD", "TRIM_THRESHOLD", "WORKER_ENVIRONMENT", "keep_freed_memory"]

MMAP_THRESHOLD = 32 * 1024 * 1024
TRIM_THRESHOLD = 256 * 1024 * 1024

#: The environment of a Dask worker process (glibc's names for the two settings).
WORKER_ENVIRONMENT = {"MALLOC_MMAP_THRESHOLD_": str(MMAP_THRESHOLD), "MALLOC_TRIM_THRESHOLD_": str(TRIM_THRESHOLD)}

# mallopt's parameter numbers (glibc's malloc.h)
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


def keep_freed_memory() -> bool:
    """Set both thresholds in this process with glibc's ``mallopt``; True if glibc took both.

    Does nothing and returns False where the C library has no ``mallopt`` (not glibc).
    """
    try:
        mallopt = ctypes.CDLL(None).mallopt  # among the symbols already loaded: glibc's, where it is the C library
    except (OSError, AttributeError, TypeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    took_mmap = bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD))  # both set, whatever the first answers
    took_trim = bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
    return took_mmap and took_trim
