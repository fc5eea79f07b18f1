"""Plain-text tables of an outcome (the CLI output and the ``ansi`` render mode)."""

from __future__ import annotations

import io

from rich.console import Console
from rich.table import Table

import planners


def _fmt(value: float) -> str:
    return "-" if value != value else f"{value:,.1f}"  # NaN -> "-"


def _multiplier(row) -> str:
    q, r = float(row[0]), float(row[1])
    return f"{q:g}" if q == r else f"{q:g}/{r:g}"


def outcome_table(outcome: planners.Outcome) -> str:
    """One row per agent: multiplier, true, reported and pivot cost, transfer, utility."""
    table = Table(title=f"{outcome.problem.name} - {outcome.variant}", title_justify="left")
    for col in ("agent", "multiplier", "true cost", "reported cost", "pivot cost", "transfer", "utility"):
        table.add_column(col, justify="right")
    for i in range(outcome.n_agents):
        table.add_row(
            str(i),
            _multiplier(outcome.multipliers[i]),
            _fmt(outcome.true_cost[i]),
            _fmt(outcome.reported_cost[i]),
            _fmt(outcome.pivot_cost[i]),
            _fmt(outcome.transfer[i]),
            _fmt(outcome.utility[i]),
        )
    return _render(table)


def outcome_summary(outcome: planners.Outcome) -> str:
    """Social valuation, safety margins (at the samples and in continuous time), central calls,
    time and status, one per line."""
    r = outcome.problem.radius
    # what ``safe`` covers: the whole path (the default) or only the samples (``inter_sample_safety=False``)
    verdict = "at the samples and between them" if outcome.safety.continuous else "at the samples only"
    lines = [
        f"social valuation       {_fmt(outcome.social_valuation)}",
        f"min separation         {outcome.min_separation:.4f} m at samples, "
        f"{outcome.min_separation_continuous:.4f} m continuous (2r = {2 * r:g} m)",
        f"min obstacle clearance {outcome.min_obstacle_clearance:.4f} m at samples, "
        f"{outcome.min_obstacle_clearance_continuous:.4f} m continuous (r = {r:g} m)",
        f"safe                   {outcome.safe} (checked {verdict})",
        f"central calls          {outcome.central_calls}",
        f"time                   {outcome.timings.get('total_s', float('nan')):.2f} s",
        f"status                 {outcome.status.value}" + (f" ({outcome.message})" if outcome.message else ""),
    ]
    return "\n".join(lines)


def _render(table: Table, width: int = 110) -> str:
    buffer = io.StringIO()
    Console(file=buffer, width=width, force_terminal=False, color_system=None).print(table)
    return buffer.getvalue().rstrip()


def _ratio(value: float | None) -> str:
    return "-" if value is None or value != value else f"{value:.2f}x"


def bench_table(report: dict) -> str:
    """The ``aam-vcg bench`` rows beside the paper's Table I (seconds)."""
    variants = ", ".join(report.get("variants", ["P4"]))
    table = Table(title=f"{variants} mechanism with transfers - {report['date']}", title_justify="left")
    columns = (
        "N", "variant", "mechanism", "x P4", "critical path", "one process", "stage 1", "stage 2", "final", "pivot",
        "execution", "agent QP",
        "baseline stage 1", "speedup", "J gap", "calls", "paper central", "paper agent",
    )  # fmt: skip
    for col in columns:
        table.add_column(col, justify="right")
    for row in report["rows"]:
        table.add_row(
            str(row["n_agents"]),
            row.get("variant", "P4"),
            f"{row['mechanism_s']:.3f}",
            _ratio(row.get("p4_ratio")),
            "-" if row.get("critical_path_s") is None else f"{row['critical_path_s']:.3f}",
            "-" if row.get("one_process_s") is None else f"{row['one_process_s']:.3f}",
            f"{row['stage1_s']:.3f}",
            f"{row['stage2_s']:.3f}",
            f"{row['final_s']:.3f}",
            f"{row['pivot_s']:.3f}",
            f"{row['execution_s']:.3f}",
            f"{row['agent_qp_s'] * 1e3:.1f} ms",
            "-" if row["baseline_stage1_s"] != row["baseline_stage1_s"] else f"{row['baseline_stage1_s']:.2f}",
            f"{row['baseline_ratio']:.0f}x" if row["baseline_ratio"] == row["baseline_ratio"] else "-",
            f"{row['stage1_objective_gap']:+.1e}"
            if row["stage1_objective_gap"] == row["stage1_objective_gap"]
            else "-",
            str(row["central_calls"]),
            "-" if row["paper_central_s"] is None else f"{row['paper_central_s']:g}",
            "-" if row["paper_agent_s"] is None else f"{row['paper_agent_s']:g}",
        )
    return _render(table, width=200)
