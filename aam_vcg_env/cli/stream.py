"""The stream commands of ``aam-vcg``:

    aam-vcg stream-run [--stream paper-stream|compact-stream|FILE] [--aircraft 12] [--rate 0.5] [--seed 0]
                       [--variant P4] [--period 4 | --every K] [--max-agents 4] [--json F] [--gif F] [--figure F]
    aam-vcg stream     [the same stream and round flags] [--variants P4,P6] [--misreport 100] [--out DIR]
    aam-vcg stream-bench [--aircraft 25,50,100] [--variants P4,P6] [--json F]

``stream-run`` allocates one stream truthfully (or with ``--reports``), prints one line per round and
the stream's summary, and writes the stream outcome JSON, a figure of three rounds and a GIF of the
whole stream. ``stream`` is the study (:mod:`aam_vcg_env.studies.stream`): within-round best
responses, the cross-round externality and the price of rounds against the batch, with the store,
resume and tables of the other studies. ``stream-bench`` times whole streams
(:mod:`aam_vcg_env.stream_benchmark`).
"""

from __future__ import annotations

import argparse

import numpy as np

import planners
from aam_vcg_env.cli.mechanism_flags import add_mechanism_flags, mechanism_options, parse_variants
from aam_vcg_env.studies.common import comma_numbers
from planners import scenarios
from planners.streams import RoundRule, run_stream


def _stream_flags(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("the stream and its rounds")
    group.add_argument("--stream", default="paper-stream", help="paper-stream, compact-stream or a stream file")
    group.add_argument("--aircraft", type=int, default=None, help="aircraft of a family (default: 12)")
    group.add_argument("--rate", type=float, default=None, help="arrivals per second of a family (default 0.5)")
    group.add_argument(
        "--duration", type=float, default=None, help="arrivals until this time (s), instead of --aircraft"
    )
    group.add_argument("--seed", type=int, default=0, help="the family's seed")
    group.add_argument(
        "--distinct", action="store_true", help="every start and goal apart from every other (a valid batch too)"
    )
    group.add_argument("--period", type=float, default=None, help="a round every PERIOD seconds (default 4)")
    group.add_argument("--every", type=int, default=None, help="a round every K arrivals (instead of --period)")
    group.add_argument("--max-agents", type=int, default=4, help="aircraft per round at most (0: no limit)")


def stream_and_rule(args: argparse.Namespace):
    """``(family name or file, family options, rule keyword arguments)`` of the flags."""
    options = {}
    if str(args.stream) in scenarios.STREAMS:
        options = {"rate": 0.5 if args.rate is None else args.rate, "seed": args.seed}
        if args.distinct:
            options["distinct"] = True
        if args.duration is not None:
            options["duration"] = args.duration
        options["n_aircraft"] = args.aircraft if args.aircraft is not None else (None if args.duration else 12)
    elif args.aircraft is not None or args.rate is not None or args.duration is not None:
        raise planners.ValidationError(
            "aircraft", "--aircraft, --rate and --duration are for a stream family, not a file"
        )
    if args.every is not None and args.period is not None:
        raise planners.ValidationError("period", "give --period or --every, not both")
    rule = {"every": args.every} if args.every is not None else {"period": 4.0 if args.period is None else args.period}
    if args.max_agents:
        rule["max_agents"] = args.max_agents
    RoundRule(**rule)
    return str(args.stream), options, rule


def _stream_run(args: argparse.Namespace) -> int:
    from aam_vcg_env.rendering.stream import save_stream_animation, save_stream_figure

    name, options, rule = stream_and_rule(args)
    stream = scenarios.get_stream(name, **options)
    reports = None if args.reports is None else comma_numbers(args.reports, "reports")
    outcome = run_stream(stream, args.variant, reports, RoundRule(**rule), **mechanism_options(args))
    for r in outcome.rounds:
        o = r.outcome
        seconds = "" if o is None else f"{o.timings.get('total_s', float('nan')):6.2f} s"
        held = f", held {[a for a, _ in r.plan.held]}" if r.plan.held else ""
        cost = "" if o is None else f" social cost {np.sum(o.true_cost):,.1f}"
        print(
            f"round {r.plan.index:3d} t = {r.plan.time(stream):7.1f} s aircraft {list(r.plan.aircraft)} "
            f"committed {len(r.plan.committed)}{held}: {r.status.value}{cost} {seconds}"
        )
    s = outcome.safety
    print(f"stream {stream.name}: {stream.n_aircraft} aircraft in {len(outcome.rounds)} rounds, {outcome.variant}")
    print(f"social cost            {outcome.social_cost:,.1f}")
    print(f"min separation         {s.min_separation:.4f} m at samples, {s.min_separation_continuous:.4f} m continuous")
    print(f"safe                   {s.safe} ({s.pairs_checked} pairs checked, between the samples too)")
    print(f"time                   {outcome.timings['total_s']:.1f} s")
    print(f"status                 {outcome.status.value}" + (f" ({outcome.message})" if outcome.message else ""))
    if args.json:
        print(f"stream JSON: {outcome.save_json(args.json)}")
    if args.figure:
        print(f"figure: {save_stream_figure(outcome, args.figure)}")
    if args.gif:
        print(f"animation: {save_stream_animation(outcome, args.gif, fps=args.fps, stride=args.stride)}")
    return 0 if outcome.ok else 1


def _stream_study(args: argparse.Namespace) -> int:
    from aam_vcg_env.cli.studies import _done, _settings
    from aam_vcg_env.studies.stream import run_stream_study

    name, options, rule = stream_and_rule(args)
    multiplier_range = comma_numbers(args.range, "range")
    if len(multiplier_range) != 2:
        raise planners.ValidationError("range", f"expected LO,HI, got {args.range!r}")
    result = run_stream_study(
        _settings(args, "stream"), stream=name, stream_options=options, variants=parse_variants(args.variants),
        rule=rule, misreport=args.misreport, multiplier_range=multiplier_range, grid_size=args.grid,
        refine=not args.no_refine, refine_tol=args.refine_tol, max_refine_evals=args.refine_evals,
        pay_tol=args.pay_tol, batch_limit=args.batch_limit,
    )  # fmt: skip
    return _done(result)


def _stream_bench(args: argparse.Namespace) -> int:
    import sys
    from pathlib import Path

    from aam_vcg_env.benchmark import report_json
    from aam_vcg_env.cli import parse_int_list
    from aam_vcg_env.stream_benchmark import run_stream_benchmark, stream_bench_table

    lengths = parse_int_list(args.aircraft, "aircraft")
    rule = {"every": args.every} if args.every is not None else {"period": args.period}
    if args.max_agents:
        rule["max_agents"] = args.max_agents

    def progress(text: str) -> None:
        print(f"stream-bench: {text}", file=sys.stderr, flush=True)

    report = run_stream_benchmark(
        lengths, parse_variants(args.variants), RoundRule(**rule), args.rate, args.seed, mechanism_options(args),
        baseline=not args.no_baseline, progress=progress,
    )  # fmt: skip
    print(stream_bench_table(report))
    print(f"Opti baseline, paper-nominal Stage 1: {report['baseline_stage1_s']:.1f} s")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(report_json(report))
        print(f"benchmark JSON: {args.json}")
    return 0


def add_stream_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``stream-run``, ``stream`` and ``stream-bench`` to the ``aam-vcg`` subparsers."""
    from aam_vcg_env.cli.studies import _common, _guard

    run = sub.add_parser("stream-run", help="allocate a stream of arriving aircraft in rounds; JSON, figure, GIF")
    _stream_flags(run)
    run.add_argument("--variant", default="P4", choices=planners.VARIANTS)
    run.add_argument(
        "--reports", default=None, help="every aircraft's report multiplier, e.g. 1,1,100,1 (default truthful)"
    )
    run.add_argument("--json", default=None, help="write the stream outcome JSON here")
    run.add_argument("--figure", default=None, help="write a PNG of three rounds here")
    run.add_argument("--gif", default=None, help="write an animation of the whole stream here (GIF)")
    run.add_argument("--fps", type=int, default=10, help="animation frames per second")
    run.add_argument("--stride", type=int, default=2, help="animation: every STRIDE-th step")
    add_mechanism_flags(run.add_argument_group("mechanism options"))
    run.set_defaults(handler=_stream_run)

    study = sub.add_parser("stream", help="stream study: within-round best responses, cross-round externality, batch")
    _stream_flags(study)
    study.add_argument("--variants", "--variant", dest="variants", default="P4,P6", help="variants, e.g. P1,P4,P6")
    study.add_argument("--misreport", type=float, default=100.0, help="the fixed misreport of the externality (x100)")
    study.add_argument("--range", default="0.01,100", help="best-response search range LO,HI")
    study.add_argument("--grid", type=int, default=9, help="log-grid points before the refinement")
    study.add_argument("--no-refine", action="store_true", help="grid only, no Brent refinement")
    study.add_argument("--refine-tol", type=float, default=0.02, help="refinement tolerance in log10 lambda")
    study.add_argument("--refine-evals", type=int, default=12, help="refinement iterations per search")
    study.add_argument("--pay-tol", type=float, default=1e-6, help="relative gain above which a misreport pays")
    study.add_argument("--batch-limit", type=int, default=10, help="compare with the batch when N <= this")
    _common(study, "stream")
    study.set_defaults(handler=_guard(_stream_study))

    bench = sub.add_parser("stream-bench", help="time whole paper-stream streams per length, one process")
    bench.add_argument("--aircraft", default="25,50,100", help="stream lengths (default 25,50,100)")
    bench.add_argument("--variants", default="P4,P6", help="variants (default P4,P6)")
    bench.add_argument("--rate", type=float, default=0.5, help="arrivals per second (default 0.5)")
    bench.add_argument("--seed", type=int, default=0)
    bench.add_argument("--period", type=float, default=4.0, help="a round every PERIOD seconds (default 4)")
    bench.add_argument("--every", type=int, default=None, help="a round every K arrivals instead")
    bench.add_argument("--max-agents", type=int, default=4, help="aircraft per round at most (default 4)")
    bench.add_argument("--no-baseline", action="store_true", help="skip the Opti baseline")
    bench.add_argument("--json", default=None, help="write the benchmark JSON here")
    add_mechanism_flags(bench.add_argument_group("mechanism options"))
    bench.set_defaults(handler=_stream_bench)
