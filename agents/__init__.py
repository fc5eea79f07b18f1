"""Report policies for the landing environment: scripted, searched and learned.

Every policy has ``act(observation) -> action`` (:class:`ReportPolicy`), so any of them can play
an opponent in :class:`aam_vcg_env.SingleReportEnv` or an agent in the parallel environment.
"""

from aam_vcg_env.policy import ReportPolicy
from agents.best_response import BestResponse, BestResponseResult, search_best_response
from agents.learned import SB3Policy
from agents.scripted import Constant, RandomMultiplier, Truthful

__all__ = [
    "BestResponse",
    "BestResponseResult",
    "Constant",
    "RandomMultiplier",
    "ReportPolicy",
    "SB3Policy",
    "Truthful",
    "search_best_response",
]
