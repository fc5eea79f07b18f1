"""Static figures of a mechanism outcome (matplotlib, Agg backend, headless).

Every function builds its own :class:`matplotlib.figure.Figure` with a
:class:`~matplotlib.backends.backend_agg.FigureCanvasAgg` attached, never ``pyplot``: no global
figure state, so rendering is safe in threads, worker processes and on machines without a display.

- :func:`plot_trajectories`: executed trajectories, walls, starts and goals, agent discs at a few
  snapshot times; a second panel zooms on the tunnel.
- :func:`plot_corridor`: one agent's time-varying polytopic corridor at a few steps (the paper's Fig. 3).
- :func:`plot_mixing`: the reconciled split ``mu*_ij(t)`` of every pair (the paper's Fig. 4).
- :func:`save_outcome_figures`: the three figures as PNG files.

The environment's ``rgb_array`` frames live in :mod:`aam_vcg_env.rendering.frames`.

A corridor ``{p : A_k p <= b_k}`` constrains the agent's *centre*: its pairwise rows are already
shifted by the corridor radius ``r_c`` and its obstacle rows are tangent to the walls inflated by
``r_c``; the figures draw the disc of radius ``r`` around the centre to show the body.
Agents are numbered from 1 in every label (agent index 2 is "agent 3"), as in the paper.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Polygon

from planners.halfspaces import corridor_rows
from planners.outcome import Outcome
from planners.problem import Problem

#: a box ``(x_min, x_max, y_min, y_max)`` in metres (the order of ``Axes.axis``)
Box = tuple[float, float, float, float]

WALL_COLOR = "0.55"
AGENT_COLORS = matplotlib.colormaps["tab10"].colors
PAIR_COLORS = matplotlib.colormaps["Dark2"].colors
#: half-size of the window drawn around the agent in each corridor panel (m)
CORRIDOR_WINDOW = 6.0
#: margin around the walls of the zoomed tunnel panel (m)
TUNNEL_MARGIN = 3.0


def agent_color(agent: int) -> tuple[float, float, float]:
    """The color of agent ``agent`` (0-based) in every figure."""
    return AGENT_COLORS[agent % len(AGENT_COLORS)]


# -- geometry ------------------------------------------------------------------------------------
def corridor_polygon(A_k: np.ndarray, b_k: np.ndarray, box: Box) -> np.ndarray:
    """Vertices ``(M, 2)`` (counter-clockwise) of ``{p : A_k p <= b_k}`` clipped to ``box``.

    Sutherland-Hodgman clipping of the box rectangle by one halfplane ``a' p <= b`` per row of
    ``A_k (rows, 2)``, ``b_k (rows,)``. A row with a zero normal keeps everything when ``b >= 0``
    and nothing otherwise. An intersection without interior (empty, a segment or a point)
    returns an empty ``(0, 2)`` array.
    """
    A_k = np.asarray(A_k, dtype=float).reshape(-1, 2)
    b_k = np.asarray(b_k, dtype=float).reshape(-1)
    if A_k.shape[0] != b_k.shape[0]:
        raise ValueError(f"A_k has {A_k.shape[0]} rows but b_k has {b_k.shape[0]}")
    x_min, x_max, y_min, y_max = (float(v) for v in box)
    if not (x_min < x_max and y_min < y_max):
        raise ValueError(f"box must be (x_min, x_max, y_min, y_max) with min < max, got {box}")
    empty = np.zeros((0, 2))
    vertices = [(x_min, y_min), (x_max, y_min), (x_max, y_max), (x_min, y_max)]
    scale = max(1.0, abs(x_min), abs(x_max), abs(y_min), abs(y_max))
    for a, b in zip(A_k, b_k, strict=True):
        if not (np.all(np.isfinite(a)) and np.isfinite(b)):
            raise ValueError(f"non-finite halfplane row a = {a.tolist()}, b = {b}")
        norm = float(np.hypot(a[0], a[1]))
        if norm == 0.0:
            if b < 0:
                return empty
            continue
        vertices = _clip_by_halfplane(vertices, a / norm, b / norm)
        if len(vertices) < 3:
            return empty
    polygon = _drop_repeated_vertices(np.array(vertices), tol=1e-12 * scale)
    if polygon.shape[0] < 3 or _polygon_area(polygon) <= 1e-18 * scale**2:
        return empty
    return polygon


def _clip_by_halfplane(vertices: list[tuple[float, float]], a: np.ndarray, b: float) -> list[tuple[float, float]]:
    """One Sutherland-Hodgman pass: the part of a convex polygon with ``a' p <= b``."""
    clipped: list[tuple[float, float]] = []
    count = len(vertices)
    for index in range(count):
        current, following = vertices[index], vertices[(index + 1) % count]
        slack_current = a[0] * current[0] + a[1] * current[1] - b
        slack_following = a[0] * following[0] + a[1] * following[1] - b
        if slack_current <= 0:
            clipped.append(current)
        if (slack_current < 0 < slack_following) or (slack_following < 0 < slack_current):
            share = slack_current / (slack_current - slack_following)
            clipped.append(
                (
                    current[0] + share * (following[0] - current[0]),
                    current[1] + share * (following[1] - current[1]),
                )
            )
    return clipped


def _drop_repeated_vertices(polygon: np.ndarray, tol: float) -> np.ndarray:
    """Remove consecutive (cyclically) duplicate vertices."""
    if polygon.shape[0] == 0:
        return polygon
    step = np.linalg.norm(polygon - np.roll(polygon, 1, axis=0), axis=1)
    keep = step > tol
    if not keep.any():
        return polygon[:1]
    return polygon[keep]


def _polygon_area(polygon: np.ndarray) -> float:
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def obstacle_x_range(problem: Problem) -> tuple[float, float] | None:
    """``(min_o c_o,x - rho_o, max_o c_o,x + rho_o)``: where the walls are along x (None without walls)."""
    if not problem.obstacles:
        return None
    lows = [o.center[0] - o.radius for o in problem.obstacles]
    highs = [o.center[0] + o.radius for o in problem.obstacles]
    return float(min(lows)), float(max(highs))


def tunnel_passage(problem: Problem, positions: np.ndarray) -> tuple[int, int, int] | None:
    """``(entry, crossing, exit)`` steps of one agent's positions ``(T+1, 2)`` through the walls' x-range.

    Entry and exit are the first and last steps with ``x`` inside the walls' x-range, crossing the
    step closest to the walls' mean centre ``x``. None without walls or if the agent never passes.
    """
    x_range = obstacle_x_range(problem)
    if x_range is None or not np.all(np.isfinite(positions)):
        return None
    x = positions[:, 0]
    inside = np.flatnonzero((x >= x_range[0]) & (x <= x_range[1]))
    if inside.size == 0:
        return None
    middle = float(np.mean([o.center[0] for o in problem.obstacles]))
    crossing = int(inside[np.argmin(np.abs(x[inside] - middle))])
    return int(inside[0]), crossing, int(inside[-1])


def snapshot_steps(outcome: Outcome, agent: int, count: int = 6) -> list[int]:
    """``count`` steps worth showing for ``agent``: tunnel entry, crossing and exit, one step before
    and after the passage, then midpoints of the widest gaps. Without a passage: evenly spaced steps
    up to the agent's landing step.
    """
    states = display_states(outcome)
    horizon = outcome.problem.horizon
    landing = outcome.problem.agents[agent].landing_step
    passage = None if states is None else tunnel_passage(outcome.problem, states[agent, :, :2])
    if passage is None:
        return sorted({int(round(s)) for s in np.linspace(0, landing, count)})
    entry, crossing, exit_ = passage
    pad = max(2, (exit_ - entry) // 2)
    priority = [entry, crossing, exit_, max(0, entry - pad), min(horizon, exit_ + pad)]
    steps = sorted(set(priority[:count]))
    while len(steps) < count:
        gaps = np.diff(steps)
        if gaps.size == 0 or gaps.max() < 2:
            break
        widest = int(np.argmax(gaps))
        steps.insert(widest + 1, steps[widest] + int(gaps[widest]) // 2)
    return steps


# -- outcome data --------------------------------------------------------------------------------
def display_states(outcome: Outcome) -> np.ndarray | None:
    """The trajectories to draw ``(N, T+1, 4)``: executed, else the allocation ``y*``, else Stage 1.

    A failed run has NaN executed states; then the planner's allocation or its Stage-1 nominal is the
    best picture of what happened (None if there is neither).
    """
    candidates = [outcome.states]
    if outcome.allocation.trajectories is not None:
        candidates.append(outcome.allocation.trajectories.states)
    if outcome.allocation.nominal is not None:
        candidates.append(outcome.allocation.nominal.states)
    for states in candidates:
        if states is not None and np.all(np.isfinite(states)):
            return np.asarray(states)
    return None


def executed_available(outcome: Outcome) -> bool:
    return bool(np.all(np.isfinite(outcome.states)))


def _nominal_positions(outcome: Outcome) -> np.ndarray | None:
    nominal = outcome.allocation.nominal
    if nominal is None or not np.all(np.isfinite(nominal.states)):
        return None
    return np.asarray(nominal.positions)


def _require_corridors(outcome: Outcome) -> None:
    allocation = outcome.allocation
    if allocation.halfspaces is None or allocation.mixing is None:
        missing = "halfspaces" if allocation.halfspaces is None else "mixing"
        raise ValueError(
            f"outcome has no corridors (variant {outcome.variant}, status {outcome.status.value}: "
            f"allocation.{missing} is None); variant P2 and runs that failed before the corridors "
            "were built have none"
        )


def _check_agent(outcome: Outcome, agent: int) -> int:
    if isinstance(agent, bool) or not isinstance(agent, (int, np.integer)):
        raise ValueError(f"agent must be an integer index, got {agent!r}")
    if not 0 <= agent < outcome.n_agents:
        raise ValueError(f"agent index {agent} out of range for {outcome.n_agents} agents (0-based)")
    return int(agent)


def scene_box(problem: Problem, states: np.ndarray | None, margin: float = 2.0) -> Box:
    """A box around starts, goals, walls and the drawn trajectories."""
    points = [a.x0[:2] for a in problem.agents] + [a.goal[:2] for a in problem.agents]
    for o in problem.obstacles:
        points += [o.center - o.radius, o.center + o.radius]
    cloud = np.array(points)
    if states is not None:
        cloud = np.vstack([cloud, states[..., :2].reshape(-1, 2)])
    low, high = cloud.min(axis=0) - margin, cloud.max(axis=0) + margin
    return float(low[0]), float(high[0]), float(low[1]), float(high[1])


def _tunnel_box(problem: Problem, states: np.ndarray | None) -> Box | None:
    """The zoom window on the walls: their x-range plus a margin, half as tall as wide, centred on
    the agents' mean ``y`` where they cross (0 if unknown). None without walls."""
    x_range = obstacle_x_range(problem)
    if x_range is None:
        return None
    x_min, x_max = x_range[0] - TUNNEL_MARGIN, x_range[1] + TUNNEL_MARGIN
    y_center = 0.0
    if states is not None:
        crossings = [tunnel_passage(problem, states[i, :, :2]) for i in range(states.shape[0])]
        ys = [states[i, c[1], 1] for i, c in enumerate(crossings) if c is not None]
        if ys:
            y_center = float(np.mean(ys))
    half_height = (x_max - x_min) / 4
    return x_min, x_max, y_center - half_height, y_center + half_height


def _multiplier_text(outcome: Outcome, agent: int) -> str:
    lam_q, lam_r = outcome.multipliers[agent]
    return f"{lam_q:g}" if lam_q == lam_r else f"({lam_q:g}, {lam_r:g})"


def _title(outcome: Outcome) -> str:
    lams = ", ".join(_multiplier_text(outcome, i) for i in range(outcome.n_agents))
    text = f"{outcome.problem.name} - variant {outcome.variant} - reports $\\lambda$ = ({lams})"
    if not outcome.ok:
        text += f"\nstatus {outcome.status.value}: {outcome.message[:120]}"
    return text


def _new_figure(figsize: tuple[float, float], dpi: float = 100, layout: str | None = "constrained") -> Figure:
    figure = Figure(figsize=figsize, dpi=dpi, layout=layout)
    FigureCanvasAgg(figure)
    return figure


# -- drawing helpers -----------------------------------------------------------------------------
def draw_walls(ax: Axes, problem: Problem, inflate: float | None = None) -> None:
    """Filled wall discs; with ``inflate``, also their outline grown by that radius (dashed)."""
    for o in problem.obstacles:
        ax.add_patch(Circle(o.center, o.radius, facecolor=WALL_COLOR, edgecolor="0.3", lw=0.8, zorder=1))
        if inflate is not None:
            ax.add_patch(Circle(o.center, o.radius + inflate, fill=False, ec="0.35", ls="--", lw=0.8, zorder=1))


def _draw_agent_disc(ax: Axes, center: np.ndarray, radius: float, agent: int, alpha: float, zorder: int = 4) -> None:
    color = agent_color(agent)
    ax.add_patch(Circle(center, radius, facecolor=(*color, alpha), edgecolor=color, lw=0.9, zorder=zorder))


def _draw_scene(ax: Axes, outcome: Outcome, states: np.ndarray | None, box: Box, snapshots: Sequence[int]) -> None:
    """Walls, nominal (dashed), trajectories, starts, goals and discs at ``snapshots``."""
    problem = outcome.problem
    draw_walls(ax, problem)
    nominal = _nominal_positions(outcome)
    executed = executed_available(outcome)
    for i, spec in enumerate(problem.agents):
        color = agent_color(i)
        if nominal is not None:
            ax.plot(nominal[i, :, 0], nominal[i, :, 1], color=color, lw=0.9, ls="--", alpha=0.7, zorder=2)
        if states is not None and (executed or nominal is None):
            ax.plot(states[i, :, 0], states[i, :, 1], color=color, lw=1.6, zorder=3)
        ax.plot(*spec.x0[:2], marker="o", ms=7, mfc=color, mec="k", ls="none", zorder=5)
        ax.plot(*spec.goal[:2], marker="x", ms=8, mew=2, color=color, ls="none", zorder=5)
        if states is not None:
            for k in snapshots:
                _draw_agent_disc(ax, states[i, k, :2], problem.radius, i, alpha=0.3)
    ax.set_xlim(box[0], box[1])
    ax.set_ylim(box[2], box[3])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, lw=0.4, alpha=0.5)


def _trajectory_legend_handles(outcome: Outcome) -> list:
    handles: list = [
        Line2D([], [], color=agent_color(i), lw=1.6, label=f"agent {i + 1} ($\\lambda$={_multiplier_text(outcome, i)})")
        for i in range(outcome.n_agents)
    ]
    if executed_available(outcome):
        handles.append(Line2D([], [], color="k", lw=1.6, label="executed"))
    if _nominal_positions(outcome) is not None:
        handles.append(Line2D([], [], color="k", lw=0.9, ls="--", label="Stage-1 nominal"))
    handles += [
        Line2D([], [], marker="o", mfc="w", mec="k", ls="none", label="start"),
        Line2D([], [], marker="x", mew=2, color="k", ls="none", label="goal"),
        Patch(facecolor=WALL_COLOR, edgecolor="0.3", label="tunnel wall"),
        Patch(facecolor=(0, 0, 0, 0.2), edgecolor="k", label="agent disc (radius r)"),
    ]
    return handles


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
        Patch(facecolor=(*color, 0.25), edgecolor=color, label=f"corridor of agent {agent + 1} (allowed centres)"),
        Patch(facecolor=(*color, 0.45), edgecolor=color, label=f"agent {agent + 1} disc (radius r)"),
        Line2D([], [], marker="+", color="k", ls="none", label=f"agent {agent + 1} Stage-1 nominal"),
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
        f"Corridor of agent {agent + 1} ($\\lambda$ = {_multiplier_text(outcome, agent)}) - "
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
        label = f"$\\mu^*_{{{i + 1}{separator}{j + 1}}}$"
        combined.plot(time, mixing[i, j], color=color, lw=1.6, zorder=3, label=label)
        ax.fill_between(time, 0.0, low[i, j], color=color, alpha=0.2, lw=0, zorder=1)
        ax.fill_between(time, high[i, j], 1.0, color=color, alpha=0.2, lw=0, zorder=1)
        ax.plot(time, mixing[i, j], color=color, lw=1.4, zorder=3)
        ax.set_title(f"{label} (agent {i + 1} vs agent {j + 1})", fontsize=9)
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
    """Write ``trajectories.png``, ``corridor_agent{K}.png`` (K 1-based) and ``mixing.png``.

    ``agent`` is the 0-based index whose corridor is drawn; by default the agent with the largest
    report multiplier (the misreporter; agent 3 in the paper's nominal case). The corridor and
    mixing figures are skipped when the outcome has no corridors (P2, or a run that failed before
    them). Creates ``directory``; returns the paths written.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    if agent is None:
        agent = int(np.argmax(outcome.multipliers[:, 0]))
    agent = _check_agent(outcome, agent)
    figures = [("trajectories.png", plot_trajectories)]
    has_corridors = outcome.allocation.halfspaces is not None and outcome.allocation.mixing is not None
    if has_corridors and display_states(outcome) is not None:
        figures.append((f"corridor_agent{agent + 1}.png", lambda o: plot_corridor(o, agent)))
    if has_corridors:
        figures.append(("mixing.png", plot_mixing))
    written = []
    for name, plot in figures:
        path = directory / name
        plot(outcome).savefig(path, dpi=dpi)
        written.append(path)
    return written
