"""The transactional result store of a study: one SQLite row per finished task.

``store.sqlite`` in the results directory holds one row per task key with the task's JSON, its
result's JSON, its status, the seconds it took and the worker that ran it. Each row is written
in its own transaction and committed as soon as the task finishes (write-ahead log,
``synchronous=FULL``), so a study killed at any moment keeps every finished task and never a
half-written one; the next run of the same command looks the keys up and computes only the
missing tasks. Only the driver process writes; workers return results to it.

A task whose worker raised (``status = "error"``) is stored for the record but does not count
as finished: the next run retries it and replaces the row.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from aam_vcg_env.studies.tasks import ERROR_STATUS, Task, canonical_json

SCHEMA_VERSION = "1"
STORE_NAME = "store.sqlite"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS results (
    key         TEXT PRIMARY KEY,
    task        TEXT NOT NULL,
    result      TEXT NOT NULL,
    status      TEXT NOT NULL,
    elapsed_s   REAL,
    worker      TEXT,
    finished_at REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS meta (
    name  TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
"""


class ResultStore:
    """Finished tasks of one results directory (thread-safe: one connection behind a lock)."""

    def __init__(self, path: str | Path) -> None:
        path = Path(path)
        if path.is_dir() or path.suffix == "":
            path = path / STORE_NAME
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._lock = threading.Lock()
        self._conn = sqlite3.connect(str(path), timeout=60.0, isolation_level=None, check_same_thread=False)
        self._conn.execute("PRAGMA journal_mode=WAL")
        self._conn.execute("PRAGMA synchronous=FULL")
        with self._transaction():
            for statement in _SCHEMA.split(";"):
                if statement.strip():
                    self._conn.execute(statement)
            row = self._conn.execute("SELECT value FROM meta WHERE name = 'schema'").fetchone()
            if row is None:
                self._conn.execute("INSERT INTO meta (name, value) VALUES ('schema', ?)", (SCHEMA_VERSION,))
            elif row[0] != SCHEMA_VERSION:
                raise RuntimeError(f"{path}: store schema {row[0]}, this version reads {SCHEMA_VERSION}")

    # -- transactions ----------------------------------------------------------------------------
    class _Txn:
        def __init__(self, conn: sqlite3.Connection) -> None:
            self.conn = conn

        def __enter__(self) -> sqlite3.Connection:
            self.conn.execute("BEGIN IMMEDIATE")
            return self.conn

        def __exit__(self, exc_type, exc, tb) -> None:
            self.conn.execute("ROLLBACK" if exc_type is not None else "COMMIT")

    def _transaction(self) -> ResultStore._Txn:
        return ResultStore._Txn(self._conn)

    # -- writing ---------------------------------------------------------------------------------
    def put(self, task: Task, result: Mapping[str, Any]) -> None:
        """Record a finished task (one committed transaction); replaces an earlier ``error`` row."""
        result = dict(result)
        elapsed = result.pop("elapsed_s", None)
        worker = result.pop("worker", None)
        with self._lock, self._transaction() as conn:
            conn.execute(
                "INSERT OR REPLACE INTO results (key, task, result, status, elapsed_s, worker, finished_at) "
                "VALUES (?, ?, ?, ?, ?, ?, ?)",
                (
                    task.key,
                    canonical_json(task.to_dict()),
                    json.dumps(result, allow_nan=True),
                    str(result.get("status", "")),
                    elapsed,
                    worker,
                    time.time(),
                ),
            )

    def set_meta(self, name: str, value: Any) -> None:
        with self._lock, self._transaction() as conn:
            conn.execute("INSERT OR REPLACE INTO meta (name, value) VALUES (?, ?)", (name, json.dumps(value)))

    # -- reading ---------------------------------------------------------------------------------
    def get_meta(self, name: str, default: Any = None) -> Any:
        with self._lock:
            row = self._conn.execute("SELECT value FROM meta WHERE name = ?", (name,)).fetchone()
        return default if row is None else json.loads(row[0])

    def finished(self, keys: Iterable[str]) -> dict[str, dict[str, Any]]:
        """``{key: result}`` of the finished tasks among ``keys`` (``error`` rows are not finished)."""
        keys = list(dict.fromkeys(keys))
        found: dict[str, dict[str, Any]] = {}
        with self._lock:
            for start in range(0, len(keys), 500):
                chunk = keys[start : start + 500]
                marks = ",".join("?" * len(chunk))
                rows = self._conn.execute(
                    f"SELECT key, result FROM results WHERE status != ? AND key IN ({marks})",
                    (ERROR_STATUS, *chunk),
                ).fetchall()
                found.update((key, json.loads(result)) for key, result in rows)
        return found

    def get(self, key: str) -> dict[str, Any] | None:
        """The stored result of ``key`` (including an ``error`` row), or None."""
        with self._lock:
            row = self._conn.execute("SELECT result FROM results WHERE key = ?", (key,)).fetchone()
        return None if row is None else json.loads(row[0])

    def records(self) -> list[dict[str, Any]]:
        """Every row, oldest first: ``key``, ``task``, ``result`` (parsed), ``status``, ``elapsed_s``,
        ``worker``, ``finished_at``."""
        with self._lock:
            rows = self._conn.execute(
                "SELECT key, task, result, status, elapsed_s, worker, finished_at FROM results ORDER BY finished_at"
            ).fetchall()
        return [
            {
                "key": key,
                "task": json.loads(task),
                "result": json.loads(result),
                "status": status,
                "elapsed_s": elapsed,
                "worker": worker,
                "finished_at": finished_at,
            }
            for key, task, result, status, elapsed, worker, finished_at in rows
        ]

    def __len__(self) -> int:
        with self._lock:
            return int(self._conn.execute("SELECT COUNT(*) FROM results").fetchone()[0])

    def close(self) -> None:
        with self._lock:
            self._conn.close()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
