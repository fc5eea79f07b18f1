"""The halfspace library built from the nominal (Stage-1) positions.

Seen from agent ``a`` against agent ``b`` at step ``k`` (agent-centric form of
``docs/design.md#corridors-and-mixing-variables``):

    n_ab = (p_b - p_a) / ||p_b - p_a||      unit normal towards b
    s_ab = n_ab' p_a                        own anchor
    d_ab = n_ab' (p_b - p_a) = ||p_b - p_a|| gap
    row:   n_ab' p <= s_ab + mu_ab d_ab - r_c

``mu_ab`` is the share of the gap that ``a`` claims; with ``mu_ab + mu_ba = 1`` the two rows
lie on either side of one split plane, ``2 r_c`` apart along ``n_ab``, hence the corridors are
``2 r_c`` apart in Euclidean distance (Cauchy-Schwarz). This equals the paper's
``a_{i|j}' p <= mu b_{i|j} - (1 - mu) b_{j|i} - r``.

Obstacle rows (tangent planes of the inflated disc at the nominal position):

    m_ao = (p_a - c_o) / ||p_a - c_o||,     row:  m_ao' p >= m_ao' c_o + rho_o + r_c

**Inter-sample rows** (``MechanismOptions.inter_sample_safety``). The rows above hold at the
samples only. Between samples ``k`` and ``k+1`` each position is a quadratic Bezier curve with
control points ``P^0 = p_k, P^1 = p_k + dt/2 v_k, P^2 = p_{k+1}`` (:mod:`planners.geometry.bezier`), and a
curve stays in the convex hull of its control points. A *static* halfspace per interval does
not work for moving agents: two aircraft following each other ``2r + delta`` apart at 10 m/s
move 1 m per step along the normal, far more than the ``delta/2`` of slack between their split
rows. So the split plane of interval ``k`` moves with the nominal pair. With the nominal control
points ``Pbar``, the direction ``n`` that best separates the nominal relative control points
``Qbar^m = Pbar_b^m - Pbar_a^m`` (it maximizes ``min_m n'Qbar^m``: the direction of the point of
their convex hull closest to the origin, :func:`separating_direction`), anchors
``s^m = n'Pbar_a^m`` and gaps ``g^m = n'Qbar^m``, agent ``a`` keeps

    n' P_a^m <= s^m + mu_ab,k g^m - r_c          m = 0, 1, 2

(``b`` the mirror row with ``mu_ba = 1 - mu_ab``). The split plane's offset is then the Bezier
curve with control points ``s^m + mu g^m``, both agents' curves stay ``r_c`` on either side of
it, and ``n'(p_b(t) - p_a(t)) >= 2 r_c`` for every ``t`` of the interval. Obstacles: the plane
normal to the best separating direction of ``Pbar_a^m - c_o``, for all three control points.
Stage 1's inter-sample rows certify each interval with *some* direction (the NLP: the relative
curve's midpoint; SCP: the best direction at the previous iterate), so the best direction keeps
``g^m >= 2r + delta`` too, and
the mixing bounds ``[r_c/d_eff, 1 - r_c/d_eff]`` with ``d_eff = min(d_k, g^0, g^1, g^2)`` keep
the nominal trajectory feasible for every reconciled split, as without the option.

The rows use the corridor radius ``r_c = r + delta / 4`` (:mod:`planners.geometry.margins`).

**Moving obstacles** (:class:`planners.problem.MovingObstacle`, :mod:`planners.geometry.traffic`)
follow the static obstacles in the obstacle rows, as obstacles ``n_obs, n_obs + 1, ...``. A moving
obstacle is another aircraft whose corridor is its own known trajectory, so agent ``a`` keeps the
distance of two corridors, ``2 r_c``, from its centre ``c_k``: at step ``k`` with
``m = (p_a - c_k) / ||p_a - c_k||`` from the nominal position, ``m' p >= m' c_k + 2 r_c``; between
samples, with ``m`` the best separating direction of ``Pbar_a^j - C^j`` (the obstacle's control
points), ``m' P_a^j >= m' C^j + 2 r_c`` for ``j = 0, 1, 2``: one offset per control point (a static
obstacle's three offsets are equal). Where the obstacle is absent (it has left the airspace) its row
is ``0' p >= -1``, always true, so every problem of one shape shares one solver; the moving rows
are padded with such rows to :func:`planners.geometry.traffic.moving_row_count`. Stage 1 keeps the
nominal ``2r + delta`` from it, so the nominal fits these rows with the slack it has in the pair rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planners.geometry.bezier import bezier_control_points, separating_direction
from planners.geometry.margins import corridor_gap, corridor_radius
from planners.geometry.traffic import moving_control_points, moving_positions, moving_row_count
from planners.problem import Problem

#: the offset of an absent moving obstacle's row ``0' p >= ABSENT_OFFSET``: always satisfied
ABSENT_OFFSET = -1.0


@dataclass(frozen=True, eq=False)
class Halfspaces:
    """Pairwise and obstacle rows for all agents, from nominal positions ``(N, T+1, 2)``.

    Attributes:
        normal: ``(N, N, T+1, 2)``, ``n_ab`` (zero on the diagonal).
        anchor: ``(N, N, T+1)``, ``s_ab = n_ab' p_a``.
        gap: ``(N, N, T+1)``, ``d_ab`` (symmetric).
        obstacle_normal: ``(N, n_obs, T+1, 2)``, ``m_ao`` (the static obstacles, then the moving ones).
        obstacle_offset: ``(N, n_obs, T+1)``, ``m_ao' c_o + rho_o + r_c`` (moving: ``m' c_k + 2 r_c``).
        radius: the corridor radius ``r_c``.
        interval_normal: ``(N, N, T, 2)``, the inter-sample direction ``n`` of interval ``k``
            (``None`` without inter-sample rows; then so are the other ``interval_*`` fields).
        interval_anchor: ``(N, N, T, 3)``, ``s^m = n'Pbar_a^m``.
        interval_gap: ``(N, N, T, 3)``, ``g^m = n'(Pbar_b^m - Pbar_a^m)`` (symmetric).
        interval_obstacle_normal: ``(N, n_obs, T, 2)``.
        interval_obstacle_offset: ``(N, n_obs, T, 3)``, ``m'c_o + rho_o + r_c`` per control point
            (moving: ``m'C^j + 2 r_c``).
    """

    normal: np.ndarray
    anchor: np.ndarray
    gap: np.ndarray
    obstacle_normal: np.ndarray
    obstacle_offset: np.ndarray
    radius: float
    interval_normal: np.ndarray | None = None
    interval_anchor: np.ndarray | None = None
    interval_gap: np.ndarray | None = None
    interval_obstacle_normal: np.ndarray | None = None
    interval_obstacle_offset: np.ndarray | None = None

    @property
    def n_agents(self) -> int:
        return self.normal.shape[0]

    @property
    def inter_sample(self) -> bool:
        return self.interval_normal is not None

    def effective_gap(self) -> np.ndarray:
        """``(N, N, T+1)``: ``d_k``, or with inter-sample rows ``min(d_k, g^0, g^1, g^2)`` of the
        interval ``k`` that ``mu_k`` also splits (the last step has no interval)."""
        if not self.inter_sample:
            return self.gap
        gap = self.gap.copy()
        horizon = self.interval_gap.shape[2]
        gap[:, :, :horizon] = np.minimum(gap[:, :, :horizon], self.interval_gap.min(axis=-1))
        return gap

    def without(self, agent: int) -> Halfspaces:
        """The library with ``agent`` and every row that involves it removed (P6's pivot range)."""
        keep = [a for a in range(self.n_agents) if a != agent]

        def pairs(arr):
            return None if arr is None else arr[np.ix_(keep, keep)]

        def agents(arr):
            return None if arr is None else arr[keep]

        return Halfspaces(
            pairs(self.normal),
            pairs(self.anchor),
            pairs(self.gap),
            agents(self.obstacle_normal),
            agents(self.obstacle_offset),
            self.radius,
            pairs(self.interval_normal),
            pairs(self.interval_anchor),
            pairs(self.interval_gap),
            agents(self.interval_obstacle_normal),
            agents(self.interval_obstacle_offset),
        )

    def mixing_bounds(self, bounded: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Bounds on ``mu_ab``: ``[r_c/d, 1 - r_c/d]`` (feasibility-preserving) or ``[0, 1]``.

        With the bounded form each agent's nominal position satisfies its own row for every
        reconciled split, so every final re-solve is feasible (docs/design.md#corridors-and-mixing-variables).
        """
        if not bounded:
            return np.zeros_like(self.gap), np.ones_like(self.gap)
        gap = self.effective_gap()
        with np.errstate(divide="ignore"):
            low = np.where(gap > 0, self.radius / gap, 0.5)
        return low, 1.0 - low


def build_halfspaces(problem: Problem, positions: np.ndarray, states: np.ndarray | None = None) -> Halfspaces:
    """The halfspace library of ``problem`` around nominal ``positions (N, T+1, 2)``; with the
    nominal ``states (N, T+1, 4)`` also the inter-sample rows."""
    r_c = corridor_radius(problem)
    offset = positions[None, :, :, :] - positions[:, None, :, :]  # [a, b] = p_b - p_a
    gap = np.linalg.norm(offset, axis=-1)
    n = positions.shape[0]
    eye = np.eye(n, dtype=bool)[:, :, None]
    safe_gap = np.where(gap > 0, gap, 1.0)
    normal = np.where(eye[..., None], 0.0, offset / safe_gap[..., None])
    anchor = np.einsum("abkc,akc->abk", normal, positions)
    centers = np.array([o.center for o in problem.obstacles]).reshape(-1, 2)
    rho = np.array([o.radius for o in problem.obstacles])
    to_agent = positions[:, None, :, :] - centers[None, :, None, :]  # [a, o] = p_a - c_o
    dist = np.linalg.norm(to_agent, axis=-1)
    obstacle_normal = to_agent / np.where(dist > 0, dist, 1.0)[..., None]
    obstacle_offset = np.einsum("aokc,oc->aok", obstacle_normal, centers) + rho[None, :, None] + r_c
    if problem.moving_obstacles:
        moving_normal, moving_offset = _moving_rows(problem, positions)
        obstacle_normal = np.concatenate([obstacle_normal, moving_normal], axis=1)
        obstacle_offset = np.concatenate([obstacle_offset, moving_offset], axis=1)
    if states is None:
        return Halfspaces(normal, anchor, gap, obstacle_normal, obstacle_offset, r_c)
    ctrl = bezier_control_points(states, problem.dynamics.dt)  # (N, T, 3, 2)
    relative = ctrl[None] - ctrl[:, None]  # [a, b] = Pbar_b - Pbar_a
    i_normal = np.where(eye[..., None], 0.0, separating_direction(relative))
    i_anchor = np.einsum("abkc,akmc->abkm", i_normal, ctrl)
    i_gap = np.einsum("abkc,abkmc->abkm", i_normal, relative)
    to_agent = ctrl[:, None] - centers[None, :, None, None, :]  # [a, o] = Pbar_a - c_o
    i_obs_normal = separating_direction(to_agent)
    i_obs_offset = np.einsum("aokc,oc->aok", i_obs_normal, centers) + rho[None, :, None] + r_c
    i_obs_offset = np.repeat(i_obs_offset[..., None], 3, axis=-1)  # one offset per control point
    if problem.moving_obstacles:
        moving_normal, moving_offset = _moving_interval_rows(problem, ctrl)
        i_obs_normal = np.concatenate([i_obs_normal, moving_normal], axis=1)
        i_obs_offset = np.concatenate([i_obs_offset, moving_offset], axis=1)
    interval = (i_normal, i_anchor, i_gap, i_obs_normal, i_obs_offset)
    return Halfspaces(normal, anchor, gap, obstacle_normal, obstacle_offset, r_c, *interval)


def _padded(arrays: tuple[np.ndarray, np.ndarray], count: int) -> tuple[np.ndarray, np.ndarray]:
    """``(points, present)`` with absent obstacles appended up to ``count``."""
    points, present = arrays
    extra = count - len(points)
    return (
        np.concatenate([points, np.zeros((extra, *points.shape[1:]))]),
        np.concatenate([present, np.zeros((extra, *present.shape[1:]), dtype=bool)]),
    )


def _moving_rows(problem: Problem, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(normal (N, M, T+1, 2), offset (N, M, T+1))`` of the moving obstacles' rows at the samples:
    ``m' p >= m' c_k + 2 r_c`` with ``m`` towards the nominal position, ``0' p >= -1`` where absent."""
    centres, present = _padded(moving_positions(problem), moving_row_count(problem))  # (M, T+1, 2), (M, T+1)
    to_agent = positions[:, None] - centres[None]  # [a, m] = p_a - c_m
    dist = np.linalg.norm(to_agent, axis=-1)
    normal = np.where(present[None, ..., None], to_agent / np.where(dist > 0, dist, 1.0)[..., None], 0.0)
    offset = np.einsum("amkc,mkc->amk", normal, centres) + corridor_gap(problem)
    return normal, np.where(present[None], offset, ABSENT_OFFSET)


def _moving_interval_rows(problem: Problem, ctrl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(normal (N, M, T, 2), offset (N, M, T, 3))`` of the moving obstacles' inter-sample rows:
    ``m' P_a^j >= m' C^j + 2 r_c`` with ``m`` the best separating direction of the nominal
    ``Pbar_a^j - C^j``, ``0' P >= -1`` where absent."""
    points, present = _padded(moving_control_points(problem), moving_row_count(problem))  # (M, T, 3, 2), (M, T)
    normal = np.where(present[None, ..., None], separating_direction(ctrl[:, None] - points[None]), 0.0)
    offset = np.einsum("amkc,mkjc->amkj", normal, points) + corridor_gap(problem)
    return normal, np.where(present[None, ..., None], offset, ABSENT_OFFSET)


def nominal_margins(halfspaces: Halfspaces, states: np.ndarray, dt: float) -> tuple[float, float]:
    """How well the nominal ``states`` the library was built from fit its own rows.

    Returns ``(min d_eff, min obstacle slack)``: the smallest (effective) pair gap, which the
    bounded splits need to be ``>= 2 r_c``, and the smallest ``m'P - offset`` of the nominal
    (control) points in the obstacle rows, which needs to be ``>= 0`` (inf without obstacles).
    """
    n = halfspaces.n_agents
    gap = float(halfspaces.effective_gap()[~np.eye(n, dtype=bool)].min()) if n > 1 else float("inf")
    if not halfspaces.obstacle_offset.size:
        return gap, float("inf")
    positions = states[..., :2]
    slack = np.einsum("aokc,akc->aok", halfspaces.obstacle_normal, positions) - halfspaces.obstacle_offset
    obstacle = float(slack.min())
    if halfspaces.inter_sample:
        ctrl = bezier_control_points(states, dt)
        slack = np.einsum("aokc,akmc->aokm", halfspaces.interval_obstacle_normal, ctrl)
        obstacle = min(obstacle, float((slack - halfspaces.interval_obstacle_offset).min()))
    return gap, obstacle


def reconcile_mixing(claimed: np.ndarray) -> np.ndarray:
    """``mu*_ab = (mu_ab + 1 - mu_ba) / 2`` and ``mu*_ba = 1 - mu*_ab`` for every pair.

    Args:
        claimed: ``(N, N, T+1)`` shares each agent claimed in Stage 2 (diagonal ignored).
    Returns:
        A consistent ``(N, N, T+1)`` split with ``mu*_ab + mu*_ba = 1`` and zero diagonal.
    """
    reconciled = 0.5 * (claimed + 1.0 - np.swapaxes(claimed, 0, 1))
    n = claimed.shape[0]
    reconciled[np.arange(n), np.arange(n)] = 0.0
    return reconciled


def corridor_rows(halfspaces: Halfspaces, mixing: np.ndarray, agent: int) -> tuple[np.ndarray, np.ndarray]:
    """Agent ``a``'s final corridor ``{p : A_k p <= b_k}`` for every step, as ``A (T+1, rows, 2)``
    and ``b (T+1, rows)``: pairwise rows ``n_ab' p <= s_ab + mu_ab d_ab - r_c`` for ``b != a``,
    then obstacle rows ``-m_ao' p <= -(m_ao' c_o + rho_o + r_c)``.
    """
    others = [b for b in range(halfspaces.n_agents) if b != agent]
    hs = halfspaces
    pair_a = hs.normal[agent, others]  # (n_others, T+1, 2)
    pair_b = hs.anchor[agent, others] + mixing[agent, others] * hs.gap[agent, others] - hs.radius
    obs_a = -hs.obstacle_normal[agent]
    obs_b = -hs.obstacle_offset[agent]
    A = np.concatenate([pair_a, obs_a], axis=0).transpose(1, 0, 2)
    b = np.concatenate([pair_b, obs_b], axis=0).T
    return A, b
