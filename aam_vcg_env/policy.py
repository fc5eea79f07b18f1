"""The report-policy protocol: what the environment accepts as an opponent (agents implement it;
the env never imports agents)."""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class ReportPolicy(Protocol):
    """Maps an agent's observation to an action of its action space (a report multiplier)."""

    def act(self, observation: np.ndarray) -> Any: ...
