"""The transactional result store of a study: one SQLite row per finished task.

``store.sqlite`` in the results directory holds one row per task key with the task's JSON, its
result's JSON, its status, the seconds it took and the worker that ran it. Each row is written
in its own transaction and committed as soon as the task finishes (write-ahead log,
``synchronous=FULL``), so a study killed at any moment keeps every finished task and never a
half-written one; the next run of the same command looks the keys up and computes only the
missing tasks. Only the driver process writes; workers return results to it.

A task whose worker raised (``status = "error"``) is stored for the record but does not count
as finished: the next run retries it and replaces the row.

Several study processes may write one store at once (SQLite's write lock serializes their
transactions; the key is the primary key, so a task both compute is one row, not two). A file
that is not a readable store (not SQLite, corrupted pages, another schema) is a
:class:`StoreError` naming the file, which the command line prints as one line (exit status 2).

``ResultStore.before_commit`` is a fault-injection hook for tests: when set, it is called with
the store and the task inside each :meth:`ResultStore.put` transaction, after the insert and
before the commit (``tests/studies/test_resume.py`` kills a study there).
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from aam_vcg_env.studies.tasks import ERROR_STATUS, Task, canonical_json

#: "2" since inter-sample safety became the default: a task key holds only the options that
#: differ from the defaults, so a schema-1 store's rows (sampled-only safety) would be read as
#: results of today's default; such a store is refused with its schema named, never mixed in
SCHEMA_VERSION = "2"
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


class StoreError(RuntimeError):
    """A results store that cannot be read or written; the message names the file."""


#: how often, and how long apart (s), a new store's switch to WAL mode is tried while another
#: process holds the file
_WAL_ATTEMPTS, _WAL_RETRY_S = 100, 0.05

#: the columns of the ``results`` table this version reads
_COLUMNS = ("key", "task", "result", "status", "elapsed_s", "worker", "finished_at")


class ResultStore:
    """Finished tasks of one results directory (thread-safe: one connection behind a lock)."""

    #: fault-injection hook (tests): ``before_commit(store, task)`` inside each put's transaction
    before_commit: Callable[[ResultStore, Task], None] | None = None

    def __init__(self, path: str | Path) -> None:
        path = Path(path)
        if path.is_dir() or path.suffix == "":
            path = path / STORE_NAME
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._lock = threading.Lock()
        try:
            self._conn = sqlite3.connect(str(path), timeout=60.0, isolation_level=None, check_same_thread=False)
        except sqlite3.Error as exc:
            raise StoreError(f"{path}: cannot open the results store ({exc})") from None
        try:
            self._open()
        except sqlite3.DatabaseError as exc:
            self._conn.close()
            raise StoreError(
                f"{path}: not a readable results store ({exc}); move the file away or choose another --out"
            ) from None
        except StoreError:
            self._conn.close()
            raise

    def _write_ahead_log(self) -> None:
        """Switch the file to WAL mode (kept in the file). The switch needs the file to itself and
        SQLite does not wait for that, so two processes opening a new store at once retry it."""
        for _ in range(_WAL_ATTEMPTS):
            if str(self._conn.execute("PRAGMA journal_mode").fetchone()[0]).lower() == "wal":
                return
            try:
                self._conn.execute("PRAGMA journal_mode=WAL")
                return
            except sqlite3.OperationalError as exc:
                if "locked" not in str(exc):
                    raise
                time.sleep(_WAL_RETRY_S)
        self._conn.execute("PRAGMA journal_mode=WAL")  # the last attempt reports its own error

    def _open(self) -> None:
        """WAL mode, an integrity check, the tables and the schema version."""
        path = self.path
        self._write_ahead_log()
        self._conn.execute("PRAGMA synchronous=FULL")
        check = self._conn.execute("PRAGMA quick_check").fetchone()[0]
        if check != "ok":
            raise StoreError(f"{path}: the results store is corrupted ({check}); move it away or choose another --out")
        with self._transaction():
            for statement in _SCHEMA.split(";"):
                if statement.strip():
                    self._conn.execute(statement)
            columns = tuple(row[1] for row in self._conn.execute("PRAGMA table_info(results)"))
            if columns != _COLUMNS:
                raise StoreError(f"{path}: its results table has columns {list(columns)}, expected {list(_COLUMNS)}")
            row = self._conn.execute("SELECT value FROM meta WHERE name = 'schema'").fetchone()
            if row is None:
                self._conn.execute("INSERT INTO meta (name, value) VALUES ('schema', ?)", (SCHEMA_VERSION,))
            elif row[0] != SCHEMA_VERSION:
                raise StoreError(f"{path}: store schema {row[0]}, this version reads {SCHEMA_VERSION}")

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
            if ResultStore.before_commit is not None:
                ResultStore.before_commit(self, task)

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
