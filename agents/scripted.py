"""Scripted report policies: truthful, a constant multiplier, a random multiplier."""

from __future__ import annotations

from typing import Any

import numpy as np

from aam_vcg_env.actions import ActionCodec


class Truthful:
    """Reports the true type: ``lambda_i = 1``."""

    def __init__(self, codec: ActionCodec) -> None:
        self.codec = codec
        self._action = codec.to_action(1.0)

    def act(self, observation: np.ndarray) -> Any:
        return self._action


class Constant:
    """Always reports ``lambda * theta_i`` (a scalar, or ``(lambda_Q, lambda_R)`` for per-term reports).

    With discrete actions the multiplier must be on the grid.
    """

    def __init__(self, multiplier, codec: ActionCodec) -> None:
        lam = np.asarray(multiplier, dtype=float)
        if not np.all(np.isfinite(lam)) or np.any(lam <= 0):
            raise ValueError(f"multiplier must be positive and finite, got {multiplier!r}")
        self.multiplier = multiplier
        self.codec = codec
        self._action = codec.to_action(multiplier)

    def act(self, observation: np.ndarray) -> Any:
        return self._action


class RandomMultiplier:
    """A multiplier drawn log-uniformly from ``[lambda_min, lambda_max]`` (continuous actions) or
    uniformly from the grid (discrete actions), from its own seeded generator."""

    def __init__(self, codec: ActionCodec, seed: int | None = None) -> None:
        self.codec = codec
        self.rng = np.random.default_rng(seed)

    def act(self, observation: np.ndarray) -> Any:
        if self.codec.action_type == "continuous":
            return self.rng.uniform(-1.0, 1.0, size=self.codec.n_terms).astype(np.float32)
        index = self.rng.integers(len(self.codec.grid), size=self.codec.n_terms)
        return int(index[0]) if self.codec.n_terms == 1 else index.astype(np.int64)
