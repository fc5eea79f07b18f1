"""Scenarios, planner data: the paper's nominal case, its Monte Carlo sampler, the N-agent scaling
family, a compact test case, and scenario files.

``get(name, **kw)`` builds a :class:`planners.Problem` by name; ``make(name, **kw)`` the scenario
object (``make_world`` / ``reset_world``, :mod:`.registry`); ``sample(rng, ...)`` draws one Monte
Carlo scenario and ``montecarlo_case(seed)`` applies the whole Monte Carlo protocol;
``load(path)`` / ``save(problem, path)`` read and write scenario files (JSON, or YAML by
extension) with the fields of the outcome JSON's ``scenario`` block. Streams of arriving aircraft
(:mod:`.stream`): ``get_stream(name, **kw)`` (``paper-stream``, ``compact-stream`` or a stream
file), ``load_stream`` / ``save_stream``. Nothing here imports gym.
"""

from planners.scenarios.compact import compact
from planners.scenarios.files import load, save
from planners.scenarios.paper import (
    MONTECARLO_RANGES,
    NOMINAL_MISREPORT,
    NOMINAL_MISREPORTER,
    NOMINAL_Q,
    NOMINAL_R,
    PAPER_DYNAMICS,
    PAPER_RADIUS,
    TUNNEL,
    check_seed,
    landing_steps,
    montecarlo_case,
    nominal_multipliers,
    paper_nominal,
    paper_scaling,
    sample,
    sample_misreporter,
    seeded_rng,
)
from planners.scenarios.registry import (
    REGISTRY,
    Compact,
    FixedScenario,
    PaperMonteCarlo,
    PaperNominal,
    PaperScaling,
    Scenario,
    get,
    is_named,
    make,
    names,
    parse_name,
)
from planners.scenarios.stream import (
    STREAMS,
    compact_stream,
    get_stream,
    load_stream,
    paper_stream,
    save_stream,
)

__all__ = [
    "STREAMS",
    "compact_stream",
    "get_stream",
    "load_stream",
    "paper_stream",
    "save_stream",
    "MONTECARLO_RANGES",
    "NOMINAL_MISREPORT",
    "NOMINAL_MISREPORTER",
    "NOMINAL_Q",
    "NOMINAL_R",
    "PAPER_DYNAMICS",
    "PAPER_RADIUS",
    "REGISTRY",
    "TUNNEL",
    "Compact",
    "FixedScenario",
    "PaperMonteCarlo",
    "PaperNominal",
    "PaperScaling",
    "Scenario",
    "check_seed",
    "compact",
    "get",
    "is_named",
    "landing_steps",
    "load",
    "make",
    "montecarlo_case",
    "names",
    "nominal_multipliers",
    "paper_nominal",
    "paper_scaling",
    "parse_name",
    "sample",
    "sample_misreporter",
    "save",
    "seeded_rng",
]
