"""The deterministic Stage-1 initial guess.

Stage 1 is nonconvex: the order in which agents pass the tunnel is the local minimum the
initial guess leads to. The guess is documented and depends on the problem data only:

1. each agent moves along the straight segment from its start to its goal position with the
   rest-to-rest smoothstep profile ``s(tau) = 3 tau^2 - 2 tau^3``, ``tau = k / L_i``, and holds
   the goal for ``k >= L_i``; agents with earlier landing steps therefore cross the middle of
   the airspace earlier, which makes them pass the tunnel first;
2. any guessed position inside an obstacle inflated by ``r + delta`` is pushed radially onto
   the inflated boundary (this moves a path that grazes a wall into the opening);
3. velocities and controls are the finite differences of the positions, clipped to the bounds.
"""

from __future__ import annotations

import numpy as np

from planners.problem import Problem


def smoothstep_positions(start: np.ndarray, goal: np.ndarray, landing_step: int, horizon: int) -> np.ndarray:
    """``(T+1, 2)`` positions ``p_k = start + s(k / L) (goal - start)``, held at the goal after ``L``."""
    tau = np.clip(np.arange(horizon + 1) / landing_step, 0.0, 1.0)
    s = 3 * tau**2 - 2 * tau**3
    return start[None, :] + s[:, None] * (goal - start)[None, :]


def push_out_of_obstacles(positions: np.ndarray, problem: Problem) -> np.ndarray:
    """Project points inside inflated obstacle discs radially onto their boundary."""
    out = positions.copy()
    inflate = problem.radius + problem.separation_margin
    for obs in problem.obstacles:
        offset = out - obs.center
        dist = np.linalg.norm(offset, axis=-1)
        limit = obs.radius + inflate
        inside = dist < limit
        safe_dist = np.where(dist > 0, dist, 1.0)
        direction = np.where(dist[:, None] > 0, offset / safe_dist[:, None], np.array([1.0, 0.0]))
        out[inside] = obs.center + direction[inside] * limit
    return out


def initial_guess(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """``(states (N, T+1, 4), controls (N, T, 2))`` of the documented guess."""
    T, dt, dyn = problem.horizon, problem.dynamics.dt, problem.dynamics
    states = np.zeros((problem.n_agents, T + 1, 4))
    controls = np.zeros((problem.n_agents, T, 2))
    for i, agent in enumerate(problem.agents):
        pos = smoothstep_positions(agent.x0[:2], agent.goal[:2], agent.landing_step, T)
        pos = push_out_of_obstacles(pos, problem)
        pos[0] = agent.x0[:2]
        pos[agent.landing_step :] = agent.goal[:2]
        vel = np.zeros_like(pos)
        vel[:-1] = np.diff(pos, axis=0) / dt
        vel[0] = agent.x0[2:]
        vel[agent.landing_step :] = 0.0
        vel = np.clip(vel, -dyn.v_max, dyn.v_max)
        states[i, :, :2], states[i, :, 2:] = pos, vel
        controls[i] = np.clip(np.diff(vel, axis=0) / dt, -dyn.u_max, dyn.u_max)
        controls[i, agent.landing_step :] = 0.0
    return states, controls
