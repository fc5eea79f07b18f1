"""Tidy tables of a study and their files.

:func:`tidy_table` makes one row per (scenario, variant, report profile, agent) from the study's
tasks and the stored results, carrying everything needed to re-run the row alone
(:meth:`Task.from_row`). The columns, in order (:data:`TIDY_COLUMNS`):

==========================  =====================================================================
``study``                   ``sweep``, ``montecarlo`` or ``probe``
``run``                     Monte Carlo run / probe scenario index (0 for a sweep)
``scenario``                scenario name (``paper-montecarlo``, ``compact-2``, a file's name)
``scenario_spec``           JSON of the scenario spec (name and arguments, or the whole problem)
``seed``                    the scenario seed (``paper-montecarlo``), else missing
``n_agents``                number of agents
``variant``                 ``P1`` .. ``P5``
``options``                 JSON of the mechanism options that differ from the defaults
``profile``                 report profile label (``truthful``, ``misreport``, ``lambda=0.1``, ...)
``multipliers``             JSON of the whole report profile (one multiplier per agent)
``deviator``                the agent whose report the study varies (missing: nobody)
``task_key``                the task's key in ``store.sqlite``
``agent``                   0-based agent index (agent 1 of the paper is 0)
``is_deviator``             ``agent == deviator``
``multiplier``              the agent's ``lambda_Q`` (its report is ``lambda * theta``)
``multiplier_R``            the agent's ``lambda_R`` (equal to ``multiplier`` for scalar reports)
``true_cost``               ``J_i`` of the executed trajectory under the true weights
``reported_cost``           ``J_i(y*)`` under the reported weights
``pivot_cost``              Clarke pivot (NaN where the variant has no transfer)
``transfer``                ``t_i`` (a charge when positive)
``utility``                 ``u_i = -J_i - t_i``
``social_valuation``        ``V = -sum_i J_i`` of the run
``status``                  the run's status (``ok``, ``stage1_failed``, ..., or ``error``)
``safe``                    the executed trajectories passed the safety check
``min_separation``          smallest pairwise distance (m)
``min_obstacle_clearance``  smallest distance to a wall (m)
``central_calls``           the paper's central call count
==========================  =====================================================================

Files are written atomically (a temporary file, then a rename): a killed study never leaves a
half-written table.
"""

from __future__ import annotations

import io
import json
import math
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from rich.console import Console
from rich.table import Table

from aam_vcg_env.studies.tasks import AGENT_FIELDS, Task, canonical_json
from planners.serialization import json_ready

TIDY_COLUMNS = (
    "study", "run", "scenario", "scenario_spec", "seed", "n_agents", "variant", "options", "profile",
    "multipliers", "deviator", "task_key", "agent", "is_deviator", "multiplier", "multiplier_R",
    "true_cost", "reported_cost", "pivot_cost", "transfer", "utility", "social_valuation", "status", "safe",
    "min_separation", "min_obstacle_clearance", "central_calls",
)  # fmt: skip

#: a task of a study with its labels (``run``, ``profile``, ``deviator``)
Entry = tuple[Task, Mapping[str, Any]]


def tidy_table(study: str, entries: Iterable[Entry], results: Mapping[str, Mapping[str, Any]]) -> pd.DataFrame:
    """One row per (task, agent) of ``entries`` (first entry per key wins) with :data:`TIDY_COLUMNS`."""
    rows: list[dict[str, Any]] = []
    seen: set[tuple] = set()
    for task, labels in entries:
        ident = (task.key, labels.get("run", 0), labels.get("profile"))
        if ident in seen:
            continue
        seen.add(ident)
        result = results[task.key]
        lam = task.multipliers_array()
        deviator = labels.get("deviator")
        common = {
            "study": study,
            "run": int(labels.get("run", 0)),
            "scenario": task.scenario_name,
            "scenario_spec": canonical_json(task.scenario),
            "seed": task.seed,
            "n_agents": lam.shape[0],
            "variant": task.variant,
            "options": canonical_json(task.options),
            "profile": str(labels["profile"]),
            "multipliers": canonical_json(task.to_dict()["multipliers"]),
            "deviator": deviator,
            "task_key": task.key,
        }
        for i in range(lam.shape[0]):
            row = dict(common)
            row.update(agent=i, is_deviator=deviator is not None and i == deviator)
            row.update(multiplier=float(lam[i, 0]), multiplier_R=float(lam[i, 1]))
            for name in AGENT_FIELDS:
                row[name] = _float(result[name][i])
            row.update(
                social_valuation=_float(result["social_valuation"]),
                status=str(result["status"]),
                safe=bool(result["safe"]),
                min_separation=_float(result["min_separation"]),
                min_obstacle_clearance=_float(result["min_obstacle_clearance"]),
                central_calls=int(result["central_calls"]),
            )
            rows.append(row)
    frame = pd.DataFrame(rows, columns=list(TIDY_COLUMNS))
    for name in ("seed", "deviator", "run"):
        frame[name] = frame[name].astype("Int64")
    for name in ("n_agents", "agent", "central_calls"):
        frame[name] = frame[name].astype("int64")
    for name in ("is_deviator", "safe"):
        frame[name] = frame[name].astype(bool)
    return frame


def _float(value: Any) -> float:
    return math.nan if value is None else float(value)


# -- files -----------------------------------------------------------------------------------------
def _atomic(path: Path, write) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def write_text(path: str | Path, text: str) -> Path:
    return _atomic(Path(path), lambda tmp: tmp.write_text(text))


def write_json(path: str | Path, data: Any) -> Path:
    """``data`` as strict JSON (non-finite numbers as ``null``, :func:`planners.serialization.json_ready`)."""
    return write_text(path, json.dumps(json_ready(data), indent=1, allow_nan=False, default=_json_default) + "\n")


def _json_default(value: Any) -> Any:
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serializable: {type(value).__name__}")


def write_table(frame: pd.DataFrame, path: str | Path, csv: bool = False) -> list[Path]:
    """``frame`` as Parquet at ``path`` (``.parquet``), plus ``.csv`` beside it when ``csv``."""
    path = Path(path).with_suffix(".parquet")
    written = [_atomic(path, lambda tmp: frame.to_parquet(tmp, index=False, engine="pyarrow"))]
    if csv:
        written.append(_atomic(path.with_suffix(".csv"), lambda tmp: frame.to_csv(tmp, index=False)))
    return written


# -- summary tables ---------------------------------------------------------------------------------
def format_value(value: Any, fmt: str | None = None) -> str:
    if value is None or value is pd.NA or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if fmt and isinstance(value, (int, float, np.integer, np.floating)):
        return format(value, fmt)
    if isinstance(value, (float, np.floating)):
        return f"{value:.6g}"
    return str(value)


def markdown_table(frame: pd.DataFrame, formats: Mapping[str, str] | None = None) -> str:
    """A GitHub-flavoured Markdown table (numbers right-aligned, ``-`` for missing)."""
    formats = dict(formats or {})
    header = [str(c) for c in frame.columns]
    numeric = [pd.api.types.is_numeric_dtype(frame[c]) and not pd.api.types.is_bool_dtype(frame[c]) for c in frame]
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---:" if n else "---" for n in numeric) + " |"]
    for _, row in frame.iterrows():
        cells = [format_value(row[c], formats.get(c)).replace("|", "\\|") for c in frame.columns]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def console_table(frame: pd.DataFrame, title: str, formats: Mapping[str, str] | None = None) -> str:
    """The table as plain text (rich), for stdout."""
    formats = dict(formats or {})
    table = Table(title=title, title_justify="left")
    for column in frame.columns:
        table.add_column(str(column), justify="right")
    for _, row in frame.iterrows():
        table.add_row(*(format_value(row[c], formats.get(c)) for c in frame.columns))
    buffer = io.StringIO()
    Console(file=buffer, width=220, force_terminal=False, color_system=None).print(table)
    return buffer.getvalue().rstrip()


def save_summary(
    frame: pd.DataFrame,
    directory: str | Path,
    name: str,
    title: str,
    formats: Mapping[str, str] | None = None,
    note: str = "",
) -> dict[str, Any]:
    """Write ``name.csv`` and ``name.md`` (title, note, table); returns the manifest entry."""
    directory = Path(directory)
    _atomic(directory / f"{name}.csv", lambda tmp: frame.to_csv(tmp, index=False))
    text = f"**{title}**\n\n" + (f"{note}\n\n" if note else "") + markdown_table(frame, formats) + "\n"
    write_text(directory / f"{name}.md", text)
    return {"name": name, "title": title, "csv": f"{name}.csv", "md": f"{name}.md", "note": note}
