"""aam-vcg-env: the multistage VCG landing mechanism as a research environment.

Importing the package registers ``aam_vcg_env/Landing-v1`` in PettingZoo's registries (parallel
and AEC) and ``aam_vcg_env/SingleReport-v1`` in Gymnasium's. ``-v1`` infos have one fixed set of
numeric keys at reset and at every step (:mod:`aam_vcg_env.infos`); the ``-v0`` ids are aliases
of the same ``-v1`` environments, kept so that code naming them still runs. ``aam_vcg_env/Stream-v0``
(parallel) is the stream of arriving aircraft (:mod:`aam_vcg_env.stream_env`).
"""

import gymnasium
import pettingzoo

from aam_vcg_env import scenarios
from aam_vcg_env.config import default_config
from aam_vcg_env.env import LandingParallelEnv, env, parallel_env, raw_env
from aam_vcg_env.infos import INFO_SCHEMA, NOT_RUN, RunInfo, status_name
from aam_vcg_env.policy import ReportPolicy
from aam_vcg_env.single import SingleReportEnv
from aam_vcg_env.stream_env import STREAM_INFO_SCHEMA, StreamParallelEnv, default_stream_config, stream_parallel_env

LANDING_ID = "aam_vcg_env/Landing-v1"
SINGLE_REPORT_ID = "aam_vcg_env/SingleReport-v1"
STREAM_ID = "aam_vcg_env/Stream-v0"
#: old id -> the id it is an alias of (the same entry point, so the same v1 environment)
ID_ALIASES = {"aam_vcg_env/Landing-v0": LANDING_ID, "aam_vcg_env/SingleReport-v0": SINGLE_REPORT_ID}


def _register() -> None:
    for landing_id in (LANDING_ID, "aam_vcg_env/Landing-v0"):
        if landing_id not in pettingzoo.parallel_registry:
            pettingzoo.register("parallel", landing_id, entry_point="aam_vcg_env.env:parallel_env")
        if landing_id not in pettingzoo.aec_registry:
            pettingzoo.register("aec", landing_id, entry_point="aam_vcg_env.env:env")
    if STREAM_ID not in pettingzoo.parallel_registry:
        pettingzoo.register("parallel", STREAM_ID, entry_point="aam_vcg_env.stream_env:stream_parallel_env")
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
    "STREAM_ID",
    "STREAM_INFO_SCHEMA",
    "LandingParallelEnv",
    "ReportPolicy",
    "RunInfo",
    "SingleReportEnv",
    "StreamParallelEnv",
    "default_config",
    "default_stream_config",
    "env",
    "parallel_env",
    "raw_env",
    "scenarios",
    "status_name",
    "stream_parallel_env",
]
