"""Static figures of a mechanism outcome (matplotlib, Agg backend, headless).

Every function builds its own :class:`matplotlib.figure.Figure` with a
:class:`~matplotlib.backends.backend_agg.FigureCanvasAgg` attached, never ``pyplot``: no global
figure state, so rendering is safe in threads, worker processes and on machines without a display.

- :func:`plot_trajectories`: executed trajectories, walls, starts and goals, agent discs at a few
  snapshot times; a second panel zooms on the tunnel.
- :func:`plot_corridor`: one agent's time-varying polytopic corridor at a few steps (the paper's Fig. 3).
- :func:`plot_mixing`: the reconciled split ``mu*_ij(t)`` of every pair (the paper's Fig. 4).
- :func:`save_outcome_figures`: the three figures as PNG files.

The scene they share (colours, corridor polygons, walls, agent discs) is :mod:`.scene`; the
environment's ``rgb_array`` frames live in :mod:`aam_vcg_env.rendering.frames`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Polygon

from aam_vcg_env.rendering.scene import (
    CORRIDOR_WINDOW,
    PAIR_COLORS,
    WALL_COLOR,
    _check_agent,
    _draw_agent_disc,
    _draw_scene,
    _multiplier_text,
    _new_figure,
    _nominal_positions,
    _require_corridors,
    _title,
    _trajectory_legend_handles,
    _tunnel_box,
    agent_color,
    corridor_polygon,
    display_states,
    draw_walls,
    scene_box,
    snapshot_steps,
    tunnel_passage,
)
from planners.geometry.halfspaces import corridor_rows
from planners.outcome import Outcome
from planners.problem import Problem


# -- figures -------------------------------------------------------------------------------------
def passage_snapshot_steps(problem: Problem, states: np.ndarray | None, count: int = 5) -> list[int]:
    """``count`` evenly spaced steps from the first agent's tunnel entry to the last one's exit
    (empty without walls, trajectories or a passage)."""
    if states is None:
        return []
    passages = [tunnel_passage(problem, states[i, :, :2]) for i in range(states.shape[0])]
    passages = [p for p in passages if p is not None]
    if not passages:
        return []
    first, last = min(p[0] for p in passages), max(p[2] for p in passages)
    return sorted({int(round(k)) for k in np.linspace(first, last, count)})


def plot_trajectories(outcome: Outcome, ax: Axes | None = None) -> Figure:
    """Trajectories of every agent in the x-y plane with walls, starts (o) and goals (x).

    Without ``ax`` the figure has two panels: the whole scene, and a zoom on the tunnel (walls'
    x-range +- 3 m) with every agent's disc at a few steps of the passage, each labelled with its
    time. With ``ax`` only the whole scene is drawn into it. Executed trajectories are solid and the
    Stage-1 nominal dashed; a failed run (NaN executed states) shows the allocation or nominal if any.
    """
    problem = outcome.problem
    states = display_states(outcome)
    snapshots = passage_snapshot_steps(problem, states)
    scene = scene_box(problem, states)
    tunnel = _tunnel_box(problem, states)
    if ax is not None:
        _draw_scene(ax, outcome, states, scene, [])
        ax.set_title(_title(outcome), fontsize=9)
        ax.legend(handles=_trajectory_legend_handles(outcome), fontsize=7, loc="best")
        return ax.get_figure()

    if tunnel is None:
        figure = _new_figure((11, 6))
        axes = [figure.add_subplot(1, 1, 1)]
    else:
        figure = _new_figure((11, 8.5), layout="compressed")
        grid = figure.add_gridspec(2, 1, height_ratios=[1, 1.7])
        axes = [figure.add_subplot(grid[0]), figure.add_subplot(grid[1])]
    _draw_scene(axes[0], outcome, states, scene, [])
    axes[0].set_title("whole scene", fontsize=9)
    if tunnel is not None:
        ax_zoom = axes[1]
        _draw_scene(ax_zoom, outcome, states, tunnel, snapshots)
        x_min, x_max, y_min, y_max = tunnel
        corners = [(x_min, y_min), (x_max, y_min), (x_max, y_max), (x_min, y_max)]
        axes[0].add_patch(Polygon(corners, fill=False, ec="k", lw=0.8, ls=":", zorder=6))
        ax_zoom.set_title("tunnel (dotted box above): agent discs at a few steps, labelled t in s", fontsize=9)
        if states is not None:
            dt = problem.dynamics.dt
            for k in snapshots:
                for i in range(problem.n_agents):
                    x, y = states[i, k, :2]
                    if x_min <= x <= x_max and y_min <= y <= y_max:
                        ax_zoom.text(x, y, f"{k * dt:.1f}", ha="center", va="center", fontsize=6, zorder=7)
    figure.suptitle(_title(outcome), fontsize=10)
    figure.legend(handles=_trajectory_legend_handles(outcome), loc="outside right upper", fontsize=8)
    return figure


def plot_corridor(
    outcome: Outcome,
    agent: int,
    steps: Sequence[int] | None = None,
    window: float = CORRIDOR_WINDOW,
    ncols: int = 3,
    show_others: bool = True,
) -> Figure:
    """The time-varying corridor of ``agent`` (0-based), one panel per step (the paper's Fig. 3).

    Each panel is a ``+- window`` metre box around the agent at step ``k`` and shows its corridor
    polygon ``{p : A_k p <= b_k}`` (the set of allowed centres), its position and disc, the other
    agents' positions, discs and (``show_others``) corridor outlines, the walls and (dashed) the
    walls inflated by ``r_c``. ``steps`` defaults to :func:`snapshot_steps` (tunnel entry,
    crossing, exit and around). Raises ValueError when the outcome has no corridors (P2).
    """
    agent = _check_agent(outcome, agent)
    _require_corridors(outcome)
    problem, allocation = outcome.problem, outcome.allocation
    states = display_states(outcome)
    nominal = _nominal_positions(outcome)
    positions = states[..., :2] if states is not None else nominal
    if positions is None:
        raise ValueError("outcome has corridors but no finite trajectory to place them")
    steps = list(snapshot_steps(outcome, agent) if steps is None else steps)
    for k in steps:
        if not 0 <= k <= problem.horizon:
            raise ValueError(f"step {k} outside 0..{problem.horizon}")
    rows = [corridor_rows(allocation.halfspaces, allocation.mixing, i) for i in range(problem.n_agents)]
    passage = tunnel_passage(problem, positions[agent])
    tags = {} if passage is None else {passage[0]: "entry", passage[1]: "crossing", passage[2]: "exit"}
    r_c, dt = allocation.halfspaces.radius, problem.dynamics.dt

    ncols = max(1, min(ncols, len(steps)))
    nrows = int(np.ceil(len(steps) / ncols))
    figure = _new_figure((4.0 * ncols + 1.5, 3.9 * nrows + 0.9))
    for panel, k in enumerate(steps):
        ax = figure.add_subplot(nrows, ncols, panel + 1)
        cx, cy = positions[agent, k]
        view = (cx - window, cx + window, cy - window, cy + window)
        clip = (view[0] - 1, view[1] + 1, view[2] - 1, view[3] + 1)  # clipping edges stay off-screen
        draw_walls(ax, problem, inflate=r_c)
        order = [i for i in range(problem.n_agents) if i != agent] + [agent]
        for i in order:
            color = agent_color(i)
            polygon = corridor_polygon(rows[i][0][k], rows[i][1][k], clip)
            if polygon.shape[0] and i == agent:
                ax.add_patch(Polygon(polygon, facecolor=(*color, 0.25), edgecolor=color, lw=1.5, zorder=2))
            elif polygon.shape[0] and show_others:
                ax.add_patch(Polygon(polygon, fill=False, edgecolor=color, lw=0.9, ls="--", zorder=2))
            alpha = 0.45 if i == agent else 0.2
            _draw_agent_disc(ax, positions[i, k], problem.radius, i, alpha=alpha, zorder=4 if i == agent else 3)
            ax.plot(*positions[i, k], marker=".", color=color, ms=4, zorder=5)
            ax.plot(positions[i, : k + 1, 0], positions[i, : k + 1, 1], color=color, lw=0.6, alpha=0.6, zorder=2)
        if nominal is not None:
            ax.plot(*nominal[agent, k], marker="+", color="k", ms=7, zorder=6)
        ax.set_xlim(view[0], view[1])
        ax.set_ylim(view[2], view[3])
        ax.set_aspect("equal", adjustable="box")
        tag = f" - {tags[k]}" if k in tags else ""
        ax.set_title(f"k = {k}, t = {k * dt:.1f} s{tag}", fontsize=9)
        ax.tick_params(labelsize=7)
        ax.grid(True, lw=0.3, alpha=0.5)
    color = agent_color(agent)
    handles = [
        Patch(facecolor=(*color, 0.25), edgecolor=color, label=f"corridor of agent {agent} (allowed centres)"),
        Patch(facecolor=(*color, 0.45), edgecolor=color, label=f"agent {agent} disc (radius r)"),
        Line2D([], [], marker="+", color="k", ls="none", label=f"agent {agent} Stage-1 nominal"),
    ]
    if show_others:
        handles.append(Line2D([], [], color="0.3", ls="--", lw=0.9, label="other agents' corridors"))
    handles += [
        Patch(facecolor=(0, 0, 0, 0.2), edgecolor="0.3", label="other agents' discs"),
        Patch(facecolor=WALL_COLOR, edgecolor="0.3", label="wall"),
        Line2D([], [], color="0.35", ls="--", lw=0.8, label="wall inflated by $r_c$"),
    ]
    figure.legend(handles=handles, loc="outside lower center", ncols=4, fontsize=8)
    figure.suptitle(
        f"Corridor of agent {agent} ($\\lambda$ = {_multiplier_text(outcome, agent)}) - "
        f"{problem.name}, variant {outcome.variant}",
        fontsize=10,
    )
    return figure


def plot_mixing(outcome: Outcome, ncols: int = 3) -> Figure:
    """The reconciled split ``mu*_ij(t)`` of every pair ``i < j`` over time (the paper's Fig. 4).

    The top panel overlays every pair; below, one panel per pair shades (in the pair's color) the
    values the feasibility-preserving bounds exclude: below ``r_c/d_ij(t)`` and above
    ``1 - r_c/d_ij(t)``, ``d_ij`` the nominal gap. The grey span is when some agent is between the
    walls. Raises ValueError when the outcome has no corridors (P2).
    """
    _require_corridors(outcome)
    problem, allocation = outcome.problem, outcome.allocation
    mixing = allocation.mixing
    low, high = allocation.halfspaces.mixing_bounds()
    dt = problem.dynamics.dt
    time = np.arange(mixing.shape[-1]) * dt
    pairs = [(i, j) for i in range(problem.n_agents) for j in range(i + 1, problem.n_agents)]
    if not pairs:
        raise ValueError("a single agent has no mixing variables")
    ncols = max(1, min(ncols, len(pairs)))
    nrows = int(np.ceil(len(pairs) / ncols))
    figure = _new_figure((11, 3.8 + 2.4 * nrows))
    grid = figure.add_gridspec(1 + nrows, ncols, height_ratios=[1.6] + [1.0] * nrows)
    combined = figure.add_subplot(grid[0, :])
    panels = [figure.add_subplot(grid[1 + n // ncols, n % ncols], sharex=combined) for n in range(len(pairs))]

    passage_span = None
    states = display_states(outcome)
    if states is not None:
        passages = [tunnel_passage(problem, states[i, :, :2]) for i in range(problem.n_agents)]
        passages = [p for p in passages if p is not None]
        if passages:
            passage_span = (min(p[0] for p in passages) * dt, max(p[2] for p in passages) * dt)
    separator = "," if problem.n_agents >= 10 else ""
    for n, ((i, j), ax) in enumerate(zip(pairs, panels, strict=True)):
        color = PAIR_COLORS[n % len(PAIR_COLORS)]
        label = f"$\\mu^*_{{{i}{separator}{j}}}$"
        combined.plot(time, mixing[i, j], color=color, lw=1.6, zorder=3, label=label)
        ax.fill_between(time, 0.0, low[i, j], color=color, alpha=0.2, lw=0, zorder=1)
        ax.fill_between(time, high[i, j], 1.0, color=color, alpha=0.2, lw=0, zorder=1)
        ax.plot(time, mixing[i, j], color=color, lw=1.4, zorder=3)
        ax.set_title(f"{label} (agent {i} vs agent {j})", fontsize=9)
        ax.set_xlabel("t (s)", fontsize=8)
    for ax in [combined, *panels]:
        if passage_span is not None:
            ax.axvspan(*passage_span, color="0.88", zorder=0)
        ax.set_xlim(time[0], time[-1])
        ax.set_ylim(0.0, 1.0)
        ax.grid(True, lw=0.4, alpha=0.5)
        ax.tick_params(labelsize=8)
    combined.set_xlabel("t (s)")
    combined.set_ylabel("$\\mu^*_{ij}$: share of the gap claimed by $i$", fontsize=9)
    handles, _ = combined.get_legend_handles_labels()
    if passage_span is not None:
        handles.append(Patch(facecolor="0.88", label="some agent between the walls"))
    handles.append(Patch(facecolor=(0, 0, 0, 0.2), label="excluded by the bounds $[r_c/d, 1 - r_c/d]$ (lower panels)"))
    combined.legend(handles=handles, fontsize=8, loc="upper right", ncols=2)
    figure.suptitle(f"Reconciled mixing variables - {problem.name}, variant {outcome.variant}", fontsize=10)
    return figure


def save_outcome_figures(
    outcome: Outcome, directory: str | Path, agent: int | None = None, dpi: int = 120
) -> list[Path]:
    """Write ``trajectories.png``, ``corridor_agent{K}.png`` (K the 0-based agent index) and ``mixing.png``.

    ``agent`` is the 0-based index whose corridor is drawn; by default the agent with the largest
    report multiplier (the misreporter; agent 2 in the paper's nominal case, the paper's "agent 3"). The corridor and
    mixing figures are skipped when the outcome has no corridors (P2, or a run that failed before
    them), the mixing figure also when there is no pair (a single agent). Creates ``directory``;
    returns the paths written.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    if agent is None:
        agent = int(np.argmax(outcome.multipliers[:, 0]))
    agent = _check_agent(outcome, agent)
    figures = [("trajectories.png", plot_trajectories)]
    has_corridors = outcome.allocation.halfspaces is not None and outcome.allocation.mixing is not None
    if has_corridors and display_states(outcome) is not None:
        figures.append((f"corridor_agent{agent}.png", lambda o: plot_corridor(o, agent)))
    if has_corridors and outcome.n_agents > 1:
        figures.append(("mixing.png", plot_mixing))
    written = []
    for name, plot in figures:
        path = directory / name
        plot(outcome).savefig(path, dpi=dpi)
        written.append(path)
    return written
