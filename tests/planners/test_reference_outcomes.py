"""Regression against stored reference outcomes, with tolerances measured across machines.

Every case of ``tests/reference_outcomes.py`` (the nominal case with the paper's misreport under
every variant, Monte Carlo draws 1 and 2 with their x100 misreporter under P4 and P6) is compared
with its outcome JSON in ``tests/data/references/`` (:func:`planners.outcome.outcome_differences`):

- exactly: what was run, the status, the safety verdict, the central calls, the winning passing
  order, the failed pivots and the pivot sources, except a field the cross-machine measurement saw
  change for that case (``not_exact`` in ``tolerances.json``: the nominal P6's winning order);
- within the case's tolerance: the social valuation and each agent's costs, pivot cost, transfer
  and utility relative to ``|V|``, the executed positions and the safety margins in metres. A
  tolerance is ten times the largest difference measured between this machine's numbers and those
  of emulated other machines (``benchmarks/cross_machine.py``: PIQP's AVX2 and generic modules,
  numpy without its AVX-512 or any SIMD kernels), at least 1e-6 of ``|V|``, 1 cm and 0.1 mm.

A missing reference or tolerance fails. ``AAM_VCG_EXACT_REFERENCES=1`` compares bit for bit (for a
restructuring checked on the machine and versions the references were made with, which
``made_with`` in each file names). To move the numbers on purpose: ``python tests/regenerate_references.py``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import reference_outcomes as refs

import planners
from planners.outcome import EXACT_FIELDS, outcome_differences


@pytest.fixture(scope="module")
def tolerances() -> dict:
    return refs.load_tolerances()


def current(case: str, nominal_run, montecarlo_run) -> planners.Outcome:
    """The case's run from the session's caches (every case is a run other tests make too)."""
    name, seed, variant = refs.CASES[case]
    return nominal_run(variant) if seed is None else montecarlo_run(seed, variant)


@pytest.mark.parametrize("case", list(refs.CASES))
def test_the_outcome_agrees_with_its_reference(case, tolerances, nominal_run, montecarlo_run):
    try:
        reference = refs.load(case)
    except FileNotFoundError as exc:
        pytest.fail(str(exc))
    assert case in tolerances["cases"], f"no tolerance for {case}: `{refs.COMMAND} --spread FILE`"
    outcome = current(case, nominal_run, montecarlo_run)
    problem, lam, variant = refs.case_inputs(case)
    assert outcome.variant == variant and planners.problem_to_dict(outcome.problem) == planners.problem_to_dict(problem)
    data = json.loads(json.dumps(outcome.to_dict(include_timings=False)))
    diff = outcome_differences(reference["outcome"], data)
    tolerance = tolerances["cases"][case]
    if refs.EXACT:  # bit for bit: nothing may differ
        limits, not_exact, scenario_limit = dict.fromkeys(refs.QUANTITIES, 0.0), [], 0.0
    else:
        limits, not_exact, scenario_limit = tolerance["limits"], tolerance["not_exact"], refs.SCENARIO_TOLERANCE
    assert [f for f in diff["exact"] if f not in not_exact] == [], (diff["exact"], not_exact)
    assert diff["scenario"] <= scenario_limit, diff["scenario"]
    beyond = {q: (diff[q], limits[q]) for q in refs.QUANTITIES if not diff[q] <= limits[q]}
    assert not beyond, f"{case}: (difference, tolerance) beyond tolerance: {beyond}"


def test_every_case_has_its_reference_and_tolerance_and_nothing_else(tolerances):
    """The data directory holds exactly the cases' files; the tolerances were derived as stated."""
    stored = {p.stem for p in refs.DATA.glob("*.json")} - {"tolerances"}
    assert stored == set(refs.CASES)
    assert set(tolerances["cases"]) == set(refs.CASES)
    assert tolerances["safety_factor"] == refs.SAFETY_FACTOR and tolerances["floors"] == refs.FLOORS
    for case, tolerance in tolerances["cases"].items():
        for q in refs.QUANTITIES:
            expected = refs.round_up(max(refs.FLOORS[q], refs.SAFETY_FACTOR * tolerance["measured"][q]))
            assert tolerance["limits"][q] == pytest.approx(expected, rel=1e-12), (case, q)
        assert set(tolerance["not_exact"]) <= {*EXACT_FIELDS, "pivot_source", "scenario"}
    for case in refs.CASES:  # each reference is an outcome file whose own identities hold
        outcome = refs.load(case)["outcome"]
        assert planners.check_outcome_identities(outcome) == [], case


def test_a_missing_reference_names_the_command_that_makes_it(monkeypatch, tmp_path):
    monkeypatch.setattr(refs, "DATA", tmp_path)
    with pytest.raises(FileNotFoundError, match="regenerate_references"):
        refs.load("nominal-P4")


def test_the_comparison_sees_each_kind_of_difference(nominal_run):
    """:func:`outcome_differences` against the stored nominal P4: a moved position (metres), a changed
    transfer (of ``|V|``), another status, another passing order."""
    reference = refs.load("nominal-P4")["outcome"]
    assert outcome_differences(reference, reference)["exact"] == []
    changed = json.loads(json.dumps(reference))
    changed["executed"]["states"][1][40][0] += 0.25
    changed["agents"][2]["transfer"] += 1e-3 * abs(reference["social_valuation"])
    changed["status"], changed["stage1_order"] = "unsafe", [2, 1, 0]
    diff = outcome_differences(reference, changed)
    assert diff["exact"] == ["status", "stage1_order"]
    assert diff["position"] == pytest.approx(0.25) and diff["velocity"] == 0.0
    assert diff["transfer"] == pytest.approx(1e-3) and diff["utility"] == 0.0 and diff["valuation"] == 0.0
    changed["social_valuation"] = None  # a number against null is as far as it gets
    assert outcome_differences(reference, changed)["valuation"] == np.inf
