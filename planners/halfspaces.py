"""The halfspace library built from the nominal (Stage-1) positions.

Seen from agent ``a`` against agent ``b`` at step ``k`` (agent-centric form of DESIGN section 3):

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

We use the corridor radius ``r_c = r + delta / 4`` (``delta`` the Stage-1 separation margin):
corridors are then ``2r + delta/2`` apart, so executed trajectories clear ``2r`` after solver
tolerance, and Stage 1's ``d >= 2r + delta`` still leaves the mixing bounds a non-empty interval.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planners.problem import Problem


def corridor_radius(problem: Problem) -> float:
    """``r_c = r + delta / 4``."""
    return problem.radius + problem.separation_margin / 4


@dataclass(frozen=True, eq=False)
class Halfspaces:
    """Pairwise and obstacle rows for all agents, from nominal positions ``(N, T+1, 2)``.

    Attributes:
        normal: ``(N, N, T+1, 2)``, ``n_ab`` (zero on the diagonal).
        anchor: ``(N, N, T+1)``, ``s_ab = n_ab' p_a``.
        gap: ``(N, N, T+1)``, ``d_ab`` (symmetric).
        obstacle_normal: ``(N, n_obs, T+1, 2)``, ``m_ao``.
        obstacle_offset: ``(N, n_obs, T+1)``, ``m_ao' c_o + rho_o + r_c``.
        radius: the corridor radius ``r_c``.
    """

    normal: np.ndarray
    anchor: np.ndarray
    gap: np.ndarray
    obstacle_normal: np.ndarray
    obstacle_offset: np.ndarray
    radius: float

    @property
    def n_agents(self) -> int:
        return self.normal.shape[0]

    def mixing_bounds(self, bounded: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Bounds on ``mu_ab``: ``[r_c/d, 1 - r_c/d]`` (feasibility-preserving) or ``[0, 1]``.

        With the bounded form each agent's nominal position satisfies its own row for every
        reconciled split, so every final re-solve is feasible (DESIGN section 3).
        """
        if not bounded:
            return np.zeros_like(self.gap), np.ones_like(self.gap)
        with np.errstate(divide="ignore"):
            low = np.where(self.gap > 0, self.radius / self.gap, 0.5)
        return low, 1.0 - low


def build_halfspaces(problem: Problem, positions: np.ndarray) -> Halfspaces:
    """The halfspace library of ``problem`` around nominal ``positions (N, T+1, 2)``."""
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
    return Halfspaces(normal, anchor, gap, obstacle_normal, obstacle_offset, r_c)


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
