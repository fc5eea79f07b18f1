"""Progress of a study: a rich progress bar on a terminal, periodic lines in a log, or nothing.

:func:`make_progress` picks the form: ``quiet=True`` gives :class:`QuietProgress`; on a terminal a
:class:`BarProgress` (rich's bar: done/total, rate and ETA from rich's speed estimate of the tasks
computed in this run, elapsed); otherwise (output redirected to a log file) a :class:`LineProgress` that writes one
line every ``interval`` seconds and one at the end. All write to stderr, so stdout keeps the tables.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import TextIO

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.text import Text


def _eta(seconds: float) -> str:
    if seconds != seconds or seconds == float("inf"):
        return "-:--:--"
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds % 3600 // 60:02d}:{seconds % 60:02d}"


class _Rate:
    """Tasks computed per second in this run (stored tasks found at the start do not count)."""

    def __init__(self) -> None:
        self.start = time.monotonic()
        self.computed = 0

    def per_second(self) -> float:
        elapsed = time.monotonic() - self.start
        return self.computed / elapsed if elapsed > 0 and self.computed else float("nan")

    def eta(self, remaining: int) -> float:
        rate = self.per_second()
        return remaining / rate if rate == rate and rate > 0 else float("nan")


class QuietProgress:
    def start(self, description: str, total: int, completed: int = 0) -> None:
        self.total, self.completed = total, completed

    def advance(self, n: int = 1) -> None:
        pass

    def add_total(self, n: int) -> None:
        pass

    def stop(self) -> None:
        pass


class _RateColumn(ProgressColumn):
    """rich's own speed estimate of the task (advances only: stored tasks at the start do not count),
    as tasks per second or, below one, seconds per task (rich has no such column for bounded tasks)."""

    def render(self, task) -> Text:
        rate = task.speed
        if not rate:
            return Text("- task/s", style="progress.data.speed")
        text = f"{rate:.2f} task/s" if rate >= 1 else f"{1 / rate:.1f} s/task"
        return Text(text, style="progress.data.speed")


class BarProgress:
    """A rich progress bar on stderr."""

    def __init__(self, console: Console | None = None) -> None:
        self.console = console or Console(stderr=True)
        self._progress: Progress | None = None

    def start(self, description: str, total: int, completed: int = 0) -> None:
        self._progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            _RateColumn(),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=self.console,
            transient=False,
        )
        self._progress.start()
        self._task = self._progress.add_task(description, total=total, completed=completed)

    def advance(self, n: int = 1) -> None:
        self._progress.advance(self._task, n)

    def add_total(self, n: int) -> None:
        task = self._progress.tasks[0]
        self._progress.update(self._task, total=max(task.completed, (task.total or 0) + n))

    def stop(self) -> None:
        if self._progress is not None:
            self._progress.stop()
            self._progress = None


class LineProgress:
    """One plain line every ``interval`` seconds (and at the end), for logs."""

    def __init__(self, stream: TextIO | None = None, interval: float = 30.0) -> None:
        self.stream = stream or sys.stderr
        self.interval = interval
        self._lock = threading.Lock()

    def start(self, description: str, total: int, completed: int = 0) -> None:
        self.description, self.total, self.completed = description, total, completed
        self.rate = _Rate()
        self._last = time.monotonic()
        self._line()

    def _line(self) -> None:
        rate = self.rate.per_second()
        rate_text = "-" if rate != rate else (f"{rate:.2f} task/s" if rate >= 1 else f"{1 / rate:.1f} s/task")
        elapsed = time.monotonic() - self.rate.start
        eta = _eta(self.rate.eta(self.total - self.completed))
        print(
            f"{self.description}: {self.completed}/{self.total} tasks, {rate_text}, elapsed {_eta(elapsed)}, ETA {eta}",
            file=self.stream,
            flush=True,
        )

    def advance(self, n: int = 1) -> None:
        with self._lock:
            self.completed += n
            self.rate.computed += n
            if time.monotonic() - self._last >= self.interval:
                self._last = time.monotonic()
                self._line()

    def add_total(self, n: int) -> None:
        with self._lock:
            self.total = max(self.completed, self.total + n)

    def stop(self) -> None:
        self._line()


def make_progress(quiet: bool = False, interval: float = 30.0):
    """Quiet, a bar (stderr is a terminal) or periodic lines (stderr is a file or pipe)."""
    if quiet:
        return QuietProgress()
    console = Console(stderr=True)
    if console.is_terminal:
        return BarProgress(console)
    return LineProgress(interval=interval)
