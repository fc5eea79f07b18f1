"""What every study shares: settings, the results directory, the runner and the manifest.

A :class:`Study` opens ``<out>/store.sqlite``, builds a :class:`StudyRunner` whose executor is
created on first need (``backend``, ``workers``, ``address``), and at the end writes
``<out>/study.json``: the study kind, its parameters, task counts (total, computed in this run,
found in the store), the backend, and the tables, figures and data files it wrote (the
``report`` command reads it).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

import planners
from aam_vcg_env.studies.executors import BACKENDS, make_executor
from aam_vcg_env.studies.outputs import write_json
from aam_vcg_env.studies.progress import make_progress
from aam_vcg_env.studies.runner import StudyRunner
from aam_vcg_env.studies.store import ResultStore
from aam_vcg_env.studies.tasks import Task, normalize_options
from planners.outcome import software_versions


def comma_numbers(text: str, field: str, expected: str = "numbers separated by commas") -> list[float]:
    """``"1,1,100"`` -> ``[1.0, 1.0, 100.0]``; a :class:`planners.ValidationError` naming ``field`` (and
    saying what was ``expected``) when an item is not a number."""
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise planners.ValidationError(field, f"expected {expected}, got {text!r}") from None


MANIFEST = "study.json"
MANIFEST_SCHEMA = "aam-vcg/study/1"


@dataclass
class StudySettings:
    """Where and how a study runs (the options every study command shares)."""

    out: Path
    workers: int | None = None  # None: all cores
    backend: str = "local"
    address: str | None = None
    quiet: bool = False
    csv: bool = False
    figures: bool = True
    options: dict = field(default_factory=dict)  # mechanism options (planners.MechanismOptions)

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        if self.backend not in BACKENDS:
            raise planners.ValidationError("backend", f"expected one of {BACKENDS}, got {self.backend!r}")
        if self.workers is not None and (not isinstance(self.workers, int) or self.workers < 1):
            raise planners.ValidationError("workers", f"must be an integer >= 1, got {self.workers!r}")
        self.options = normalize_options(self.options)


@dataclass
class StudyResult:
    """What a study produced: its tables (DataFrames), written paths and task counts."""

    kind: str
    out: Path
    tables: dict[str, pd.DataFrame]
    paths: list[Path]
    computed: int
    cached: int
    total: int
    manifest: dict[str, Any]


def code_state() -> dict[str, Any]:
    """The code this process imported: where ``planners`` was loaded from, the commit of that
    checkout and whether it had local changes, taken when the study starts (worker processes
    import the same tree), and the software the numbers' last digits depend on
    (:func:`planners.outcome.software_versions`: Python, numpy, scipy, CasADi, PIQP and the module
    PIQP loaded for this CPU). ``AAM_VCG_COMMIT`` names the commit of an exported tree without ``.git``."""
    root = Path(planners.__file__).resolve().parents[1]
    state: dict[str, Any] = {"git_commit": os.environ.get("AAM_VCG_COMMIT"), "git_dirty": None}
    try:
        out = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5
        )
        if out.returncode == 0 and out.stdout.strip():
            dirty = subprocess.run(
                ["git", "-C", str(root), "status", "--porcelain", "--", "planners", "aam_vcg_env", "agents"],
                capture_output=True, text=True, timeout=5,
            )  # fmt: skip
            state = {"git_commit": out.stdout.strip(), "git_dirty": bool(dirty.stdout.strip())}
    except (OSError, subprocess.SubprocessError):
        pass
    return {"code_path": str(root), **state, "versions": software_versions()}


class Study:
    """The results directory of one study run (a context manager)."""

    def __init__(self, kind: str, settings: StudySettings, parameters: dict[str, Any]) -> None:
        self.kind = kind
        self.settings = settings
        self.parameters = parameters
        self.out = settings.out
        self.out.mkdir(parents=True, exist_ok=True)
        self.store = ResultStore(self.out)
        self.runner = StudyRunner(
            self.store,
            lambda: make_executor(settings.backend, settings.workers, settings.address),
            make_progress(settings.quiet),
        )
        self.started = time.monotonic()
        self.code = code_state()  # before any task runs: the tree the workers will import
        self.tables: list[dict[str, Any]] = []
        self.figures: list[dict[str, Any]] = []
        self.data: list[str] = []
        self.paths: list[Path] = []

    def log(self, text: str) -> None:
        if not self.settings.quiet:
            print(f"{self.kind}: {text}", file=sys.stderr, flush=True)

    def add_table(self, entry: dict[str, Any]) -> None:
        self.tables.append(entry)
        self.paths += [self.out / entry["csv"], self.out / entry["md"]]

    def add_figure(self, path: Path, caption: str) -> None:
        path = Path(path)
        self.figures.append({"path": str(path.relative_to(self.out)), "caption": caption})
        self.paths.append(path)

    def add_data(self, paths: list[Path]) -> None:
        self.data += [str(Path(p).relative_to(self.out)) for p in paths]
        self.paths += list(paths)

    def snapshot(self, task: Task, what: str) -> None:
        """Trajectory, corridor and mixing figures and ``allocation.gif`` of one run in ``<out>/snapshot/``.

        The mechanism runs again in this process only when the figures of this task are missing
        (``snapshot/snapshot.json`` names the task), so a re-run of a finished study does no solver work.
        """
        from aam_vcg_env.rendering import study_figures as figures

        directory = self.out / "snapshot"
        marker = directory / "snapshot.json"
        names = None
        if marker.is_file():
            try:
                data = json.loads(marker.read_text())
                if data.get("task_key") == task.key and all((directory / n).is_file() for n in data["files"]):
                    names = data["files"]
            except (OSError, ValueError, KeyError):
                names = None
        if names is None:
            self.log(f"snapshot figures of {what}")
            outcome = task.run()
            names = [p.name for p in figures.save_snapshot(outcome, directory)]
            write_json(
                marker, {"task_key": task.key, "task": task.to_dict(), "files": names, "status": outcome.status.value}
            )
        captions = {
            "trajectories.png": f"Trajectories of {what}",
            "mixing.png": f"Reconciled mixing variables of {what}",
            "allocation.gif": f"Animated allocation of {what} (agents, corridors, tunnel)",
        }
        for name in names:
            self.add_figure(directory / name, captions.get(name, f"Corridor of the deviating agent, {what}"))

    def finish(self, total: int, extra: dict[str, Any] | None = None) -> dict[str, Any]:
        manifest = {
            "schema": MANIFEST_SCHEMA,
            "study": self.kind,
            "parameters": self.parameters,
            "settings": {k: v for k, v in asdict(self.settings).items() if k != "out"},
            "command": sys.argv if sys.argv and sys.argv[0].endswith(("aam-vcg", "__main__.py")) else None,
            "tasks": {"total": total, "computed": self.runner.computed, "from_store": self.runner.cached},
            "stored_rows": len(self.store),
            "wall_s": round(time.monotonic() - self.started, 3),
            "finished_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            **self.code,
            "tables": self.tables,
            "figures": self.figures,
            "data": self.data,
        }
        if extra:
            manifest.update(extra)
        write_json(self.out / MANIFEST, manifest)
        self.paths.append(self.out / MANIFEST)
        return manifest

    def result(self, tables: dict[str, pd.DataFrame], manifest: dict[str, Any]) -> StudyResult:
        return StudyResult(
            self.kind,
            self.out,
            tables,
            self.paths,
            self.runner.computed,
            self.runner.cached,
            manifest["tasks"]["total"],
            manifest,
        )

    def close(self, cancel: bool = False) -> None:
        self.runner.close(cancel=cancel)
        self.store.close()

    def __enter__(self) -> Study:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(cancel=exc_type is not None)
