"""Stage 1 written the straightforward way: CasADi ``Opti``, rebuilt for every call, cold start.

This is how a reader of the paper would first code the central NLP, and it is the baseline
the benchmarks time side by side with :class:`planners.stage1.nlp.CentralNLP` (the same problem
built once per shape, parametrized, and started from the documented guess). Same constraints,
same IPOPT tolerances (IPOPT's defaults otherwise); the start is the straight line from start to goal, as a cold start.

    min  sum_i J_i(X_i, U_i; theta~_i)
    s.t. x_{i,k+1} = A x_{i,k} + B u_{i,k}, |v| <= v_max, |u| <= u_max,
         x_{i,0} = x0_i, x_{i,k} = goal_i (k >= L_i),
         ||p_{i,k} - p_{j,k}||^2 >= (2r + delta)^2,  ||p_{i,k} - c_o||^2 >= (rho_o + r + delta)^2
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from planners.cost import trajectory_cost
from planners.geometry.margins import obstacle_clearances, separation_distance
from planners.problem import Problem
from planners.results import SolveRecord, Stage1Result, TrajectorySet
from planners.solvers.settings import IPOPT_ACCEPTED, NLP_MAX_ITER, NLP_TOLERANCE

#: IPOPT as a reader would call it: the same tolerances, otherwise IPOPT's defaults
BASELINE_IPOPT_OPTIONS = {
    "print_level": 0,
    "sb": "yes",
    "tol": NLP_TOLERANCE,
    "constr_viol_tol": NLP_TOLERANCE,
    "max_iter": NLP_MAX_ITER,
}


def solve_stage1_opti(problem: Problem, weights: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> Stage1Result:
    """Build and solve the Stage-1 NLP with ``casadi.Opti`` (the timed baseline includes the build)."""
    started = time.perf_counter()
    n, T, dyn = problem.n_agents, problem.horizon, problem.dynamics
    A, B = ca.DM(dyn.A), ca.DM(dyn.B)
    opti = ca.Opti()
    X = [opti.variable(4, T + 1) for _ in range(n)]  # x_{i,k} = [px, py, vx, vy]
    U = [opti.variable(2, T) for _ in range(n)]  # u_{i,k} = [ax, ay]
    cost = 0
    for i, agent in enumerate(problem.agents):
        Q, Qf, R = (ca.DM(m) for m in weights[i])
        goal = ca.DM(agent.goal)
        for k in range(T):
            e = X[i][:, k] - goal
            cost += ca.bilin(Q, e, e) + ca.bilin(R, U[i][:, k], U[i][:, k])
            opti.subject_to(X[i][:, k + 1] == A @ X[i][:, k] + B @ U[i][:, k])
        e = X[i][:, T] - goal
        cost += ca.bilin(Qf, e, e)
        opti.subject_to(X[i][:, 0] == ca.DM(agent.x0))
        for k in range(agent.landing_step, T + 1):
            opti.subject_to(X[i][:, k] == goal)
        opti.subject_to(opti.bounded(-dyn.v_max, ca.vec(X[i][2:, :]), dyn.v_max))
        opti.subject_to(opti.bounded(-dyn.u_max, ca.vec(U[i]), dyn.u_max))
        line = np.linspace(agent.x0[:2], agent.goal[:2], T + 1).T  # cold start: the straight line
        opti.set_initial(X[i][:2, :], line)
    pair, clearances = separation_distance(problem), obstacle_clearances(problem)
    for k in range(1, T + 1):
        for i in range(n):
            for j in range(i + 1, n):
                opti.subject_to(ca.sumsqr(X[i][:2, k] - X[j][:2, k]) >= pair**2)
            for o, clearance in zip(problem.obstacles, clearances, strict=True):
                opti.subject_to(ca.sumsqr(X[i][:2, k] - ca.DM(o.center)) >= clearance**2)
    opti.minimize(cost)
    opti.solver("ipopt", {"print_time": False}, BASELINE_IPOPT_OPTIONS)
    try:
        sol = opti.solve()
        status = sol.stats()["return_status"]
        values = sol
    except RuntimeError:
        status = opti.stats().get("return_status", "error")
        values = opti.debug
    states = np.stack([np.asarray(values.value(X[i])).reshape(4, T + 1).T for i in range(n)])
    controls = np.stack([np.asarray(values.value(U[i])).reshape(2, T).T for i in range(n)])
    seconds = time.perf_counter() - started
    objective = sum(trajectory_cost(states[i], controls[i], a.goal, *weights[i]) for i, a in enumerate(problem.agents))
    iterations = int(opti.stats().get("iter_count", -1))
    record = SolveRecord("stage1_opti", status in IPOPT_ACCEPTED, str(status), iterations, seconds)
    return Stage1Result(TrajectorySet(states, controls), float(objective), record)
