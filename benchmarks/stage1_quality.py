"""How close the Stage 1 ends to its KKT point: the lifted default against the plain SCP, and IPOPT
on the lifted NLP started at the lifted solution (the reference implementation).

For the allocation and every leave-one-out problem (P4's pipelines: the reported weights, the
documented guess) of each case, it solves Stage 1 with ``stage1_solver="scp"`` and ``"lifted"``
from the same guess and reports ``(lifted - scp) / |scp|`` (negative: the lifted point is lower),
the lifted record's scaled KKT residual and whether it was certified (``converged``) or fell back,
and, with ``--reference``, ``(reference - lifted) / |lifted|`` for IPOPT on the lifted NLP started
at the lifted solution (negative: the reference lowers it).

    python benchmarks/stage1_quality.py --cases nominal,scaling5,draws --reference --json out.json
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time

import numpy as np

import planners
from planners import scenarios
from planners.cache import MechanismCache
from planners.options import MechanismOptions
from planners.problem import reported_weights
from planners.stage1.fine import lifted_reference
from planners.stage1.nlp import CentralShape
from planners.stage1.solve import solve_stage1


def cases(names: list[str]):
    """``(name, problem, multipliers)`` of each case: the last agent (or the Monte Carlo misreporter) x100."""
    for name in names:
        if name == "nominal":
            yield name, scenarios.get("paper-nominal"), scenarios.nominal_multipliers(3)
        elif name.startswith("scaling"):
            n = int(name.removeprefix("scaling"))
            yield name, scenarios.paper_scaling(n), [1.0] * (n - 1) + [100.0]
        elif name == "draws":
            for seed in range(5):
                problem, liar = scenarios.montecarlo_case(seed)
                yield f"draw{seed}", problem, [100.0 if i == liar else 1.0 for i in range(problem.n_agents)]
        else:
            raise SystemExit(f"unknown case {name!r}")


def problems(problem, multipliers):
    """The allocation's Stage-1 problem and each leave-one-out one, with their reported weights."""
    lam = planners.problem.as_report_multipliers(multipliers, problem.n_agents)
    weights = [reported_weights(a, lam[i]) for i, a in enumerate(problem.agents)]
    yield "allocation", problem, weights
    for i in range(problem.n_agents):
        yield f"without {i}", problem.without(i), [w for j, w in enumerate(weights) if j != i]


def kkt_of(status: str) -> float:
    found = re.search(r"KKT ([0-9.e+-]+)", status)
    return float(found.group(1)) if found else float("nan")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", default="nominal,scaling5,draws", help="nominal, scalingN, draws")
    parser.add_argument("--reference", action="store_true", help="also IPOPT on the lifted NLP from the solution")
    parser.add_argument("--json", help="write the rows here")
    args = parser.parse_args(argv)
    cache, rows = MechanismCache(), []
    scp, lifted = MechanismOptions(stage1_solver="scp"), MechanismOptions(stage1_solver="lifted")
    print("| case | problem | SCP | lifted | (lifted - SCP) / \\|SCP\\| | KKT | lifted status | reference |")
    print("| --- | --- | ---: | ---: | ---: | ---: | --- | ---: |")
    for case, problem, multipliers in cases(args.cases.split(",")):
        for which, sub, weights in problems(problem, multipliers):
            started = time.perf_counter()
            a = solve_stage1(sub, weights, scp, cache)
            b = solve_stage1(sub, weights, lifted, cache)
            status = b.record.return_status
            row = {
                "case": case, "problem": which, "scp": a.objective, "lifted": b.objective,
                "relative": (b.objective - a.objective) / abs(a.objective), "kkt": kkt_of(status),
                "converged": status.startswith("converged"), "status": status[:60],
            }  # fmt: skip
            if args.reference:
                shape = CentralShape(sub.n_agents, sub.horizon, len(sub.obstacles), sub.dynamics.dt, inter_sample=True)
                ref, _ = lifted_reference(sub, weights, b.trajectories, shape)
                row["reference"] = (ref - b.objective) / abs(b.objective)
            row["seconds"] = time.perf_counter() - started
            rows.append(row)
            ref = f"{row['reference']:+.1e}" if "reference" in row else "-"
            print(
                f"| {case} | {which} | {a.objective:.6e} | {b.objective:.6e} | {row['relative']:+.1e} | "
                f"{row['kkt']:.1e} | {'converged' if row['converged'] else status[:40]} | {ref} |",
                flush=True,
            )
    worst = max(r["relative"] for r in rows)
    print(f"largest (lifted - SCP) / |SCP|: {worst:+.1e}; not converged: {sum(not r['converged'] for r in rows)}")
    if args.reference:
        print(f"largest lowering by the reference: {min(r['reference'] for r in rows):+.1e}")
    if args.json:
        with open(args.json, "w") as f:
            command = "python benchmarks/stage1_quality.py " + " ".join(argv if argv is not None else sys.argv[1:])
            json.dump({"command": command, "rows": rows}, f, indent=1)
    return 0 if np.isfinite(worst) else 1


if __name__ == "__main__":
    raise SystemExit(main())
