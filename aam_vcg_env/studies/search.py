"""Best-response search: the report multiplier that maximizes one agent's utility, others fixed.

A plain 1-D optimizer over a utility function ``lambda -> u_i(lambda)``, shared by the regret
probe (:mod:`aam_vcg_env.studies.probe`) and :class:`agents.BestResponse`. A coarse log-spaced
grid over ``[lambda_min, lambda_max]`` brackets the best multiplier; a bounded scalar search in
``log10 lambda`` (scipy's Brent method) then refines it between the grid neighbours of the best
grid point. Every evaluated point is kept in the returned utility curve.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

import planners


@dataclass(frozen=True)
class BestResponseResult:
    """The search of agent ``agent``: ``u_i(lambda)`` with the others' reports fixed."""

    agent: int
    multiplier: float  # lambda_i^BR
    utility: float  # u_i(lambda_i^BR)
    truthful_utility: float  # u_i(1)
    multipliers: np.ndarray  # every evaluated lambda, increasing
    utilities: np.ndarray  # u_i at those lambdas

    @property
    def regret(self) -> float:
        """``max(0, u_best - u_truth)``: what agent ``i`` gains by its best misreport."""
        return max(0.0, self.utility - self.truthful_utility)


def check_search_settings(
    multiplier_range, grid_size: int, refine_tol: float, max_refine_evals: int, pay_tol: float = 0.0
) -> tuple[float, float]:
    """``(lambda_min, lambda_max)`` after checking the search's settings (a ValidationError naming the
    command-line field): ``0 < lambda_min <= 1 <= lambda_max``, ``grid >= 2``, ``refine_tol > 0`` (in
    ``log10 lambda``), ``refine_evals >= 0`` and ``pay_tol >= 0`` (a misreport pays above it)."""
    lo, hi = (float(v) for v in multiplier_range)
    if not (0 < lo <= 1.0 <= hi and np.isfinite(hi)):
        raise planners.ValidationError("range", f"need 0 < lambda_min <= 1 <= lambda_max, got {multiplier_range}")
    if grid_size < 2:
        raise planners.ValidationError("grid", f"must be >= 2, got {grid_size}")
    if not (np.isfinite(refine_tol) and refine_tol > 0):
        raise planners.ValidationError("refine_tol", f"must be > 0 (in log10 lambda), got {refine_tol}")
    if max_refine_evals < 0:
        raise planners.ValidationError("refine_evals", f"must be >= 0, got {max_refine_evals}")
    if not (np.isfinite(pay_tol) and pay_tol >= 0):
        raise planners.ValidationError("pay_tol", f"must be >= 0, got {pay_tol}")
    return lo, hi


def search_best_response(
    utility_of: Callable[[float], float],
    multiplier_range: tuple[float, float] = (0.01, 100.0),
    grid_size: int = 9,
    refine: bool = True,
    refine_tol: float = 0.02,
    max_refine_evals: int = 12,
    agent: int = 0,
) -> BestResponseResult:
    """Maximize ``utility_of(lambda)`` over ``[lambda_min, lambda_max]`` (grid, then Brent in log10).

    ``refine_tol`` is the tolerance in ``log10 lambda``. The truthful point ``lambda = 1`` is
    always evaluated (and on the grid when the range's log-midpoint is 1).
    """
    check_search_settings(multiplier_range, grid_size, refine_tol, max_refine_evals)
    lo, hi = (float(np.log10(v)) for v in multiplier_range)
    evaluated: dict[float, float] = {}

    def u(log_lam: float) -> float:
        log_lam = float(np.clip(log_lam, lo, hi))
        if log_lam not in evaluated:
            evaluated[log_lam] = float(utility_of(10.0**log_lam))
        return evaluated[log_lam]

    grid = np.linspace(lo, hi, grid_size)
    values = [u(g) for g in grid]
    truthful = u(0.0) if lo <= 0.0 <= hi else float(utility_of(1.0))
    best = int(np.argmax(values))
    if refine:
        left, right = grid[max(best - 1, 0)], grid[min(best + 1, grid_size - 1)]
        minimize_scalar(
            lambda x: -u(x),
            bounds=(left, right),
            method="bounded",
            options={"xatol": refine_tol, "maxiter": max_refine_evals},
        )
    logs = sorted(evaluated)
    utilities = np.array([evaluated[x] for x in logs])
    # the multipliers exactly as utility_of received them (Python's float power: numpy's array power
    # can differ in the last bit, and a study keys its tasks by these floats)
    multipliers = np.array([10.0**x for x in logs])
    k = int(np.argmax(utilities))
    return BestResponseResult(
        agent=agent,
        multiplier=float(multipliers[k]),
        utility=float(utilities[k]),
        truthful_utility=truthful,
        multipliers=multipliers,
        utilities=utilities,
    )
