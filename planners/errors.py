"""Errors raised for bad input."""

from __future__ import annotations


class ValidationError(ValueError):
    """Bad input; ``field`` names the offending field (e.g. ``agents[2].goal``)."""

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")
