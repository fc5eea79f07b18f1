"""aam-vcg-env: the multistage VCG landing mechanism as a research environment.

Importing the package registers ``aam_vcg_env/Landing-v0`` in PettingZoo's registries
(parallel and AEC) and ``aam_vcg_env/SingleReport-v0`` in Gymnasium's.
"""

import gymnasium
import pettingzoo

from aam_vcg_env import scenarios
from aam_vcg_env.config import default_config
from aam_vcg_env.env import LandingParallelEnv, env, parallel_env, raw_env
from aam_vcg_env.policy import ReportPolicy
from aam_vcg_env.single import SingleReportEnv

LANDING_ID = "aam_vcg_env/Landing-v0"
SINGLE_REPORT_ID = "aam_vcg_env/SingleReport-v0"


def _register() -> None:
    if LANDING_ID not in pettingzoo.parallel_registry:
        pettingzoo.register("parallel", LANDING_ID, entry_point="aam_vcg_env.env:parallel_env")
    if LANDING_ID not in pettingzoo.aec_registry:
        pettingzoo.register("aec", LANDING_ID, entry_point="aam_vcg_env.env:env")
    if SINGLE_REPORT_ID not in gymnasium.registry:
        gymnasium.register(SINGLE_REPORT_ID, entry_point="aam_vcg_env.single:SingleReportEnv")


_register()

__all__ = [
    "LANDING_ID",
    "SINGLE_REPORT_ID",
    "LandingParallelEnv",
    "ReportPolicy",
    "SingleReportEnv",
    "default_config",
    "env",
    "parallel_env",
    "raw_env",
    "scenarios",
]
