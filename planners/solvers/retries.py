"""A QP attempted along a retry chain of profiles (:data:`planners.solvers.settings.CORRIDOR_QP_CHAIN`)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import TypeVar

Solved = TypeVar("Solved")  # a result with a ``record`` (:class:`planners.results.SolveRecord`)


def with_fallbacks(chain: Sequence[str], solve: Callable[[str], Solved]) -> Solved:
    """``solve(chain[0])``; while the QP fails, once more with each later profile of ``chain``.

    The corridor and joint QPs are convex and, with the bounded mixing, feasible by construction,
    so a PIQP failure (e.g. its iteration limit) is numerical: the chain goes from PIQP at a tight
    relative tolerance to its usual one, at a higher regularization floor, with the equality rows
    condensed in its KKT matrix, then to IPOPT (slower but robust). A retried record reads
    ``ipopt after piqp (<piqp status>): <ipopt status>`` (each earlier attempt named with its status,
    the latest first), its seconds the sum.
    """
    first, *retries = chain
    result, tried, seconds, current = solve(first), [], 0.0, first
    for retry in retries:
        if result.record.success:
            break
        tried.insert(0, f"{current} ({result.record.return_status})")
        seconds += result.record.seconds
        result, current = solve(retry), retry
    if not tried:
        return result
    status = f"{current} after {' after '.join(tried)}: {result.record.return_status}"
    return replace(result, record=replace(result.record, return_status=status, seconds=seconds + result.record.seconds))
