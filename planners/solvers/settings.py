"""Every solver setting of the package, each written once: IPOPT on the Stage-1 NLP, the SCP's
PIQP QPs, the corridor and joint QPs (PIQP or IPOPT through CasADi), the QP profiles and the
retry chains. The modules that build solvers read them from here; ``tests/test_layout.py`` checks
that no other module of the packages writes one of these values as a literal solver option.

Why each value (measured; the numbers are in docs/performance.md):

- IPOPT's MUMPS without its own (permuting) scaling and with AMF ordering is 2-3x faster per
  iteration and needs fewer iterations on the banded Stage-1 KKT, and ended at equal or lower
  objectives than the defaults on the nominal and Monte Carlo cases.
- PIQP's regularization floor :data:`PIQP_REGULARIZATION_FLOOR` = 1e-8 instead of its 1e-10 for
  the SCP's QPs and the joint QP: the separation rows of consecutive steps are nearly parallel and
  a x100 report scales the Hessian unevenly; at the default floor the KKT factorization stalled to
  the iteration limit (paper-scaling N = 4 truthful and N = 5 with the misreport; every x10 / x100
  P6 step on paper-nominal fell back to IPOPT); 1e-7 fails more often.
- 20 Ruiz preconditioner iterations instead of PIQP's 10 in the corridor and joint QPs: with a x100
  report a joint QP otherwise took 10x longer (0.8 s instead of 0.09 s on paper-nominal); 30 and 50
  end the same.
- The corridor and joint QPs to PIQP's absolute tolerance 1e-10 instead of 1e-8: at 1e-8 the
  cost, scaled to one, is flat enough that two formulations of the same corridor QP (the symbolic
  one and the screened one) ended 2 mm apart and their social valuations 1.5e-7 apart on
  paper-nominal; at 1e-10, 6e-5 m and 9e-10, for 3-4 more iterations.
- Their relative tolerance: 1e-11 on a first attempt, 1e-9 after it. At 1e-9 alone a P6 pivot
  (a joint QP whose optimum is ~60 |V|, the misreporter's x100 cost in it) ended 3.3e-7 of |V|
  apart between two CPUs; with only the joint QPs at 1e-11, V 3.5e-8 apart (a final re-solve then
  stopped elsewhere); with every QP at 1e-11 first, V agrees to 1.9e-10 and transfers to 5.5e-9.
  1e-11 as the only tolerance stalled PIQP to its iteration limit on final and execution QPs beside
  a x100 report (paper-scaling N = 5: three under P6, two of them solved only by IPOPT), so a
  corridor QP's tight attempts stop at 100 iterations and the chain goes on at 1e-9 (of 257
  corridor QPs of the bench cases N = 2-5, the Monte Carlo draws 0-4 and paper-nominal, 249 reached
  1e-11 at the first attempt: median 21 PIQP iterations, 99th percentile 92, at most 180; 200 at
  first, 100 since it took P6's step on paper-scaling N = 5 from 2.34 s to 1.86 s); a joint QP
  needs up to ~1,000 iterations at 1e-11 (Monte Carlo draw 3), so its tight attempt keeps the QP's
  limit.
- The corridor QP's retries: a Stage-2 QP beside a x100 report that stalled to the limit at the
  default floor solved in 33 ms at the floor 1e-8 (paper-scaling N = 5); four stalled QPs of the
  paper-scaling bench (N = 5, 10, 15) all solve with the equality rows condensed in PIQP's KKT
  (0.04-0.27 s), two of which stall at the floor too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

# -- IPOPT -----------------------------------------------------------------------------------------
#: IPOPT's tolerances on the Stage-1 NLP (and the Opti baseline's, so the two compare like for like)
NLP_TOLERANCE = 1e-8
#: IPOPT's iteration limit on the Stage-1 NLP (``MechanismOptions.stage1_max_iter``'s default)
NLP_MAX_ITER = 3000
#: the CasADi options of IPOPT on the Stage-1 NLP (``ipopt.max_iter`` is set per solver)
IPOPT_NLP_OPTIONS: dict[str, Any] = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "ipopt.tol": NLP_TOLERANCE,
    "ipopt.constr_viol_tol": NLP_TOLERANCE,
    "ipopt.mu_strategy": "adaptive",
    "ipopt.mumps_permuting_scaling": 0,
    "ipopt.mumps_scaling": 0,
    "ipopt.mumps_pivot_order": 2,
    "print_time": False,
}
#: IPOPT's return statuses that count as solved
IPOPT_ACCEPTED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
#: IPOPT's tolerances on a corridor or joint QP
QP_IPOPT_TOLERANCE = 1e-9
#: the CasADi options of IPOPT on a corridor or joint QP (``ipopt.max_iter`` is set per solver)
IPOPT_QP_OPTIONS: dict[str, Any] = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "ipopt.tol": QP_IPOPT_TOLERANCE,
    "ipopt.constr_viol_tol": QP_IPOPT_TOLERANCE,
    "ipopt.hessian_constant": "yes",
    "ipopt.jac_c_constant": "yes",
    "ipopt.jac_d_constant": "yes",
    "ipopt.mu_strategy": "adaptive",
    "print_time": False,
}

# -- PIQP ------------------------------------------------------------------------------------------
#: PIQP's regularization floor for the SCP's QPs, the joint QP and the corridor QP's first retry
PIQP_REGULARIZATION_FLOOR = 1e-8
#: the default ``MechanismOptions.corridor_screen_margin`` (m): a screened corridor QP
#: (:mod:`planners.corridors.screened_qp`) starts with the items whose least slack at the guess is
#: at most this
CORRIDOR_SCREEN_MARGIN = 5.0
#: the default ``MechanismOptions.joint_screen_margin`` (m), the same for P5/P6's joint QP
#: (:mod:`planners.corridors.screened_joint_qp`). Measured on a P6 step of paper-scaling N = 5 with
#: the x100 report (six joint QPs, PIQP at 1e-11): 2.87 s for the symbolic QP with every row, 2.69 s
#: screened with the items within 5 m, 1.10 s within 1 m and 1.19 s within 0 m (there two or three
#: check-and-add rounds each); every row holds at the first solve from 1 m on.
JOINT_SCREEN_MARGIN = 1.0
#: a screened corridor QP adds the items with a row left out that its solution violates by more than
#: this (m); PIQP's own residuals on the rows it carries are of this order
CORRIDOR_ADD_TOL = 1e-8
#: iteration limit of a corridor or joint QP (``MechanismOptions.qp_max_iter``'s default)
QP_MAX_ITER = 1000
#: PIQP's settings in a corridor or joint QP (``max_iter`` is set per solver)
PIQP_QP_SETTINGS: dict[str, Any] = {"verbose": False, "eps_abs": 1e-10, "eps_rel": 1e-9, "preconditioner_iter": 20}
#: the relative tolerance of a corridor or joint QP's first attempt (transfers then agree across CPUs to
#: 1.8e-9 of |V|, 3.3e-7 at 1e-9); where a corridor QP does not reach it within :data:`TIGHT_QP_MAX_ITER`
#: iterations (PIQP stalls on some QPs beside a x100 report) the chain goes on at 1e-9
TIGHT_QP_EPS_REL = 1e-11
TIGHT_QP_MAX_ITER = 100
#: iteration limits of the SCP's QPs, and of its extrapolated trial QPs (a trial that PIQP cannot
#: solve quickly is dropped)
SCP_QP_MAX_ITER = 500
SCP_TRIAL_MAX_ITER = 100
#: PIQP's relative tolerance in the SCP's QPs is its absolute one over this
SCP_EPS_REL_DIVISOR = 10


@dataclass(frozen=True)
class SCPSettings:
    """Settings of the SCP Stage 1 (:class:`planners.stage1.scp.CentralSCP`).

    Stopping rule, on a plain fine step: ``|J^l - J^{l+1}| <= rtol max(1, |J^l|)`` and either
    every position moved less than ``step_tol`` (m) or the NLP's KKT residual at the new iterate
    is at most ``kkt_tol`` relative to the cost gradient (the QP's multipliers times the change of
    the row directions, zero at a fixed point). Positions drift where the cost is flat, so the step
    rule alone can bind long after the fixed point is certified; controls are not compared.

    Early QPs are solved to ``coarse_eps`` until the cost changes by less than ``switch_rtol``;
    the rest (and the returned solution) to ``fine_eps``.

    A fine QP that fails is retried coarse (the step counts, but convergence is only declared on
    a fine step). A QP that fails at an iterate violating a separation row (an infeasible guess)
    is retried *elastic*: each separation row gets a slack ``s >= 0`` priced ``elastic_penalty``
    per metre in the normalized cost (``c J(z) + rho 1's``), so it is always feasible; ``rho``
    grows by ``elastic_growth`` after each elastic QP that still needs slack. A step whose slack
    is zero lands on a feasible iterate (the tangent rows are an inner approximation).

    Screening: a QP carries the rows of items with margin ``<= screen_margin`` (m) at the
    iterate (``inf``: every row, the unscreened SCP); rows it left out that the solution violates
    by more than ``add_tol`` (m) are added and the QP re-solved. ``kkt`` is PIQP's KKT backend.
    ``coarse_trust_region`` (m): a coarse QP keeps every position within this of the iterate, per
    axis (``inf``: no trust region), so that a step cannot outrun the screen by far.

    Extrapolation (fine phase): the rows ``n'Q^m(z) >= d`` are an inner approximation for *any*
    unit directions ``n``, so a trial QP takes them from ``z^l + beta (z^l - z^{l-1})``; it is kept
    when its cost is below ``J(z^l)`` (then ``beta`` doubles, up to ``extrapolation_max``), else the
    plain step is taken and ``beta`` resets to ``extrapolation`` (0: off). Every kept iterate is
    feasible and the cost still decreases monotonically; convergence is only declared on a plain step.
    """

    max_iterations: int = 100
    rtol: float = 1e-7
    step_tol: float = 1e-2
    coarse_eps: float = 1e-5
    fine_eps: float = 1e-9
    switch_rtol: float = 1e-4
    elastic_penalty: float = 1e2
    elastic_growth: float = 10.0
    feasibility_tol: float = 1e-4  # m: well inside the margin delta, above the coarse QP residuals
    screen_margin: float = 1.0
    add_tol: float = 1e-6
    kkt: str = "sparse_ldlt"
    extrapolation: float = 1.0
    kkt_tol: float = 1e-3
    extrapolation_max: float = 8.0
    coarse_trust_region: float = float("inf")


# -- the lifted Stage-1 NLP (stage1_solver="lifted") ----------------------------------------------
#: IPOPT on the lifted NLP (:mod:`planners.stage1.lifted`), warm-started at the SCP's coarse end:
#: the start's multipliers kept (a small barrier and small pushes off the bounds) and the monotone
#: barrier rule (measured on paper-scaling N = 5 with the x100 misreport: 122 iterations, against
#: 147 cold and 157 with the adaptive rule from the same warm start); MUMPS as for the Stage-1 NLP.
#: The tolerances are set per solve relative to the cost gradient (:class:`LiftedSettings`).
#: Tried and dropped, from the same warm start (iterations on that case: 122): the watchdog, more or
#: no second-order corrections, recomputed equality multipliers, the affine corrector, filter
#: resets, MUMPS's own scaling and orderings, small pivot tolerances (Solved_To_Acceptable_Level
#: above the SCP), a scaled-up cost (835-2,095), a starting barrier of 1e-10 to 1e-3 (115-1,236,
#: some in other local optima) and the directions as angles instead of norm-bounded vectors (153).
LIFTED_IPOPT_OPTIONS: dict[str, Any] = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "ipopt.mu_strategy": "monotone",
    "ipopt.mu_init": 1e-8,
    "ipopt.warm_start_init_point": "yes",
    "ipopt.warm_start_bound_push": 1e-9,
    "ipopt.warm_start_slack_bound_push": 1e-9,
    "ipopt.warm_start_mult_bound_push": 1e-9,
    "ipopt.constr_viol_tol": 1e-10,
    "ipopt.mumps_permuting_scaling": 0,
    "ipopt.mumps_scaling": 0,
    "ipopt.mumps_pivot_order": 2,
    "print_time": False,
}

#: IPOPT on the lifted NLP started cold (IPOPT's own initial barrier, adaptive rule and multipliers),
#: an option of :func:`planners.stage1.fine.lifted_reference`
LIFTED_REFERENCE_OPTIONS: dict[str, Any] = {
    "ipopt.warm_start_init_point": "no",
    "ipopt.mu_strategy": "adaptive",
    "ipopt.mu_init": 0.1,
}


@dataclass(frozen=True)
class LiftedSettings:
    """Settings of the lifted Stage 1 (:mod:`planners.stage1.fine`): the SCP's coarse phase, then IPOPT
    on the lifted NLP over the screened items, with check-and-add over every item.

    ``screen_margin`` (m): the lifted NLP carries the items with margin at most this at the coarse
    end, and those of the coarse phase's last QP; ``add_margin`` (m): after a solve, the items left
    out whose margin at the solution is at most this are added and IPOPT restarts from the solution,
    at most ``max_restarts`` times; a solution is *certified* when every item's margin with its best
    separating direction is at least ``-certify_tol`` (m). ``ipopt_tol``: IPOPT's dual and
    complementarity tolerances relative to the largest cost gradient;
    ``kkt_tol``: the scaled KKT residual (:func:`planners.stage1.lifted.kkt_residual`) a solution must
    reach; ``max_iterations``: IPOPT's iteration limit per solve; ``coarse_trust_region`` (m): the
    coarse phase's :attr:`SCPSettings.coarse_trust_region`; ``polish``: after a certified solve, IPOPT
    once more from its point with fresh multipliers (those of the SCP's fine QP there), kept when it
    ends certified and lower (:mod:`planners.stage1.fine`, step 5); ``stall_window`` (iterations)
    and ``stall_tol``: a solve whose objective moved by at most ``stall_tol`` relative over the last
    ``stall_window`` IPOPT iterations, while its least scaled KKT residual over them stayed above
    ``stall_ratio`` times the least before them and its constraints held within ``certify_tol``,
    is stopped and restarted from its point with fresh multipliers (step 3b; ``stall_window=0``:
    never). Measured on the first lifted solves of paper-scaling N = 4, 5 and 10 with the x100 report
    (2026-12-24), on the objective alone: windows of 15 to 25 stop the one solve in a singular
    tail (N = 5 without agent 0, at iterations 110 to 148 of 724, 6.5e-9 to 4.8e-9 above its end)
    and none of the other 17; a window of 10 or 12 also stops N = 4 without agent 2 at iteration 41
    of 51, which the residual's test leaves alone.

    ``carry_perturbation_from`` (variables ``z`` and ``n``): on a lifted NLP at least this large,
    IPOPT starts each iteration's inertia correction from the last iteration's Hessian perturbation
    instead of first factoring the unperturbed matrix (:func:`planners.stage1.lifted.build_ipopt`).
    Measured side by side on the 11 Stage 1s of paper-scaling N = 10 with the x100 report (21,000
    to 25,000 variables, 2026-12-24): 514 -> 387 s, every one faster, 5,580 -> 5,886 IPOPT
    iterations, eight at the same point to 2e-11, two lower (3.2e-6, 2.4e-7) and one 7.0e-8
    higher. On the 30 of the nominal case, paper-scaling N = 5 and Monte Carlo draws 0-4 (at most
    9,000 variables), where IPOPT needs no perturbation on most iterations, it costs more than it
    saves: 40.6 -> 46.0 s, 2,632 -> 3,485 iterations. Carried on every NLP of paper-scaling
    N = 6 (9,300 to 11,400 variables): 61 -> 48 s, the same points to 1e-11; N = 7 (12,000 to
    14,200): 84 -> 82 s, and the problem without agent 6 at another KKT point 9.0e-4 higher; N = 8
    (14,900 to 17,400): 188 -> 149 s, seven at the same point to 2e-11, two 3e-8 and 7e-8 apart. The
    default leaves N <= 7 as it was, and N = 8's leave-one-out problems sit at the threshold (some
    carried, some not, by their item counts). ``0`` carries it on every NLP, ``inf`` on none.

    ``retain_heap``: each IPOPT solve runs in :func:`planners.solvers.heap.retained_heap`, so that
    MUMPS's workspace, allocated and freed on every factorization, stays in the process instead of
    being mapped from the kernel each time (glibc; the same iterates bit for bit).
    """

    screen_margin: float = 1.0
    add_margin: float = 0.1
    max_restarts: int = 10
    certify_tol: float = 1e-9
    ipopt_tol: float = 1e-7
    kkt_tol: float = 1e-6
    max_iterations: int = 1000
    coarse_trust_region: float = float("inf")
    polish: bool = True
    stall_window: int = 15
    stall_tol: float = 1e-9
    stall_ratio: float = 0.9
    carry_perturbation_from: float = 15_000
    retain_heap: bool = True


# -- QP profiles and their retry chains -------------------------------------------------------------
QpBackend = Literal["piqp", "ipopt"]


@dataclass(frozen=True)
class QpProfile:
    """How one attempt at a corridor or joint QP is solved: the CasADi backend, the PIQP settings
    it changes over :data:`PIQP_QP_SETTINGS` and an iteration cap of its own below the QP's limit
    (``name`` is what solver records call the attempt)."""

    name: str
    backend: QpBackend
    piqp: tuple[tuple[str, Any], ...] = ()
    iteration_cap: int | None = None

    def piqp_settings(self, max_iter: int) -> dict[str, Any]:
        """PIQP's settings of this profile with the limit ``max_iter`` (``kkt_solver`` by name)."""
        if self.backend != "piqp":
            raise ValueError(f"profile {self.name!r} is not a PIQP profile")
        limit = max_iter if self.iteration_cap is None else min(max_iter, self.iteration_cap)
        return {**PIQP_QP_SETTINGS, "max_iter": limit, **dict(self.piqp)}

    def casadi_options(self, max_iter: int) -> dict[str, Any]:
        """The options of ``casadi.qpsol`` (PIQP) or ``casadi.nlpsol`` (IPOPT) with the limit ``max_iter``."""
        if self.backend == "ipopt":
            return {**IPOPT_QP_OPTIONS, "ipopt.max_iter": max_iter}
        return {"error_on_fail": False, "print_time": False, "piqp": self.piqp_settings(max_iter)}


PIQP = QpProfile("piqp", "piqp")
#: PIQP with the regularization floor :data:`PIQP_REGULARIZATION_FLOOR` instead of its default 1e-10
PIQP_FLOOR = QpProfile("piqp_floor", "piqp", (("reg_lower_limit", PIQP_REGULARIZATION_FLOOR),))
#: PIQP with the equality rows condensed into its KKT matrix
PIQP_CONDENSED = QpProfile("piqp_condensed", "piqp", (("kkt_solver", "sparse_ldlt_eq_cond"),))
#: PIQP at the relative tolerance :data:`TIGHT_QP_EPS_REL`, at most :data:`TIGHT_QP_MAX_ITER` iterations
#: (a corridor QP's first attempt), and the same at the regularization floor (its second)
PIQP_TIGHT = QpProfile("piqp_tight", "piqp", (("eps_rel", TIGHT_QP_EPS_REL),), TIGHT_QP_MAX_ITER)
_TIGHT_FLOOR = (("eps_rel", TIGHT_QP_EPS_REL), ("reg_lower_limit", PIQP_REGULARIZATION_FLOOR))
PIQP_TIGHT_FLOOR = QpProfile("piqp_tight_floor", "piqp", _TIGHT_FLOOR, TIGHT_QP_MAX_ITER)
#: the tight PIQP at the floor up to the QP's own limit (the joint QP's first attempt: one that needs
#: more than :data:`TIGHT_QP_MAX_ITER` iterations is common there, a stall rare)
PIQP_TIGHT_JOINT = QpProfile("piqp_tight_joint", "piqp", _TIGHT_FLOOR)
IPOPT = QpProfile("ipopt", "ipopt")
QP_PROFILES: dict[str, QpProfile] = {
    p.name: p for p in (PIQP_TIGHT, PIQP_TIGHT_FLOOR, PIQP_TIGHT_JOINT, PIQP, PIQP_FLOOR, PIQP_CONDENSED, IPOPT)
}
#: the attempts at a corridor QP for each ``qp_backend``: the first, then the retries while it fails
CORRIDOR_QP_CHAIN: dict[str, tuple[str, ...]] = {
    "piqp": (PIQP_TIGHT.name, PIQP_TIGHT_FLOOR.name, PIQP.name, PIQP_FLOOR.name, PIQP_CONDENSED.name, IPOPT.name),
    "ipopt": (IPOPT.name,),
}
#: the joint QP's: tight PIQP at the floor, PIQP at the floor, then IPOPT
JOINT_QP_CHAIN: dict[str, tuple[str, ...]] = {
    "piqp": (PIQP_TIGHT_JOINT.name, PIQP_FLOOR.name, IPOPT.name),
    "ipopt": (IPOPT.name,),
}
#: the PIQP retries of a corridor QP (what ``aam-vcg bench`` counts as ``qp_retries``)
PIQP_RETRIES: tuple[str, ...] = tuple(
    name for name in CORRIDOR_QP_CHAIN["piqp"][1:] if QP_PROFILES[name].backend == "piqp"
)
