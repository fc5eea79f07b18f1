"""A corridor or joint QP built once through CasADi with one QP profile
(:data:`planners.solvers.settings.QP_PROFILES`): ``qpsol`` with PIQP, or ``nlpsol`` with IPOPT."""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from planners.results import SolveRecord
from planners.solvers.settings import QP_PROFILES


class CasadiQP:
    """The QP ``min f(x; p) s.t. lbg <= g(x; p) <= ubg, lbx <= x <= ubx`` of the symbolic ``problem``
    (``{"x", "p", "f", "g"}``), solved with the QP profile named ``profile`` at most ``max_iter``
    iterations."""

    def __init__(self, name: str, problem: dict, lbg: np.ndarray, ubg: np.ndarray, profile: str, max_iter: int):
        if profile not in QP_PROFILES:
            raise ValueError(f"profile: expected one of {tuple(QP_PROFILES)}, got {profile!r}")
        chosen = QP_PROFILES[profile]
        options = chosen.casadi_options(max_iter)
        if chosen.backend == "ipopt":
            self._solver = ca.nlpsol(name, "ipopt", problem, options)
        else:
            self._solver = ca.qpsol(name, "piqp", problem, options)
        self._lbg, self._ubg = lbg, ubg

    def solve(
        self, stage: str, x0: np.ndarray, p: np.ndarray, lbx: np.ndarray, ubx: np.ndarray
    ) -> tuple[np.ndarray, SolveRecord]:
        """``(x, record)``: the solution (success needs a finite one) and the solver's report."""
        started = time.perf_counter()
        sol = self._solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=self._lbg, ubg=self._ubg)
        seconds = time.perf_counter() - started
        stats = self._solver.stats()
        x = np.asarray(sol["x"]).ravel()
        success = bool(stats.get("success", False)) and bool(np.all(np.isfinite(x)))
        iterations = int(stats.get("iter_count", stats.get("iter", -1)) or -1)
        return x, SolveRecord(stage, success, str(stats.get("return_status", "unknown")), iterations, seconds)
