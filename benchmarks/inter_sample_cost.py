"""What the default ``inter_sample_safety=True`` costs against the paper's sampled-only option: the
table of docs/reliability.md ("What the default costs, and what the sampled-only option saves").

    python benchmarks/inter_sample_cost.py [--variant P4] [--seeds 0,1,2,3,4]

For ``paper-nominal`` and the Monte Carlo protocol's draws (a sampled scenario and its x100
misreporter, :func:`aam_vcg_env.studies.tasks.montecarlo_case`), with the protocol's reports and with
everyone truthful, it runs the variant with the sampled-only option (``inter_sample_safety=False``)
and with the default and prints the social valuation ``V = -sum_i J_i(true)`` of both, the cost
``V(sampled-only) - V(default)``, the change of the reported social cost, the Stage-1 solver that
produced each plan, and the continuous-time margins (separation / obstacle clearance, metres).
"""

from __future__ import annotations

import argparse

import planners
from aam_vcg_env import scenarios
from aam_vcg_env.studies.tasks import montecarlo_case


def cases(seeds: list[int]):
    """``(name, problem, protocol multipliers)``: the nominal case, then one Monte Carlo draw per seed."""
    yield "paper-nominal", scenarios.get("paper-nominal"), scenarios.nominal_multipliers()
    for seed in seeds:
        problem, liar = montecarlo_case(seed)
        lam = [1.0] * problem.n_agents
        lam[liar] = scenarios.NOMINAL_MISREPORT
        yield f"montecarlo seed {seed}", problem, lam


def stage1_solver(outcome: planners.Outcome) -> str:
    """Which solver produced the allocation's Stage 1 (SCP, or IPOPT after an SCP failure)."""
    status = next(r.return_status for r in outcome.solver_records if r.stage == "stage1")
    return "IPOPT" if status.startswith("ipopt") or status == "Solve_Succeeded" else "SCP"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variant", default="P4")
    parser.add_argument("--seeds", default="0,1,2,3,4")
    args = parser.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",") if s]
    print(
        "| case | reports | -V sampled-only | -V inter-sample (default) | cost in V | reported social cost "
        "| Stage 1 | margins |"
    )
    print("| --- | --- | ---: | ---: | ---: | ---: | --- | --- |")
    for profile in ("protocol", "truthful"):
        for name, problem, lam in cases(seeds):
            lam = lam if profile == "protocol" else [1.0] * problem.n_agents
            sampled = planners.run(problem, lam, args.variant, inter_sample_safety=False)
            default = planners.run(problem, lam, args.variant)
            if not (sampled.ok and default.ok):
                print(f"| {name} | {profile} | {sampled.status.value} | {default.status.value} | | | | |")
                continue
            cost = sampled.social_valuation - default.social_valuation
            reported = default.reported_cost.sum() / sampled.reported_cost.sum() - 1
            margins = " -> ".join(
                f"{o.min_separation_continuous:.3f} / {o.min_obstacle_clearance_continuous:.3f}"
                for o in (sampled, default)
            )
            print(
                f"| {name} | {profile} | {-sampled.social_valuation:,.0f} | {-default.social_valuation:,.0f} "
                f"| {cost:+,.0f} ({cost / abs(sampled.social_valuation):+.4%}) | {reported:+.4%} "
                f"| {stage1_solver(sampled)} / {stage1_solver(default)} | {margins} |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
