"""Run numerics single-threaded, for identical bits in any process."""

from __future__ import annotations

from threadpoolctl import threadpool_limits


def single_threaded() -> threadpool_limits:
    """Context manager: BLAS and OpenMP thread pools limited to one thread inside it.

    Every matrix here is tiny, so threads only cost; and OpenBLAS's results
    depend on its thread count. A Dask worker limits threads, the main
    process does not: without this a run would differ in the last bits
    between a serial and a parallel study, and a walk's step switching
    amplifies that into different numbers.

    Used as ``with single_threaded():`` around a function's body rather than
    as a decorator, so that mutation testing (docs/mutation.md), which skips
    decorated functions, reaches the simulation loop and the walk.
    """
    return threadpool_limits(limits=1)
