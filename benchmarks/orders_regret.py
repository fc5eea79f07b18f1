"""Passing-order search and P6 on the Monte Carlo protocol: does a misreport still pay?

For each draw (``studies.tasks.montecarlo_case(seed)``: the scenario and its misreporter at
``lambda = 100``) and each configuration, the misreporter's ``Delta u = u(truth) - u(lie)``, the
social valuations' difference ``delta_V = V(truth) - V(lie)`` and the wall time of the two runs.

    python benchmarks/orders_regret.py --seeds 0,1,2,3,4 --json benchmarks/results/orders-regret-2026-12-16.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import time

import planners
from aam_vcg_env.studies.tasks import montecarlo_case

CONFIGS = {
    "P1 guess": ("P1", "guess"),
    "P4 guess": ("P4", "guess"),
    "P4 all": ("P4", "all"),
    "P6 guess": ("P6", "guess"),
    "P6 all": ("P6", "all"),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default="0,1,2,3,4")
    parser.add_argument("--configs", default=",".join(CONFIGS))
    parser.add_argument("--misreport", type=float, default=100.0)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    # the commit of the code this process imports (taken now: HEAD may move while it runs)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    rows = []
    for seed in (int(s) for s in args.seeds.split(",")):
        problem, liar = montecarlo_case(seed)
        lie = [1.0] * problem.n_agents
        lie[liar] = args.misreport
        for name in args.configs.split(","):
            variant, orders = CONFIGS[name]
            started = time.perf_counter()
            truth_run = planners.run(problem, [1.0] * problem.n_agents, variant, stage1_orders=orders)
            lie_run = planners.run(problem, lie, variant, stage1_orders=orders)
            seconds = time.perf_counter() - started
            delta_u = float(truth_run.utility[liar] - lie_run.utility[liar])
            row = {
                "seed": seed,
                "config": name,
                "misreporter": liar,
                "delta_u": delta_u,
                "delta_u_rel": delta_u / abs(float(truth_run.utility[liar])),
                "delta_V": float(truth_run.social_valuation - lie_run.social_valuation),
                "V_truth": float(truth_run.social_valuation),
                "status": f"{truth_run.status.value}/{lie_run.status.value}",
                "order_truth": truth_run.allocation.stage1_order,
                "order_lie": lie_run.allocation.stage1_order,
                "seconds": seconds,
            }
            rows.append(row)
            print(
                f"seed {seed} {name:9s} Delta u {delta_u:12.5g} ({row['delta_u_rel']:9.2e})  "
                f"delta_V {row['delta_V']:12.5g}  V {row['V_truth']:.8e}  {row['status']}  {seconds:6.1f} s",
                flush=True,
            )
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"commit": commit, "date": time.strftime("%Y-%m-%d"), "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
