"""RGB frames of a landing scene for the environment's ``rgb_array`` mode and for videos.

The viewer is separate from the simulation: the environment creates a :class:`Viewer` lazily on
the first ``render()`` and hands it the problem and the last outcome. A :class:`FrameRenderer`
keeps one matplotlib Figure (Agg canvas, no ``pyplot``) per outcome and only moves its artists
between frames, so a frame costs one canvas draw.
"""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon

from aam_vcg_env.rendering.scene import (
    CORRIDOR_WINDOW,
    Box,
    agent_color,
    corridor_polygon,
    display_states,
    draw_walls,
    executed_available,
    scene_box,
    tunnel_passage,
)
from planners.geometry.halfspaces import corridor_rows
from planners.outcome import Outcome
from planners.problem import Problem


def _check_pixels(name: str, value: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 16:
        raise ValueError(f"{name} must be an integer >= 16 pixels, got {value!r}")
    return int(value)


class FrameRenderer:
    """Reusable RGB frames of one scene: build once, then :meth:`render` any step ``k in 0..T``.

    The frame has an overview of the whole scene (top) and a follow camera on the agents (bottom)
    with their discs, trails and current corridors (translucent, when the outcome has corridors).
    Without an outcome (before the first allocation) it shows the agents at their starts.
    Not shared between threads: give each thread its own renderer.
    """

    def __init__(
        self, problem: Problem, outcome: Outcome | None = None, width: int = 640, height: int = 480, dpi: int = 100
    ) -> None:
        self.width, self.height = _check_pixels("width", width), _check_pixels("height", height)
        self.problem, self.outcome = problem, outcome
        if outcome is None:
            # at rest at the starts for the whole horizon
            self._states = np.repeat(np.stack([a.x0 for a in problem.agents])[:, None, :], problem.horizon + 1, axis=1)
        else:
            self._states = display_states(outcome)
        self._rows = None
        allocation = None if outcome is None else outcome.allocation
        if allocation is not None and allocation.halfspaces is not None and allocation.mixing is not None:
            self._rows = [corridor_rows(allocation.halfspaces, allocation.mixing, i) for i in range(problem.n_agents)]
        self.figure = Figure(figsize=(self.width / dpi, self.height / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.figure)
        self.figure.patch.set_facecolor("white")
        self._overview = self.figure.add_axes((0.0, 0.64, 1.0, 0.36))
        self._camera = self.figure.add_axes((0.0, 0.0, 1.0, 0.63))
        scene = scene_box(problem, self._states, margin=1.0)
        for ax in (self._overview, self._camera):
            draw_walls(ax, problem)
            ax.set_xticks([])
            ax.set_yticks([])
        self._overview.set_xlim(scene[0], scene[1])
        self._overview.set_ylim(scene[2], scene[3])
        self._overview.set_aspect("equal", adjustable="box")
        self._camera.set_aspect("equal", adjustable="datalim")
        self._camera.set_facecolor("0.98")
        self._trails, self._markers, self._discs, self._corridors = [], [], [], []
        for i in range(problem.n_agents):
            color = agent_color(i)
            self._overview.plot(*problem.agents[i].goal[:2], marker="x", color=color, ms=5, mew=1.5)
            self._camera.plot(*problem.agents[i].goal[:2], marker="x", color=color, ms=7, mew=2)
            (trail_overview,) = self._overview.plot([], [], color=color, lw=1.0)
            (trail_camera,) = self._camera.plot([], [], color=color, lw=1.2)
            (marker,) = self._overview.plot([], [], marker="o", color=color, ms=4, ls="none")
            disc = Circle((0, 0), problem.radius, facecolor=(*color, 0.55), edgecolor=color, lw=1.2, zorder=5)
            self._camera.add_patch(disc)
            corridor = Polygon(np.zeros((3, 2)), facecolor=(*color, 0.15), edgecolor=(*color, 0.8), lw=0.8, zorder=2)
            corridor.set_visible(False)
            self._camera.add_patch(corridor)
            self._trails.append((trail_overview, trail_camera))
            self._markers.append(marker)
            self._discs.append(disc)
            self._corridors.append(corridor)
        self._label = self._camera.text(
            0.01, 0.98, "", transform=self._camera.transAxes, va="top", ha="left", fontsize=9, zorder=10
        )
        self._view_box = self._overview.add_patch(Polygon(np.zeros((4, 2)), fill=False, ec="k", lw=0.6, ls=":"))
        position = self._camera.get_position()
        self._camera_aspect = (position.height * self.height) / (position.width * self.width)

    def default_step(self) -> int:
        """The step worth one frame: the first agent's tunnel crossing, else 0."""
        if self.outcome is None or self._states is None:
            return 0
        for i in range(self.problem.n_agents):
            passage = tunnel_passage(self.problem, self._states[i, :, :2])
            if passage is not None:
                return passage[1]
        return 0

    def _camera_box(self, positions: np.ndarray) -> Box:
        """A box around the agents' current positions (at least +-6 m wide) with the camera's aspect."""
        low, high = positions.min(axis=0), positions.max(axis=0)
        center = (low + high) / 2
        half_width = max(
            CORRIDOR_WINDOW, (high[0] - low[0]) / 2 + 3.0, ((high[1] - low[1]) / 2 + 3.0) / self._camera_aspect
        )
        half_height = half_width * self._camera_aspect
        return center[0] - half_width, center[0] + half_width, center[1] - half_height, center[1] + half_height

    def _label_text(self, step: int) -> str:
        text = f"t = {step * self.problem.dynamics.dt:.2f} s (k = {step})"
        if self.outcome is None:
            return text + "  before allocation"
        text += f"  {self.outcome.variant}"
        if self._states is None:
            return text + f"  [{self.outcome.status.value}: no trajectory]"
        if not executed_available(self.outcome):
            return text + f"  [{self.outcome.status.value}: planned, not executed]"
        return text

    def render(self, step: int | None = None) -> np.ndarray:
        """The scene at ``step`` (0..T; None: :meth:`default_step`) as RGB ``uint8`` ``(height, width, 3)``."""
        horizon = self.problem.horizon
        if step is None:
            step = self.default_step()
        if isinstance(step, bool) or not isinstance(step, (int, np.integer)) or not 0 <= step <= horizon:
            raise ValueError(f"step must be an integer in 0..{horizon}, got {step!r}")
        step = int(step)
        self._label.set_text(self._label_text(step))
        if self._states is None:
            x_min, x_max, y_min, y_max = scene_box(self.problem, None)
            self._camera.set_xlim(x_min, x_max)
            self._camera.set_ylim(y_min, y_max)
        else:
            positions = self._states[:, step, :2]
            box = self._camera_box(positions)
            self._camera.set_xlim(box[0], box[1])
            self._camera.set_ylim(box[2], box[3])
            self._view_box.set_xy([(box[0], box[2]), (box[1], box[2]), (box[1], box[3]), (box[0], box[3])])
            clip = (box[0] - 1, box[1] + 1, box[2] - 1, box[3] + 1)
            for i, (trail_overview, trail_camera) in enumerate(self._trails):
                trail = self._states[i, : step + 1, :2]
                trail_overview.set_data(trail[:, 0], trail[:, 1])
                trail_camera.set_data(trail[:, 0], trail[:, 1])
                self._markers[i].set_data([positions[i, 0]], [positions[i, 1]])
                self._discs[i].set_center(positions[i])
                if self._rows is not None:
                    polygon = corridor_polygon(self._rows[i][0][step], self._rows[i][1][step], clip)
                    self._corridors[i].set_visible(polygon.shape[0] >= 3)
                    if polygon.shape[0] >= 3:
                        self._corridors[i].set_xy(polygon)
        self.canvas.draw()
        frame = np.asarray(self.canvas.buffer_rgba())[..., :3]
        return _fit_frame(frame, self.height, self.width)


def _fit_frame(frame: np.ndarray, height: int, width: int) -> np.ndarray:
    """Crop or edge-pad a frame to exactly ``(height, width, 3)`` (Agg may round a pixel)."""
    frame = frame[:height, :width]
    pad_rows, pad_cols = height - frame.shape[0], width - frame.shape[1]
    if pad_rows or pad_cols:
        frame = np.pad(frame, ((0, pad_rows), (0, pad_cols), (0, 0)), mode="edge")
    return np.ascontiguousarray(frame, dtype=np.uint8)


class Viewer:
    """The environment's lazily created viewer: one :class:`FrameRenderer` per (problem, outcome) shown."""

    def __init__(self, width: int = 640, height: int = 480) -> None:
        self.width, self.height = _check_pixels("width", width), _check_pixels("height", height)
        self._renderer: FrameRenderer | None = None

    def frame(self, problem: Problem, outcome: Outcome | None, step: int | None = None) -> np.ndarray:
        """An RGB frame of ``outcome`` (or of ``problem`` before any allocation) at ``step``."""
        renderer = self._renderer
        if renderer is None or renderer.problem is not problem or renderer.outcome is not outcome:
            renderer = self._renderer = FrameRenderer(problem, outcome, self.width, self.height)
        return renderer.render(step)

    def close(self) -> None:
        self._renderer = None
