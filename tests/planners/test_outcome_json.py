"""The outcome JSON (``"schema": "aam-vcg/outcome/1"``, docs/design.md#public-surface): checkable from the file alone.

Costs are recomputed from ``executed`` and ``scenario`` with ``conftest.quadratic_cost`` (explicit
loops, independent of ``planners.cost``).

Over 350 lines: the file's layout, its identities for every status and the corruptions the checker
must report are one subject (the outcome file), kept together.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
from conftest import quadratic_cost

import planners
from planners import scenarios

TOP_LEVEL_KEYS = {
    "schema",
    "scenario",
    "variant",
    "multipliers",
    "agents",
    "executed",
    "social_valuation",
    "min_separation",
    "min_obstacle_clearance",
    "safe",
    "central_calls",
    "status",
    "timings",
}
SCENARIO_KEYS = {"dt", "radius", "v_max", "u_max", "obstacles", "agents"}
SCENARIO_AGENT_KEYS = {"x0", "goal", "landing_step", "Q", "Qf", "R"}
AGENT_KEYS = {"true_cost", "reported_cost", "pivot_cost", "transfer", "utility"}


def _reject_constant(name: str):
    raise ValueError(f"non-standard JSON constant {name}")


def load_strict(path: Path) -> dict:
    """``json.load`` that refuses ``NaN`` / ``Infinity`` (not JSON by RFC 8259)."""
    return json.loads(Path(path).read_text(), parse_constant=_reject_constant)


def saved(outcome: planners.Outcome, tmp_path: Path, name: str = "outcome.json", **kw) -> dict:
    path = outcome.save_json(tmp_path / name, **kw)
    assert path == tmp_path / name and path.is_file()
    with open(path) as fh:
        return json.load(fh)


def recompute_from_file(data: dict) -> dict:
    """Every derived number of an ok outcome, from the file's own fields only."""
    scenario, agents = data["scenario"], data["agents"]
    states = np.array(data["executed"]["states"], dtype=float)
    controls = np.array(data["executed"]["controls"], dtype=float)
    true_cost = np.array(
        [
            quadratic_cost(states[i], controls[i], spec["goal"], spec["Q"], spec["Qf"], spec["R"])
            for i, spec in enumerate(scenario["agents"])
        ]
    )
    reported = np.array([a["reported_cost"] for a in agents], dtype=float)
    pivot = np.array([np.nan if a["pivot_cost"] is None else a["pivot_cost"] for a in agents])
    transfer = np.where(np.isnan(pivot), 0.0, reported.sum() - reported - pivot)
    n = states.shape[0]
    pos = states[..., :2]
    separation = min(float(np.linalg.norm(pos[i] - pos[j], axis=-1).min()) for i in range(n) for j in range(i + 1, n))
    clearance = min(
        float((np.linalg.norm(pos[i] - np.array(o["center"]), axis=-1) - o["radius"]).min())
        for i in range(n)
        for o in scenario["obstacles"]
    )
    return {
        "true_cost": true_cost,
        "transfer": transfer,
        "utility": -true_cost - transfer,
        "social_valuation": -true_cost.sum(),
        "min_separation": separation,
        "min_obstacle_clearance": clearance,
    }


def infeasible_problem() -> planners.Problem:
    """Valid input, infeasible dynamics: 10.5 m in 1 s from rest needs v_max = 10.5 m/s from step 0."""
    agent = planners.AgentSpec(
        x0=[0.0, 0.0, 0.0, 0.0], goal=[10.5, 0.0, 0.0, 0.0], landing_step=10, Q=np.eye(4), Qf=np.eye(4), R=np.eye(2)
    )
    return planners.Problem(agents=(agent,), name="infeasible")


# -- schema and layout -----------------------------------------------------------------------------------
def test_schema_and_keys(compact_run, tmp_path):
    outcome = compact_run("P4")
    data = saved(outcome, tmp_path)
    assert data["schema"] == "aam-vcg/outcome/1" == planners.SCHEMA
    assert TOP_LEVEL_KEYS <= set(data)
    assert SCENARIO_KEYS <= set(data["scenario"])
    assert all(SCENARIO_AGENT_KEYS <= set(a) for a in data["scenario"]["agents"])
    assert all(AGENT_KEYS <= set(a) for a in data["agents"])
    assert all(set(o) >= {"center", "radius"} for o in data["scenario"]["obstacles"])
    assert data["variant"] == "P4"
    assert data["multipliers"] == [1.0, 100.0]
    assert data["status"] == "ok" and data["safe"] is True
    assert data["central_calls"] == 10 and isinstance(data["central_calls"], int)
    n, T = outcome.n_agents, outcome.problem.horizon
    assert np.array(data["executed"]["states"]).shape == (n, T + 1, 4)
    assert np.array(data["executed"]["controls"]).shape == (n, T, 2)
    assert "total_s" in data["timings"]


def test_file_numbers_equal_outcome(compact_run, tmp_path):
    """JSON floats round-trip exactly: the file holds the outcome's numbers bit for bit."""
    outcome = compact_run("P4")
    data = saved(outcome, tmp_path)
    for field in AGENT_KEYS:
        np.testing.assert_array_equal([a[field] for a in data["agents"]], getattr(outcome, field))
    np.testing.assert_array_equal(data["executed"]["states"], outcome.states)
    np.testing.assert_array_equal(data["executed"]["controls"], outcome.controls)
    assert data["social_valuation"] == outcome.social_valuation
    assert data["min_separation"] == outcome.min_separation


@pytest.mark.parametrize("variant", planners.VARIANTS)
def test_identities_recomputed_from_file_alone(compact_run, tmp_path, variant):
    data = saved(compact_run(variant), tmp_path)
    assert data["status"] == "ok", data["message"]
    expected = recompute_from_file(data)
    agents = data["agents"]
    scale = max(abs(a["reported_cost"]) for a in agents)
    np.testing.assert_allclose([a["true_cost"] for a in agents], expected["true_cost"], rtol=1e-10)
    np.testing.assert_allclose([a["transfer"] for a in agents], expected["transfer"], atol=1e-10 * scale)
    np.testing.assert_allclose([a["utility"] for a in agents], expected["utility"], atol=1e-10 * scale)
    assert data["social_valuation"] == pytest.approx(expected["social_valuation"], rel=1e-10)
    assert data["min_separation"] == pytest.approx(expected["min_separation"], abs=1e-12)
    assert data["min_obstacle_clearance"] == pytest.approx(expected["min_obstacle_clearance"], abs=1e-12)
    # scalar reports: the reported cost is the multiplier times the executed true cost
    np.testing.assert_allclose(
        [a["reported_cost"] for a in agents], np.array(data["multipliers"]) * expected["true_cost"], rtol=1e-6
    )
    assert planners.check_outcome_identities(data) == []


def test_nominal_identities_from_file(nominal_run, tmp_path):
    data = saved(nominal_run("P4"), tmp_path)
    expected = recompute_from_file(data)
    np.testing.assert_allclose([a["true_cost"] for a in data["agents"]], expected["true_cost"], rtol=1e-10)
    np.testing.assert_allclose([a["transfer"] for a in data["agents"]], expected["transfer"], rtol=1e-8)
    assert data["multipliers"] == [1.0, 1.0, 100.0]
    assert data["central_calls"] == 17
    assert planners.check_outcome_identities(data) == []


def test_p1_pivot_is_null(compact_run, tmp_path):
    data = saved(compact_run("P1"), tmp_path)
    assert all(a["pivot_cost"] is None for a in data["agents"])
    assert all(a["transfer"] == 0.0 for a in data["agents"])
    assert planners.check_outcome_identities(data) == []


def test_mixing_block(compact_run, tmp_path):
    """Corridor variants store the reconciled split mu* (consistent); P2 has no corridors."""
    data = saved(compact_run("P4"), tmp_path)
    mixing = np.array(data["mixing"])
    n, T = 2, compact_run("P4").problem.horizon
    assert mixing.shape == (n, n, T + 1)
    np.testing.assert_allclose(mixing[0, 1] + mixing[1, 0], 1.0, atol=1e-12)
    assert "mixing" not in saved(compact_run("P2"), tmp_path, "p2.json")


def test_per_term_multipliers(compact_run, tmp_path):
    lam = [[1.0, 1.0], [2.0, 0.5]]
    data = saved(compact_run("P4", lam), tmp_path)
    assert data["status"] == "ok", data["message"]
    assert data["multipliers"] == lam
    assert planners.check_outcome_identities(data) == []


def test_without_timings(compact_run, tmp_path):
    data = saved(compact_run("P4"), tmp_path, include_timings=False)
    assert data["timings"] == {}
    assert planners.check_outcome_identities(data) == []


@pytest.mark.parametrize(
    "path, delta, needle",
    [
        (("agents", 0, "transfer"), 1.0, "transfer"),
        (("agents", 1, "true_cost"), 1.0, "true_cost"),
        (("agents", 0, "utility"), -5.0, "utility"),
        (("social_valuation",), 3.0, "social_valuation"),
    ],
)
def test_identity_checker_detects_tampering(compact_run, tmp_path, path, delta, needle):
    data = saved(compact_run("P4"), tmp_path)
    tampered = copy.deepcopy(data)
    target = tampered
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] += delta
    problems = planners.check_outcome_identities(tampered)
    assert problems and any(needle in p for p in problems), problems


def test_identity_checker_detects_wrong_schema(compact_run, tmp_path):
    data = saved(compact_run("P4"), tmp_path)
    data["schema"] = "aam-vcg/outcome/0"
    assert any("schema" in p for p in planners.check_outcome_identities(data))


# -- failed outcomes: NaN becomes null -------------------------------------------------------------------
def test_failed_outcome_writes_nulls(tmp_path):
    outcome = planners.run(infeasible_problem(), [1.0], "P4")
    assert outcome.status is planners.Status.STAGE1_FAILED
    assert outcome.message and not outcome.safe
    path = outcome.save_json(tmp_path / "failed.json")
    data = load_strict(path)  # no NaN tokens in the file
    assert data["status"] == "stage1_failed" and data["safe"] is False
    assert data["social_valuation"] is None and data["min_separation"] is None
    for agent in data["agents"]:
        assert all(agent[k] is None for k in AGENT_KEYS)
    states = data["executed"]["states"]
    assert len(states) == 1 and len(states[0]) == 11
    assert all(v is None for step in states[0] for v in step)
    assert planners.check_outcome_identities(data) == []
    rebuilt = planners.problem_from_dict(data["scenario"])
    assert planners.problem_to_dict(rebuilt) == planners.problem_to_dict(infeasible_problem())


def test_final_infeasible_outcome_writes_nulls(tmp_path):
    """The paper's unbounded mixing leaves a compact agent outside its corridor: a status, not a crash.
    (compact-3 with truthful reports; on compact-2 the inter-sample nominal of either Stage-1 solver
    happens to leave every re-solve feasible.)"""
    problem = scenarios.get("compact", n_agents=3)
    outcome = planners.run(problem, [1.0, 1.0, 1.0], "P4", bounded_mixing=False)
    assert outcome.status is planners.Status.FINAL_INFEASIBLE, outcome.status
    data = load_strict(outcome.save_json(tmp_path / "final.json"))
    assert data["status"] == "final_infeasible"
    assert all(a["true_cost"] is None and a["reported_cost"] is None for a in data["agents"])
    assert data["min_obstacle_clearance"] is None
    assert planners.check_outcome_identities(data) == []


def test_ok_outcome_file_is_strict_json(compact_run, tmp_path):
    data = load_strict(compact_run("P4").save_json(tmp_path / "o.json"))
    assert data["status"] == "ok"


def test_outcome_without_obstacles_is_strict_json(small_run, tmp_path):
    outcome = small_run("far", "P4")
    assert outcome.ok
    load_strict(outcome.save_json(tmp_path / "far.json"))


# -- the scenario block round-trips ----------------------------------------------------------------------
def test_scenario_block_round_trips(compact_run, tmp_path):
    outcome = compact_run("P4")
    data = saved(outcome, tmp_path)
    original = planners.problem_to_dict(outcome.problem)
    assert data["scenario"] == json.loads(json.dumps(original))
    rebuilt = planners.problem_from_dict(data["scenario"])
    assert planners.problem_to_dict(rebuilt) == original
    block = tmp_path / "scenario.json"
    block.write_text(json.dumps(data["scenario"]))
    assert planners.problem_to_dict(scenarios.load(block)) == original
    assert planners.problem_to_dict(scenarios.get(str(block))) == original


def test_rerun_from_file_reproduces_outcome(compact_run, tmp_path):
    """The file alone is enough to rebuild the run: same scenario, variant and reports, same numbers."""
    outcome = compact_run("P4")
    data = saved(outcome, tmp_path)
    again = planners.run(planners.problem_from_dict(data["scenario"]), data["multipliers"], data["variant"])
    assert again.status.value == data["status"]
    np.testing.assert_allclose([a["transfer"] for a in data["agents"]], again.transfer, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(data["executed"]["states"], again.states, rtol=1e-12, atol=1e-12)


def test_scenarios_load_reads_outcome_json(compact_run, tmp_path):
    outcome = compact_run("P4")
    path = outcome.save_json(tmp_path / "outcome.json")
    assert planners.problem_to_dict(scenarios.load(path)) == planners.problem_to_dict(outcome.problem)


# -- every status: the identities hold, and a corrupted file of each status is reported ----------------------
def _shift(data: dict, *path_and_delta) -> dict:
    """A deep copy of ``data`` with ``delta`` added to (or, for a non-number, put in place of) each path."""
    data = copy.deepcopy(data)
    for path, delta in path_and_delta:
        target = data
        for key in path[:-1]:
            target = target[key]
        old, number = target[path[-1]], (int, float)
        adds = isinstance(old, number) and isinstance(delta, number) and not isinstance(delta, bool)
        target[path[-1]] = old + delta if adds else delta
    return data


def corruptions(status: str, data: dict) -> dict[str, tuple[dict, str]]:
    """Per status, named corruptions of its file and the word the checker's report must contain."""
    if status in ("ok", "pivot_failed", "unsafe"):
        out = {
            "true cost": (_shift(data, (("agents", 0, "true_cost"), 1.0)), "true_cost"),
            "transfer": (_shift(data, (("agents", 1, "transfer"), 1.0)), "transfer"),
            "a null utility": (_shift(data, (("agents", 0, "utility"), None)), "utility"),
            "the verdict": (_shift(data, (("safe",), status == "unsafe")), "safe"),
        }
        if status == "pivot_failed":
            i = data["failed_pivots"][0]
            # a different pivot with a consistent transfer and utility: only the fallback rule sees it
            moved = [(("agents", i, "pivot_cost"), 5.0), (("agents", i, "transfer"), -5.0)]
            moved.append((("agents", i, "utility"), 5.0))
            out["fallback pivot"] = (_shift(data, *moved), "fallback pivot")
            out["no failed pivot"] = (_shift(data, (("failed_pivots",), [])), "failed_pivots")
        if status == "ok":
            out["a failed pivot in an ok file"] = (_shift(data, (("failed_pivots",), [0])), "failed_pivots")
        return out
    if status == "execution_failed":
        return {
            "a true cost": (_shift(data, (("agents", 0, "true_cost"), 1.0)), "true_cost"),
            "a transfer": (_shift(data, (("agents", 1, "transfer"), 1.0)), "transfer"),
            "a social valuation": (_shift(data, (("social_valuation",), -1.0)), "social_valuation"),
            "called safe": (_shift(data, (("safe",), True)), "safe"),
        }
    return {
        "a social valuation": (_shift(data, (("social_valuation",), -1.0)), "social_valuation"),
        "a utility": (_shift(data, (("agents", 0, "utility"), -1.0)), "utility"),
        "a state": (_shift(data, (("executed", "states", 0, 0, 0), 0.0)), "executed"),
        "called safe": (_shift(data, (("safe",), True)), "safe"),
    }


@pytest.mark.parametrize("status", [s.value for s in planners.Status])
def test_identities_of_every_status_and_a_corrupted_file_of_each(status_outcome, tmp_path, status):
    data = load_strict(status_outcome(status).save_json(tmp_path / f"{status}.json"))
    assert data["status"] == status
    assert planners.check_outcome_identities(data) == []
    for name, (corrupted, needle) in corruptions(status, data).items():
        problems = planners.check_outcome_identities(corrupted)
        assert any(needle in p for p in problems), (name, problems)


def test_pivot_failed_identities_use_the_fallback_pivot(status_outcome):
    """The fallback pivot of a failed leave-one-out run is the others' reported cost in ``y*``."""
    outcome = status_outcome("pivot_failed")
    reported = outcome.reported_cost
    assert outcome.failed_pivots
    for i in outcome.failed_pivots:
        assert outcome.pivot_cost[i] == pytest.approx(reported.sum() - reported[i], rel=1e-12)
        assert outcome.transfer[i] == pytest.approx(0.0, abs=1e-9 * reported.sum())


def test_the_file_records_the_versions_it_was_made_with(compact_run, tmp_path):
    """Beside the numbers, the software whose floating-point paths set their last digits: Python,
    numpy, scipy, CasADi, PIQP, the compiled module PIQP loaded for this CPU and numpy's SIMD targets."""
    import sys
    from importlib import metadata

    data = saved(compact_run("P4"), tmp_path)
    versions = data["versions"]
    assert versions["python"] == ".".join(map(str, sys.version_info[:3]))
    for name in ("numpy", "scipy", "casadi", "piqp"):
        assert versions[name] == metadata.version(name), name
    module = {"avx512": "piqp.piqp_python_avx512", "avx2": "piqp.piqp_python_avx2", "generic": "piqp.piqp_python"}
    assert module[versions["piqp_instruction_set"]] in sys.modules
    assert isinstance(versions["numpy_simd"], list) and versions["machine"]
