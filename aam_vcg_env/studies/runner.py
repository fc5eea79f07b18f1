"""Run a study's tasks: look them up in the store, compute the missing ones, commit each as it ends.

:class:`StudyRunner` ties a :class:`~aam_vcg_env.studies.store.ResultStore`, an executor (created
only when some task is missing, so a finished study starts no worker) and a progress display.

- :meth:`StudyRunner.run_batch` runs a list of tasks (duplicates by key run once) and returns
  ``{key: result}``; it keeps a bounded window of tasks submitted (twice the executor's workers,
  one for the in-process executor) and stores each result in its own transaction as it arrives.
- :meth:`StudyRunner.evaluate` runs one task and waits for it; it is thread-safe, so adaptive
  searches (the probe's best-response refinement) run as threads that share the executor.

``computed`` and ``cached`` count the tasks this runner sent to the executor and found in the
store; a re-run of a finished study has ``computed == 0``. A task is a :class:`Task` (one mechanism
run, computed by :func:`~aam_vcg_env.studies.tasks.execute_task`) or any object with ``key``,
``to_dict()`` and a ``worker`` function importable by module path that computes it from that dict
(a whole stream: :class:`aam_vcg_env.studies.stream_task.StreamTask`).
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from aam_vcg_env.studies.progress import QuietProgress
from aam_vcg_env.studies.store import ResultStore
from aam_vcg_env.studies.tasks import Task, execute_task


def worker_of(task) -> Callable[[dict], dict]:
    """The function that computes ``task`` from its ``to_dict()`` (``execute_task`` for a :class:`Task`)."""
    return getattr(task, "worker", execute_task)


class StudyRunner:
    def __init__(self, store: ResultStore, executor_factory: Callable[[], Any], progress=None) -> None:
        self.store = store
        self._executor_factory = executor_factory
        self._executor = None
        self.progress = progress or QuietProgress()
        self.computed = 0
        self.cached = 0
        self._lock = threading.Lock()
        self._inflight: dict[str, Future] = {}
        self._memo: dict[str, dict[str, Any]] = {}

    # -- executor --------------------------------------------------------------------------------
    def executor(self):
        with self._lock:
            if self._executor is None:
                self._executor = self._executor_factory()
            return self._executor

    @property
    def workers(self) -> int:
        return 1 if self._executor is None else int(self._executor.workers)

    def close(self, cancel: bool = False) -> None:
        if self._executor is not None:
            self._executor.shutdown(cancel=cancel)
            self._executor = None

    def __enter__(self) -> StudyRunner:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(cancel=exc_type is not None)

    # -- running ---------------------------------------------------------------------------------
    def _record(self, task: Task, result: dict[str, Any]) -> dict[str, Any]:
        self.store.put(task, result)
        clean = {k: v for k, v in result.items() if k not in ("elapsed_s", "worker")}
        with self._lock:
            self._memo[task.key] = clean
            self.computed += 1
        return clean

    def run_batch(self, tasks: Sequence[Task], description: str = "tasks") -> dict[str, dict[str, Any]]:
        """Every task's result (stored or computed now), keyed by task key."""
        unique = list({t.key: t for t in tasks}.values())
        done = self.store.finished(t.key for t in unique)
        with self._lock:
            self.cached += len(done)
            self._memo.update(done)
        todo = [t for t in unique if t.key not in done]
        self.progress.start(description, total=len(unique), completed=len(done))
        try:
            if todo:
                executor = self.executor()
                # a bounded window of submitted tasks: each result is committed as soon as it is
                # back (an in-process executor computes on submit, so its window is one task)
                window = 1 if executor.workers == 1 else 2 * int(executor.workers)
                pending = iter(todo)
                inflight: dict[Future, Task] = {}
                try:
                    while True:
                        while len(inflight) < window and (task := next(pending, None)) is not None:
                            inflight[executor.submit(worker_of(task), task.to_dict())] = task
                        if not inflight:
                            break
                        finished, _ = wait(inflight, return_when=FIRST_COMPLETED)
                        for future in finished:
                            task = inflight.pop(future)
                            done[task.key] = self._record(task, future.result())
                            self.progress.advance()
                except BrokenProcessPool as exc:
                    raise RuntimeError(
                        f"a worker process died ({exc}); {len(self.store)} finished tasks are kept in "
                        f"{self.store.path}, re-run the same command to resume"
                    ) from None
        finally:
            self.progress.stop()
        return done

    def evaluate(self, task: Task, advance: bool = True) -> dict[str, Any]:
        """One task's result, from memory, the store, or computed now (thread-safe, waits).

        ``advance``: count a computed task on the progress display (callers that count their
        evaluations themselves pass False)."""
        key = task.key
        with self._lock:
            if key in self._memo:
                return self._memo[key]
            future = self._inflight.get(key)
            owner = future is None
            if owner:
                future = self._inflight[key] = Future()
        if not owner:
            return future.result()
        try:
            stored = self.store.finished([key]).get(key)
            if stored is not None:
                with self._lock:
                    self._memo[key] = stored
                    self.cached += 1
                result = stored
            else:
                raw = self.executor().submit(worker_of(task), task.to_dict()).result()
                result = self._record(task, raw)
                if advance:
                    self.progress.advance()
            future.set_result(result)
            return result
        except BaseException as exc:
            future.set_exception(exc)
            raise
        finally:
            with self._lock:
                self._inflight.pop(key, None)
