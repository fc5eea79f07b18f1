"""Make the reference outcomes of ``tests/planners/test_reference_outcomes.py`` with the code of this checkout.

    python tests/regenerate_references.py [--cases nominal-P4,...] [--spread CROSS_MACHINE_JSON]

Runs every case of ``tests/reference_outcomes.py`` (``CASES``) in this process and writes its
outcome JSON (without timings) with the commit and versions it was made with into
``tests/data/references/``. For a change that is meant to move the numbers: the diff of those files
shows what moved. ``--spread FILE`` also rewrites ``tolerances.json`` from a measurement of
``benchmarks/cross_machine.py`` (which must cover every case); without it the tolerances stay.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

# this directory is on the path (as pytest puts it) for reference_outcomes, and the checkout before it:
# tests/planners would otherwise shadow the planners package
sys.path[:0] = [str(Path(__file__).resolve().parents[1]), str(Path(__file__).resolve().parent)]

import reference_outcomes as refs  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default=",".join(refs.CASES), help="comma-separated cases (default: all)")
    parser.add_argument("--spread", type=Path, default=None, help="a benchmarks/cross_machine.py JSON")
    args = parser.parse_args(argv)
    cases = [c for c in args.cases.split(",") if c]
    unknown = [c for c in cases if c not in refs.CASES]
    if unknown:
        parser.error(f"--cases: unknown {unknown}; the cases are {sorted(refs.CASES)}")
    import planners

    refs.DATA.mkdir(parents=True, exist_ok=True)
    made_with = refs.made_with()
    for case in cases:
        started = time.perf_counter()
        problem, lam, variant = refs.case_inputs(case)
        outcome = planners.run(problem, lam, variant)
        data = {"case": case, "made_with": made_with, "outcome": outcome.to_dict(include_timings=False)}
        refs.path_of(case).write_text(json.dumps(data, separators=(",", ":"), allow_nan=False) + "\n")
        print(
            f"{case}: {outcome.status.value}, V = {outcome.social_valuation!r} ({time.perf_counter() - started:.1f} s)"
        )
    if args.spread is not None:
        measurement = json.loads(args.spread.read_text())
        path = args.spread.resolve()
        name = str(path.relative_to(refs.ROOT)) if path.is_relative_to(refs.ROOT) else str(path)
        tolerances = refs.tolerances_from(measurement, name)
        refs.TOLERANCES.write_text(json.dumps(tolerances, indent=1) + "\n")
        print(f"tolerances from {name} (x{refs.SAFETY_FACTOR:g}) written to {refs.TOLERANCES}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
