"""A study command run as a child process with a fault-injection hook in its store (not a test module).

``python tests/studies/study_child.py sweep ...`` runs ``aam-vcg sweep ...`` with
:attr:`ResultStore.before_commit` set from the environment:

- ``KILL_AT_COMMIT=k`` (k >= 1): at the k-th stored task, between its insert and its commit, the
  process kills its own process group with SIGKILL (the study and any worker processes), so the
  transaction is cut off mid-way;
- ``SLEEP_IN_COMMIT=s``: sleep ``s`` seconds inside each transaction (holding the write lock),
  so concurrent writers contend for the store.
"""

from __future__ import annotations

import os
import signal
import sys
import time

from aam_vcg_env import cli
from aam_vcg_env.studies.store import ResultStore


def main() -> int:
    kill_at = int(os.environ.get("KILL_AT_COMMIT", "0"))
    pause = float(os.environ.get("SLEEP_IN_COMMIT", "0"))
    commits = 0

    def before_commit(store: ResultStore, task) -> None:
        nonlocal commits
        commits += 1
        if pause:
            time.sleep(pause)
        if commits == kill_at:
            if os.getpgid(0) == os.getpid():  # a session of its own: take the worker processes too
                os.killpg(0, signal.SIGKILL)
            os.kill(os.getpid(), signal.SIGKILL)

    ResultStore.before_commit = before_commit
    return cli.main(sys.argv[1:])


if __name__ == "__main__":
    raise SystemExit(main())
