"""Errors raised for bad input."""

from __future__ import annotations


class ValidationError(ValueError):
    """Bad input; ``field`` names the offending field (e.g. ``agents[2].goal``)."""

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")


def finite_number(
    value, field: str, *, minimum: float | None = None, strict: bool = False, maximum: float | None = None
) -> float:
    """``float(value)`` if it is a real finite number (``> minimum`` if strict, else ``>=``; and
    ``<= maximum``); else a :class:`ValidationError` naming ``field``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) and not hasattr(value, "__float__"):
        raise ValidationError(field, f"must be a number, got {value!r}")
    try:
        number = float(value)
    except OverflowError:  # an integer beyond double precision
        raise ValidationError(field, f"must be finite, got an integer of {len(str(abs(int(value))))} digits") from None
    except (TypeError, ValueError):
        raise ValidationError(field, f"must be a number, got {value!r}") from None
    if number != number or number in (float("inf"), float("-inf")):
        raise ValidationError(field, f"must be finite, got {value!r}")
    if minimum is not None and (number <= minimum if strict else number < minimum):
        relation = ">" if strict else ">="
        raise ValidationError(field, f"must be {relation} {minimum:g}, got {value!r}")
    if maximum is not None and number > maximum:
        raise ValidationError(field, f"must be <= {maximum:g}, got {value!r}")
    return number
