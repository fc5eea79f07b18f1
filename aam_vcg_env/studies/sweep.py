"""``aam-vcg sweep``: one agent's utility, true cost and transfer over a grid of its multiplier.

For each variant and each multiplier ``lambda`` of the grid (plus the truthful ``lambda = 1``),
agent ``i`` reports ``lambda * theta_i`` while the others report their given multipliers
(truthful by default). Outputs in the results directory:

- ``sweep.parquet`` (``.csv`` with ``--csv``): the tidy table, every agent of every run;
- ``sweep_agent.csv`` / ``.md``: the swept agent per variant and multiplier (utility, its gain
  over the truthful report ``gain = u(lambda) - u(1)``, true and reported cost, transfer, status);
- ``sweep_utility.png``: utility, gain, true cost and transfer vs multiplier per variant, the
  truthful point marked;
- with ``snapshot=LAMBDA``: ``snapshot/`` with the trajectory, corridor and mixing figures and
  ``allocation.gif`` of the run where the agent reports ``LAMBDA`` under the last variant.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np
import pandas as pd

import planners
from aam_vcg_env.rendering import study_figures as figures
from aam_vcg_env.studies.common import Study, StudyResult, StudySettings, comma_numbers
from aam_vcg_env.studies.outputs import console_table, save_summary, write_table
from aam_vcg_env.studies.tasks import MONTECARLO, Task, build_problem, scenario_spec
from aam_vcg_env.studies.tidy import tidy_table
from planners.options import check_variant

DEFAULT_GRID = "logspace(-2,2,9)"
_LOGSPACE = re.compile(r"^\s*logspace\s*\(\s*([-+0-9.eE]+)\s*,\s*([-+0-9.eE]+)\s*,\s*(\d+)\s*\)\s*$", re.IGNORECASE)


def parse_grid(text: str) -> list[float]:
    """``"LOGSPACE(-2,2,9)"`` (``10**linspace(a, b, K)``) or a comma list ``"0.1,1,10"``; sorted, positive."""
    match = _LOGSPACE.match(text)
    if match:
        a, b, k = float(match[1]), float(match[2]), int(match[3])
        if k < 1:
            raise planners.ValidationError("multipliers", f"LOGSPACE needs K >= 1, got {k}")
        values = [float(10.0**x) for x in np.linspace(a, b, k)]
    else:
        values = comma_numbers(text, "multipliers", "LOGSPACE(a,b,K) or numbers separated by commas")
    if not values or not all(np.isfinite(v) and v > 0 for v in values):
        raise planners.ValidationError("multipliers", f"need positive finite multipliers, got {text!r}")
    return sorted(set(values))


def sweep_tasks(
    spec: dict,
    seed: int | None,
    variants: Sequence[str],
    agent: int,
    grid: Sequence[float],
    base: Sequence[float],
    options: dict,
) -> list[tuple[Task, dict]]:
    entries = []
    for variant in variants:
        for lam in sorted(set(grid) | {1.0}):
            profile = list(base)
            profile[agent] = lam
            label = "truthful" if lam == 1.0 and all(v == 1.0 for v in base) else f"lambda={lam:.6g}"
            task = Task.make(spec, variant, profile, options, seed)
            entries.append((task, {"run": 0, "profile": label, "deviator": agent}))
    return entries


def run_sweep(
    settings: StudySettings,
    scenario: str = "paper-nominal",
    n_agents: int | None = None,
    seed: int | None = None,
    variants: Sequence[str] = ("P1", "P4"),
    agent: int | None = None,
    multipliers: Sequence[float] | str = DEFAULT_GRID,
    others: Sequence[float] | None = None,
    snapshot: float | None = None,
) -> StudyResult:
    """Run (or resume) a sweep; returns the tidy table (``"sweep"``) and the agent table (``"agent"``)."""
    for v in variants:
        check_variant(v, "variants")
    spec = scenario_spec(scenario, n_agents)
    if spec["name"] == MONTECARLO and seed is None:
        seed = 0
    if spec["name"] != MONTECARLO:
        seed = None
    if snapshot is not None and not (np.isfinite(snapshot) and snapshot > 0):
        raise planners.ValidationError("snapshot", f"must be a positive multiplier, got {snapshot}")
    problem = build_problem(spec, seed)
    n = problem.n_agents
    if agent is None:
        agent = min(2, n - 1)  # the paper's misreporter (its "agent 3") when there is one
    if not 0 <= agent < n:
        raise planners.ValidationError("agent", f"agent index {agent} outside 0..{n - 1} (0-based)")
    grid = parse_grid(multipliers) if isinstance(multipliers, str) else sorted({float(v) for v in multipliers})
    base = [1.0] * n if others is None else [float(v) for v in others]
    if len(base) != n:
        raise planners.ValidationError("others", f"expected {n} multipliers (one per agent), got {len(base)}")
    planners.as_report_multipliers(base, n)  # validates
    parameters = {
        "scenario": spec,
        "seed": seed,
        "variants": list(variants),
        "agent": agent,
        "multipliers": grid,
        "others": base,
        "options": settings.options,
    }
    with Study("sweep", settings, parameters) as study:
        entries = sweep_tasks(spec, seed, variants, agent, grid, base, settings.options)
        tasks = [t for t, _ in entries]
        results = study.runner.run_batch(tasks, "sweep")
        tidy = tidy_table("sweep", entries, results)
        study.add_data(write_table(tidy, study.out / "sweep.parquet", csv=settings.csv))
        table = agent_table(tidy, agent)
        formats = {c: ",.1f" for c in ("utility", "gain", "true_cost", "reported_cost", "transfer")}
        formats["multiplier"] = ".4g"
        title = f"Sweep of agent {agent} on {problem.name} (others report {base})"
        study.add_table(save_summary(table, study.out, "sweep_agent", title, formats))
        if not settings.quiet:
            print(console_table(table, title, formats))
        if settings.figures:
            figure = figures.sweep_figure(table, agent, title=f"{title} - {', '.join(variants)}")
            study.add_figure(
                figures.save_figure(figure, study.out / "sweep_utility.png"),
                f"Utility, gain over truth-telling, true cost and transfer of agent {agent} vs its multiplier",
            )
            if snapshot is not None:
                profile = list(base)
                profile[agent] = float(snapshot)
                task = Task.make(spec, variants[-1], profile, settings.options, seed)
                study.snapshot(task, f"agent {agent} reporting x{snapshot:g}, {variants[-1]}")
        manifest = study.finish(len({t.key for t in tasks}))
        study.log(
            f"{study.runner.computed} tasks computed, {study.runner.cached} from the store; results in {study.out}"
        )
        return study.result({"sweep": tidy, "agent": table}, manifest)


def agent_table(tidy: pd.DataFrame, agent: int) -> pd.DataFrame:
    """The swept agent's rows with ``gain = u(lambda) - u(1)`` per variant (positive: the misreport pays)."""
    rows = tidy[tidy["agent"] == agent].copy()
    truthful = rows[rows["multiplier"] == 1.0].set_index("variant")["utility"]
    rows["gain"] = rows["utility"] - rows["variant"].map(truthful)
    columns = ["variant", "multiplier", "utility", "gain", "true_cost", "reported_cost", "transfer", "status"]
    return rows.sort_values(["variant", "multiplier"]).loc[:, columns].reset_index(drop=True)
