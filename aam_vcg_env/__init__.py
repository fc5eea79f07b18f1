"""aam-vcg-env: the multistage VCG landing mechanism as a research environment.

Importing the package registers ``aam_vcg_env/Landing-v1`` in PettingZoo's registries (parallel
and AEC) and ``aam_vcg_env/SingleReport-v1`` in Gymnasium's. ``-v1`` infos have one fixed set of
numeric keys at reset and at every step (:mod:`aam_vcg_env.infos`); the ``-v0`` ids are aliases
of the same ``-v1`` environments, kept so that code naming them still runs.
"""

import gymnasium
import pettingzoo

from aam_vcg_env import scenarios
from aam_vcg_env.config import default_config
from aam_vcg_env.env import LandingParallelEnv, env, parallel_env, raw_env
from aam_vcg_env.infos import INFO_SCHEMA, NOT_RUN, RunInfo, status_name
from aam_vcg_env.policy import ReportPolicy
from aam_vcg_env.single import SingleReportEnv

LANDING_ID = "aam_vcg_env/Landing-v1"
SINGLE_REPORT_ID = "aam_vcg_env/SingleReport-v1"
#: old id -> the id it is an alias of (the same entry point, so the same v1 environment)
ID_ALIASES = {"aam_vcg_env/Landing-v0": LANDING_ID, "aam_vcg_env/SingleReport-v0": SINGLE_REPORT_ID}


def _register() -> None:
    for landing_id in (LANDING_ID, "aam_vcg_env/Landing-v0"):
        if landing_id not in pettingzoo.parallel_registry:
            pettingzoo.register("parallel", landing_id, entry_point="aam_vcg_env.env:parallel_env")
        if landing_id not in pettingzoo.aec_registry:
            pettingzoo.register("aec", landing_id, entry_point="aam_vcg_env.env:env")
    for single_id in (SINGLE_REPORT_ID, "aam_vcg_env/SingleReport-v0"):
        if single_id not in gymnasium.registry:
            gymnasium.register(single_id, entry_point="aam_vcg_env.single:SingleReportEnv")


_register()

__all__ = [
    "ID_ALIASES",
    "INFO_SCHEMA",
    "LANDING_ID",
    "NOT_RUN",
    "SINGLE_REPORT_ID",
    "LandingParallelEnv",
    "ReportPolicy",
    "RunInfo",
    "SingleReportEnv",
    "default_config",
    "env",
    "parallel_env",
    "raw_env",
    "scenarios",
    "status_name",
]
