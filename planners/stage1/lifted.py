"""The lifted Stage-1 NLP: the trajectories ``z`` and one direction ``n_k`` per separation item as unknowns.

The SCP's rows ``n_k' Q_k^m(z) >= d_k`` (:mod:`planners.stage1.rows`) certify item ``k`` for *any*
unit ``n_k``. Making the directions unknowns gives the NLP the SCP solves by alternation:

    min_{z, n}  f(z) = 1/2 z'Pz + q'z
    s.t.        D z = 0,   l <= z <= u,
                n_k' Q_k^m(z) >= d_k      (m = 0..M-1,  Q_k^m(z) = A_km z + a_km)
                ||n_k||^2 <= 1

over a set of items ``k``. Its Lagrangian (multipliers ``lambda_km >= 0`` of the rows, ``sigma_k >= 0``
of the norms, ``y`` of the dynamics, ``w`` of the bounds) is stationary where

    Pz + q - sum_km lambda_km A_km' n_k - D'y + w = 0,      sum_m lambda_km Q_k^m = 2 sigma_k n_k,

the second saying that each item's forces ``lambda_km`` act along its direction: where two control
points of an item touch (an edge of its hull), the split of the force between them must put the
resultant at the edge's foot. The SCP's alternation cannot move an edge contact whose split is off
(its QP keeps both rows with ``n_k`` fixed, and the best direction of the new iterate is the same
edge normal), so it can stop at a point where the second condition fails.

:class:`LiftedNLP` holds the NLP of one item set as numbers; :func:`solve_lifted_ipopt` solves it with
IPOPT (CasADi, exact Hessian, MUMPS), warm-started, and :class:`~planners.stage1.stall.StallStop`
can stop it where its point has settled; :func:`kkt_residual` measures how far a point and its
multipliers are from the conditions above.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.sparse as sp

from planners.problem import Problem
from planners.solvers.heap import retained_heap
from planners.solvers.settings import LIFTED_IPOPT_OPTIONS, LiftedSettings
from planners.stage1.rows import SeparationRows
from planners.stage1.stall import StallStop

#: the least cost-gradient scale (a cost that is flat at the start)
_TINY = float(np.finfo(float).tiny)


@dataclass(frozen=True, eq=False)
class LiftedNLP:
    """The lifted NLP of ``items`` as numbers: ``P`` (full, symmetric), ``q``, ``D``, the bounds
    ``lower``/``upper``, the point map ``points`` (row ``(k M + m) 2 + axis`` holds axis ``axis`` of
    ``Q_k^m(z) - a_km``), its ``offsets`` ``a_km`` and ``required`` ``d_k``."""

    items: np.ndarray
    P: sp.csc_matrix
    q: np.ndarray
    D: sp.csc_matrix
    lower: np.ndarray
    upper: np.ndarray
    points: sp.csr_matrix
    offsets: np.ndarray
    required: np.ndarray
    points_per_item: int

    @classmethod
    def build(
        cls, rows: SeparationRows, problem: Problem, data: dict, items: np.ndarray, required: np.ndarray
    ) -> LiftedNLP:
        """The NLP of ``items`` (indices into ``rows``) with the SCP's QP ``data`` (``P`` as its upper
        triangle, ``q``, ``D``, ``lbz``, ``ubz``) and every item's ``required`` distance."""
        P = data["P"]
        full = (P + P.T - sp.diags(P.diagonal())).tocsc()
        maps, offsets = [], []
        for axis in range(2):  # e'Q >= d is e'(Q - a) >= d - e'a for the unit vectors e
            unit = np.zeros((rows.size, 2))
            unit[:, axis] = 1.0
            G, lower = rows.rows(problem, items, unit, required)
            maps.append(G.tocsr())
            offsets.append(np.repeat(required[items], rows.rows_per_item) - lower)
        count = maps[0].shape[0]
        order = np.arange(2 * count).reshape(2, count).T.ravel()  # interleave x and y
        points = sp.vstack(maps, format="csr")[order]
        points.eliminate_zeros()
        return cls(
            items, full, data["q"], data["D"], data["lbz"], data["ubz"], points,
            np.concatenate(offsets)[order], required[items], rows.rows_per_item,
        )  # fmt: skip

    @property
    def n_items(self) -> int:
        return len(self.items)

    def relative(self, z: np.ndarray) -> np.ndarray:
        """``(K, M, 2)``: ``Q_k^m(z)``."""
        return (self.points @ z + self.offsets).reshape(self.n_items, self.points_per_item, 2)

    def objective(self, z: np.ndarray) -> float:
        """``f(z)``."""
        return float(0.5 * z @ (self.P @ z) + self.q @ z)

    def gradient(self, z: np.ndarray) -> np.ndarray:
        """``Pz + q``."""
        return self.P @ z + self.q


@dataclass(frozen=True, eq=False)
class LiftedPoint:
    """A point of the lifted NLP with its multipliers (all ``>= 0``): the trajectories ``z``, the
    directions ``n (K, 2)``, ``lam (K, M)`` of the rows, ``sigma (K,)`` of the norms, ``y`` of the
    dynamics and ``w`` (signed, ``+`` at an upper bound) of the bounds on ``z``."""

    z: np.ndarray
    n: np.ndarray
    lam: np.ndarray
    sigma: np.ndarray
    y: np.ndarray | None = None
    w: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class LiftedSolution:
    """IPOPT's end point on one :class:`LiftedNLP`: the point, IPOPT's status and iterations, the
    seconds of the build and of the solve, and on how many iterations IPOPT perturbed the Hessian
    (its inertia correction)."""

    point: LiftedPoint
    status: str
    iterations: int
    build_seconds: float
    solve_seconds: float
    perturbed_iterations: int = 0

    @property
    def success(self) -> bool:
        return self.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")

    @property
    def stalled(self) -> bool:
        """Stopped by :class:`~planners.stage1.stall.StallStop`: the point held, its objective no
        longer moving."""
        return self.status == "User_Requested_Stop"


def _dm(matrix: sp.spmatrix) -> ca.DM:
    """A sparse numpy matrix as a CasADi ``DM`` with the same pattern."""
    m = sp.csc_matrix(matrix)
    pattern = ca.Sparsity(m.shape[0], m.shape[1], m.indptr.tolist(), m.indices.tolist())
    return ca.DM(pattern, m.data.tolist())


def _selection(rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int]) -> ca.DM:
    return _dm(sp.csc_matrix((np.ones(len(rows)), (rows, cols)), shape=shape))


def build_ipopt(nlp: LiftedNLP, options: dict, carry_perturbation: bool = False) -> ca.Function:
    """IPOPT on ``nlp`` over ``x = [z; n]`` as a CasADi ``MX`` graph of a few sparse products (its build
    does not grow with the item count): ``g = [D z; S (Q(z) .* E n) - d; S_2 (n .* n)]``, ``E``
    repeating each ``n_k`` for the item's points, ``S`` summing the two axes of each row.

    With ``carry_perturbation`` ``x`` ends in one more variable ``v`` that enters neither the cost
    nor any constraint (start it at 0, unbounded; it stays 0). Its row of the KKT matrix is zero
    unless the Hessian is perturbed, so IPOPT's degeneracy test (its first three iterations) finds
    the Hessian structurally singular, and from then on IPOPT starts each iteration's inertia
    correction from the last perturbation times ``perturb_dec_fact`` (IPOPT's
    ``PDPerturbationHandler``) instead of first factoring the unperturbed matrix, which on a lifted
    NLP has the wrong inertia on most iterations: one or two factorizations per iteration instead of
    two or three."""
    nz, K, M = len(nlp.q), nlp.n_items, nlp.points_per_item
    x = ca.MX.sym("x", nz + 2 * K + int(carry_perturbation))
    z, n = x[:nz], x[nz : nz + 2 * K]
    f = 0.5 * ca.dot(z, ca.mtimes(_dm(nlp.P), z)) + ca.dot(ca.DM(nlp.q), z)
    relative = ca.mtimes(_dm(nlp.points), z) + ca.DM(nlp.offsets)
    entry = np.arange(2 * K * M)
    expand = _selection(entry, 2 * (entry // (2 * M)) + entry % 2, (2 * K * M, 2 * K))
    pairs = _selection(entry // 2, entry, (K * M, 2 * K * M))
    norms = _selection(np.arange(2 * K) // 2, np.arange(2 * K), (K, 2 * K))
    rows = ca.mtimes(pairs, relative * ca.mtimes(expand, n)) - ca.DM(np.repeat(nlp.required, M))
    g = ca.vertcat(ca.mtimes(_dm(nlp.D), z), rows, ca.mtimes(norms, n * n))
    return ca.nlpsol("lifted_nlp", "ipopt", {"x": x, "f": f, "g": g}, options)


def solve_lifted_ipopt(
    nlp: LiftedNLP,
    start: LiftedPoint,
    settings: LiftedSettings | None = None,
    options: dict | None = None,
    stall: bool = False,
) -> LiftedSolution:
    """IPOPT on ``nlp`` from ``start`` (its multipliers as IPOPT's warm start).

    IPOPT's tolerances are ``settings.ipopt_tol`` times the largest cost gradient at the start, so
    that they are relative to the cost's scale, and its "acceptable" ones (where it stops after a run
    of iterations that do not reach the tolerances) ``settings.kkt_tol`` times it and
    ``settings.certify_tol`` (m) for the rows: IPOPT's defaults assume a cost gradient of order one.
    ``options`` overrides any IPOPT option (a cold reference start). With ``stall`` (and
    ``settings.stall_window > 0``) a :class:`~planners.stage1.stall.StallStop` ends the solve where
    its point has settled (the status ``User_Requested_Stop``, :attr:`LiftedSolution.stalled`). An
    NLP of at least ``settings.carry_perturbation_from`` variables is built to carry IPOPT's Hessian
    perturbation from one iteration to the next (:func:`build_ipopt`). With ``settings.retain_heap``
    the solve runs in :func:`~planners.solvers.heap.retained_heap`."""
    settings = settings or LiftedSettings()
    K, M, nz, m_dyn = nlp.n_items, nlp.points_per_item, len(nlp.q), nlp.D.shape[0]
    carry = nz + 2 * K >= settings.carry_perturbation_from
    extra = int(carry)  # the variable v of build_ipopt
    scale = max(float(np.max(np.abs(nlp.gradient(start.z)))), _TINY)
    ipopt = {
        **LIFTED_IPOPT_OPTIONS,
        "ipopt.tol": settings.ipopt_tol * scale,
        "ipopt.dual_inf_tol": settings.ipopt_tol * scale,
        "ipopt.compl_inf_tol": settings.ipopt_tol * scale,
        "ipopt.acceptable_tol": settings.kkt_tol * scale,
        "ipopt.acceptable_dual_inf_tol": settings.kkt_tol * scale,
        "ipopt.acceptable_compl_inf_tol": settings.kkt_tol * scale,
        "ipopt.acceptable_constr_viol_tol": settings.certify_tol,
        "ipopt.max_iter": settings.max_iterations,
        **(options or {}),
    }
    lbg = np.concatenate([np.zeros(m_dyn), np.zeros(K * M), np.full(K, -np.inf)])
    ubg = np.concatenate([np.zeros(m_dyn), np.full(K * M, np.inf), np.ones(K)])
    if stall and settings.stall_window > 0:

        def residual(x: np.ndarray, lam_g: np.ndarray, lam_x: np.ndarray) -> float:
            return kkt_residual(nlp, _lifted_point(nlp, x, lam_g, lam_x), settings)

        window, tol, ratio = settings.stall_window, settings.stall_tol, settings.stall_ratio
        ipopt["iteration_callback"] = StallStop(
            nz + 2 * K + extra, lbg, ubg, residual, window, tol, ratio, settings.certify_tol
        )
    started = time.perf_counter()
    solver = build_ipopt(nlp, ipopt, carry)
    built = time.perf_counter() - started
    y = np.zeros(m_dyn) if start.y is None else start.y
    w = np.zeros(nz) if start.w is None else start.w
    # CasADi's Lagrangian is f + lam_g'g + lam_x'x: -lambda on rows held at their lower bound
    lam_g0 = np.concatenate([-y, -np.ravel(start.lam), start.sigma])
    x0 = np.concatenate([start.z, np.ravel(start.n), np.zeros(extra)])
    lbx = np.concatenate([nlp.lower, np.full(2 * K + extra, -np.inf)])
    ubx = np.concatenate([nlp.upper, np.full(2 * K + extra, np.inf)])
    lam_x0 = np.concatenate([w, np.zeros(2 * K + extra)])
    started = time.perf_counter()
    with retained_heap(settings.retain_heap):
        sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, lam_g0=lam_g0, lam_x0=lam_x0)
    seconds = time.perf_counter() - started
    stats = solver.stats()
    point = _lifted_point(nlp, *(np.asarray(sol[k]).ravel() for k in ("x", "lam_g", "lam_x")))
    status = str(stats.get("return_status", "unknown"))
    perturbed = int(np.count_nonzero(stats.get("iterations", {}).get("regularization_size", [])))
    return LiftedSolution(point, status, int(stats.get("iter_count", -1)), built, seconds, perturbed)


def _lifted_point(nlp: LiftedNLP, x: np.ndarray, lam_g: np.ndarray, lam_x: np.ndarray) -> LiftedPoint:
    """The point and multipliers of IPOPT's ``x``, ``lam_g`` and ``lam_x`` on ``nlp`` (without the
    variable ``v`` of :func:`build_ipopt` where it has one)."""
    K, M, nz, m_dyn = nlp.n_items, nlp.points_per_item, len(nlp.q), nlp.D.shape[0]
    return LiftedPoint(
        z=x[:nz],
        n=x[nz : nz + 2 * K].reshape(K, 2),
        lam=np.maximum(-lam_g[m_dyn : m_dyn + K * M], 0.0).reshape(K, M),
        sigma=np.maximum(lam_g[m_dyn + K * M :], 0.0),
        y=-lam_g[:m_dyn],
        w=lam_x[:nz],
    )


def kkt_residual(nlp: LiftedNLP, point: LiftedPoint, settings: LiftedSettings | None = None) -> float:
    """The scaled KKT residual of ``point``: the largest of

    - stationarity in ``z``, ``||Pz + q - sum lambda_km A_km'n_k - D'y + w||_inf``, and in the
      directions, ``max_k ||sum_m lambda_km Q_k^m - 2 sigma_k n_k||_inf / d_k``, over
      ``g = ||Pz + q||_inf``;
    - complementarity ``lambda_km (n_k'Q_k^m - d_k)`` and ``sigma_k (1 - ||n_k||^2) d_k`` over ``g``
      (a metre of margin times a multiplier is a cost gradient), and that of the bounds;
    - the violation (in metres) of the rows, the norms, the dynamics and the bounds.
    """
    settings = settings or LiftedSettings()
    z, n, lam, sigma = point.z, point.n, point.lam, point.sigma
    y = np.zeros(nlp.D.shape[0]) if point.y is None else point.y
    w = np.zeros(len(z)) if point.w is None else point.w
    gradient = nlp.gradient(z)
    g = max(float(np.max(np.abs(gradient))), _TINY)
    K, M = lam.shape
    relative = nlp.relative(z)
    forces = (lam[:, :, None] * n[:, None, :]).reshape(K * M * 2)  # lambda_km n_k per point and axis
    stationarity_z = gradient - nlp.points.T @ forces - nlp.D.T @ y + w
    resultant = np.einsum("km,kmc->kc", lam, relative) - 2 * sigma[:, None] * n
    rows = np.einsum("kmc,kc->km", relative, n) - nlp.required[:, None]
    norm_slack = 1.0 - np.sum(n * n, axis=1)
    free_lower = np.minimum(np.maximum(z - nlp.lower, 0.0), 1.0)
    free_upper = np.minimum(np.maximum(nlp.upper - z, 0.0), 1.0)
    bound_complementarity = np.maximum(-w, 0.0) * free_lower + np.maximum(w, 0.0) * free_upper
    parts = [
        np.max(np.abs(stationarity_z), initial=0.0) / g,
        np.max(np.abs(resultant) / nlp.required[:, None], initial=0.0) / g,
        np.max(lam * np.abs(rows), initial=0.0) / g,
        np.max(sigma * np.abs(norm_slack) * nlp.required, initial=0.0) / g,
        np.max(bound_complementarity, initial=0.0) / g,
        np.max(-rows, initial=0.0),
        np.max(-norm_slack, initial=0.0),
        np.max(np.abs(nlp.D @ z), initial=0.0),
        np.max(np.maximum(nlp.lower - z, 0.0) + np.maximum(z - nlp.upper, 0.0), initial=0.0),
    ]
    return float(max(parts))
