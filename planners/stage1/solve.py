"""Stage 1 from a start: the SCP solver with its IPOPT fallback, or the NLP directly."""

from __future__ import annotations

from dataclasses import replace

from planners.cache import MechanismCache
from planners.geometry.traffic import moving_steps
from planners.options import MechanismOptions
from planners.problem import Problem, Weights
from planners.results import Stage1Result, TrajectorySet
from planners.stage1.fine import CentralLifted
from planners.stage1.initial_guess import initial_guess
from planners.stage1.nlp import CentralNLP, CentralShape
from planners.stage1.scp import CentralSCP


def solve_stage1(
    problem: Problem,
    weights: Weights,
    options: MechanismOptions,
    cache: MechanismCache,
    guess: TrajectorySet | None = None,
) -> Stage1Result:
    """Stage 1 of ``problem`` with ``weights`` from the documented deterministic guess (or ``guess``).

    It reads ``options.stage1_solver``, ``options.inter_sample_safety`` (the continuous-time
    separation rows) and ``options.stage1_max_iter`` (IPOPT's iteration limit). ``"scp"`` tries the
    sequential convex solver first and falls back to IPOPT from SCP's last feasible iterate when it
    fails (the record then says ``ipopt after scp: ...``); ``"lifted"`` runs the SCP's coarse phase
    and then IPOPT on the lifted NLP (:mod:`planners.stage1.fine`), with the same fallback.
    """
    dims = (problem.n_agents, problem.horizon, len(problem.obstacles), problem.dynamics.dt)
    inter_sample, moving = options.inter_sample_safety, moving_steps(problem)
    shape = CentralShape(*dims, inter_sample=inter_sample, max_iter=options.stage1_max_iter, moving=moving)
    start = guess if guess is not None else TrajectorySet(*initial_guess(problem))
    if options.stage1_solver in ("scp", "lifted"):
        kind = CentralSCP if options.stage1_solver == "scp" else CentralLifted
        scp_shape = CentralShape(*dims, inter_sample=inter_sample, moving=moving)
        result = cache.solver(kind, scp_shape).solve(problem, weights, start)
        if result.record.success:
            return result
        # IPOPT starts where SCP stopped (its last feasible iterate, or the guess when it had
        # none), so a fallback does not leave the passing order SCP was in
        fallback = cache.solver(CentralNLP, shape).solve(problem, weights, result.trajectories)
        status = f"ipopt after scp ({result.record.return_status}): {fallback.record.return_status}"
        record = replace(fallback.record, return_status=status, seconds=fallback.record.seconds + result.record.seconds)
        return replace(fallback, record=record)
    return cache.solver(CentralNLP, shape).solve(problem, weights, start)
