"""``aam-vcg stream-bench`` on two short streams: the report's rows, the growth and the table."""

from __future__ import annotations

import contextlib
import io
import json

from aam_vcg_env import cli


def test_stream_bench_reports_rows_and_growth(tmp_path):
    path = tmp_path / "bench.json"
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        code = cli.main(["stream-bench", "--aircraft", "2,4", "--variants", "P3", "--no-baseline", "--json", str(path)])
    assert code == 0
    report = json.loads(path.read_text())
    rows = report["rows"]
    assert [(r["variant"], r["n_aircraft"]) for r in rows] == [("P3", 2), ("P3", 4)]
    assert rows[0]["growth"] == 1.0 and rows[1]["growth"] == rows[1]["per_aircraft_s"] / rows[0]["per_aircraft_s"]
    assert all(r["status"] == "ok" and r["safe"] and r["max_round_agents"] <= 4 for r in rows)
    assert report["baseline_stage1_s"] is None and report["rule"]["max_agents"] == 4
    assert "| P3 | 4 |" in stdout.getvalue()
