"""Fault injection with real inputs and options: every failure mode is reachable, ends in
its documented status and fallback, keeps the environment running, and never returns an unsafe
trajectory as ``ok``. No solver is mocked: each failure is produced by the solvers themselves.

| route                                                      | status             |
| ---------------------------------------------------------- | ------------------ |
| ``stage1_solver="ipopt", stage1_max_iter=2``               | ``stage1_failed``  |
| two agents that must pass a tunnel single file, landing    | ``stage1_failed``  |
|   too tight for the one behind (each alone is feasible)    |                    |
| NaN weights handed to the allocation pipeline (NaN inside  | ``stage1_failed``  |
|   the Stage-1 solvers; ``planners.run`` refuses them)      |                    |
| ``qp_max_iter=1`` (P4: Stage 2; P5: the joint QP)          | ``corridor_failed``|
| ``bounded_mixing=False`` (the paper's ``mu in [0, 1]``)    | ``final_infeasible``|
| a per-term misreport and a QP iteration limit the final    | ``execution_failed``|
|   re-solves meet but an execution QP does not              |                    |
| a QP iteration limit one leave-one-out run misses          | ``pivot_failed``   |
| ``continuous_safety=True`` with the paper's sampled-only   | ``unsafe``         |
|   planning (``inter_sample_safety=False``)                 |                    |

Every other route runs with the default inter-sample safety.

Over 350 lines: one test per failure route of the table (the pivot-failure routes take several), each
with its environment counterpart, sharing the compact scenarios defined here.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from conftest import continuous_distance, independent_violations

import aam_vcg_env
import planners
from aam_vcg_env.rewards import utility_scale
from planners import scenarios

S = planners.Status
FAILED = (S.STAGE1_FAILED, S.CORRIDOR_FAILED, S.FINAL_INFEASIBLE, S.EXECUTION_FAILED)
COMPACT2, COMPACT3 = scenarios.get("compact", n_agents=2), scenarios.get("compact", n_agents=3)
#: compact(2) with a per-term misreport of agent 0: its reported Q/R ratio differs from its true one,
#: so its execution QP (true type) is a different problem from its final re-solve (reported type).
#: (Agent 1's misreport was the route under the sampled-only default; with the inter-sample rows no
#: limit separates its Stage-2 QPs from its execution QP, agent 0's does: 12-13 and 15-16.)
PER_TERM = [[0.01, 100.0], [1.0, 1.0]]
#: the paper's sampled-only planning with the continuous-time check in the verdict: the unsafe route
SAMPLED_CHECKED = {"inter_sample_safety": False, "continuous_safety": True}


def tight_tunnel(distance: float = 8.6, landing_step: int = 13) -> planners.Problem:
    """Two agents side by side (0.62 m apart) that must pass a 1 m opening single file, both landing
    after ``distance`` m in 1.3 s: each alone can, the one passing second cannot."""
    Q, R = np.diag([1.0, 1.0, 0.1, 0.1]), 0.01 * np.eye(2)
    walls = (planners.Obstacle(center=(0.0, 2.5), radius=2.0), planners.Obstacle(center=(0.0, -2.5), radius=2.0))
    agents = tuple(
        planners.AgentSpec(
            x0=[-distance / 2, y, 0, 0], goal=[distance / 2, y, 0, 0], landing_step=landing_step, Q=Q, Qf=Q, R=R
        )
        for y in (0.31, -0.31)
    )
    return planners.Problem(agents=agents, obstacles=walls, name="tight-tunnel")


def far_apart(distance: float) -> planners.Problem:
    """Two agents ``2 distance`` m apart, each moving 1 m towards the other."""
    Q, R = np.eye(4), np.eye(2)
    agents = (
        planners.AgentSpec(x0=[distance, 0, 0, 0], goal=[distance - 1, 0, 0, 0], landing_step=10, Q=Q, Qf=Q, R=R),
        planners.AgentSpec(x0=[-distance, 0, 0, 0], goal=[-distance + 1, 0, 0, 0], landing_step=10, Q=Q, Qf=Q, R=R),
    )
    return planners.Problem(agents=agents, name="far-apart")


def assert_failed_contract(outcome: planners.Outcome, status: planners.Status, tmp_path) -> dict:
    """A failed run: its status and a message, no allocation numbers (NaN), nothing called safe,
    and a strict-JSON file (null for NaN) whose identities check."""
    assert outcome.status is status, (outcome.status, outcome.message)
    assert outcome.message
    assert not outcome.safe and not outcome.ok
    for name in ("true_cost", "utility") + (() if outcome.variant == "P1" else ("transfer",)):
        assert np.all(np.isnan(getattr(outcome, name))), name
    assert np.isnan(outcome.social_valuation)
    assert np.all(np.isnan(outcome.states)) and np.all(np.isnan(outcome.controls))
    path = outcome.save_json(tmp_path / f"{status.value}.json")
    data = json.loads(path.read_text(), parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))
    assert data["status"] == status.value and data["safe"] is False
    assert data["social_valuation"] is None and data["min_separation_continuous"] is None
    assert planners.check_outcome_identities(data) == []
    return data


def assert_env_survives(config: dict, multipliers, status: planners.Status, problem: planners.Problem) -> None:
    """The environment steps through the failure (finite rewards: ``failure_utility * s_i``) round
    after round, shows the status in every info, and keeps running: a reset and another episode
    work the same way. Without an allocation the infos hold no numbers (0.0, never NaN); an ``unsafe`` run
    keeps its numbers in the infos (to inspect) but is rewarded as a failure."""
    env = aam_vcg_env.parallel_env(**config, failure_utility=-7.0, rounds=2)
    expected = -7.0 * utility_scale(problem)
    for seed in (0, 1):
        env.reset(seed=seed)
        for _ in range(2):
            actions = {a: env.codec.to_action(m) for a, m in zip(env.agents, multipliers, strict=True)}
            _, rewards, terminations, _, infos = env.step(actions)
            assert env.last_outcome.status is status
            assert [rewards[a] for a in env.possible_agents] == pytest.approx(expected.tolist(), rel=1e-12)
            assert all(np.isfinite(r) for r in rewards.values())
            for i, info in enumerate(infos.values()):
                assert info["status_code"] == planners.status_code(status) and info["safe"] is False
                assert info["cumulative_transfer"] == 0.0  # a failed round charges nothing
                if status is S.UNSAFE:
                    assert info["utility"] == env.last_outcome.utility[i] != info["reward"]
                else:
                    assert info["utility"] == 0.0  # no number: MISSING, never NaN
        assert all(terminations.values()) and env.agents == []


# -- stage1_failed ---------------------------------------------------------------------------------------
def test_stage1_iteration_limit(tmp_path):
    outcome = planners.run(COMPACT2, [1.0, 100.0], "P4", stage1_solver="ipopt", stage1_max_iter=2)
    assert_failed_contract(outcome, S.STAGE1_FAILED, tmp_path)
    assert "Maximum_Iterations_Exceeded" in outcome.message
    assert outcome.solver_records[0].stage == "stage1" and not outcome.solver_records[0].success
    assert outcome.central_calls == COMPACT2.n_agents + 2  # one pipeline's calls, no leave-one-out runs
    # the same limit with the SCP Stage 1 (it has its own iteration rule; IPOPT is only its fallback)
    assert planners.run(COMPACT2, [1.0, 100.0], "P4", stage1_max_iter=2).ok


def test_stage1_iteration_limit_in_the_environment():
    config = {
        "scenario": "compact",
        "n_agents": 2,
        "mechanism_options": {"stage1_solver": "ipopt", "stage1_max_iter": 2},
    }
    assert_env_survives(config, (1.0, 100.0), S.STAGE1_FAILED, COMPACT2)


def test_infeasible_stage1_once_agents_must_pass_in_turn(tmp_path):
    problem = tight_tunnel()
    for i in range(2):  # each agent alone makes it in time
        assert planners.run(problem.without(1 - i), [1.0], "P4").ok
    for solver in ("ipopt", "scp"):
        outcome = planners.run(problem, [1.0, 1.0], "P4", stage1_solver=solver)
        assert_failed_contract(outcome, S.STAGE1_FAILED, tmp_path)
        assert "Infeasible_Problem_Detected" in outcome.message
    # two steps more and the second agent makes it too
    assert planners.run(tight_tunnel(landing_step=15), [1.0, 1.0], "P4").ok


def test_infeasible_stage1_in_the_environment():
    problem = tight_tunnel()
    assert_env_survives({"scenario": problem}, (1.0, 1.0), S.STAGE1_FAILED, problem)


@pytest.mark.parametrize("solver", ["ipopt", "scp"])
def test_nan_inside_the_stage1_solver(solver):
    """NaN inside the Stage-1 solvers (IPOPT: ``Invalid_Number_Detected``; the SCP QP fails and its IPOPT
    fallback too) is a status, not a number. No valid input reaches it any more (every field has a
    range, :func:`test_positions_beyond_the_range_are_refused_before_any_solver`), so the NaN is
    handed to the allocation pipeline itself, where the real solvers meet it."""
    from planners.mechanism.allocation import allocate

    nan_q = np.diag([np.nan, 1.0, 1.0, 1.0])
    weights = [(nan_q, nan_q, np.eye(2)), tuple(getattr(COMPACT2.agents[1], name) for name in ("Q", "Qf", "R"))]
    options = planners.MechanismOptions(stage1_solver=solver).for_variant("P4")
    allocation = allocate(COMPACT2, weights, "P4", options, planners.SolverCache())
    assert allocation.status is S.STAGE1_FAILED and "Invalid_Number_Detected" in allocation.message
    assert allocation.trajectories is None and np.all(np.isnan(allocation.reported_cost))
    if solver == "scp":
        assert allocation.records[0].return_status.startswith("ipopt after scp (qp_failed")


@pytest.mark.parametrize("distance", [1e6 + 1, 1e153, 1e154, 1e308])
def test_positions_beyond_the_range_are_refused_before_any_solver(distance):
    """Positions far enough apart for squared distances to overflow (1e154 m) once reached NaN inside
    the solvers, and 1e308 m overflowed in the validation itself; every position now has a range
    (``planners.problem.POSITION_LIMIT``, 1e6 m), checked before any arithmetic."""
    with pytest.raises(planners.ValidationError) as info:
        far_apart(distance)
    assert info.value.field == "x0" and "POSITION_LIMIT" in info.value.reason


@pytest.mark.parametrize("variant", ["P2", "P4"])
def test_the_edge_of_the_position_range_still_solves(variant):
    """At the edge of the range (agents 2e6 m apart) the solvers keep their precision: ok and safe,
    and the two Stage-1 solvers agree on the social valuation."""
    outcomes = [planners.run(far_apart(1e6 - 1), [1.0, 1.0], variant, stage1_solver=s) for s in ("scp", "ipopt")]
    for outcome in outcomes:
        assert outcome.ok and outcome.safe, outcome.message
    assert outcomes[0].social_valuation == pytest.approx(outcomes[1].social_valuation, rel=1e-4)


# -- corridor_failed ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(("variant", "needle"), [("P4", "Stage-2 corridor QP failed"), ("P5", "joint corridor QP")])
def test_corridor_qp_iteration_limit(tmp_path, variant, needle):
    """PIQP stops at the limit; the IPOPT fallback (same limit) stops too: ``corridor_failed``."""
    outcome = planners.run(COMPACT2, [1.0, 100.0], variant, qp_max_iter=1)
    assert_failed_contract(outcome, S.CORRIDOR_FAILED, tmp_path)
    assert needle in outcome.message and "ipopt after piqp" in outcome.message
    failed = [r for r in outcome.solver_records if not r.success]
    assert failed and all("Maximum_Iterations_Exceeded" in r.return_status for r in failed)


def test_corridor_failure_in_the_environment():
    config = {"scenario": "compact", "n_agents": 2, "variant": "P5", "mechanism_options": {"qp_max_iter": 1}}
    assert_env_survives(config, (1.0, 100.0), S.CORRIDOR_FAILED, COMPACT2)


# -- final_infeasible ----------------------------------------------------------------------------------------
def test_unbounded_mixing_final_reallocation_is_infeasible(tmp_path):
    """The paper's ``mu in [0, 1]``: the reconciled split leaves an agent's fixed start or goal
    outside its corridor. The bounded form (the default) is feasible by construction."""
    outcome = planners.run(COMPACT3, [1.0, 1.0, 1.0], "P4", bounded_mixing=False)
    assert_failed_contract(outcome, S.FINAL_INFEASIBLE, tmp_path)
    assert "final corridor re-solve failed for agent(s)" in outcome.message
    final = [r for r in outcome.solver_records if r.stage == "final"]
    assert any(not r.success for r in final)
    assert planners.run(COMPACT3, [1.0, 1.0, 1.0], "P4").ok


def test_final_infeasible_in_the_environment():
    config = {"scenario": "compact", "n_agents": 3, "mechanism_options": {"bounded_mixing": False}}
    assert_env_survives(config, (1.0, 1.0, 1.0), S.FINAL_INFEASIBLE, COMPACT3)


# -- execution_failed ----------------------------------------------------------------------------------------
def execution_failure_limit() -> int:
    """A QP iteration limit at which compact(2) under P1 with :data:`PER_TERM` allocates (every final
    re-solve succeeds) but agent 0's execution QP fails (PIQP and its IPOPT fallback)."""
    for limit in range(6, 30):
        outcome = planners.run(COMPACT2, PER_TERM, "P1", qp_max_iter=limit)
        if outcome.status is S.EXECUTION_FAILED:
            return limit
    pytest.fail("no QP iteration limit separates the final re-solves from the execution QP")


def test_execution_qp_failure(tmp_path):
    limit = execution_failure_limit()
    outcome = planners.run(COMPACT2, PER_TERM, "P1", qp_max_iter=limit)
    assert_failed_contract(outcome, S.EXECUTION_FAILED, tmp_path)
    assert "execution QP failed for agent(s) [0]" in outcome.message
    # the allocation itself succeeded: its reported costs are kept, the executed trajectories are not
    assert outcome.allocation.ok and np.all(np.isfinite(outcome.reported_cost))
    records = {r.stage: r for r in outcome.solver_records if not r.success}
    assert set(records) == {"execution"}
    assert planners.run(COMPACT2, PER_TERM, "P1").ok  # the default limit


def test_execution_failure_in_the_environment():
    config = {
        "scenario": "compact",
        "n_agents": 2,
        "variant": "P1",
        "report": "per_term",
        "mechanism_options": {"qp_max_iter": execution_failure_limit()},
    }
    assert_env_survives(config, PER_TERM, S.EXECUTION_FAILED, COMPACT2)


# -- pivot_failed ----------------------------------------------------------------------------------------------
@pytest.fixture
def no_order_retries(monkeypatch):
    """A failed leave-one-out run normally retries further passing orders before its pivot fails;
    with none left to try, an iteration limit reaches ``pivot_failed`` again."""
    monkeypatch.setattr(planners.stage1.passing_orders, "RETRY_ORDERS", 0)


def pivot_failure_limit() -> int:
    """A QP iteration limit at which compact(3) under P3 allocates but a leave-one-out pipeline fails."""
    lam = scenarios.nominal_multipliers(3)
    for limit in range(6, 30):
        if planners.run(COMPACT3, lam, "P3", qp_max_iter=limit).status is S.PIVOT_FAILED:
            return limit
    pytest.fail("no QP iteration limit separates the allocation from a leave-one-out run")


def test_pivot_failure_falls_back_to_zero_transfer(no_order_retries):
    limit = pivot_failure_limit()
    lam = scenarios.nominal_multipliers(3)
    outcome = planners.run(COMPACT3, lam, "P3", qp_max_iter=limit)
    assert outcome.status is S.PIVOT_FAILED and "pivot fallback" in outcome.message
    # the allocation and the execution are fine and checked safe
    assert outcome.safe and np.all(np.isfinite(outcome.utility))
    fallback = [i for i, source in enumerate(outcome.pivot_source) if source == "fallback"]
    assert fallback and list(outcome.failed_pivots) == fallback
    reported = outcome.reported_cost
    for i in fallback:  # the pivot is the others' reported cost in y*: a zero transfer
        assert outcome.pivot_cost[i] == pytest.approx(reported.sum() - reported[i], rel=1e-12)
        assert outcome.transfer[i] == pytest.approx(0.0, abs=1e-9 * reported.sum())
    data = outcome.to_dict()
    assert data["status"] == "pivot_failed" and data["failed_pivots"] == fallback
    assert [a["pivot_source"] for a in data["agents"]] == list(outcome.pivot_source)


def _induced_orders_fail(monkeypatch) -> None:
    """Every leave-one-out run from its induced orders fails (its QPs get one iteration each, a
    real solver failure); the runs from the retried orders get the caller's options."""
    transfers = planners.mechanism.transfers
    allocate, retry_orders = transfers.allocate, transfers.retry_orders
    retrying = []

    def allocate_failing_induced(problem, weights, variant, options, cache, **kwargs):
        if retrying:
            retrying.clear()
            return allocate(problem, weights, variant, options, cache, **kwargs)
        return allocate(problem, weights, variant, dataclasses.replace(options, qp_max_iter=1), cache, **kwargs)

    def marking_retry(*args, **kwargs):
        orders = retry_orders(*args, **kwargs)
        retrying.append(bool(orders))
        return orders

    monkeypatch.setattr(transfers, "allocate", allocate_failing_induced)
    monkeypatch.setattr(transfers, "retry_orders", marking_retry)


def test_a_failed_pivot_retries_other_passing_orders(monkeypatch):
    """Where the induced orders' leave-one-out run fails (constructed), the retry from the nearest
    other orders finds a pivot: the agent keeps its transfer instead of silently playing P1."""
    lam = scenarios.nominal_multipliers(3)
    _induced_orders_fail(monkeypatch)
    monkeypatch.setattr(planners.stage1.passing_orders, "RETRY_ORDERS", 0)
    without_retry = planners.run(COMPACT3, lam, "P3")
    failed = without_retry.failed_pivots
    assert without_retry.status is S.PIVOT_FAILED and len(failed) >= 2
    monkeypatch.setattr(planners.stage1.passing_orders, "RETRY_ORDERS", 3)
    outcome = planners.run(COMPACT3, lam, "P3")
    assert outcome.status is S.OK and outcome.failed_pivots == ()
    assert all(outcome.pivot_source[i] == "pipeline" for i in failed)
    # the retried runs are in the records and the calls: one more Stage 1 per retried order
    stage1 = [r for r in outcome.solver_records if r.stage == "stage1"]
    assert len(stage1) > 1 + COMPACT3.n_agents + len(failed)


def test_pivot_failure_is_a_failure_reward_in_the_environment(no_order_retries):
    limit = pivot_failure_limit()
    lam = scenarios.nominal_multipliers(3)
    actions = None
    for mode in ("failure", "fallback"):
        env = aam_vcg_env.parallel_env(
            scenario="compact", n_agents=3, variant="P3", mechanism_options={"qp_max_iter": limit}, pivot_failure=mode
        )
        env.reset(seed=0)
        actions = {a: env.codec.to_action(m) for a, m in zip(env.agents, lam, strict=True)}
        _, rewards, _, _, infos = env.step(actions)
        assert env.last_outcome.status is S.PIVOT_FAILED
        code = planners.status_code(S.PIVOT_FAILED)
        assert all(info["status_code"] == code and info["safe"] is True for info in infos.values())
        got = [rewards[a] for a in env.possible_agents]
        if mode == "fallback":  # today's behaviour on request: the fallback pivot's utilities
            assert got == pytest.approx(env.last_outcome.utility.tolist(), rel=1e-12)
            assert env.cumulative_transfer == pytest.approx(env.last_outcome.transfer)
        else:  # the default: a failed pivot is a failed step
            assert got == pytest.approx((env.config["failure_utility"] * env.scale).tolist(), rel=1e-12)


# -- unsafe ------------------------------------------------------------------------------------------------------
def test_continuous_check_without_inter_sample_corridors_is_unsafe(tmp_path):
    """The paper's sampled-only plan of compact(3) cuts a wall corner between samples: with the
    continuous-time check in the verdict it is ``unsafe``; with the inter-sample corridors (the
    default) it is certified ok."""
    lam = scenarios.nominal_multipliers(3)
    outcome = planners.run(COMPACT3, lam, "P4", **SAMPLED_CHECKED)
    assert outcome.status is S.UNSAFE and not outcome.safe
    assert "continuous-time obstacle clearance" in outcome.message
    # the trajectories and numbers are still reported (so the violation can be inspected) ...
    assert np.all(np.isfinite(outcome.states)) and np.all(np.isfinite(outcome.utility))
    assert outcome.min_obstacle_clearance_continuous < COMPACT3.radius - 1e-3
    data = outcome.to_dict()
    assert data["status"] == "unsafe" and data["safe"] is False and data["continuous_safety"] is True
    # ... and enforcing inter-sample safety (the default) fixes it
    strict = planners.run(COMPACT3, lam, "P4")
    assert strict.ok and strict.safe and strict.safety.continuous


def test_unsafe_in_the_environment():
    """``unsafe`` is a failure for the rewards: every agent gets ``failure_utility * s_i``."""
    config = {"scenario": "compact", "n_agents": 3, "mechanism_options": SAMPLED_CHECKED}
    assert_env_survives(config, scenarios.nominal_multipliers(3), S.UNSAFE, COMPACT3)


# -- overflow is refused up front -----------------------------------------------------------------------------------
def test_multipliers_whose_cost_would_overflow_are_a_validation_error():
    with pytest.raises(planners.ValidationError) as info:
        planners.run(COMPACT2, [1e300, 1.0], "P4")
    assert info.value.field == "multipliers" and "overflow" in info.value.reason
    outcome = planners.run(COMPACT2, [1e200, 1.0], "P2")  # huge but representable: numbers stay finite
    assert outcome.ok and np.all(np.isfinite(outcome.transfer)) and np.all(np.isfinite(outcome.utility))


def test_weights_whose_cost_would_overflow_are_a_validation_error():
    agent = COMPACT2.agents[0]
    with pytest.raises(planners.ValidationError) as info:
        planners.Problem(agents=(planners.AgentSpec(agent.x0, agent.goal, 30, 1e290 * agent.Q, agent.Qf, agent.R),))
    assert info.value.field == "agents[0].Q" and "overflow" in info.value.reason


# -- across every route: nothing unsafe is ok ------------------------------------------------------------------------
def test_no_route_returns_an_unsafe_ok_outcome():
    """Every route's verdict agrees with a safety check written in the tests
    (``conftest.independent_violations``: sampled and exact continuous-time distances and clearances,
    bounds, dynamics, start and landing; none of :mod:`planners.safety`): an ``ok`` outcome has no
    violation, a failed one is never safe, and the one ``unsafe`` route has a violation the
    independent check finds too (between the samples: a wall corner is cut by the paper's
    sampled-only plan)."""
    runs = [
        (COMPACT2, [1.0, 100.0], "P4", {"stage1_solver": "ipopt", "stage1_max_iter": 2}),
        (tight_tunnel(), [1.0, 1.0], "P4", {}),
        (COMPACT3, [1.0, 1.0, 1.0], "P4", {"bounded_mixing": False}),
        (COMPACT2, [1.0, 100.0], "P5", {"qp_max_iter": 1}),
        (COMPACT3, scenarios.nominal_multipliers(3), "P4", SAMPLED_CHECKED),
        (COMPACT3, scenarios.nominal_multipliers(3), "P4", {}),
        (COMPACT3, scenarios.nominal_multipliers(3), "P4", {"inter_sample_safety": False}),
    ]
    statuses, outcomes = [], []
    for problem, lam, variant, options in runs:
        outcome = planners.run(problem, lam, variant, **options)
        outcomes.append(outcome)
        continuous = bool(options.get("continuous_safety", options.get("inter_sample_safety", True)))
        assert outcome.safety.continuous is continuous
        violations = independent_violations(problem, outcome.states, outcome.controls, continuous)
        assert outcome.safe == (not violations), (options, violations, outcome.safety.violations)
        if outcome.status in (S.OK, S.PIVOT_FAILED):
            assert violations == [], (options, violations)
        statuses.append(outcome.status)
    assert statuses == [S.STAGE1_FAILED, S.STAGE1_FAILED, S.FINAL_INFEASIBLE, S.CORRIDOR_FAILED, S.UNSAFE, S.OK, S.OK]
    # the unsafe plan is the sampled-only plan with the continuous check in the verdict: sampled ok ...
    sampled = outcomes[-1]
    assert independent_violations(COMPACT3, sampled.states, sampled.controls) == []
    # ... and the independent check sees it cut the wall between the samples
    cut = independent_violations(COMPACT3, sampled.states, sampled.controls, continuous=True)
    assert cut and all("obstacle between the samples" in v for v in cut), cut
    # the two continuous-time computations (roots of the quartic here, bisection in planners.safety) agree
    pos, vel = sampled.states[:, :, :2], sampled.states[:, :, 2:]
    clearance = min(
        continuous_distance(pos[i] - np.asarray(o.center), vel[i], sampled.controls[i], COMPACT3.dynamics.dt) - o.radius
        for i in range(COMPACT3.n_agents)
        for o in COMPACT3.obstacles
    )
    assert clearance == pytest.approx(sampled.min_obstacle_clearance_continuous, abs=1e-9)
