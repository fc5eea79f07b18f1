"""Action spaces and the map between an agent's action and its report multiplier."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gymnasium import spaces


@dataclass(frozen=True)
class ActionCodec:
    """Encodes report multipliers as actions and back.

    Continuous: ``a in [-1, 1]^m`` maps to ``log10 lambda = l0 + (a + 1) / 2 (l1 - l0)`` with
    ``l0 = log10 lambda_min``, ``l1 = log10 lambda_max``. Discrete: ``a`` indexes ``grid``.
    ``m = 1`` for a scalar report, ``2`` for a per-term report ``(lambda_Q, lambda_R)``.
    """

    action_type: str
    report: str
    multiplier_range: tuple[float, float]
    grid: tuple[float, ...]

    @property
    def n_terms(self) -> int:
        return 1 if self.report == "scalar" else 2

    def space(self) -> spaces.Space:
        if self.action_type == "continuous":
            return spaces.Box(-1.0, 1.0, shape=(self.n_terms,), dtype=np.float32)
        if self.n_terms == 1:
            return spaces.Discrete(len(self.grid))
        return spaces.MultiDiscrete([len(self.grid)] * 2)

    def to_multiplier(self, action, agent: str = "agent") -> np.ndarray:
        """``(lambda_Q, lambda_R)`` of a valid action; a clear ValueError naming ``agent`` otherwise."""
        if isinstance(action, (bool, np.bool_, str, bytes)) or np.asarray(action).dtype.kind in "bUSO":
            raise ValueError(f"action of {agent}: expected a number or an array of numbers, got {action!r}")
        if np.ndim(action) > 1:
            raise ValueError(f"action of {agent}: expected shape ({self.n_terms},) or a scalar, got {np.shape(action)}")
        if self.action_type == "continuous":
            arr = np.asarray(action, dtype=float).reshape(-1)
            if arr.shape != (self.n_terms,):
                raise ValueError(f"action of {agent}: expected shape ({self.n_terms},), got {np.shape(action)}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"action of {agent}: contains NaN or inf ({arr.tolist()})")
            if np.any(np.abs(arr) > 1.0 + 1e-6):
                raise ValueError(f"action of {agent}: outside the action space [-1, 1] ({arr.tolist()})")
            lo, hi = np.log10(self.multiplier_range)
            lam = 10.0 ** (lo + (np.clip(arr, -1, 1) + 1.0) / 2.0 * (hi - lo))
        else:
            arr = np.asarray(action).reshape(-1)
            if arr.shape != (self.n_terms,) or not np.issubdtype(arr.dtype, np.integer):
                if (
                    arr.shape == (self.n_terms,)
                    and np.all(np.isfinite(arr.astype(float)))
                    and np.all(arr == np.round(arr))
                ):
                    arr = arr.astype(int)
                else:
                    raise ValueError(f"action of {agent}: expected {self.n_terms} integer index(es), got {action!r}")
            if np.any(arr < 0) or np.any(arr >= len(self.grid)):
                raise ValueError(f"action of {agent}: index outside [0, {len(self.grid) - 1}] ({arr.tolist()})")
            lam = np.array(self.grid)[arr]
        return np.repeat(lam, 2) if self.n_terms == 1 else lam

    def to_action(self, multiplier) -> np.ndarray | int:
        """The action reporting ``multiplier`` (scalar or ``(lambda_Q, lambda_R)``).

        Continuous: exact inverse (clipped to the range). Discrete: the grid point nearest in
        log scale; :class:`ValueError` if no grid point is within 1e-9 relative.
        """
        lam = np.broadcast_to(np.asarray(multiplier, dtype=float), (self.n_terms,))
        if self.action_type == "continuous":
            lo, hi = np.log10(self.multiplier_range)
            a = 2.0 * (np.log10(lam) - lo) / (hi - lo) - 1.0
            return np.clip(a, -1.0, 1.0).astype(np.float32)
        grid = np.log10(self.grid)
        idx = np.array([int(np.argmin(np.abs(grid - np.log10(v)))) for v in lam])
        if np.any(np.abs(np.array(self.grid)[idx] / lam - 1.0) > 1e-9):
            raise ValueError(f"multiplier {lam.tolist()} is not on the grid {list(self.grid)}")
        return int(idx[0]) if self.n_terms == 1 else idx.astype(np.int64)


def check_step_actions(agents: list[str], actions: dict) -> None:
    """A step's ``actions`` name every live agent in ``agents`` and no other (``ValueError`` names them)."""
    missing = [a for a in agents if a not in actions]
    if missing:
        raise ValueError(f"actions missing for {missing}")
    extra = sorted(set(actions) - set(agents))
    if extra:
        raise ValueError(f"actions for unknown or finished agents {extra}")
