"""A thin re-export of :mod:`planners.scenarios` (scenarios are planner data; this keeps
``from aam_vcg_env import scenarios`` working)."""

from planners.scenarios import *  # noqa: F403
from planners.scenarios import __all__  # noqa: F401
