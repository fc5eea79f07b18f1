"""The lifted phase's stall rule as IPOPT's iteration callback (step 3b of :mod:`planners.stage1.fine`).

A contact at a sample point shared by two intervals makes the lifted NLP's limit KKT matrix
singular; IPOPT's multipliers then converge only linearly at a point that no longer moves.
:class:`StallStop` watches IPOPT's iterates and asks it to stop there, so the lifted phase can
restart from that point with fresh multipliers.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np


class StallStop(ca.Callback):
    """IPOPT's iteration callback that stops a solve whose point has settled while its multipliers
    converge slowly: over the last ``window`` iterations the objective ``f`` moved by at most
    ``tol |f|``, the least scaled KKT residual ``residual(x, lam_g, lam_x)`` of those iterations is
    at least ``ratio`` times the least before them, and ``g`` is within ``[lbg - feasibility, ubg +
    feasibility]``. (A solve about to converge lowers its residual by orders of magnitude over a
    window; one in a singular tail by a few per cent.)"""

    def __init__(
        self,
        nx: int,
        lbg: np.ndarray,
        ubg: np.ndarray,
        residual: Callable[[np.ndarray, np.ndarray, np.ndarray], float],
        window: int,
        tol: float,
        ratio: float,
        feasibility: float,
    ):
        ca.Callback.__init__(self)
        self.nx, self.lbg, self.ubg, self.residual = nx, lbg, ubg, residual
        self.window, self.tol, self.ratio, self.feasibility = window, tol, ratio, feasibility
        self.objectives: list[float] = []
        self.residuals: list[float] = []
        self.construct("lifted_stall_stop", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "stop"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        size = {"f": 1, "x": self.nx, "lam_x": self.nx, "g": len(self.lbg), "lam_g": len(self.lbg)}
        return ca.Sparsity.dense(size[ca.nlpsol_out(i)]) if ca.nlpsol_out(i) in size else ca.Sparsity(0, 0)

    def has_eval_buffer(self) -> bool:
        return True

    def eval_buffer(self, arg: tuple, res: tuple) -> int:
        """IPOPT's iterate as views of its buffers (no copy: at N = 10 copying ``x``, ``g`` and the
        multipliers into ``DM``s and arrays took 6-7 ms of every iteration's ~80 ms)."""
        value = dict(zip(ca.nlpsol_out(), arg, strict=True))  # lam_p's empty buffer is None
        value = {name: np.frombuffer(value[name], dtype=np.float64) for name in ("f", "x", "g", "lam_g", "lam_x")}
        stop = self.stop(float(value["f"][0]), value["x"], value["g"], value["lam_g"], value["lam_x"])
        np.frombuffer(res[0], dtype=np.float64)[0] = float(stop)
        return 0

    def stop(self, f: float, x: np.ndarray, g: np.ndarray, lam_g: np.ndarray, lam_x: np.ndarray) -> bool:
        """Record the iterate; whether the solve has stalled there."""
        self.objectives.append(f)
        self.residuals.append(self.residual(x, lam_g, lam_x))
        if len(self.objectives) <= self.window:
            return False
        violation = max(float(np.max(self.lbg - g, initial=0.0)), float(np.max(g - self.ubg, initial=0.0)))
        settled = abs(self.objectives[-1 - self.window] - f) <= self.tol * abs(f)
        slow = min(self.residuals[-self.window :]) >= self.ratio * min(self.residuals[: -self.window])
        return settled and slow and violation <= self.feasibility
