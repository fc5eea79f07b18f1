"""Re-run a sample of a finished study's rows with the code imported now and compare.

    python benchmarks/verify_study_rows.py results/montecarlo/montecarlo.parquet --seeds 0,4,13

For each selected task (one mechanism run: scenario, variant, report profile) it prints the
largest absolute change of the agents' utilities and transfers and of the social valuation
against the stored rows, and that change relative to the task's ``|V|`` (the size of the
numbers), so a study run at one commit can be checked against another.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pandas as pd

import planners
from aam_vcg_env.studies.tasks import Task


def largest_change(new, old) -> float:
    """``max |new - old|`` over the entries (the NaN pivots of P1 compare equal)."""
    new, old = np.asarray(new, dtype=float), np.asarray(old, dtype=float)
    diff = np.where(np.isnan(new) & np.isnan(old), 0.0, np.abs(new - old))
    return float(np.nanmax(diff)) if diff.size else 0.0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("table", help="a study's tidy Parquet table")
    parser.add_argument("--seeds", default="0", help="comma-separated scenario seeds to re-run")
    parser.add_argument("--variants", default="P1,P4", help="comma-separated variants to re-run")
    args = parser.parse_args(argv)
    rows = pd.read_parquet(args.table)
    seeds = [int(s) for s in args.seeds.split(",")]
    variants = args.variants.split(",")
    chosen = rows[rows["seed"].isin(seeds) & rows["variant"].isin(variants)]
    print(f"planners from {planners.__file__}")
    worst = 0.0
    for _, task_rows in chosen.groupby("task_key", sort=False):
        task_rows = task_rows.sort_values("agent")
        started = time.perf_counter()
        outcome = Task.from_row(task_rows.iloc[0]).run()
        scale = abs(float(task_rows["social_valuation"].iloc[0]))  # |V|: the size of the numbers
        utility = largest_change(outcome.utility, task_rows["utility"])
        transfer = largest_change(outcome.transfer, task_rows["transfer"])
        valuation = largest_change([outcome.social_valuation], task_rows["social_valuation"].iloc[:1])
        change = max(utility, transfer, valuation) / scale
        worst = max(worst, change)
        first = task_rows.iloc[0]
        print(
            f"seed {first['seed']} {first['variant']} {first['profile']:<9} {outcome.status.value:<6} "
            f"|change| utility {utility:.3g} transfer {transfer:.3g} V {valuation:.3g} "
            f"(x |V| {change:.1e}, {time.perf_counter() - started:.1f} s)",
            flush=True,
        )
    print(f"{chosen['task_key'].nunique()} tasks, largest change {worst:.1e} of |V|")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
