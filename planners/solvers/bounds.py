"""Variable bounds shared by every trajectory problem: start, landing, speed and control limits."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planners.problem import AgentSpec, Dynamics
from planners.solvers.layout import TrajectoryLayout


def trajectory_bounds(
    layout: TrajectoryLayout, agents: Sequence[AgentSpec], dynamics: Dynamics
) -> tuple[np.ndarray, np.ndarray]:
    """``(lbz, ubz)`` for the states and controls of ``agents`` in ``layout``.

    ``x_{i,0} = x0_i``; ``x_{i,k} = goal_i`` and ``u_{i,k} = 0`` for ``k >= L_i`` (holding a
    rest state needs zero control); ``|v| <= v_max``, ``|u| <= u_max`` componentwise.
    Extra variables are left unbounded (the caller sets them).
    """
    lb = np.full(layout.size, -np.inf)
    ub = np.full(layout.size, np.inf)
    s_idx, u_idx = layout.state_index, layout.control_index
    lb[s_idx[..., 2:]] = -dynamics.v_max
    ub[s_idx[..., 2:]] = dynamics.v_max
    lb[u_idx] = -dynamics.u_max
    ub[u_idx] = dynamics.u_max
    for i, agent in enumerate(agents):
        lb[s_idx[i, 0]] = ub[s_idx[i, 0]] = agent.x0
        landed = s_idx[i, agent.landing_step :]
        lb[landed] = ub[landed] = agent.goal
        held = u_idx[i, agent.landing_step :]
        lb[held] = ub[held] = 0.0
    return lb, ub
