"""The ``aam-vcg`` command line (docs/design.md#public-surface): ``aam-vcg run``, its files and its errors.

Most tests call :func:`aam_vcg_env.cli.main` in process (solvers stay cached); one runs the real
``python -m aam_vcg_env`` process to pin the exit status and the stderr line.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import planners
from aam_vcg_env import cli

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
COMPACT_FIGURES = ("trajectories.png", "corridor_agent1.png", "mixing.png")  # agent 1 (0-based) reports x100


def assert_png(path: Path) -> None:
    assert path.is_file(), path
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 1000, path


def assert_one_line_error(stderr: str, field: str) -> None:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("aam-vcg: error:"), lines[0]
    assert field in lines[0], lines[0]


def test_parse_multipliers():
    assert cli.parse_multipliers("1,1,100") == [1.0, 1.0, 100.0]
    assert cli.parse_multipliers(" 1, 2 ") == [1.0, 2.0]
    assert cli.parse_multipliers("1,2:0.5") == [(1.0, 1.0), (2.0, 0.5)]
    with pytest.raises(planners.ValidationError) as excinfo:
        cli.parse_multipliers("1,x")
    assert excinfo.value.field == "multipliers"


def test_run_compact_writes_json_and_figures(tmp_path, capsys):
    json_path = tmp_path / "out" / "outcome.json"
    plots = tmp_path / "plots"
    code = cli.main(["run", "--scenario", "compact", "--json", str(json_path), "--plots", str(plots)])
    out = capsys.readouterr().out
    assert code == 0, out
    data = json.loads(json_path.read_text())
    assert data["schema"] == planners.SCHEMA
    assert data["status"] == "ok" and data["variant"] == "P4"
    assert data["multipliers"] == [1.0, 100.0]  # the nominal profile for two agents
    assert planners.check_outcome_identities(data) == []
    for name in COMPACT_FIGURES:
        assert_png(plots / name)
    # the per-agent table and the summary are printed
    assert "compact-2 - P4" in out
    assert "transfer" in out and "utility" in out
    assert "status                 ok" in out
    assert str(json_path) in out
    # by default safety is planned and checked between the samples too, and the summary says so
    assert data["continuous_safety"] is True
    assert "safe                   True (checked at the samples and between them)" in out


def test_run_one_agent_writes_figures_without_the_mixing_one(tmp_path, capsys):
    """One aircraft has a corridor but no pair: the run and its figures, no mixing figure (was a traceback)."""
    plots = tmp_path / "plots"
    code = cli.main(
        ["run", "--scenario", "compact", "--agents", "1", "--json", str(tmp_path / "o.json"), "--plots", str(plots)]
    )
    assert code == 0, capsys.readouterr().out
    assert sorted(p.name for p in plots.iterdir()) == ["corridor_agent0.png", "trajectories.png"]
    for name in ("corridor_agent0.png", "trajectories.png"):
        assert_png(plots / name)


@pytest.mark.parametrize(
    ("flags", "expected"),
    [
        ([], {}),
        (["--inter-sample-safety"], {"inter_sample_safety": True}),
        (["--no-inter-sample-safety"], {"inter_sample_safety": False}),
        (["--sampled-safety"], {"inter_sample_safety": False}),
    ],
)
@pytest.mark.parametrize("command", ["run", "sweep", "montecarlo", "probe"])
def test_safety_flags_reach_the_options(command, flags, expected):
    """``--no-inter-sample-safety`` (or ``--sampled-safety``) asks for the paper's sampled-only safety
    in every command with mechanism flags; no flag leaves the default (inter-sample safety)."""
    options = cli.mechanism_options(cli.build_parser().parse_args([command, *flags]))
    assert options == expected
    resolved = planners.MechanismOptions.from_mapping(options)
    assert resolved.inter_sample_safety is expected.get("inter_sample_safety", True)
    assert resolved.continuous_safety is resolved.inter_sample_safety


def test_run_with_sampled_safety(tmp_path, capsys):
    """The flag reaches the run: the outcome's verdict covers the samples only, as the summary says."""
    json_path = tmp_path / "o.json"
    code = cli.main(["run", "--scenario", "compact", "--sampled-safety", "--json", str(json_path)])
    out = capsys.readouterr().out
    assert code == 0, out
    data = json.loads(json_path.read_text())
    assert data["status"] == "ok" and data["continuous_safety"] is False
    assert "safe                   True (checked at the samples only)" in out


@pytest.mark.parametrize("variant", ["P2", "P5"])
def test_run_compact_variant_and_multipliers(tmp_path, variant):
    json_path = tmp_path / "o.json"
    code = cli.main(
        ["run", "--scenario", "compact", "--variant", variant, "--multipliers", "2,1", "--json", str(json_path)]
    )
    assert code == 0
    data = json.loads(json_path.read_text())
    assert data["variant"] == variant and data["multipliers"] == [2.0, 1.0]
    assert planners.check_outcome_identities(data) == []
    assert not (tmp_path / "results").exists()  # --json alone writes no default folder


def test_run_scenario_file(tmp_path):
    from aam_vcg_env import scenarios

    path = scenarios.save(scenarios.get("compact"), tmp_path / "scenario.yaml")
    json_path = tmp_path / "o.json"
    assert cli.main(["run", "--scenario", str(path), "--multipliers", "1,1", "--json", str(json_path)]) == 0
    data = json.loads(json_path.read_text())
    assert data["scenario"] == json.loads(json.dumps(planners.problem_to_dict(scenarios.load(path))))


@pytest.mark.parametrize(
    "multipliers, reason",
    [
        ("1,nan", "NaN"),
        ("1,inf", "infinite"),
        ("1,1,1", "expected 2 values"),
        ("1", "expected 2 values"),
        ("0,1", "positive"),
        ("1,-2", "positive"),
        ("1,abc", "abc"),
    ],
)
def test_bad_multipliers_exit_2(tmp_path, capsys, multipliers, reason):
    json_path = tmp_path / "o.json"
    code = cli.main(["run", "--scenario", "compact", "--multipliers", multipliers, "--json", str(json_path)])
    err = capsys.readouterr().err
    assert code == 2
    assert_one_line_error(err, "multipliers")
    assert reason in err
    assert not json_path.exists()


def test_bad_scenario_exit_2(capsys):
    assert cli.main(["run", "--scenario", "no-such-scenario"]) == 2
    assert_one_line_error(capsys.readouterr().err, "scenario")


@pytest.mark.parametrize(
    "flags, field",
    [
        (["--scenario", "paper-scaling", "--agents", "0"], "n_agents"),
        (["--scenario", "paper-nominal", "--agents", "4"], "n_agents"),
        (["--scenario", "compact", "--corridor-agent", "2"], "corridor_agent"),
        (["--scenario", "compact", "--corridor-agent", "-1"], "corridor_agent"),
    ],
)
def test_bad_agent_flags_exit_2_before_any_run(tmp_path, capsys, flags, field):
    json_path = tmp_path / "o.json"
    assert cli.main(["run", *flags, "--json", str(json_path), "--plots", str(tmp_path / "plots")]) == 2
    assert_one_line_error(capsys.readouterr().err, field)
    assert not json_path.exists() and not (tmp_path / "plots").exists()


def test_invalid_scenario_file_names_field(tmp_path, capsys):
    from aam_vcg_env import scenarios

    data = planners.problem_to_dict(scenarios.get("compact"))
    data["agents"][0]["Q"] = [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]  # not PSD
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    assert cli.main(["run", "--scenario", str(path)]) == 2
    assert_one_line_error(capsys.readouterr().err, "agents[0].Q")


def test_subprocess_bad_multipliers(tmp_path):
    """The real command: exit status 2 and one readable stderr line, no traceback."""
    proc = subprocess.run(
        [sys.executable, "-m", "aam_vcg_env", "run", "--scenario", "compact", "--multipliers", "1,nan,1"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 2, proc.stderr
    assert_one_line_error(proc.stderr, "multipliers")
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "results").exists()


def test_default_run_writes_results_in_cwd(tmp_path, monkeypatch, capsys, nominal_run):
    """``aam-vcg run`` with no options: paper-nominal, P4, agent 2 x100, into ./results/."""
    monkeypatch.chdir(tmp_path)
    code = cli.main(["run"])
    out = capsys.readouterr().out
    assert code == 0, out
    results = tmp_path / "results"
    data = json.loads((results / "outcome.json").read_text())
    assert data["variant"] == "P4" and data["multipliers"] == [1.0, 1.0, 100.0]
    assert data["scenario"]["name"] == "paper-nominal"
    assert data["status"] == "ok" and data["central_calls"] == 17
    for name in ("trajectories.png", "corridor_agent2.png", "mixing.png"):  # agent 2 reports x100
        assert_png(results / name)
    # the command computes what the API computes
    reference = nominal_run("P4")
    np.testing.assert_allclose([a["transfer"] for a in data["agents"]], reference.transfer, rtol=1e-9)
    np.testing.assert_allclose([a["true_cost"] for a in data["agents"]], reference.true_cost, rtol=1e-12)
    assert "paper-nominal - P4" in out
    assert "safe                   True (checked at the samples and between them)" in out
