"""The process pools that run leave-one-out pipelines (``MechanismOptions.workers``): one per worker
count, kept so their workers keep their built solvers."""

from __future__ import annotations

import atexit
import multiprocessing
from concurrent.futures import ProcessPoolExecutor

_POOLS: dict[int, ProcessPoolExecutor] = {}


def worker_pool(workers: int) -> ProcessPoolExecutor:
    """A process pool kept until :func:`shutdown_pools` (at the latest at exit), so its workers keep
    their built solvers. Spawned, not forked: a worker never inherits the caller's threads, locks or
    solver objects, whatever process calls :func:`planners.run`."""
    if workers not in _POOLS:
        _POOLS[workers] = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
    return _POOLS[workers]


def shutdown_pools() -> None:
    """Shut the leave-one-out pools down (queued work is cancelled); the next run starts a fresh pool."""
    while _POOLS:
        _, pool = _POOLS.popitem()
        pool.shutdown(wait=True, cancel_futures=True)


atexit.register(shutdown_pools)
