"""P6's time per environment step beside P4's, on one scenario, in one process.

P6 builds its reference range once per scenario (the first step); every later step is convex
QPs only. This times the first step and then ``--repeats`` further steps with varying reports
(the misreporter's multiplier cycles through a grid, so the env's outcome cache never hits),
for P6 and for P4 with the same options, and prints the medians and the ratio.

    python benchmarks/p6_step_time.py --scenario paper-nominal --repeats 5 [--stage1-orders guess] [--sampled-safety]

(any mechanism flag of ``aam-vcg run`` is accepted).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import time

import planners
from aam_vcg_env import scenarios
from aam_vcg_env.cli.mechanism_flags import add_mechanism_flags, mechanism_options

GRID = (1.0, 100.0, 0.3, 3.0, 10.0, 0.1, 30.0, 0.5)


def step_times(problem: planners.Problem, variant: str, repeats: int, **options) -> tuple[float, list[float]]:
    """Seconds of the first run and of ``repeats`` later runs (fresh solver cache)."""
    cache = planners.MechanismCache()
    n = problem.n_agents
    times = []
    for k in range(repeats + 1):
        multipliers = [1.0] * n
        multipliers[k % n] = GRID[k % len(GRID)]
        started = time.perf_counter()
        outcome = planners.run(problem, multipliers, variant, cache=cache, **options)
        times.append(time.perf_counter() - started)
        if not outcome.ok:
            raise SystemExit(f"{variant} {multipliers}: {outcome.status.value} ({outcome.message})")
    return times[0], times[1:]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="paper-nominal")
    parser.add_argument("--agents", type=int, default=None)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", default=None)
    add_mechanism_flags(parser.add_argument_group("mechanism options (default: the planner's)"))
    args = parser.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    problem = scenarios.get(args.scenario, **({} if args.agents is None else {"n_agents": args.agents}))
    options = mechanism_options(args)
    result = {"scenario": args.scenario, "n_agents": problem.n_agents, "options": options}
    for variant in ("P4", "P6"):
        first, later = step_times(problem, variant, args.repeats, **options)
        result[variant] = {"first_s": first, "median_s": statistics.median(later), "runs_s": later}
        print(f"{variant}: first step {first:.2f} s, later steps median {statistics.median(later):.3f} s ({later})")
    ratio = result["P6"]["median_s"] / result["P4"]["median_s"]
    result["ratio_P6_over_P4"] = ratio
    print(f"P6 / P4 per step (after the first): {ratio:.3f}")
    if args.json:
        result["commit"] = commit
        result["date"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
