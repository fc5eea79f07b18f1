"""The study subcommands of ``aam-vcg``: ``sweep``, ``montecarlo``, ``probe``, ``report``.

:func:`add_study_commands` adds them to the ``aam-vcg`` parser (:mod:`aam_vcg_env.cli`, one parser). Every
study writes into ``--out DIR`` (default ``results/<study>``) and resumes from the store there;
bad input raises :class:`planners.ValidationError` (one line on stderr, exit status 2).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import planners
from aam_vcg_env.cli.mechanism_flags import add_mechanism_flags, mechanism_options, parse_variants
from aam_vcg_env.studies.common import StudySettings, comma_numbers

DEFAULT_RESULTS = Path("results")


def _settings(args: argparse.Namespace, study: str) -> StudySettings:
    options = mechanism_options(args)
    if args.workers is not None and args.workers < 1:
        raise planners.ValidationError("workers", f"must be >= 1, got {args.workers}")
    return StudySettings(
        out=Path(args.out) if args.out else DEFAULT_RESULTS / study,
        workers=args.workers,
        backend=args.backend,
        address=args.address,
        quiet=args.quiet,
        csv=args.csv,
        figures=not args.no_figures,
        options=options,
    )


def _common(parser: argparse.ArgumentParser, study: str) -> None:
    group = parser.add_argument_group("execution and output")
    group.add_argument("--out", default=None, help=f"results directory (default results/{study}); resumes from it")
    group.add_argument("--workers", type=int, default=None, help="local worker processes (default: all cores)")
    group.add_argument("--backend", default="local", choices=("local", "ray"), help="where tasks run")
    group.add_argument("--address", default=None, help="Ray cluster to join (default: start a local Ray)")
    group.add_argument("--quiet", action="store_true", help="no progress bar and no tables (for logs)")
    group.add_argument("--csv", action="store_true", help="also write the tidy tables as CSV")
    group.add_argument("--no-figures", action="store_true", help="skip the figures")
    add_mechanism_flags(parser.add_argument_group("mechanism options"))


def _sweep(args: argparse.Namespace) -> int:
    from aam_vcg_env.studies.sweep import run_sweep

    result = run_sweep(
        _settings(args, "sweep"),
        scenario=args.scenario,
        n_agents=args.agents,
        seed=args.seed,
        variants=parse_variants(args.variants),
        agent=args.agent,
        multipliers=args.multipliers,
        others=comma_numbers(args.others, "others") if args.others else None,
        snapshot=args.snapshot,
    )
    return _done(result)


def _montecarlo(args: argparse.Namespace) -> int:
    from aam_vcg_env.studies.montecarlo import run_montecarlo

    result = run_montecarlo(
        _settings(args, "montecarlo"),
        runs=args.runs,
        seed=args.seed,
        variants=parse_variants(args.variants),
        n_agents=args.agents,
        misreport=args.misreport,
        snapshot_run=None if args.no_snapshot else args.snapshot_run,
        snapshot_variant=args.snapshot_variant.upper() if args.snapshot_variant else None,
    )
    return _done(result)


def _probe(args: argparse.Namespace) -> int:
    from aam_vcg_env.studies.probe import run_probe

    multiplier_range = comma_numbers(args.range, "range")
    if len(multiplier_range) != 2:
        raise planners.ValidationError("range", f"expected LO,HI, got {args.range!r}")
    result = run_probe(
        _settings(args, "probe"),
        n_scenarios=args.scenarios,
        seed=args.seed,
        scenario=args.scenario,
        n_agents=args.agents,
        variants=parse_variants(args.variants),
        multiplier_range=multiplier_range,
        grid_size=args.grid,
        refine=not args.no_refine,
        refine_tol=args.refine_tol,
        max_refine_evals=args.refine_evals,
        failure_utility=args.failure_utility,
        pay_tol=args.pay_tol,
        profile=None if args.profile == "truthful" else args.profile,
    )
    return _done(result)


def _report(args: argparse.Namespace) -> int:
    from aam_vcg_env.studies.report import write_report

    paths = write_report(args.results_dir, out=args.output, html=not args.no_html)
    for path in paths:
        print(f"report: {path}")
    return 0


def _done(result) -> int:
    print(
        f"{result.kind}: {result.total} tasks ({result.computed} computed now, {result.cached} from the store); "
        f"results in {result.out}"
    )
    return 0


def _guard(handler):
    """Ctrl-C keeps the finished tasks: say so and exit 130."""

    def run(args: argparse.Namespace) -> int:
        try:
            return handler(args)
        except KeyboardInterrupt:
            print(
                "aam-vcg: interrupted; finished tasks are kept in the store, re-run the same command to resume",
                file=sys.stderr,
            )
            return 130

    return run


def add_study_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``sweep``, ``montecarlo``, ``probe`` and ``report`` to the ``aam-vcg`` subparsers."""
    sweep = sub.add_parser("sweep", help="one agent's utility, true cost and transfer over a grid of its multiplier")
    sweep.add_argument("--scenario", default="paper-nominal", help="scenario name or .json/.yaml file")
    sweep.add_argument("--agents", type=int, default=None, help="number of agents of a scenario family")
    sweep.add_argument("--seed", type=int, default=None, help="seed of a paper-montecarlo scenario (default 0)")
    sweep.add_argument("--variants", "--variant", dest="variants", default="P1,P4", help="variants, e.g. P1,P4")
    sweep.add_argument("--agent", type=int, default=None, help="0-based agent index swept (default: min(2, N-1))")
    sweep.add_argument(
        "--multipliers", default="LOGSPACE(-2,2,9)", help="LOGSPACE(a,b,K) = 10**linspace(a,b,K), or 0.1,1,10"
    )
    sweep.add_argument("--others", default=None, help="every agent's multiplier, e.g. 1,1,1 (the swept one ignored)")
    sweep.add_argument(
        "--snapshot", type=float, default=None, metavar="LAMBDA",
        help="also draw the run where the agent reports LAMBDA (last variant) and its animated GIF",
    )  # fmt: skip
    _common(sweep, "sweep")
    sweep.set_defaults(handler=_guard(_sweep))

    mc = sub.add_parser("montecarlo", help="the paper's Monte Carlo protocol: Table II and the Delta u study")
    mc.add_argument("--runs", type=int, default=70, help="Monte Carlo runs (the paper: 70)")
    mc.add_argument("--seed", type=int, default=0, help="run r uses the seed SEED + r")
    mc.add_argument("--variants", "--variant", dest="variants", default=",".join(planners.VARIANTS))
    mc.add_argument("--agents", type=int, default=3, help="agents per scenario (the paper: 3)")
    mc.add_argument("--misreport", type=float, default=100.0, help="the misreporter's multiplier (the paper: 100)")
    mc.add_argument("--snapshot-run", type=int, default=0, help="run whose misreport case is drawn (default 0)")
    mc.add_argument("--snapshot-variant", default=None, help="variant of the drawn run (default P4)")
    mc.add_argument("--no-snapshot", action="store_true", help="skip the snapshot figures and the GIF")
    _common(mc, "montecarlo")
    mc.set_defaults(handler=_guard(_montecarlo))

    probe = sub.add_parser("probe", help="best-response multipliers and regret per scenario and agent")
    probe.add_argument("--scenarios", type=int, default=5, help="paper-montecarlo scenarios (seeds SEED..SEED+K-1)")
    probe.add_argument("--seed", type=int, default=0)
    probe.add_argument("--scenario", default="paper-montecarlo", help="paper-montecarlo, another name, or a file")
    probe.add_argument("--agents", type=int, default=None, help="number of agents (default 3 for paper-montecarlo)")
    probe.add_argument("--variants", "--variant", dest="variants", default="P4", help="variants, e.g. P1,P4")
    probe.add_argument("--range", default="0.01,100", help="multiplier range LO,HI (default 0.01,100)")
    probe.add_argument("--grid", type=int, default=9, help="log-grid points before the refinement (default 9)")
    probe.add_argument("--no-refine", action="store_true", help="grid only, no Brent refinement")
    probe.add_argument("--refine-tol", type=float, default=0.02, help="refinement tolerance in log10 lambda")
    probe.add_argument("--refine-evals", type=int, default=12, help="refinement iterations per search")
    probe.add_argument("--failure-utility", type=float, default=-10.0, help="utility of a failed run, in units of s_i")
    probe.add_argument("--pay-tol", type=float, default=1e-6, help="relative regret above which a misreport pays")
    probe.add_argument(
        "--profile", default="truthful", metavar="truthful|1,1,100|FILE|MODEL",
        help="the others' reports in every search: truthful, multipliers, a .json profile (examples/marl_ppo.py's "
        "profile.json) or a saved SB3 model (.zip, or a folder of agent_<i>.zip); tables probe_gains, probe_nashconv",
    )  # fmt: skip
    _common(probe, "probe")
    probe.set_defaults(handler=_guard(_probe))

    report = sub.add_parser("report", help="a Markdown (and HTML) report of the studies in a results directory")
    report.add_argument("results_dir", nargs="?", default=str(DEFAULT_RESULTS), help="default: results")
    report.add_argument("--output", default=None, help="report file (default RESULTS_DIR/report.md)")
    report.add_argument("--no-html", action="store_true", help="Markdown only (no self-contained report.html)")
    report.set_defaults(handler=_report)
