"""Pictures of a stream: a frame of one round (its new aircraft and corridors in colour, the committed
ones and theirs in grey), a figure of several rounds, an animation of the whole stream (GIF), and the
text table of a round (the ``ansi`` render mode of ``Stream-v0``).

Aircraft are numbered by arrival, from 0 (``aircraft 3`` is the fourth arrival). A corridor is drawn
at a global step from its own round's allocation (its halfspaces and split at the step's local
time); P2 has no corridors, so only the aircraft are drawn. A committed aircraft flies its executed
trajectory, so a new corridor keeps clear of that trajectory (the grey disc), not of the committed
aircraft's old corridor: the old corridors are drawn dashed and may overlap the new ones.
"""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon

from aam_vcg_env.rendering.scene import corridor_polygon, draw_walls
from planners.geometry.halfspaces import corridor_rows
from planners.streams import RoundOutcome, RoundPlan, Stream, StreamOutcome

ROUND_COLORS = matplotlib.colormaps["tab10"].colors
COMMITTED_COLOR = (0.45, 0.45, 0.45)
TRAIL_STEPS = 20  # steps of trail behind each aircraft


def round_color(index: int) -> tuple[float, float, float]:
    return ROUND_COLORS[index % len(ROUND_COLORS)]


def stream_box(stream: Stream, margin: float = 2.0) -> tuple[float, float, float, float]:
    """A box around every start, goal and wall of the stream."""
    points = [p for a in stream.arrivals for p in (a.x0[:2], a.goal[:2])]
    for o in stream.obstacles:
        points += [o.center - o.radius, o.center + o.radius]
    cloud = np.array(points)
    low, high = cloud.min(axis=0) - margin, cloud.max(axis=0) + margin
    return float(low[0]), float(high[0]), float(low[1]), float(high[1])


class StreamScene:
    """What the pictures draw, by aircraft: the flight and its round's corridor rows."""

    def __init__(self, outcome: StreamOutcome) -> None:
        self.outcome, self.stream = outcome, outcome.stream
        self.box = stream_box(self.stream)
        self.rows: dict[int, tuple[np.ndarray, np.ndarray, int]] = {}  # aircraft -> (A, b, round step)
        for r in outcome.rounds:
            allocation = None if r.outcome is None else r.outcome.allocation
            if not r.flights or allocation is None or allocation.halfspaces is None or allocation.mixing is None:
                continue
            for a, aircraft in enumerate(r.plan.aircraft):
                A, b = corridor_rows(allocation.halfspaces, allocation.mixing, a)
                self.rows[aircraft] = (A, b, r.plan.step)

    def present(self, step: int) -> list:
        """The flights in the airspace at global ``step``."""
        return [f for f in self.outcome.flights if f is not None and f.entry <= step <= f.landing]

    def draw(self, ax: Axes, step: int, new: frozenset[int] = frozenset(), waiting: RoundPlan | None = None) -> None:
        """The airspace at global ``step``: every flight present (``new`` aircraft in their round's colour,
        the others grey), its corridor at the step, its trail; ``waiting``'s aircraft at their starts."""
        stream, r = self.stream, self.stream.radius
        draw_walls(ax, _Walls(stream.obstacles))
        for flight in self.present(step):
            color = round_color(flight.round) if flight.aircraft in new else COMMITTED_COLOR
            k = step - flight.entry
            if flight.aircraft in self.rows:
                A, b, start = self.rows[flight.aircraft]
                local = step - start
                if local < len(b):
                    vertices = corridor_polygon(A[local], b[local], self.box)
                    if len(vertices) and flight.aircraft in new:
                        ax.add_patch(Polygon(vertices, facecolor=(*color, 0.15), edgecolor=color, lw=0.7, zorder=2))
                    elif len(vertices):
                        ax.add_patch(Polygon(vertices, fill=False, edgecolor=(*color, 0.5), lw=0.5, ls="--", zorder=2))
            trail = flight.states[max(0, k - TRAIL_STEPS) : k + 1, :2]
            ax.plot(trail[:, 0], trail[:, 1], color=color, lw=1.0, zorder=3)
            ax.add_patch(Circle(flight.states[k, :2], r, facecolor=(*color, 0.6), edgecolor=color, lw=0.8, zorder=4))
            ax.plot(*stream.arrivals[flight.aircraft].goal[:2], marker="x", color=color, ms=4, mew=1.2, zorder=3)
        if waiting is not None and waiting.step == step:
            for aircraft in waiting.aircraft:
                if self.outcome.flights[aircraft] is None:
                    color = round_color(waiting.index)
                    ax.add_patch(Circle(stream.arrivals[aircraft].x0[:2], r, fill=False, ec=color, lw=1.0, zorder=4))
        x0, x1, y0, y1 = self.box
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xticks([])
        ax.set_yticks([])


class _Walls:
    """The walls in the shape :func:`draw_walls` reads (``.obstacles``)."""

    def __init__(self, obstacles) -> None:
        self.obstacles = obstacles


def _round_label(stream: Stream, plan: RoundPlan, step: int | None = None) -> str:
    step = plan.step if step is None else step
    new = ", ".join(str(a) for a in plan.aircraft) or "none"
    return (
        f"t = {step * stream.dynamics.dt:.1f} s - round {plan.index}: aircraft {new} new, "
        f"{len(plan.committed)} committed"
    )


def _canvas(width: float, height: float, dpi: float) -> tuple[Figure, FigureCanvasAgg]:
    figure = Figure(figsize=(width, height), dpi=dpi)
    return figure, FigureCanvasAgg(figure)


def _rgb(figure: Figure, canvas: FigureCanvasAgg) -> np.ndarray:
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def stream_frame(outcome: StreamOutcome, plan: RoundPlan | None, width: int = 800, height: int = 260) -> np.ndarray:
    """An RGB frame ``(height, width, 3)`` of ``plan``'s round at its step: its aircraft and corridors in
    colour (at their starts, circled, before the round is allocated), the committed ones in grey."""
    dpi = 100
    figure, canvas = _canvas(width / dpi, height / dpi, dpi)
    ax = figure.add_axes((0.0, 0.0, 1.0, 0.88))
    scene = StreamScene(outcome)
    if plan is None:
        scene.draw(ax, 0)
        figure.suptitle(f"{outcome.stream.name}: no round yet", fontsize=9)
    else:
        scene.draw(ax, plan.step, frozenset(plan.aircraft), plan)
        figure.suptitle(f"{outcome.stream.name} ({outcome.variant}) - {_round_label(outcome.stream, plan)}", fontsize=9)
    return _rgb(figure, canvas)


def save_stream_figure(outcome: StreamOutcome, path: str | Path, rounds: int = 3, dpi: int = 110) -> Path:
    """A PNG of ``rounds`` rounds spread over the stream, each at its start (new corridors in colour,
    committed grey), one panel per round."""
    allocated = [r for r in outcome.rounds if r.flights]
    picks = [allocated[int(i)] for i in np.linspace(0, len(allocated) - 1, min(rounds, len(allocated))).round()]
    picks = list({r.plan.index: r for r in picks}.values())
    x0, x1, y0, y1 = stream_box(outcome.stream)
    aspect = (y1 - y0) / (x1 - x0)
    figure, canvas = _canvas(10.0, max(1, len(picks)) * (10.0 * aspect + 0.5), dpi)
    scene = StreamScene(outcome)
    for k, r in enumerate(picks):
        ax = figure.add_subplot(len(picks), 1, k + 1)
        scene.draw(ax, r.plan.step, frozenset(r.plan.aircraft))
        ax.set_title(_round_label(outcome.stream, r.plan), fontsize=9)
    figure.suptitle(f"{outcome.stream.name}, {outcome.n_aircraft} aircraft, {outcome.variant}", fontsize=10)
    figure.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    canvas.print_png(str(path))
    return path


def save_stream_animation(
    outcome: StreamOutcome, path: str | Path, fps: int = 10, stride: int = 2, width: int = 800, height: int = 260
) -> Path:
    """A GIF of the whole stream, every ``stride``-th step from the first entry to the last landing:
    at each frame the aircraft of the latest round in colour, the committed ones grey."""
    from PIL import Image

    flights = [f for f in outcome.flights if f is not None]
    if not flights:
        raise ValueError("the stream has no flight to animate")
    scene = StreamScene(outcome)
    plans = [r.plan for r in outcome.rounds if r.flights]
    dpi = 100
    figure, canvas = _canvas(width / dpi, height / dpi, dpi)
    frames = []
    for step in range(min(f.entry for f in flights), max(f.landing for f in flights) + 1, max(1, int(stride))):
        figure.clear()
        ax = figure.add_axes((0.0, 0.0, 1.0, 0.88))
        latest = [p for p in plans if p.step <= step]
        plan = latest[-1] if latest else plans[0]
        scene.draw(ax, step, frozenset(plan.aircraft))
        figure.suptitle(
            f"{outcome.stream.name} ({outcome.variant}) - {_round_label(outcome.stream, plan, step)}", fontsize=9
        )
        frames.append(Image.fromarray(_rgb(figure, canvas)).convert("P", palette=Image.Palette.ADAPTIVE, colors=64))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(1000 / fps), loop=0, optimize=True)
    return path


def stream_round_table(stream: Stream, last: RoundOutcome | None, upcoming: RoundPlan | None) -> str:
    """The last round's aircraft (report, true cost, transfer, utility) and the next round's."""
    from rich.console import Console
    from rich.table import Table

    lines = []
    if last is not None and last.outcome is not None:
        o = last.outcome
        table = Table(
            title=f"{stream.name} - {_round_label(stream, last.plan)} - {o.status.value}", title_justify="left"
        )
        for col in ("aircraft", "multiplier", "true cost", "transfer", "utility"):
            table.add_column(col, justify="right")
        for a, aircraft in enumerate(last.plan.aircraft):
            lam = o.multipliers[a]
            table.add_row(
                str(aircraft), f"{lam[0]:g}" if lam[0] == lam[1] else f"{lam[0]:g}/{lam[1]:g}",
                f"{o.true_cost[a]:,.1f}", f"{o.transfer[a]:,.1f}", f"{o.utility[a]:,.1f}",
            )  # fmt: skip
        buffer = io.StringIO()
        Console(file=buffer, width=100, force_terminal=False, color_system=None).print(table)
        lines.append(buffer.getvalue().rstrip())
    if upcoming is not None:
        lines.append(f"next: {_round_label(stream, upcoming)}")
    else:
        lines.append(f"{stream.name}: the stream is over")
    return "\n".join(lines)
