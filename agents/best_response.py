"""The best-response report policy: the multiplier that maximizes one agent's utility, others fixed.

:class:`BestResponse` evaluates the agent's utility in an environment's current scenario (every
evaluation a full mechanism run, cached by the environment) and searches it with
:func:`aam_vcg_env.studies.search.search_best_response` (re-exported here).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

import planners
from aam_vcg_env.rewards import effective_utility
from aam_vcg_env.studies.search import BestResponseResult, search_best_response

__all__ = ["BestResponse", "BestResponseResult", "search_best_response"]


class BestResponse:
    """The best-response report of agent ``agent`` in an environment's current scenario.

    ``search(others)`` returns a :class:`BestResponseResult` (the others report ``others``, a
    sequence of multipliers, truthful by default); ``act(observation)`` returns the action of
    the best multiplier (for discrete actions the best grid point, with no refinement). Utilities
    are raw quasilinear utilities; a failed run counts as the environment's failure utility.
    """

    def __init__(self, env, agent: int, grid_size: int = 9, refine: bool = True, refine_tol: float = 0.02) -> None:
        self.env = env
        self.agent = int(agent)
        if not 0 <= self.agent < env.n_agents:
            raise ValueError(f"agent index {agent} outside [0, {env.n_agents - 1}]")
        self.grid_size = grid_size
        self.refine = refine
        self.refine_tol = refine_tol

    def _utility(self, others: np.ndarray) -> Callable[[float], float]:
        env, i = self.env, self.agent

        def utility_of(lam: float) -> float:
            multipliers = others.copy()
            multipliers[i] = lam
            outcome: planners.Outcome = env.evaluate(multipliers)
            return float(
                effective_utility(outcome, env.scale, env.config["failure_utility"], env.config["pivot_failure"])[i]
            )

        return utility_of

    def search(self, others: Sequence[float] | None = None) -> BestResponseResult:
        n = self.env.n_agents
        base = np.ones(n) if others is None else np.asarray(others, dtype=float).copy()
        if base.shape != (n,):
            raise ValueError(f"others must hold one multiplier per agent ({n}), got shape {base.shape}")
        codec = self.env.codec
        utility_of = self._utility(base)
        if codec.action_type == "discrete":
            grid = np.array(codec.grid)
            values = np.array([utility_of(lam) for lam in grid])
            truthful = utility_of(1.0)
            k = int(np.argmax(values))
            return BestResponseResult(self.agent, float(grid[k]), float(values[k]), truthful, grid, values)
        return search_best_response(
            utility_of, codec.multiplier_range, self.grid_size, self.refine, self.refine_tol, agent=self.agent
        )

    def act(self, observation: np.ndarray) -> Any:
        return self.env.codec.to_action(self.search().multiplier)
