"""A sparse convex QP through PIQP's own Python API (``piqp.SparseSolver``).

    min  1/2 x'Px + c'x   s.t.   Ax = b,   h_l <= Gx <= h_u,   x_l <= x <= x_u

The solver keeps its setup (ordering, symbolic factorization, allocations) and is only
``update()``-d while the sparsity patterns of ``P``, ``A`` and ``G`` stay the same; a new
pattern is a new ``setup()``. CasADi's ``conic("piqp")`` plugin runs the setup on every call.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import piqp
import scipy.sparse as sp

from planners.solvers.settings import SCP_EPS_REL_DIVISOR

_log = logging.getLogger(__name__)
KKT_SOLVERS = ("sparse_ldlt", "sparse_multistage")
#: the names of PIQP's settings
_SETTING_NAMES = tuple(name for name in dir(piqp.SparseSolver().settings) if not name.startswith("_"))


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


def status_name(piqp_status: str) -> str:
    """PIQP's status in the words of CasADi's PIQP interface (the symbolic QPs' records):
    ``PIQP_MAX_ITER_REACHED`` is ``max iterations reached``, ``PIQP_PRIMAL_INFEASIBLE`` ``primal infeasible``."""
    if piqp_status == "PIQP_MAX_ITER_REACHED":
        return "max iterations reached"
    return piqp_status.removeprefix("PIQP_").lower().replace("_", " ")


def _pattern(*matrices: sp.csc_matrix) -> tuple:
    return tuple((m.shape, m.indptr.tobytes(), m.indices.tobytes()) for m in matrices)


class PiqpQP:
    """One PIQP sparse solver with fixed ``settings`` (PIQP's attribute names over its defaults,
    ``kkt_solver`` by name), re-``setup()`` only when the pattern changes. :meth:`scp` makes the
    SCP's (the values it uses and why: :mod:`planners.solvers.settings`)."""

    def __init__(self, settings: Mapping[str, Any]):
        unknown = sorted(set(settings) - set(_SETTING_NAMES))
        if unknown:
            raise ValueError(f"{unknown[0]}: not a PIQP setting (known: {sorted(_SETTING_NAMES)})")
        kkt = settings.get("kkt_solver", "sparse_ldlt")
        if not isinstance(getattr(piqp, str(kkt), None), type(piqp.sparse_ldlt)):
            raise ValueError(f"kkt_solver: not one of PIQP's KKT solvers, got {kkt!r}")
        self.settings = {"verbose": False, **settings}
        self._solver: piqp.SparseSolver | None = None
        self._key: tuple | None = None
        self.setups = 0

    @classmethod
    def scp(cls, eps: float, max_iter: int, reg_lower_limit: float, kkt: str) -> PiqpQP:
        """The SCP's solver: absolute tolerance ``eps`` (relative ``eps / SCP_EPS_REL_DIVISOR``), the
        regularization floor ``reg_lower_limit``, the KKT backend ``kkt`` (one of :data:`KKT_SOLVERS`)."""
        if kkt not in KKT_SOLVERS:
            raise ValueError(f"kkt: expected one of {KKT_SOLVERS}, got {kkt!r}")
        return cls({
            "eps_abs": eps, "eps_rel": eps / SCP_EPS_REL_DIVISOR, "max_iter": max_iter,
            "reg_lower_limit": reg_lower_limit, "kkt_solver": kkt,
        })  # fmt: skip

    @property
    def eps(self) -> float:
        """PIQP's absolute tolerance."""
        return float(self.settings["eps_abs"])

    def reset(self) -> None:
        """Forget the setup: the next solve sets up afresh. PIQP's ``update()`` keeps state from the
        previous solve (the same data updated in place can end at a different point of a flat
        optimum), so a caller whose result must not depend on earlier calls resets first."""
        self._solver, self._key = None, None

    def _new_solver(self) -> piqp.SparseSolver:
        solver = piqp.SparseSolver()
        for name, value in self.settings.items():
            setattr(solver.settings, name, getattr(piqp, value) if name == "kkt_solver" else value)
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
