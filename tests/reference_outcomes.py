"""The reference outcomes of the regression test (``tests/planners/test_reference_outcomes.py``).

Each case is one mechanism run with the default options; its outcome JSON (without timings) is
stored in ``tests/data/references/<case>.json`` with the commit and the software versions it was
made with. ``tests/data/references/tolerances.json`` holds how far each number of each case may
differ from its reference: the largest difference measured across numerical set-ups that differ as
machines do (``benchmarks/cross_machine.py``) times :data:`SAFETY_FACTOR`, at least :data:`FLOORS`.

A change meant to move the numbers regenerates the references (on any machine; the tolerances stay)::

    .venv/bin/python tests/regenerate_references.py

and, after a new cross-machine measurement, the tolerances with them::

    .venv/bin/python benchmarks/cross_machine.py --json /tmp/cross-machine.json
    .venv/bin/python tests/regenerate_references.py --spread /tmp/cross-machine.json
"""

from __future__ import annotations

import json
import math
import os
import platform
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / "data" / "references"
TOLERANCES = DATA / "tolerances.json"
COMMAND = "python tests/regenerate_references.py"

#: the cases: ``(scenario, Monte Carlo seed or None, variant)``; every one is a run the suite makes
#: anyway (the nominal case under every variant, the slow sweep's Monte Carlo draws), so comparing
#: them costs no solver time
CASES = {
    **{f"nominal-{v}": ("paper-nominal", None, v) for v in ("P1", "P2", "P3", "P4", "P5", "P6")},
    **{f"montecarlo-{seed}-{v}": ("paper-montecarlo", seed, v) for seed in (1, 2) for v in ("P4", "P6")},
}
#: the differences compared (``planners.outcome.outcome_differences``): costs, transfers and
#: utilities relative to ``|V|``, positions and safety margins in metres
QUANTITIES = ("valuation", "true_cost", "reported_cost", "pivot_cost", "transfer", "utility", "position", "margin")
#: a tolerance is the measured spread times this factor ...
SAFETY_FACTOR = 10.0
#: ... and at least this: 1e-6 of |V| (ten times the SCP's relative stopping rule), 1 cm, 0.1 mm
FLOORS = {**{q: 1e-6 for q in QUANTITIES[:6]}, "position": 1e-2, "margin": 1e-4}
#: the scenario is input, not a solver result: its numbers agree to rounding
SCENARIO_TOLERANCE = 1e-12
#: ``AAM_VCG_EXACT_REFERENCES=1``: compare bit for bit instead (a restructuring on the machine and
#: versions the references were made with must keep every number)
EXACT = os.environ.get("AAM_VCG_EXACT_REFERENCES", "") not in ("", "0")


def case_inputs(case: str):
    """``(problem, multipliers, variant)`` of ``case``: the nominal case with the paper's misreport, or
    the Monte Carlo protocol's draw with its x100 misreporter."""
    from planners import scenarios

    name, seed, variant = CASES[case]
    if seed is None:
        return scenarios.get(name), scenarios.nominal_multipliers(), variant
    problem, liar = scenarios.montecarlo_case(seed)
    lam = [1.0] * problem.n_agents
    lam[liar] = scenarios.NOMINAL_MISREPORT
    return problem, lam, variant


def path_of(case: str) -> Path:
    return DATA / f"{case}.json"


def _shown(path: Path) -> str:
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def load(case: str) -> dict:
    """The stored reference of ``case``; a missing file is an error naming the command that makes it."""
    path = path_of(case)
    if not path.is_file():
        raise FileNotFoundError(f"no reference outcome {_shown(path)}: make it with `{COMMAND}`")
    return json.loads(path.read_text())


def load_tolerances() -> dict:
    if not TOLERANCES.is_file():
        raise FileNotFoundError(f"no {_shown(TOLERANCES)}: make it with `{COMMAND} --spread FILE`")
    return json.loads(TOLERANCES.read_text())


def round_up(value: float) -> float:
    """``value`` rounded up to one significant digit (``3.2e-5`` -> ``4e-5``)."""
    if value <= 0:
        return 0.0
    exponent = math.floor(math.log10(value))
    return float(f"{math.ceil(value / 10.0**exponent - 1e-9)}e{exponent}")


def tolerances_from(measurement: dict, measurement_name: str) -> dict:
    """The tolerances of every case from a ``benchmarks/cross_machine.py`` measurement: per case and
    quantity the largest difference over its set-ups times :data:`SAFETY_FACTOR`, at least
    :data:`FLOORS`; ``not_exact`` the outcome fields that differed in some set-up (e.g. the winning
    passing order of a near tie)."""
    cases = {}
    for case in CASES:
        rows = [row for row in measurement["differences"] if row["case"] == case]
        if not rows:
            raise SystemExit(f"{measurement_name} has no case {case!r}")
        limits = {q: round_up(max(FLOORS[q], SAFETY_FACTOR * max(row[q] for row in rows))) for q in QUANTITIES}
        measured = {q: max(row[q] for row in rows) for q in QUANTITIES}
        not_exact = sorted({field for row in rows for field in row["exact"]})
        cases[case] = {"limits": limits, "measured": measured, "not_exact": not_exact}
    return {
        "measurement": measurement_name,
        "setups": sorted({row["setup"] for row in measurement["differences"]}),
        "safety_factor": SAFETY_FACTOR,
        "floors": FLOORS,
        "cases": cases,
    }


def made_with() -> dict:
    """The commit, CPU and software a reference is made with."""
    from planners.outcome import software_versions

    out = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
        cpu = next((line.split(":", 1)[1].strip() for line in lines if line.startswith("model name")), None)
    except OSError:
        cpu = None
    return {"commit": out.stdout.strip() or None, "cpu": cpu or platform.processor() or None, **software_versions()}
