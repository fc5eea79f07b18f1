"""Check-and-add over screened items, shared by the screened corridor QP
(:mod:`planners.corridors.screened_qp`) and the screened joint QP
(:mod:`planners.corridors.screened_joint_qp`).

Each row belongs to one *item*; the QP is solved over the rows of the items marked active, and the
items with a row left out that the solution violates by more than
:data:`planners.solvers.settings.CORRIDOR_ADD_TOL` (m) are added until none is.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from planners.results import SolveRecord
from planners.solvers.piqp_sparse import QPSolution, status_name
from planners.solvers.settings import CORRIDOR_ADD_TOL, QP_PROFILES, QpProfile


def screens(profile: str, screen_margin: float) -> bool:
    """Whether a QP of the profile named ``profile`` is solved screened: a PIQP profile and a finite
    ``screen_margin`` (an IPOPT profile, or ``inf``, keeps the symbolic QP with every row)."""
    return bool(np.isfinite(screen_margin)) and QP_PROFILES[profile].backend == "piqp"


def screened_profile(profile: str, screen_margin: float, what: str) -> QpProfile:
    """The PIQP profile named ``profile`` of a screened ``what`` QP, with its margin checked."""
    chosen = QP_PROFILES[profile]
    if chosen.backend != "piqp":
        raise ValueError(f"profile: a screened {what} QP is solved by PIQP, got {profile!r}")
    if not screen_margin >= 0.0:
        raise ValueError(f"screen_margin: expected a number >= 0, got {screen_margin!r}")
    return chosen


def screened_items(item: np.ndarray, slack: np.ndarray, n_items: int, screen_margin: float) -> np.ndarray:
    """``(n_items,)``: the items with a row of ``slack <= screen_margin`` at the start."""
    active = np.zeros(n_items, dtype=bool)
    np.logical_or.at(active, item, slack <= screen_margin)
    return active


def mixing_columns(G: sp.spmatrix, gap: np.ndarray, mixing: np.ndarray) -> tuple[sp.csc_matrix, np.ndarray]:
    """``([G, M], mu_items)``: the rows ``G z - gap mu`` over the ``mu`` they use, ``mixing`` the index
    of each row's ``mu`` (-1: none); ``mu_items`` the used indices in column order."""
    mu_items = np.unique(mixing[mixing >= 0])
    row = np.flatnonzero(mixing >= 0)
    column = np.searchsorted(mu_items, mixing[row])
    part = sp.csr_matrix((-gap[row], (row, column)), shape=(len(mixing), len(mu_items)))
    return sp.hstack([G, part], format="csc"), mu_items


def row_bounds(h: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(h_l, h_u)`` of PIQP's ``h_l <= G x <= h_u`` for rows ``<= h`` (``upper``) or ``>= h``."""
    return np.where(upper, -np.inf, h), np.where(upper, h, np.inf)


@dataclass(frozen=True, eq=False)
class Screened:
    """The last solve of :func:`check_and_add`: the trajectory ``z``, what else the solve returned
    (``extra``: its ``mu``), PIQP's solution, the QPs solved and their iterations in all."""

    z: np.ndarray
    extra: Any
    solution: QPSolution
    solves: int
    iterations: int

    def record(self, stage: str, seconds: float) -> SolveRecord:
        """The solver record of the screened QP: PIQP's last status, with the count of QPs when
        rows were added, and the iterations of every QP."""
        status = status_name(self.solution.status) + (f" ({self.solves} QPs)" if self.solves > 1 else "")
        return SolveRecord(stage, self.solution.solved, status, self.iterations, seconds)


def check_and_add(
    solve_active: Callable[[np.ndarray], tuple[np.ndarray, Any, QPSolution]],
    slack: Callable[[np.ndarray], np.ndarray],
    item: np.ndarray,
    active: np.ndarray,
) -> Screened:
    """``solve_active(active)`` until the solution holds every row left out (``slack(z)`` of each row,
    >= 0 where it holds; ``item`` the item of each row) or a solve fails; ``active`` grows in place."""
    solves = iterations = 0
    while True:
        z, extra, solution = solve_active(active)
        solves, iterations = solves + 1, iterations + solution.iterations
        if not solution.solved:
            break
        violated = ~active[item] & (slack(z) < -CORRIDOR_ADD_TOL)
        if not violated.any():
            break
        active[item[violated]] = True
    return Screened(z, extra, solution, solves, iterations)
