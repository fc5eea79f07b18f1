"""One convention each, as a user reads them (docs/design.md#notation-and-signs).

- **Agents** are numbered one way everywhere: the row of ``aam-vcg run``'s table, the ``agent``
  column of the probe's regret table, the probe's profile labels, ``--agent`` and the sweep's title,
  and the environment's ``agent_<i>`` name all call the same aircraft ``i`` (0-based). A table that
  printed ``i + 1`` again, or an env that named its agents from 1, fails here.
- **The gain** of a misreport has one sign, ``u(misreport) - u(truth)``: the sweep's ``gain`` at the
  Monte Carlo's multiplier, the Monte Carlo's ``gain`` of the same run and the environment's
  ``reward_mode="gain"`` are the same number, positive where lying pays. A study that went back to
  ``u(truth) - u(misreport)`` fails here.
"""

from __future__ import annotations

import contextlib
import io
import json
import re

import numpy as np
import pandas as pd
import pytest

import aam_vcg_env
from aam_vcg_env import cli
from aam_vcg_env.studies.tasks import montecarlo_case

#: compact with two agents: agent 1 (0-based) reports x100, so "1" is the only right label for it
REPORTS = "1,100"
LIAR = 1


def cli_stdout(argv: list[str]) -> str:
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        assert cli.main(argv) == 0
    return stdout.getvalue()


def test_one_agent_numbering_in_the_run_table_the_probe_table_and_the_env(tmp_path):
    # the run table: the row whose multiplier is 100 is labelled with the agent's index
    out = cli_stdout(["run", "--scenario", "compact", "--variant", "P1", "--multipliers", REPORTS,
                      "--json", str(tmp_path / "o.json")])  # fmt: skip
    rows = {m.group(2): m.group(1) for m in re.finditer(r"^\W*(\d+)\W+(\d+(?:\.\d+)?)\W", out, flags=re.M)}
    assert rows.get("100") == str(LIAR), out

    # the env: the same index names the same aircraft, and its reward is the run's utility
    env = aam_vcg_env.parallel_env(scenario="compact", n_agents=2, variant="P1", action_type="discrete")
    env.reset(seed=0)
    assert env.possible_agents == ["agent_0", "agent_1"]
    actions = {a: env.codec.to_action(1.0) for a in env.agents}
    actions[f"agent_{LIAR}"] = env.codec.to_action(100.0)
    _, rewards, _, _, infos = env.step(actions)
    assert infos[f"agent_{LIAR}"]["multiplier"] == 100.0
    outcome = json.loads((tmp_path / "o.json").read_text())
    assert rewards[f"agent_{LIAR}"] == pytest.approx(outcome["agents"][LIAR]["utility"], rel=1e-12)

    # the probe: its table's agent column and its profile labels use the same index
    probe = tmp_path / "probe"
    cli_stdout(["probe", "--scenario", "compact", "--agents", "2", "--variant", "P1", "--grid", "3", "--no-refine",
                "--workers", "1", "--quiet", "--no-figures", "--out", str(probe)])  # fmt: skip
    regret = pd.read_parquet(probe / "probe_regret.parquet")
    assert sorted(regret["agent"].tolist()) == [0, 1]
    tidy = pd.read_parquet(probe / "probe.parquet")
    for _, row in tidy[tidy["profile"].str.startswith("agent")].iterrows():
        labelled = int(re.match(r"agent(\d+):", row["profile"]).group(1))
        assert labelled == row["deviator"], row["profile"]
        multipliers = json.loads(row["multipliers"])
        assert [i for i, m in enumerate(multipliers) if m != 1.0] == [labelled]

    # the sweep: --agent i sweeps agent i, and its title says so
    sweep = ["sweep", "--scenario", "compact", "--agents", "2", "--variant", "P1", "--agent", str(LIAR)]
    out = cli_stdout(
        [*sweep, "--multipliers", "100", "--workers", "1", "--no-figures", "--out", str(tmp_path / "sweep")]
    )
    assert f"Sweep of agent {LIAR} on compact-2" in out
    agent = pd.read_csv(tmp_path / "sweep" / "sweep_agent.csv")
    assert agent.loc[agent["multiplier"] == 100, "utility"].item() == pytest.approx(
        outcome["agents"][LIAR]["utility"], rel=1e-12
    )


def test_the_sweep_the_montecarlo_and_the_env_report_the_gain_with_one_sign(tmp_path):
    seed = 1
    problem, liar = montecarlo_case(seed)
    lam = [1.0] * problem.n_agents
    lam[liar] = 100.0  # the protocol's misreport
    cli_stdout(["montecarlo", "--runs", "1", "--seed", str(seed), "--variants", "P1", "--workers", "1", "--quiet",
                "--no-snapshot", "--no-figures", "--out", str(tmp_path / "mc")])  # fmt: skip
    runs = pd.read_parquet(tmp_path / "mc" / "montecarlo_runs.parquet")
    mc_gain = runs["gain"].item()
    assert mc_gain == runs["utility_misreport"].item() - runs["utility_truthful"].item()

    cli_stdout(
        [
            "sweep",
            "--scenario",
            "paper-montecarlo",
            "--seed",
            str(seed),
            "--variant",
            "P1",
            "--agent",
            str(liar),
            "--multipliers",
            str(lam[liar]),
            "--workers",
            "1",
            "--quiet",
            "--no-figures",
            "--out",
            str(tmp_path / "mc"),
        ]
    )  # fmt: skip  (the same store: the sweep's runs are the Monte Carlo's)
    agent = pd.read_csv(tmp_path / "mc" / "sweep_agent.csv")
    sweep_gain = agent.loc[agent["multiplier"] == lam[liar], "gain"].item()
    assert sweep_gain == mc_gain

    env = aam_vcg_env.parallel_env(scenario=problem, variant="P1", reward_mode="gain")
    env.reset(seed=0)
    actions = {a: env.codec.to_action(float(m)) for a, m in zip(env.agents, lam, strict=True)}
    _, rewards, _, _, _ = env.step(actions)
    assert rewards[f"agent_{liar}"] == pytest.approx(mc_gain, rel=1e-9, abs=1e-6)
    # and the sign means what the docs say: the summary counts a positive gain as paying
    summary = pd.read_csv(tmp_path / "mc" / "gain.csv")
    assert summary["share > 0"].item() == float(mc_gain > 0)
    assert np.isfinite(mc_gain)
