"""``aam-vcg stream`` (the study) and ``aam-vcg stream-run`` on a short compact stream: the tables, the
within-round truth reproduced by the round tasks, P6's gains, the externality's bookkeeping, the batch,
resume from the store, and the files of one stream (JSON, figure, GIF)."""

from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from aam_vcg_env import cli
from planners.streams import check_stream_identities

STREAM = ["--stream", "compact-stream", "--aircraft", "3", "--rate", "1", "--period", "1", "--distinct"]
ARGV = ["stream", *STREAM, "--variants", "P1,P6", "--grid", "3", "--no-refine", "--workers", "1", "--no-figures"]


def run_cli(argv) -> tuple[int, str]:
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        code = cli.main(argv)
    return code, stdout.getvalue()


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("stream")
    code, stdout = run_cli([*ARGV, "--out", str(out)])
    assert code == 0, stdout
    return out, stdout


def counts(stdout: str) -> tuple[int, int, int]:
    line = stdout.strip().splitlines()[-1]
    found = re.fullmatch(r"stream: (\d+) tasks \((\d+) computed now, (\d+) from the store\); results in .*", line)
    assert found, line
    return tuple(int(g) for g in found.groups())


def test_the_study_writes_its_tables(study):
    out, _ = study
    for name in ("stream_summary", "stream_aircraft", "stream_rounds"):
        assert (out / f"{name}.md").is_file() and (out / f"{name}.csv").is_file()
    assert json.loads((out / "study.json").read_text())["study"] == "stream"
    summary = pd.read_csv(out / "stream_summary.csv")
    assert list(summary["variant"]) == ["P1", "P6"] and set(summary["status"]) == {"ok"}
    assert set(summary["batch_status"]) == {"ok"} and summary["price_rel"].notna().all()
    assert summary.loc[summary["variant"] == "P6", "max_gain_rel"].iloc[0] <= 1e-6  # truthful within rounds


def test_round_tasks_reproduce_the_stream_and_the_externality_adds_up(study):
    """A round run alone (its problem and commitments embedded) gives the stream's truthful utility; the
    last round has no later aircraft, so no externality; the externality is a change of later costs."""
    out, _ = study
    aircraft = pd.read_parquet(out / "stream_aircraft.parquet")
    assert np.allclose(aircraft["u_truth"], aircraft["utility"], rtol=1e-9, atol=0.0)
    last = aircraft["round"] == aircraft.groupby("variant")["round"].transform("max")
    assert (aircraft.loc[last, ["externality_br", "externality_fixed"]] == 0).all().all()
    assert (aircraft.loc[last, "later_aircraft"] == 0).all()
    assert aircraft["externality_fixed"].notna().all() and (aircraft["later_aircraft"] >= 0).all()


def test_a_second_run_takes_everything_from_the_store(study):
    out, first = study
    total, computed, _ = counts(first)
    assert computed == total > 0
    code, again = run_cli([*ARGV, "--out", str(out)])
    assert code == 0 and counts(again)[1] == 0


def test_stream_run_writes_the_stream_json_figure_and_gif(tmp_path):
    paths = {k: tmp_path / f"s.{k}" for k in ("json", "png", "gif")}
    code, stdout = run_cli(
        ["stream-run", *STREAM, "--variant", "P3", "--json", str(paths["json"]), "--figure", str(paths["png"]),
         "--gif", str(paths["gif"]), "--stride", "4"]
    )  # fmt: skip
    assert code == 0, stdout
    assert "status                 ok" in stdout and re.search(r"round +0 t =", stdout)
    assert not check_stream_identities(json.loads(paths["json"].read_text()))
    with Image.open(paths["gif"]) as gif:
        assert gif.n_frames > 5
    assert Image.open(paths["png"]).size[0] > 500


@pytest.mark.parametrize(
    "command, flags, field",
    [
        ("stream", ["--grid", "1"], "grid"),
        ("stream", ["--refine-evals", "-1"], "refine_evals"),
        ("stream", ["--refine-tol", "0"], "refine_tol"),
        ("stream", ["--pay-tol", "-1"], "pay_tol"),
        ("stream", ["--batch-limit", "-1"], "batch_limit"),
        ("probe", ["--refine-evals", "-1"], "refine_evals"),
        ("probe", ["--refine-tol", "0"], "refine_tol"),
        ("probe", ["--pay-tol", "-1"], "pay_tol"),
        ("stream", ["--seed", "-1"], "seed"),
        ("probe", ["--seed", "-1"], "seed"),
        ("montecarlo", ["--seed", "-1"], "seed"),
        ("sweep", ["--seed", "-1"], "seed"),
    ],
)
def test_bad_search_settings_exit_2_before_any_task(tmp_path, capsys, command, flags, field):
    """The studies check their settings and seeds up front (they ran silently, or ended in numpy's
    error, before)."""
    scenario = {
        "stream": ["--stream", "compact-stream", "--aircraft", "2"],
        "probe": ["--scenario", "paper-montecarlo", "--scenarios", "1"],
        "montecarlo": ["--runs", "1"],
        "sweep": ["--scenario", "paper-montecarlo"],
    }[command]
    out = tmp_path / "out"
    assert cli.main([command, *scenario, *flags, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [err[0]] and err[0].startswith(f"aam-vcg: error: {field}:")
    assert not out.exists()  # nothing written


def test_bad_stream_flags_end_with_one_line(capsys):
    assert cli.main(["stream-run", "--stream", "compact-stream", "--period", "0.25", "--every", "2"]) == 2
    assert cli.main(["stream-run", "--stream", "nowhere.yaml"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("aam-vcg: error:") for line in err)
