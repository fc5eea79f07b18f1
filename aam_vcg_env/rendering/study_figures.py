"""Figures of the studies (matplotlib Figure + Agg canvas, no pyplot, like :mod:`aam_vcg_env.rendering.figures`).

- :func:`sweep_figure`: utility, utility gain, true cost and transfer of the swept agent vs its
  multiplier, one line per variant, the truthful point marked;
- :func:`gain_figure`: histograms of the misreporter's gain ``u(misreport) - u(truth)`` per variant;
- :func:`social_valuation_figure`: mean social valuation per variant, truthful and misreport,
  with 95% confidence intervals, and the paired difference to P4;
- :func:`probe_curves_figure` and :func:`best_response_figure`: the probe's utility curves and
  the distribution of best-response multipliers;
- :func:`save_snapshot`: the corridor/trajectory figures of one run
  (:func:`aam_vcg_env.rendering.figures.save_outcome_figures`) and an animated GIF of its allocation from
  the environment's frames (:class:`aam_vcg_env.rendering.frames.FrameRenderer`).

Agents are numbered from 0 in labels, as everywhere in the package (``agent_0``, the tables, ``--agent``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from aam_vcg_env.rendering.scene import agent_color
from planners.outcome import Outcome

VARIANT_COLORS = {
    "P1": "tab:red",
    "P2": "tab:orange",
    "P3": "tab:green",
    "P4": "tab:blue",
    "P5": "tab:purple",
    "P6": "tab:brown",
}


def _new_figure(figsize: tuple[float, float], dpi: float = 100) -> Figure:
    figure = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def variant_color(variant: str) -> str:
    return VARIANT_COLORS.get(variant, "tab:gray")


def save_figure(figure: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Write a figure atomically (temporary file, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
    try:
        figure.savefig(tmp, dpi=dpi)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def sweep_figure(frame: pd.DataFrame, agent: int, title: str = "") -> Figure:
    """``frame``: the swept agent's rows (``variant``, ``multiplier``, ``utility``, ``gain``,
    ``true_cost``, ``transfer``, ``status``)."""
    figure = _new_figure((11, 7.5))
    axes = figure.subplots(2, 2, sharex=True)
    panels = [
        ("utility", f"utility $u_{{{agent}}}$"),
        ("gain", f"gain $u_{{{agent}}}(\\lambda) - u_{{{agent}}}(1)$"),
        ("true_cost", f"true cost $J_{{{agent}}}$"),
        ("transfer", f"transfer $t_{{{agent}}}$"),
    ]
    for ax, (column, label) in zip(axes.flat, panels, strict=True):
        for variant, rows in frame.groupby("variant", sort=True):
            rows = rows.sort_values("multiplier")
            ok = rows["status"] == "ok"
            color = variant_color(variant)
            ax.plot(rows["multiplier"], rows[column].where(ok), "-o", ms=3.5, color=color, label=variant)
            if (~ok).any():
                ax.plot(rows["multiplier"][~ok], np.zeros((~ok).sum()), "x", color=color, ms=7)
            truthful = rows[np.isclose(rows["multiplier"], 1.0)]
            if len(truthful):
                ax.plot(truthful["multiplier"], truthful[column], marker="*", ms=14, color=color, mec="k", ls="none")
        ax.set_xscale("log")
        ax.set_ylabel(label)
        ax.grid(True, lw=0.4, alpha=0.5)
        ax.axvline(1.0, color="0.5", lw=0.8, ls=":")
    for ax in axes[1]:
        ax.set_xlabel(f"report multiplier $\\lambda_{{{agent}}}$ (others fixed)")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    handles.append(Line2D([], [], marker="*", ms=12, color="w", mfc="0.6", mec="k", label="truthful ($\\lambda = 1$)"))
    figure.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=9)
    figure.suptitle(title or f"Misreport sweep of agent {agent}", fontsize=11)
    return figure


def gain_figure(runs: pd.DataFrame, tolerance: float = 1e-6) -> Figure:
    """Histograms of the misreport's gain relative to the truthful utility, one panel per variant.

    ``runs``: one row per (run, variant) with ``gain = u(misreport) - u(truth)`` and
    ``utility_truthful``. The x axis is ``gain / |u(truth)|`` on a symlog scale whose linear part
    is the solver tolerance ``[-tolerance, tolerance]``: that band is one shaded bin of its own
    ("within tolerance"), so a bar never straddles the line between "the misreport paid" and
    "truth paid". Each title gives the three shares (pays beyond tolerance, within it, truth better
    beyond it); the legend sits below the panels, never over a bar.
    """
    variants = sorted(runs["variant"].unique())
    ncols = min(3, max(1, len(variants)))
    nrows = int(np.ceil(len(variants) / ncols)) if variants else 1
    figure = _new_figure((4.4 * ncols + 0.4, 3.2 * nrows + 1.3))
    axes = [figure.add_subplot(nrows, ncols, n + 1) for n in range(len(variants))] or [figure.add_subplot(1, 1, 1)]
    for ax, variant in zip(axes, variants, strict=False):
        rows = runs[runs["variant"] == variant]
        gain = rows["gain"].to_numpy(float)
        scale = np.abs(rows["utility_truthful"].to_numpy(float))
        keep = np.isfinite(gain) & np.isfinite(scale) & (scale > 0)
        rel = gain[keep] / scale[keep]
        pays, truth = rel > tolerance, rel < -tolerance
        within = ~(pays | truth)
        top = max(10 * tolerance, float(np.max(np.abs(rel))) * 1.5 if rel.size else 0.0)
        decades = max(1, int(np.ceil(np.log10(top / tolerance))))
        outer = np.logspace(np.log10(tolerance), np.log10(tolerance) + decades, 2 * decades + 1)
        for values, edges, color, label in (
            (rel[truth], -outer[::-1], "tab:green", "truth better beyond tolerance"),
            (rel[within], np.array([-tolerance, tolerance]), "0.65", f"within tolerance (|gain| <= {tolerance:g} |u|)"),
            (rel[pays], outer, "tab:red", "misreport pays beyond tolerance"),
        ):
            ax.hist(values, bins=edges, color=color, alpha=0.85, edgecolor="k", lw=0.4, label=label)
        ax.axvspan(-tolerance, tolerance, color="0.9", zorder=0)
        ax.set_xscale("symlog", linthresh=tolerance, linscale=0.6)
        ticks = [-(10.0**k) for k in range(int(np.log10(top)) + 1, int(np.log10(tolerance)) - 1, -3)]
        ticks = [t for t in ticks if abs(t) >= tolerance]
        ticks = ticks + [0.0] + [-t for t in reversed(ticks)]
        ax.set_xticks(ticks, [f"{t:.0e}".replace("e+0", "e").replace("e-0", "e-") if t else "0" for t in ticks])
        ax.tick_params(axis="x", labelrotation=45, labelsize=7)
        ax.tick_params(axis="y", labelsize=7)
        n = rel.size
        ax.set_title(
            f"{variant} (n = {n}): pays {np.mean(pays) if n else 0:.0%}, within tol. {np.mean(within) if n else 0:.0%},"
            f" truth better {np.mean(truth) if n else 0:.0%}",
            fontsize=8.5,
        )
        ax.set_xlabel("gain / |u(truth)| of the misreporter", fontsize=8)
        ax.set_ylabel("runs", fontsize=8)
        ax.grid(True, lw=0.3, alpha=0.5)
    handles, labels = axes[0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="outside lower center", ncols=3, fontsize=8)
    figure.suptitle(
        "The misreport's gain, gain = u(misreport) - u(truth), relative to |u(truth)| (> 0: lying paid)", fontsize=10
    )
    return figure


def social_valuation_figure(summary: pd.DataFrame) -> Figure:
    """``summary``: per variant ``variant``, ``truthful_mean``, ``truthful_ci_low/high``,
    ``misreport_mean``, ``misreport_ci_low/high`` and (optional) paired differences to P4
    ``truthful_minus_P4``, ``truthful_minus_P4_ci_low/high`` (same for misreport). Units 1e8."""
    figure = _new_figure((11, 4.2))
    left, right = figure.subplots(1, 2)
    x = np.arange(len(summary))
    for offset, profile, marker in ((-0.12, "truthful", "o"), (0.12, "misreport", "s")):
        mean = summary[f"{profile}_mean"].to_numpy(float) / 1e8
        low = summary[f"{profile}_ci_low"].to_numpy(float) / 1e8
        high = summary[f"{profile}_ci_high"].to_numpy(float) / 1e8
        err = np.vstack([mean - low, high - mean])
        left.errorbar(x + offset, mean, yerr=np.nan_to_num(err), fmt=marker, capsize=4, label=profile)
        if "paper_" + profile in summary:
            paper = summary["paper_" + profile].to_numpy(float)
            left.plot(x + offset, paper, marker="_", ms=16, mew=2, color="k", ls="none")
        column = f"{profile}_minus_P4"
        if column in summary:
            diff = summary[column].to_numpy(float)
            d_err = np.vstack([diff - summary[column + "_ci_low"], summary[column + "_ci_high"] - diff])
            right.errorbar(
                x + offset, diff, yerr=np.nan_to_num(d_err.astype(float)), fmt=marker, capsize=4, label=profile
            )
    left.plot([], [], marker="_", ms=16, mew=2, color="k", ls="none", label="paper (Table II)")
    left.set_xticks(x, summary["variant"])
    left.set_ylabel("mean social valuation ($\\times 10^8$)")
    left.set_title("Mean social valuation (95% CI)", fontsize=10)
    left.grid(True, lw=0.4, alpha=0.5)
    left.legend(fontsize=8)
    right.axhline(0.0, color="0.4", lw=0.8)
    right.set_xticks(x, summary["variant"])
    right.set_ylabel("$V_{variant} - V_{P4}$, same runs")
    right.set_title("Paired difference to P4 (95% bootstrap CI; > 0: better than P4)", fontsize=10)
    right.grid(True, lw=0.4, alpha=0.5)
    if right.has_data():
        right.legend(fontsize=8)
    return figure


def probe_curves_figure(curves: pd.DataFrame) -> Figure:
    """``curves``: ``variant``, ``run``, ``agent``, ``multiplier``, ``gain_rel`` (``(u - u_truth) / |u_truth|``)."""
    variants = sorted(curves["variant"].unique())
    figure = _new_figure((5.2 * max(1, len(variants)) + 0.5, 4.2))
    axes = np.atleast_1d(figure.subplots(1, max(1, len(variants)), sharey=True))
    for ax, variant in zip(axes, variants, strict=False):
        for (_run, agent), rows in curves[curves["variant"] == variant].groupby(["run", "agent"]):
            rows = rows.sort_values("multiplier")
            ax.plot(rows["multiplier"], rows["gain_rel"], "-", marker=".", ms=3, lw=0.9, color=agent_color(int(agent)))
        ax.set_xscale("log")
        ax.set_yscale("symlog", linthresh=1e-4)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.axvline(1.0, color="0.5", lw=0.8, ls=":")
        ax.set_title(f"{variant}", fontsize=10)
        ax.set_xlabel("report multiplier $\\lambda_i$ (others truthful)")
        ax.grid(True, lw=0.4, alpha=0.5)
    axes[0].set_ylabel("$(u_i(\\lambda) - u_i(1)) / |u_i(1)|$")
    agents = sorted(curves["agent"].unique())
    handles = [Line2D([], [], color=agent_color(int(a)), label=f"agent {int(a)}") for a in agents]
    figure.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8)
    figure.suptitle(
        "Probe: utility gain of a misreport, per scenario and agent (above 0: the misreport pays)", fontsize=10
    )
    return figure


def best_response_figure(regret: pd.DataFrame, multiplier_range: Sequence[float] = (0.01, 100.0)) -> Figure:
    """``regret``: per (variant, run, agent) ``br_multiplier`` and ``regret_rel``."""
    figure = _new_figure((11, 4.0))
    left, right = figure.subplots(1, 2)
    lo, hi = np.log10(multiplier_range[0]), np.log10(multiplier_range[1])
    bins = np.linspace(lo, hi, 17)
    variants = sorted(regret["variant"].unique())
    data = [np.log10(regret.loc[regret["variant"] == v, "br_multiplier"].dropna().to_numpy(float)) for v in variants]
    left.hist(data, bins=bins, label=variants, color=[variant_color(v) for v in variants], edgecolor="k", lw=0.3)
    left.axvline(0.0, color="k", lw=0.8, ls=":")
    left.set_xlabel("$\\log_{10} \\lambda^{BR}$ (best-response multiplier, others truthful)")
    left.set_ylabel("agent-scenarios")
    left.set_title("Distribution of best-response multipliers", fontsize=10)
    left.legend(fontsize=8)
    for n, v in enumerate(variants):
        values = regret.loc[regret["variant"] == v, "regret_rel"].to_numpy(float)
        right.scatter(np.full(values.size, n) + np.linspace(-0.15, 0.15, values.size), values, color=variant_color(v))
    right.set_xticks(range(len(variants)), variants)
    right.set_yscale("symlog", linthresh=1e-6)
    right.set_ylabel("regret / $|u_i(1)|$")
    right.set_title("Relative regret per agent-scenario", fontsize=10)
    for ax in (left, right):
        ax.grid(True, lw=0.4, alpha=0.5)
    return figure


# -- one run: snapshots and an animation -------------------------------------------------------------
def save_gif(
    outcome: Outcome, path: str | Path, frames: int = 60, width: int = 560, height: int = 420, fps: int = 12
) -> Path:
    """An animated GIF of the allocation: ``frames`` steps from 0 to the last landing step."""
    from PIL import Image

    from aam_vcg_env.rendering.frames import FrameRenderer

    renderer = FrameRenderer(outcome.problem, outcome, width=width, height=height)
    last = min(outcome.problem.horizon, max(a.landing_step for a in outcome.problem.agents) + 5)
    steps = sorted({int(round(s)) for s in np.linspace(0, last, frames)})
    images = [Image.fromarray(renderer.render(k)).convert("P", palette=Image.Palette.ADAPTIVE) for k in steps]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
    try:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def save_snapshot(outcome: Outcome, directory: str | Path, gif: bool = True, agent: int | None = None) -> list[Path]:
    """Trajectory, corridor and mixing figures of ``outcome`` in ``directory``, and ``allocation.gif``."""
    from aam_vcg_env.rendering.figures import save_outcome_figures

    directory = Path(directory)
    paths = save_outcome_figures(outcome, directory, agent=agent)
    if gif:
        paths.append(save_gif(outcome, directory / "allocation.gif"))
    return paths
