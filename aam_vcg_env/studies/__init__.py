"""Incentive studies at scale: misreport sweeps, the paper's Monte Carlo, regret probes, reports.

A study is a set of independent tasks, each one mechanism run (:class:`~.tasks.Task`, keyed by
scenario spec, variant, report profile, options and seed). Finished tasks live in a
transactional SQLite store in the results directory (:mod:`.store`), so an interrupted study
keeps every finished run and a re-run computes only the missing ones. Tasks run through one
executor interface (:mod:`.executors`): in this process, a local process pool, or Ray.

Modules: :mod:`.tasks`, :mod:`.store`, :mod:`.executors`, :mod:`.runner`, :mod:`.progress`,
:mod:`.tidy`, :mod:`.outputs`, the best-response :mod:`.search`, the studies :mod:`.sweep`, :mod:`.montecarlo`,
:mod:`.probe`, :mod:`.report` (the mechanism benchmark is :mod:`aam_vcg_env.benchmark`). Their figures are
:mod:`aam_vcg_env.rendering.study_figures`; :mod:`aam_vcg_env.cli.studies` adds the ``aam-vcg``
subcommands. See docs/studies.md.
"""

from aam_vcg_env.studies.common import StudyResult, StudySettings
from aam_vcg_env.studies.store import ResultStore
from aam_vcg_env.studies.tasks import Task, execute_task

__all__ = ["ResultStore", "StudyResult", "StudySettings", "Task", "execute_task"]
