"""The report-policy protocol lives with the environment that accepts it (:mod:`aam_vcg_env.policy`)."""

from aam_vcg_env.policy import ReportPolicy

__all__ = ["ReportPolicy"]
