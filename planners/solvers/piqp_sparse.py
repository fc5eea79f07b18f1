"""A sparse convex QP through PIQP's own Python API (``piqp.SparseSolver``).

    min  1/2 x'Px + c'x   s.t.   Ax = b,   h_l <= Gx <= h_u,   x_l <= x <= x_u

The solver keeps its setup (ordering, symbolic factorization, allocations) and is only
``update()``-d while the sparsity patterns of ``P``, ``A`` and ``G`` stay the same; a new
pattern is a new ``setup()``. CasADi's ``conic("piqp")`` plugin runs the setup on every call.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import piqp
import scipy.sparse as sp

from planners.solvers.settings import SCP_EPS_REL_DIVISOR

_log = logging.getLogger(__name__)
KKT_SOLVERS = ("sparse_ldlt", "sparse_multistage")


@dataclass(frozen=True)
class QPSolution:
    x: np.ndarray
    status: str  # PIQP's status name, "solved" when it solved
    iterations: int
    row_duals: np.ndarray  # multipliers of h_l <= Gx (>= 0)
    equality_duals: np.ndarray | None = None  # PIQP's y of Ax = b (its Lagrangian has +y'(Ax - b))
    bound_duals: np.ndarray | None = None  # z_bu - z_bl: the multipliers of x_l <= x <= x_u, signed

    @property
    def solved(self) -> bool:
        return self.status == "solved" and bool(np.all(np.isfinite(self.x)))


def _pattern(*matrices: sp.csc_matrix) -> tuple:
    return tuple((m.shape, m.indptr.tobytes(), m.indices.tobytes()) for m in matrices)


class PiqpQP:
    """One PIQP sparse solver with fixed settings, re-``setup()`` only when the pattern changes.

    ``eps`` is PIQP's absolute tolerance (its relative one is ``eps / SCP_EPS_REL_DIVISOR``),
    ``reg_lower_limit`` its regularization floor, ``kkt`` its KKT backend (the values the SCP uses
    and why: :mod:`planners.solvers.settings`)."""

    def __init__(self, eps: float, max_iter: int, reg_lower_limit: float, kkt: str):
        if kkt not in KKT_SOLVERS:
            raise ValueError(f"kkt: expected one of {KKT_SOLVERS}, got {kkt!r}")
        self.eps, self.max_iter, self.reg_lower_limit, self.kkt = eps, max_iter, reg_lower_limit, kkt
        self._solver: piqp.SparseSolver | None = None
        self._key: tuple | None = None
        self.setups = 0

    def reset(self) -> None:
        """Forget the setup: the next solve sets up afresh. PIQP's ``update()`` keeps state from the
        previous solve (the same data updated in place can end at a different point of a flat
        optimum), so a caller whose result must not depend on earlier calls resets first."""
        self._solver, self._key = None, None

    def _new_solver(self) -> piqp.SparseSolver:
        solver = piqp.SparseSolver()
        s = solver.settings
        s.verbose = False
        s.eps_abs, s.eps_rel = self.eps, self.eps / SCP_EPS_REL_DIVISOR
        s.max_iter, s.reg_lower_limit = self.max_iter, self.reg_lower_limit
        s.kkt_solver = getattr(piqp, self.kkt)
        return solver

    def solve(
        self,
        P: sp.csc_matrix,
        c: np.ndarray,
        A: sp.csc_matrix,
        b: np.ndarray,
        G: sp.csc_matrix,
        h_l: np.ndarray,
        h_u: np.ndarray,
        x_l: np.ndarray,
        x_u: np.ndarray,
    ) -> QPSolution:
        """Solve; ``P`` is passed as its upper triangle."""
        key = _pattern(P, A, G)
        data = {"P": P, "c": c, "A": A, "b": b, "G": G, "h_l": h_l, "h_u": h_u, "x_l": x_l, "x_u": x_u}
        if self._solver is None or key != self._key:
            self._solver, self._key = self._new_solver(), key
            self._solver.setup(**data)
            self.setups += 1
        else:
            self._solver.update(**data)
        status = self._solver.solve()
        result = self._solver.result
        _log.debug(
            "PIQP eps %.0e: %s after %d iterations, %.1f ms",
            self.eps,
            status.name,
            result.info.iter,
            result.info.run_time * 1e3,
        )
        name = "solved" if status == piqp.PIQP_SOLVED else str(status.name)
        bounds = np.array(result.z_bu) - np.array(result.z_bl)
        x, rows, equalities = np.array(result.x), np.array(result.z_l), np.array(result.y)
        return QPSolution(x, name, int(result.info.iter), rows, equalities, bounds)
