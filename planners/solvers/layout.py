"""Decision-vector layouts, ordered by time step so the KKT matrices are banded."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planners.problem import CONTROL_DIM, STATE_DIM


@dataclass(frozen=True)
class TrajectoryLayout:
    """Index map of ``z = [x_0 (all agents), u_0 (all agents), x_1, u_1, ..., x_T]``.

    ``state_index[i, k]`` holds the 4 indices of ``x_{i,k}``; ``control_index[i, k]`` the 2 of
    ``u_{i,k}``. ``extra`` trailing entries per step hold other variables (mixing variables).
    """

    n_agents: int
    horizon: int
    extra_per_step: int = 0

    @property
    def step_size(self) -> int:
        return self.n_agents * (STATE_DIM + CONTROL_DIM) + self.extra_per_step

    @property
    def size(self) -> int:
        # the last step has states and extras but no controls
        return self.horizon * self.step_size + self.n_agents * STATE_DIM + self.extra_per_step

    def _step_start(self, k: np.ndarray) -> np.ndarray:
        return k * self.step_size

    @property
    def state_index(self) -> np.ndarray:
        k = np.arange(self.horizon + 1)[None, :, None]
        i = np.arange(self.n_agents)[:, None, None]
        c = np.arange(STATE_DIM)[None, None, :]
        return self._step_start(k) + i * STATE_DIM + c

    @property
    def control_index(self) -> np.ndarray:
        k = np.arange(self.horizon)[None, :, None]
        i = np.arange(self.n_agents)[:, None, None]
        c = np.arange(CONTROL_DIM)[None, None, :]
        return self._step_start(k) + self.n_agents * STATE_DIM + i * CONTROL_DIM + c

    @property
    def extra_index(self) -> np.ndarray:
        """``(T+1, extra_per_step)`` indices; the last step's extras follow its states."""
        k = np.arange(self.horizon + 1)[:, None]
        e = np.arange(self.extra_per_step)[None, :]
        offset = np.where(k < self.horizon, self.n_agents * (STATE_DIM + CONTROL_DIM), self.n_agents * STATE_DIM)
        return self._step_start(k) + offset + e

    def split(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``z -> (states (N, T+1, 4), controls (N, T, 2))``."""
        z = np.asarray(z).ravel()
        return z[self.state_index], z[self.control_index]

    def extras(self, z: np.ndarray) -> np.ndarray:
        return np.asarray(z).ravel()[self.extra_index]

    def pack(self, states: np.ndarray, controls: np.ndarray, extras: np.ndarray | None = None) -> np.ndarray:
        z = np.zeros(self.size)
        z[self.state_index] = states
        z[self.control_index] = controls
        if extras is not None:
            z[self.extra_index] = extras
        return z
