"""The multistage VCG corridor-allocation mechanism (pure numpy + CasADi; no gym here).

Main entry point: :func:`run` (``planners.run(problem, multipliers, variant="P4")``).
"""

from planners.cache import MechanismCache, SolverCache
from planners.errors import ValidationError
from planners.mechanism.run import run
from planners.options import MechanismOptions
from planners.outcome import SCHEMA, Outcome, check_outcome_identities
from planners.problem import AgentSpec, Dynamics, MovingObstacle, Obstacle, Problem, as_report_multipliers
from planners.safety import SafetyReport, check_safety
from planners.serialization import problem_from_dict, problem_to_dict
from planners.status import STATUS_CODES, Status, status_code
from planners.variants import VARIANT_SPECS, VARIANTS, VariantSpec

__all__ = [
    "VARIANTS",
    "VARIANT_SPECS",
    "SCHEMA",
    "STATUS_CODES",
    "AgentSpec",
    "Dynamics",
    "MechanismOptions",
    "MovingObstacle",
    "Obstacle",
    "Outcome",
    "Problem",
    "SafetyReport",
    "MechanismCache",
    "SolverCache",
    "Status",
    "ValidationError",
    "VariantSpec",
    "as_report_multipliers",
    "check_outcome_identities",
    "check_safety",
    "problem_from_dict",
    "problem_to_dict",
    "run",
    "status_code",
]
