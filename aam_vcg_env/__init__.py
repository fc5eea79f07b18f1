"""aam-vcg-env: the multistage VCG landing mechanism as a research environment."""

from aam_vcg_env import scenarios

__all__ = ["scenarios"]
