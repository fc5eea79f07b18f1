"""Where tasks run: one executor interface, a local process pool by default, Ray for clusters.

An executor has ``submit(fn, payload) -> concurrent.futures.Future``, ``workers`` (how many tasks
it runs at once) and ``shutdown(cancel=False)``. The study code only submits tasks and collects
futures, so it does not know where they run. ``fn`` must be importable by module path (the
workers import it): the studies always submit :func:`aam_vcg_env.studies.tasks.execute_task`.

- :class:`InlineExecutor` (``--workers 1``): runs each task in the calling process, one at a
  time (solvers stay built between tasks).
- :class:`ProcessExecutor` (``--workers N``): a :class:`concurrent.futures.ProcessPoolExecutor`
  of ``N`` spawned processes; each builds its solvers once and keeps them.
- :class:`RayExecutor` (``--backend ray [--address ADDR]``): one Ray task (1 CPU) per study task,
  on a running cluster when ``address`` is given (``"auto"`` or ``"ray://host:10001"``), else on
  a local Ray instance started with ``workers`` CPUs. Needs ``pip install "aam-vcg-env[ray]"``,
  and the package installed on every node.

The mechanism is deterministic, so every backend gives the same numbers for the same tasks.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any, Protocol

import planners

BACKENDS = ("local", "ray")


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - macOS, Windows
        return max(1, os.cpu_count() or 1)


class Executor(Protocol):
    workers: int

    def submit(self, fn: Callable[[Any], Any], payload: Any) -> Future: ...

    def shutdown(self, cancel: bool = False) -> None: ...


class InlineExecutor:
    """Runs every task synchronously in this process (serialized by a lock)."""

    workers = 1

    def __init__(self) -> None:
        self._lock = threading.Lock()

    def submit(self, fn: Callable[[Any], Any], payload: Any) -> Future:
        future: Future = Future()
        future.set_running_or_notify_cancel()
        with self._lock:
            try:
                future.set_result(fn(payload))
            except BaseException as exc:  # noqa: BLE001 - handed to the caller through the future
                future.set_exception(exc)
        return future

    def shutdown(self, cancel: bool = False) -> None:
        pass


class ProcessExecutor:
    """A pool of ``workers`` spawned local processes."""

    def __init__(self, workers: int) -> None:
        self.workers = int(workers)
        # spawn, not fork: the driver has threads (progress bar, probe searches), and a fork
        # copies their locks; spawned workers import the package cleanly on every platform.
        self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"))

    def submit(self, fn: Callable[[Any], Any], payload: Any) -> Future:
        return self._pool.submit(fn, payload)

    def shutdown(self, cancel: bool = False) -> None:
        self._pool.shutdown(wait=not cancel, cancel_futures=cancel)


class RayExecutor:
    """Tasks as Ray remote functions (1 CPU each), on a cluster or a local Ray instance."""

    def __init__(self, workers: int | None = None, address: str | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise planners.ValidationError("backend", 'ray is not installed (pip install "aam-vcg-env[ray]")') from None
        self._ray = ray
        self._started = False
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            if address:
                kwargs["address"] = address
            else:
                kwargs["num_cpus"] = int(workers or default_workers())
                # Ray starts its workers at nice 15 (the driver first); here the workers do all the
                # work, so a local instance runs them at normal priority unless the user says otherwise.
                os.environ.setdefault("RAY_worker_niceness", "0")
            ray.init(**kwargs)
            self._started = True
        self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._remotes: dict[Callable, Any] = {}

    def submit(self, fn: Callable[[Any], Any], payload: Any) -> Future:
        remote = self._remotes.get(fn)
        if remote is None:
            remote = self._remotes[fn] = self._ray.remote(num_cpus=1, max_retries=2)(fn)
        return remote.remote(payload).future()

    def shutdown(self, cancel: bool = False) -> None:
        if self._started:
            self._ray.shutdown()
            self._started = False


def make_executor(backend: str = "local", workers: int | None = None, address: str | None = None) -> Executor:
    """The executor of ``--backend`` / ``--workers`` / ``--address``."""
    if backend not in BACKENDS:
        raise planners.ValidationError("backend", f"expected one of {BACKENDS}, got {backend!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise planners.ValidationError("workers", f"must be an integer >= 1, got {workers!r}")
    if backend == "ray":
        return RayExecutor(workers, address)
    if address:
        raise planners.ValidationError("address", "--address needs --backend ray")
    workers = default_workers() if workers is None else workers
    return InlineExecutor() if workers == 1 else ProcessExecutor(workers)
