"""A trained stable-baselines3 model as a report policy."""

from __future__ import annotations

from typing import Any

import numpy as np


class SB3Policy:
    """Wraps a stable-baselines3 model (``model.predict(obs, deterministic)``) as a ``ReportPolicy``.

    A discrete action comes back as a 0-d array from SB3; it is returned as a plain ``int`` so
    the environment's action check accepts it.
    """

    def __init__(self, model, deterministic: bool = True) -> None:
        if not hasattr(model, "predict"):
            raise TypeError(f"expected a stable-baselines3 model with predict(), got {type(model).__name__}")
        self.model = model
        self.deterministic = deterministic

    def act(self, observation: np.ndarray) -> Any:
        action, _ = self.model.predict(observation, deterministic=self.deterministic)
        action = np.asarray(action)
        return int(action) if action.ndim == 0 else action
