"""What ``inter_sample_safety=True`` costs: the table of docs/reliability.md ("What it costs").

    python benchmarks/inter_sample_cost.py [--variant P4] [--seeds 0,1,2,3,4]

For ``paper-nominal`` and the Monte Carlo protocol's draws (a sampled scenario and its x100
misreporter, :func:`aam_vcg_env.studies.tasks.montecarlo_case`), with the protocol's reports and with
everyone truthful, it runs the variant with and without the option and prints the social
valuation ``V = -sum_i J_i(true)`` of both, the cost ``V(default) - V(option)``, the change of the
reported social cost, the Stage-1 solver that produced each plan, and the continuous-time margins
(separation / obstacle clearance, metres).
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
    print("| case | reports | -V default | -V inter-sample | cost in V | reported social cost | Stage 1 | margins |")
    print("| --- | --- | ---: | ---: | ---: | ---: | --- | --- |")
    for profile in ("protocol", "truthful"):
        for name, problem, lam in cases(seeds):
            lam = lam if profile == "protocol" else [1.0] * problem.n_agents
            default = planners.run(problem, lam, args.variant)
            option = planners.run(problem, lam, args.variant, inter_sample_safety=True)
            if not (default.ok and option.ok):
                print(f"| {name} | {profile} | {default.status.value} | {option.status.value} | | | | |")
                continue
            cost = default.social_valuation - option.social_valuation
            reported = option.reported_cost.sum() / default.reported_cost.sum() - 1
            margins = " -> ".join(
                f"{o.min_separation_continuous:.3f} / {o.min_obstacle_clearance_continuous:.3f}"
                for o in (default, option)
            )
            print(
                f"| {name} | {profile} | {-default.social_valuation:,.0f} | {-option.social_valuation:,.0f} "
                f"| {cost:+,.0f} ({cost / abs(default.social_valuation):+.4%}) | {reported:+.4%} "
                f"| {stage1_solver(default)} / {stage1_solver(option)} | {margins} |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
