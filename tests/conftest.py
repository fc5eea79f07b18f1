"""Shared fixtures of the planner test suite.

Expensive mechanism runs (the nominal case under every variant, sampled Monte Carlo scenarios)
are computed once per *session*, even under ``pytest -n 2``: :class:`RunCache` keeps results in
memory and in a directory shared by all xdist workers, guarded by a file lock, so whichever
worker needs a run first computes it and the other one loads the pickle. Runs are deterministic
(pinned by ``test_mechanism_nominal.py``), so it does not matter which process computed them.

Tests marked ``slow`` (the Monte Carlo sweep over every variant, 1,000 environment steps of
memory, the N = 5 Stage-1 basin, PPO learning) run in the default suite and in CI like every
other test; ``-m "not slow"`` deselects them for a quick local loop.

Over 350 lines: the shared builders, the independent checks (LQ optimum, cost, safety at and
between the samples) and the session caches of every mechanism run the suite shares (nominal,
Monte Carlo, compact, hand-made, one outcome of each status) belong in one conftest.
"""

from __future__ import annotations

import dataclasses
import fcntl
import os
import pickle
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import planners
from planners import scenarios

#: Monte Carlo seeds run under P4 (seed 0 once needed the IPOPT fallback of Stage 1; its SCP converges now)
DEFAULT_MC_SEEDS = (0, 1)
#: Monte Carlo seeds of the slow sweep over every variant: seeds 0 and 3 were left out when their
#: Stage 1 fell back to IPOPT, which made each of their runs 20-40x as long (120-220 s per variant on
#: the loaded 2-core machine); at 5369821 both converge with SCP (2-7 s per run); seed 0 stays under P4 above
SLOW_MC_SEEDS = (1, 2, 4)

# Hand-made weights for the small algebraic problems: light enough that the speed and control
# bounds stay inactive, so the single-agent optimum is the equality-constrained LQ solution.
SMALL_Q = np.diag([2.0, 2.0, 1.0, 1.0])
SMALL_R = np.eye(2)


# -- problem builders ------------------------------------------------------------------------------
def make_agent(x0, goal, landing_step: int, scale: float = 1.0, Q=SMALL_Q, R=SMALL_R) -> planners.AgentSpec:
    """An agent starting at rest (2-vector ``x0``) or in a given state (4-vector), resting at ``goal``."""
    x0 = list(x0) + [0.0, 0.0] if len(x0) == 2 else list(x0)
    return planners.AgentSpec(
        x0=x0, goal=list(goal) + [0.0, 0.0], landing_step=landing_step, Q=scale * Q, Qf=scale * Q, R=scale * R
    )


def far_lanes_problem() -> planners.Problem:
    """Two agents in lanes 10 m apart, no obstacles, 2.5-3 s horizon: they never interact."""
    return planners.Problem(
        agents=(make_agent([10.0, 5.0], [0.0, 5.0], 30), make_agent([10.0, -5.0], [0.0, -5.0], 25)),
        name="far-lanes",
    )


def swap_problem() -> planners.Problem:
    """Two agents that swap sides head-on (lanes 0.35 m apart < 2r) in 3 s: each must dodge the other."""
    return planners.Problem(
        agents=(make_agent([0.0, 0.2], [8.0, 0.2], 30), make_agent([8.0, -0.15], [0.0, -0.15], 30)),
        name="swap",
    )


def lq_optimum(agent: planners.AgentSpec, dynamics: planners.Dynamics, horizon: int):
    """The single-agent optimum without speed/control bounds, by a dense numpy KKT solve.

    Error coordinates ``e = x - goal`` (the goal is a rest state, so ``A goal = goal``):
    ``min sum_{k<T} e'Qe + u'Ru + e_T'Qf e_T`` s.t. ``e_{k+1} = A e_k + B u_k``, ``e_0 = x0 - goal``,
    ``e_k = 0`` for ``k >= L``. Returns ``(states (T+1, 4), controls (T, 2), cost)``.
    """
    T, nx, nu, dt = horizon, 4, 2, dynamics.dt
    nz = (T + 1) * nx + T * nu
    eye = np.eye(2)
    A = np.block([[eye, dt * eye], [np.zeros((2, 2)), eye]])
    B = np.vstack([0.5 * dt**2 * eye, dt * eye])

    def xs(k):
        return slice(k * nx, (k + 1) * nx)

    def us(k):
        return slice((T + 1) * nx + k * nu, (T + 1) * nx + (k + 1) * nu)

    H = np.zeros((nz, nz))
    for k in range(T):
        H[xs(k), xs(k)] = agent.Q
        H[us(k), us(k)] = agent.R
    H[xs(T), xs(T)] = agent.Qf
    rows, rhs = [], []

    def new_row():
        return np.zeros((nx, nz))

    row = new_row()
    row[:, xs(0)] = np.eye(nx)
    rows.append(row)
    rhs.append(agent.x0 - agent.goal)
    for k in range(T):
        row = new_row()
        row[:, xs(k + 1)] = np.eye(nx)
        row[:, xs(k)] = -A
        row[:, us(k)] = -B
        rows.append(row)
        rhs.append(np.zeros(nx))
    for k in range(agent.landing_step, T + 1):
        row = new_row()
        row[:, xs(k)] = np.eye(nx)
        rows.append(row)
        rhs.append(np.zeros(nx))
    C, d = np.vstack(rows), np.concatenate(rhs)
    kkt = np.block([[2 * H, C.T], [C, np.zeros((C.shape[0], C.shape[0]))]])
    z = np.linalg.solve(kkt, np.concatenate([np.zeros(nz), d]))[:nz]
    states = np.array([z[xs(k)] for k in range(T + 1)]) + agent.goal
    controls = np.array([z[us(k)] for k in range(T)])
    return states, controls, float(z @ H @ z)


def quadratic_cost(states, controls, goal, Q, Qf, R) -> float:
    """``J`` recomputed with explicit loops (independent of ``planners.cost``)."""
    states, controls, goal = np.asarray(states), np.asarray(controls), np.asarray(goal)
    Q, Qf, R = np.asarray(Q), np.asarray(Qf), np.asarray(R)
    total = 0.0
    for k in range(controls.shape[0]):
        e = states[k] - goal
        total += float(e @ Q @ e) + float(controls[k] @ R @ controls[k])
    e = states[-1] - goal
    return total + float(e @ Qf @ e)


#: the slack of the independent safety check (metres, m/s, m/s^2): the planner's own tolerance
SAFETY_TOL = 1e-6


def _quartic_min_on_interval(c0: np.ndarray, c1: np.ndarray, c2: np.ndarray, dt: float) -> float:
    """``min_{0 <= t <= dt} ||c0 + c1 t + c2 t^2||`` by the roots of the derivative of its square."""
    derivative = [4 * c2 @ c2, 6 * c1 @ c2, 2 * (c1 @ c1 + 2 * c0 @ c2), 2 * c0 @ c1]
    ts = [0.0, dt]
    if np.any(np.abs(derivative) > 0):
        ts += [t.real for t in np.roots(np.trim_zeros(derivative, "f")) if abs(t.imag) < 1e-9 and 0 < t.real < dt]
    return min(float(np.linalg.norm(c0 + c1 * t + c2 * t * t)) for t in ts)


def continuous_distance(p: np.ndarray, v: np.ndarray, u: np.ndarray, dt: float) -> float:
    """The minimum over continuous time of ``||p(t)||`` for the relative zero-order-hold curve with
    samples ``p (T+1, 2)``, velocities ``v (T+1, 2)`` and accelerations ``u (T, 2)``: on each interval
    ``p(t) = p_k + v_k t + u_k t^2 / 2`` exactly (no code of :mod:`planners.safety`)."""
    return min(_quartic_min_on_interval(p[k], v[k], 0.5 * u[k], dt) for k in range(u.shape[0]))


def independent_violations(
    problem: planners.Problem, states: np.ndarray, controls: np.ndarray, continuous: bool = False
) -> list[str]:
    """The safety conditions of docs/design.md#stage-1, recomputed here with explicit loops (not
    :func:`planners.check_safety`): pairwise distance ``>= 2r`` and obstacle clearance ``>= r`` at
    the samples and, with ``continuous``, over continuous time; speed and control bounds; the
    dynamics residual; start and landing. Non-finite trajectories are one violation."""
    if not (np.all(np.isfinite(states)) and np.all(np.isfinite(controls))):
        return ["trajectories are not finite"]
    out = []
    n, r, dt = problem.n_agents, problem.radius, problem.dynamics.dt
    pos, vel = states[:, :, :2], states[:, :, 2:]
    for i in range(n):
        for j in range(i + 1, n):
            d = np.sqrt(((pos[i] - pos[j]) ** 2).sum(axis=1)).min()
            if d < 2 * r - SAFETY_TOL:
                out.append(f"pair {i},{j} at the samples: {d}")
            if continuous:
                d = continuous_distance(pos[i] - pos[j], vel[i] - vel[j], controls[i] - controls[j], dt)
                if d < 2 * r - SAFETY_TOL:
                    out.append(f"pair {i},{j} between the samples: {d}")
        for o in problem.obstacles:
            centre = np.asarray(o.center, dtype=float)
            c = np.sqrt(((pos[i] - centre) ** 2).sum(axis=1)).min() - o.radius
            if c < r - SAFETY_TOL:
                out.append(f"agent {i} obstacle at the samples: {c}")
            if continuous:
                c = continuous_distance(pos[i] - centre, vel[i], controls[i], dt) - o.radius
                if c < r - SAFETY_TOL:
                    out.append(f"agent {i} obstacle between the samples: {c}")
    if np.abs(vel).max() > problem.dynamics.v_max + SAFETY_TOL:
        out.append("speed")
    if controls.size and np.abs(controls).max() > problem.dynamics.u_max + SAFETY_TOL:
        out.append("control")
    p_next = pos[:, :-1] + dt * vel[:, :-1] + 0.5 * dt**2 * controls
    v_next = vel[:, :-1] + dt * controls
    if max(np.abs(pos[:, 1:] - p_next).max(), np.abs(vel[:, 1:] - v_next).max()) > SAFETY_TOL:
        out.append("dynamics")
    for i, agent in enumerate(problem.agents):
        if np.abs(states[i, 0] - agent.x0).max() > SAFETY_TOL:
            out.append(f"agent {i} start")
        if np.abs(states[i, agent.landing_step :] - agent.goal).max() > SAFETY_TOL:
            out.append(f"agent {i} landing")
    return out


def montecarlo_case(seed: int) -> tuple[planners.Problem, list[float], int]:
    """The Monte Carlo protocol for one seed (:func:`planners.scenarios.montecarlo_case`) with the
    misreporter's report profile (x100): ``(problem, multipliers, misreporter)``."""
    problem, liar = scenarios.montecarlo_case(seed)
    lam = [1.0] * problem.n_agents
    lam[liar] = scenarios.NOMINAL_MISREPORT
    return problem, lam, liar


# -- the cross-worker run cache ----------------------------------------------------------------------
class RunCache:
    """Memoize expensive runs by key, in memory and in a directory shared by the xdist workers."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self.directory.mkdir(parents=True, exist_ok=True)
        self._memory: dict[str, object] = {}

    def get(self, key: str, compute: Callable[[], object]):
        if key in self._memory:
            return self._memory[key]
        stem = re.sub(r"[^A-Za-z0-9_.=-]+", "_", key)
        path = self.directory / f"{stem}.pkl"
        with open(self.directory / f"{stem}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            try:
                if path.exists():
                    value = pickle.loads(path.read_bytes())
                else:
                    value = compute()
                    tmp = path.with_suffix(f".tmp{os.getpid()}")
                    tmp.write_bytes(pickle.dumps(value))
                    tmp.replace(path)
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)
        self._memory[key] = value
        return value


#: the options' defaults: an option given at its default is the same run (one cache entry, not two)
_DEFAULT_OPTIONS = {f.name: f.default for f in dataclasses.fields(planners.MechanismOptions)}


def options_key(options: dict) -> str:
    """The cache-key suffix of ``options``: the ones that differ from the defaults, sorted."""
    return "".join(f"-{k}={v}" for k, v in sorted(options.items()) if v != _DEFAULT_OPTIONS.get(k, object()))


@pytest.fixture(scope="session")
def run_cache(tmp_path_factory: pytest.TempPathFactory) -> RunCache:
    base = tmp_path_factory.getbasetemp()
    shared = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    return RunCache(shared / "aam-vcg-run-cache")


@pytest.fixture(scope="session")
def nominal_problem() -> planners.Problem:
    return scenarios.get("paper-nominal")


@pytest.fixture(scope="session")
def nominal_multipliers() -> list[float]:
    return scenarios.nominal_multipliers()


@pytest.fixture(scope="session")
def nominal_run(run_cache, nominal_problem, nominal_multipliers) -> Callable[..., planners.Outcome]:
    """``nominal_run(variant, **options)``: the nominal case with the paper's misreport (agent 2 x100),
    computed once per session."""

    def get(variant: str, **options) -> planners.Outcome:
        key = "nominal-" + variant + options_key(options)
        return run_cache.get(key, lambda: planners.run(nominal_problem, nominal_multipliers, variant, **options))

    return get


@pytest.fixture(scope="session")
def montecarlo_run(run_cache) -> Callable[[int, str], planners.Outcome]:
    """``montecarlo_run(seed, variant)``: one sampled paper-montecarlo case, computed once per session."""

    def get(seed: int, variant: str) -> planners.Outcome:
        problem, lam, _ = montecarlo_case(seed)
        return run_cache.get(f"montecarlo-{seed}-{variant}", lambda: planners.run(problem, lam, variant))

    return get


@pytest.fixture(scope="session")
def small_run(run_cache) -> Callable[..., planners.Outcome]:
    """``small_run(name, variant, multipliers=None, **options)`` for the hand-made problems."""
    builders = {"far": far_lanes_problem, "swap": swap_problem}

    def get(name: str, variant: str, multipliers=None, **options) -> planners.Outcome:
        problem = builders[name]()
        lam = [1.0] * problem.n_agents if multipliers is None else list(multipliers)
        key = f"small-{name}-{variant}-{lam}" + options_key(options)
        return run_cache.get(key, lambda: planners.run(problem, lam, variant, **options))

    return get


@pytest.fixture(scope="session")
def compact_run(run_cache) -> Callable[..., planners.Outcome]:
    """``compact_run(variant, multipliers=None, n_agents=2, **options)``: the fast ``compact``
    scenario (default report: the nominal profile, the last agent x100), once per session."""

    def get(variant: str, multipliers=None, n_agents: int = 2, **options) -> planners.Outcome:
        problem = scenarios.get("compact", n_agents=n_agents)
        lam = scenarios.nominal_multipliers(n_agents) if multipliers is None else multipliers
        key = f"compact{n_agents}-{variant}-{lam}" + options_key(options)
        return run_cache.get(key, lambda: planners.run(problem, lam, variant, **options))

    return get


# -- one real outcome of every status ----------------------------------------------------------------------
def _first_status(status: str, problem: planners.Problem, lam, variant: str, limits: range) -> planners.Outcome:
    """The first ``qp_max_iter`` in ``limits`` whose run ends in ``status`` (the fault routes of
    ``tests/planners/test_faults.py``: a limit the allocation's QPs meet and a later QP does not)."""
    for limit in limits:
        outcome = planners.run(problem, lam, variant, qp_max_iter=limit)
        if outcome.status.value == status:
            return outcome
    pytest.fail(f"no qp_max_iter in {limits} reaches {status}")


def _pivot_failed_outcome() -> planners.Outcome:
    """compact(3) under P3 at a QP iteration limit a leave-one-out run misses, with no retried orders."""
    retries = planners.stage1.passing_orders.RETRY_ORDERS
    planners.stage1.passing_orders.RETRY_ORDERS = 0
    try:
        return _first_status("pivot_failed", scenarios.get("compact", n_agents=3), [1, 1, 100], "P3", range(6, 30))
    finally:
        planners.stage1.passing_orders.RETRY_ORDERS = retries


def _status_route(status: str) -> planners.Outcome:
    compact2, compact3 = scenarios.get("compact", n_agents=2), scenarios.get("compact", n_agents=3)
    stuck = planners.AgentSpec([0.0, 0, 0, 0], [10.5, 0, 0, 0], 10, np.eye(4), np.eye(4), np.eye(2))
    routes: dict[str, Callable[[], planners.Outcome]] = {
        "ok": lambda: planners.run(compact2, [1, 100], "P4"),
        # 10.5 m in 1 s from rest needs v_max from step 0: Stage 1 is infeasible
        "stage1_failed": lambda: planners.run(planners.Problem(agents=(stuck,)), [1], "P4"),
        "corridor_failed": lambda: planners.run(compact2, [1, 100], "P5", qp_max_iter=1),
        "final_infeasible": lambda: planners.run(compact3, [1, 1, 1], "P4", bounded_mixing=False),
        # agent 0's per-term misreport: its execution QP (true type) is not its final re-solve
        "execution_failed": lambda: _first_status(
            "execution_failed", compact2, [[0.01, 100.0], [1.0, 1.0]], "P4", range(6, 30)
        ),
        "pivot_failed": _pivot_failed_outcome,
        # the paper's sampled-only plan cuts a wall corner between samples: unsafe when checked there
        "unsafe": lambda: planners.run(compact3, [1, 1, 100], "P4", inter_sample_safety=False, continuous_safety=True),
    }
    return routes[status]()


@pytest.fixture(scope="session")
def status_outcome(run_cache) -> Callable[[str], planners.Outcome]:
    """``status_outcome(status)``: a real outcome (no mock) that ends in ``status``, once per session."""

    def get(status: str) -> planners.Outcome:
        outcome = run_cache.get(f"status-{status}", lambda: _status_route(status))
        assert outcome.status.value == status, (outcome.status, outcome.message)
        return outcome

    return get
