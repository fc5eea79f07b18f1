"""``aam-vcg report RESULTS_DIR``: one Markdown (and a self-contained HTML) report of the studies found there.

Every directory under ``RESULTS_DIR`` (and ``RESULTS_DIR`` itself) holding a ``study.json`` is a
study; the report has one section per study (sweeps, then Monte Carlo, then probes) with its
parameters, task counts, summary tables and figures. ``report.md`` links the figures by paths
relative to it (keep it next to the study directories); ``report.html`` embeds them (base64),
so it is one file to send around.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import json
import os
from pathlib import Path
from typing import Any

import markdown

import planners
from aam_vcg_env.studies.common import MANIFEST
from aam_vcg_env.studies.outputs import write_text

ORDER = {"sweep": 0, "montecarlo": 1, "probe": 2}
TITLES = {"sweep": "Misreport sweep", "montecarlo": "Monte Carlo (the paper's protocol)", "probe": "Incentive probe"}
MIME = {".png": "image/png", ".gif": "image/gif", ".jpg": "image/jpeg", ".svg": "image/svg+xml"}


def find_studies(results_dir: str | Path) -> list[tuple[Path, dict[str, Any]]]:
    """``(directory, manifest)`` of every study under ``results_dir``, in report order."""
    root = Path(results_dir)
    if not root.is_dir():
        raise planners.ValidationError("results_dir", f"not a directory: {root}")
    found = []
    for path in sorted(root.resolve().rglob(MANIFEST)):
        try:
            manifest = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(manifest, dict) and manifest.get("study") in ORDER:
            found.append((path.parent, manifest))
    if not found:
        raise planners.ValidationError("results_dir", f"no study ({MANIFEST}) found under {root}")
    return sorted(found, key=lambda item: (ORDER[item[1]["study"]], str(item[0])))


def _parameters(manifest: dict[str, Any]) -> list[str]:
    lines = []
    for key, value in manifest.get("parameters", {}).items():
        text = json.dumps(value) if not isinstance(value, str) else value
        if len(text) > 160:
            text = text[:157] + "..."
        lines.append(f"`{key}` = `{text}`")
    return lines


def _counts(manifest: dict[str, Any]) -> str:
    tasks = manifest.get("tasks", {})
    settings = manifest.get("settings", {})
    return (
        f"{tasks.get('total', '?')} tasks ({tasks.get('computed', '?')} computed in the last run, "
        f"{tasks.get('from_store', '?')} from the store); backend `{settings.get('backend', '?')}`, "
        f"workers `{settings.get('workers') or 'all cores'}`; last run {manifest.get('wall_s', '?')} s, "
        f"finished {manifest.get('finished_at', '?')}, commit `{manifest.get('git_commit') or '?'}`"
        + (
            ""
            if manifest.get("git_commit") or not manifest.get("code_path")
            else f" (code from `{manifest['code_path']}`)"
        )
        + (" (with local changes)" if manifest.get("git_dirty") else "")
    )


def markdown_report(studies: list[tuple[Path, dict[str, Any]]], base: Path) -> str:
    """The Markdown text; figure links relative to ``base`` (the report's directory)."""
    now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    parts = [
        f"# aam-vcg study report\n\nGenerated {now} from {len(studies)} stud{'y' if len(studies) == 1 else 'ies'}.\n"
    ]
    for directory, manifest in studies:
        kind = manifest["study"]
        rel_dir = os.path.relpath(directory, base)
        parts.append(f"## {TITLES[kind]} (`{rel_dir}`)\n")
        parts.append(_counts(manifest) + "\n")
        parts.append("Parameters: " + "; ".join(_parameters(manifest)) + "\n")
        for table in manifest.get("tables", []):
            path = directory / table["md"]
            if path.is_file():
                parts.append(path.read_text().strip() + "\n")
        for figure in manifest.get("figures", []):
            path = directory / figure["path"]
            if path.is_file():
                parts.append(f"![{figure['caption']}]({os.path.relpath(path, base)})\n\n*{figure['caption']}*\n")
        data = manifest.get("data", [])
        if data:
            parts.append("Data: " + ", ".join(f"[`{d}`]({os.path.relpath(directory / d, base)})" for d in data) + "\n")
    return "\n".join(parts)


def _markdown_block_to_html(text: str) -> str:
    """A summary table file (bold title, note, pipe table) as HTML (the ``markdown`` package)."""
    return markdown.markdown(text, extensions=["tables"])


def html_report(studies: list[tuple[Path, dict[str, Any]]]) -> str:
    now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>aam-vcg study report</title><style>"
        "body{font-family:sans-serif;max-width:1200px;margin:2em auto;padding:0 1em}"
        "table{border-collapse:collapse;margin:1em 0;font-size:0.9em}"
        "td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}th{background:#eee}"
        "img{max-width:100%;border:1px solid #ddd}figure{margin:1.5em 0}code{background:#f4f4f4}"
        "</style></head><body>",
        f"<h1>aam-vcg study report</h1><p>Generated {now} from {len(studies)} studies.</p>",
    ]
    for directory, manifest in studies:
        kind = manifest["study"]
        parts.append(f"<h2>{html.escape(TITLES[kind])} (<code>{html.escape(str(directory))}</code>)</h2>")
        parts.append(f"<p>{html.escape(_counts(manifest))}</p>")
        parts.append("<p>Parameters: " + html.escape("; ".join(_parameters(manifest))) + "</p>")
        for table in manifest.get("tables", []):
            path = directory / table["md"]
            if path.is_file():
                parts.append(_markdown_block_to_html(path.read_text()))
        for figure in manifest.get("figures", []):
            path = directory / figure["path"]
            if path.is_file():
                mime = MIME.get(path.suffix.lower(), "application/octet-stream")
                data = base64.b64encode(path.read_bytes()).decode("ascii")
                caption = html.escape(figure["caption"])
                parts.append(
                    f"<figure><img src='data:{mime};base64,{data}' alt='{caption}'>"
                    f"<figcaption>{caption}</figcaption></figure>"
                )
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(results_dir: str | Path, out: str | Path | None = None, html: bool = True) -> list[Path]:
    """Write ``report.md`` (and ``report.html``) for the studies under ``results_dir``; returns the paths."""
    studies = find_studies(results_dir)
    path = Path(out) if out else Path(results_dir) / "report.md"
    path.parent.mkdir(parents=True, exist_ok=True)
    written = [write_text(path, markdown_report(studies, path.parent.resolve()))]
    if html:
        written.append(write_text(path.with_suffix(".html"), html_report(studies)))
    return written
