"""What the figures and frames share: agent colours, the corridor polygon of a step (halfplanes
clipped to a box), where the walls and the tunnel passage are, the outcome's drawable states, and
the drawing helpers of the scene (walls, agent discs, trajectories).

A corridor ``{p : A_k p <= b_k}`` constrains the agent's *centre*: its pairwise rows are already
shifted by the corridor radius ``r_c`` and its obstacle rows are tangent to the walls inflated by
``r_c``; the figures draw the disc of radius ``r`` around the centre to show the body.
Agents are numbered from 0 in every label, as everywhere in the package (the paper's "agent 3" is agent 2).
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, HalfspaceIntersection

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

    scipy's ``HalfspaceIntersection`` (qhull) of the rows ``A_k (rows, 2)``, ``b_k (rows,)`` and the
    box, from the Chebyshev centre (``linprog``) as its interior point. A row with a zero normal
    keeps everything when ``b >= 0`` and nothing otherwise. An intersection without interior
    (empty, a segment or a point) returns an empty ``(0, 2)`` array.
    """
    A_k = np.asarray(A_k, dtype=float).reshape(-1, 2)
    b_k = np.asarray(b_k, dtype=float).reshape(-1)
    if A_k.shape[0] != b_k.shape[0]:
        raise ValueError(f"A_k has {A_k.shape[0]} rows but b_k has {b_k.shape[0]}")
    x_min, x_max, y_min, y_max = (float(v) for v in box)
    if not (x_min < x_max and y_min < y_max):
        raise ValueError(f"box must be (x_min, x_max, y_min, y_max) with min < max, got {box}")
    bad = ~(np.all(np.isfinite(A_k), axis=1) & np.isfinite(b_k))
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(f"non-finite halfplane row a = {A_k[k].tolist()}, b = {b_k[k]}")
    empty = np.zeros((0, 2))
    A = np.vstack([A_k, [[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]]])
    b = np.concatenate([b_k, [-x_min, x_max, -y_min, y_max]])
    norm = np.hypot(A[:, 0], A[:, 1])
    if np.any(b[norm == 0.0] < 0):
        return empty
    A, b, norm = A[norm > 0] / norm[norm > 0, None], b[norm > 0] / norm[norm > 0], norm[norm > 0]
    # the Chebyshev centre: the deepest point, max r s.t. a'p + r <= b for every (unit) row
    centre = linprog(
        [0.0, 0.0, -1.0], A_ub=np.column_stack([A, np.ones(len(b))]), b_ub=b, bounds=[(None, None)] * 2 + [(0, None)]
    )
    scale = max(1.0, abs(x_min), abs(x_max), abs(y_min), abs(y_max))
    if centre.status != 0 or centre.x[2] <= 1e-9 * scale:
        return empty
    vertices = HalfspaceIntersection(np.column_stack([A, -b]), centre.x[:2]).intersections
    return vertices[ConvexHull(vertices).vertices]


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
        Line2D([], [], color=agent_color(i), lw=1.6, label=f"agent {i} ($\\lambda$={_multiplier_text(outcome, i)})")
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
