"""Draw the README's figure: one step of the game on ``paper-nominal``, reports in, utilities out.

Left, the allocation: the aircraft's executed paths through the tunnel under P4 when agent 2 (the
paper's "agent 3") reports x100 and the others the truth, with every agent's corridor at the step
where agent 2 crosses the opening. Middle, what each agent pays under P1, P4 and P6 for these
reports (``t_i > 0`` is a charge). Right, the question the package asks: the gain of agent 2's
report, ``gain = u_2(lambda) - u_2(1)``, over a grid of its multiplier with the others truthful,
under P1 (no transfers: overstating pays), P4 (the paper's pipeline) and P6 (strategyproof by
construction: no gain beyond tolerance). Everything comes from ``planners.run`` and the package's
rendering helpers; the numbers are printed too.

    python benchmarks/one_step_figure.py                       # writes docs/figures/one_step.png

About 40 s on one core (27 P1/P4/P6 runs of the nominal case).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from matplotlib.patches import Polygon

import planners
from aam_vcg_env.rendering.figures import plot_trajectories
from aam_vcg_env.rendering.scene import _new_figure, agent_color, corridor_polygon, tunnel_passage
from aam_vcg_env.rendering.study_figures import save_figure, variant_color
from planners import scenarios
from planners.geometry.halfspaces import corridor_rows

VARIANTS = ("P1", "P4", "P6")
GRID = np.logspace(-2, 2, 9)
LIAR = scenarios.NOMINAL_MISREPORTER


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/figures/one_step.png")
    args = parser.parse_args(argv)
    problem = scenarios.get("paper-nominal")
    reports = scenarios.nominal_multipliers()
    start = time.perf_counter()
    step = {v: planners.run(problem, reports, v) for v in VARIANTS}
    gains = {}
    for v in VARIANTS:
        utilities = []
        for lam in GRID:
            m = np.ones(problem.n_agents)
            m[LIAR] = lam
            utilities.append(planners.run(problem, m, v).utility[LIAR])
        utilities = np.array(utilities)
        gains[v] = utilities - utilities[np.argmin(np.abs(GRID - 1.0))]
    print(f"{len(VARIANTS) * (len(GRID) + 1)} runs in {time.perf_counter() - start:.0f} s")
    for v in VARIANTS:
        print(v, "transfers", np.round(step[v].transfer, 1), "utilities", np.round(step[v].utility, 1))
        print(v, "gain of agent 2 over the grid", np.array2string(gains[v], precision=4))

    figure = _new_figure((15, 4.8))
    axes = figure.subplots(1, 3, width_ratios=[1.35, 1, 1.15])
    outcome = step["P4"]
    ax = axes[0]
    plot_trajectories(outcome, ax=ax)
    positions = outcome.states[..., :2]
    k = tunnel_passage(problem, positions[LIAR])[1]
    rows = [corridor_rows(outcome.allocation.halfspaces, outcome.allocation.mixing, i) for i in range(3)]
    for i in range(problem.n_agents):
        polygon = corridor_polygon(rows[i][0][k], rows[i][1][k], (-7, 7, -4, 4))
        if polygon.shape[0]:
            color = agent_color(i)
            ax.add_patch(Polygon(polygon, facecolor=(*color, 0.18), edgecolor=color, lw=1.2, zorder=2))
        ax.plot(*positions[i, k], "o", color=agent_color(i), mec="k", ms=5, zorder=7)
    handles = ax.get_legend().legend_handles
    ax.get_legend().remove()
    ax.legend(handles=handles[: problem.n_agents + 2], fontsize=7, loc="upper left", ncols=2, framealpha=0.9)
    ax.set_xlim(-6, 6)
    ax.set_ylim(-3.2, 3.2)
    ax.set_title(
        f"Allocation (P4, reports 1, 1, 100): paths and corridors at t = {k * problem.dynamics.dt:.1f} s", fontsize=9
    )

    ax = axes[1]
    width = 0.26
    for n, v in enumerate(VARIANTS):
        x = np.arange(problem.n_agents) + (n - 1) * width
        ax.bar(x, step[v].transfer, width, color=variant_color(v), label=v, edgecolor="k", lw=0.4)
    ax.axhline(0.0, color="k", lw=0.7)
    ax.set_xticks(range(problem.n_agents), [f"agent {i}\n(reports x{reports[i]:g})" for i in range(3)], fontsize=8)
    ax.set_ylabel("transfer $t_i$ (> 0: the agent pays)", fontsize=8)
    ax.set_title("Transfers for these reports (P1 charges none)", fontsize=9)
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(True, axis="y", lw=0.3, alpha=0.5)

    ax = axes[2]
    for v in VARIANTS:
        ax.plot(GRID, gains[v], "-o", ms=4, color=variant_color(v), label=v)
    ax.set_xscale("log")
    ax.set_yscale("symlog", linthresh=10.0)
    ax.axhline(0.0, color="k", lw=0.7)
    ax.axvline(1.0, color="0.5", lw=0.8, ls=":")
    ax.set_xlabel("agent 2's report multiplier $\\lambda_2$ (others truthful)", fontsize=8)
    ax.set_ylabel("gain $u_2(\\lambda_2) - u_2(1)$ (> 0: lying pays)", fontsize=8)
    ax.set_title("Does lying pay? Agent 2's gain per report", fontsize=9)
    ax.legend(fontsize=8, loc="lower left")
    ax.grid(True, lw=0.3, alpha=0.5)
    for ax in axes:
        ax.tick_params(labelsize=7)
    figure.suptitle(
        "One step of the game on paper-nominal: reports in, corridors and transfers, utilities out", fontsize=11
    )
    path = save_figure(figure, Path(args.out), dpi=100)
    print("wrote", path)


if __name__ == "__main__":
    main()
