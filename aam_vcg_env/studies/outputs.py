"""The files of a study, written atomically (a temporary file, then a rename: a killed study never
leaves a half-written file): text, strict JSON, Parquet/CSV tables, and the summary tables as
Markdown (files) and plain text (stdout)."""

from __future__ import annotations

import io
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from rich.console import Console
from rich.table import Table

from planners.serialization import json_ready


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
