"""Where the leave-one-out pipelines run (``MechanismOptions.workers`` and ``pipelines``): a local
process pool per worker count, or Ray tasks; kept so their workers keep their built solvers."""

from __future__ import annotations

import atexit
import multiprocessing
import os
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any

from planners.errors import ValidationError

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
    _RAY_REMOTES.clear()


_RAY_REMOTES: dict[Callable, Any] = {}


def ray_submit(fn: Callable, workers: int, *args) -> Future:
    """``fn(*args)`` as a Ray task (1 CPU) whose result arrives as a :class:`concurrent.futures.Future`.

    Connects with ``ray.init()`` when Ray is not running in this process: to the cluster
    ``RAY_ADDRESS`` names, else to a local instance started for it with ``workers`` CPUs (every core
    of the machine when ``workers`` is 1), its workers at normal priority (not Ray's nice 15: they
    do all the work). ``fn`` must be importable by module path on every node."""
    try:
        import ray
    except ImportError:
        raise ValidationError("pipelines", 'ray is not installed (pip install "aam-vcg-env[ray]")') from None
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if not os.environ.get("RAY_ADDRESS"):
            kwargs["num_cpus"] = workers if workers > 1 else os.cpu_count() or 1
            os.environ.setdefault("RAY_worker_niceness", "0")
        ray.init(**kwargs)
        _RAY_REMOTES.clear()  # remote functions of an earlier Ray session are not this one's
    remote = _RAY_REMOTES.get(fn)
    if remote is None:
        remote = _RAY_REMOTES[fn] = ray.remote(num_cpus=1, max_retries=2)(fn)
    return remote.remote(*args).future()


def submit(fn: Callable, workers: int, pipelines: str, *args) -> Future:
    """``fn(*args)`` on the process pool of ``workers`` (``pipelines="processes"``) or as a Ray task."""
    if pipelines == "ray":
        return ray_submit(fn, workers, *args)
    return worker_pool(workers).submit(fn, *args)


atexit.register(shutdown_pools)
