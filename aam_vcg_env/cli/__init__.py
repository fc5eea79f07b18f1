"""The ``aam-vcg`` command line.

    aam-vcg run [--scenario NAME|FILE] [--variant P4] [--multipliers 1,1,100] [--json FILE] [--plots DIR]
    aam-vcg bench [--agents 3,5] [--repeats 3] [--json FILE]
    aam-vcg sweep [--scenario S] [--variants P1,P4] [--agent I] [--multipliers LOGSPACE(-2,2,9)] [--out DIR]
    aam-vcg montecarlo [--runs 70] [--seed 0] [--variants P1,P2,P3,P4,P5] [--workers N] [--out DIR]
    aam-vcg probe [--scenarios 5] [--variants P4] [--out DIR]
    aam-vcg report [RESULTS_DIR]
    aam-vcg stream-run [--stream paper-stream] [--aircraft 12] [--period 4] [--gif F]   (streams: cli/stream.py)
    aam-vcg stream [--stream paper-stream] [--variants P4,P6] [--out DIR]

With no options ``aam-vcg run`` runs the paper's nominal case (agent 2, the paper's agent 3, misreports x100, P4)
and writes ``results/outcome.json`` and the figures into ``results/``. Bad input ends with one
readable line on stderr and exit status 2. The study commands (:mod:`aam_vcg_env.studies`,
``docs/studies.md``) write into a results directory and resume from its store.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import planners
from aam_vcg_env.cli.mechanism_flags import add_mechanism_flags, mechanism_options, parse_orders, parse_variants  # noqa: F401
from aam_vcg_env.rendering.text import outcome_summary, outcome_table
from planners import scenarios

DEFAULT_RESULTS = Path("results")


def parse_multipliers(text: str) -> list:
    """``"1,1,100"`` -> ``[1.0, 1.0, 100.0]``; ``"1,2:0.5,1"`` gives agent 1 (0-based)
    ``(lambda_Q, lambda_R) = (2, 0.5)``."""
    values = []
    for item in text.split(","):
        item = item.strip()
        try:
            if ":" in item:
                q, r = item.split(":")
                values.append((float(q), float(r)))
            else:
                values.append(float(item))
        except ValueError:
            raise planners.ValidationError("multipliers", f"cannot read {item!r} as a number") from None
    if any(isinstance(v, tuple) for v in values):
        values = [v if isinstance(v, tuple) else (v, v) for v in values]
    return values


def _run(args: argparse.Namespace) -> int:
    problem = scenarios.get(args.scenario, **({} if args.agents is None else {"n_agents": args.agents}))
    if args.corridor_agent is not None and not 0 <= args.corridor_agent < problem.n_agents:
        raise planners.ValidationError(
            "corridor_agent", f"must be a 0-based agent index below {problem.n_agents}, got {args.corridor_agent}"
        )
    if args.multipliers is None:
        multipliers = scenarios.nominal_multipliers(problem.n_agents)
    else:
        multipliers = parse_multipliers(args.multipliers)
    outcome = planners.run(problem, multipliers, args.variant, **mechanism_options(args))
    print(outcome_table(outcome))
    print(outcome_summary(outcome))
    defaults = args.json is None and args.plots is None
    json_path = Path(args.json) if args.json else (DEFAULT_RESULTS / "outcome.json" if defaults else None)
    plots_dir = Path(args.plots) if args.plots else (DEFAULT_RESULTS if defaults else None)
    if json_path is not None:
        outcome.save_json(json_path)
        print(f"outcome JSON: {json_path}")
    if plots_dir is not None:
        from aam_vcg_env.rendering.figures import save_outcome_figures

        for path in save_outcome_figures(outcome, plots_dir, agent=args.corridor_agent):
            print(f"figure: {path}")
    return 0 if outcome.ok else 1


def parse_int_list(text: str, field: str) -> list[int]:
    """``"2,3,5"`` -> ``[2, 3, 5]`` (a ValidationError naming ``field`` otherwise)."""
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise planners.ValidationError(field, f"expected integers separated by commas, got {text!r}") from None
    if not values:
        raise planners.ValidationError(field, "empty list")
    return values


def _bench(args: argparse.Namespace) -> int:
    from aam_vcg_env.benchmark import report_json, run_benchmark
    from aam_vcg_env.rendering.text import bench_table

    agents = parse_int_list(args.agents, "agents")
    if any(n < 2 for n in agents):
        raise planners.ValidationError("agents", f"need at least 2 agents per row, got {agents}")
    if args.repeats < 0:
        raise planners.ValidationError("repeats", f"must be >= 0, got {args.repeats}")
    variants = parse_variants(args.variants)
    options = {**mechanism_options(args), "workers": args.workers}
    report = run_benchmark(
        agents, args.repeats, baseline=not args.no_baseline, options=options,
        progress=lambda text: print(f"bench: {text}", file=sys.stderr, flush=True), variants=variants,
    )  # fmt: skip
    print(bench_table(report))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(report_json(report))
        print(f"benchmark JSON: {args.json}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="aam-vcg", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run the mechanism once and print the per-agent table")
    run.add_argument("--scenario", default="paper-nominal", help="scenario name or .json/.yaml file")
    run.add_argument(
        "--agents", type=int, default=None, help="number of agents (paper-scaling, paper-montecarlo, compact)"
    )
    run.add_argument("--variant", default="P4", choices=planners.VARIANTS)
    run.add_argument("--multipliers", default=None, help="report multipliers, e.g. 1,1,100 (default: the paper's)")
    add_mechanism_flags(run.add_argument_group("mechanism options"))
    run.add_argument(
        "--corridor-agent",
        type=int,
        default=None,
        help="0-based index of the agent whose corridor is drawn (default: the largest report)",
    )
    run.add_argument("--json", default=None, help="write the outcome JSON here")
    run.add_argument("--plots", default=None, help="write the figures into this folder")
    run.set_defaults(handler=_run)

    bench = sub.add_parser("bench", help="time the mechanism per agent count next to a straightforward baseline")
    bench.add_argument("--variants", default="P4", help="variants timed, e.g. P4,P6 (default P4)")
    bench.add_argument("--agents", default="3,5", help="agent counts, e.g. 2,3,4,5,6,7,8,9,10 (default 3,5)")
    bench.add_argument(
        "--repeats",
        type=int,
        default=3,
        help="timed runs per agent count after a first run that builds the solvers (median); "
        "0: time the first run itself, builds included (large N)",
    )
    bench.add_argument("--workers", type=int, default=1, help="processes for the leave-one-out pipelines")
    bench.add_argument("--no-baseline", action="store_true", help="skip the Opti baseline (slow for large N)")
    bench.add_argument("--json", default=None, help="write the benchmark JSON here")
    add_mechanism_flags(bench.add_argument_group("mechanism options (default: the planner's)"))
    bench.set_defaults(handler=_bench)

    from aam_vcg_env.cli.studies import add_study_commands

    add_study_commands(sub)
    from aam_vcg_env.cli.stream import add_stream_commands

    add_stream_commands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.handler(args)
    except planners.ValidationError as exc:
        print(f"aam-vcg: error: {exc}", file=sys.stderr)
        return 2
    except (OSError, RuntimeError) as exc:
        print(f"aam-vcg: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    np.set_printoptions(precision=4)
    raise SystemExit(main())
