"""The mechanism's variants as one table: what each one allocates with, whether it charges
transfers, how many central calls a pipeline of it counts, and where its Stage 1 starts.

The allocation, the transfers and :func:`planners.run` read this table, never the variant's name,
so a new variant that combines existing parts is one row. ``split`` says how the split ``mu*``
of the corridors is chosen:

- ``"stage1"``: no corridors; the allocation is the Stage-1 trajectory, flown as planned (P2);
- ``"even"``: ``mu* = 1/2`` for every pair and step (P3);
- ``"claims"``: each agent's Stage-2 corridor QP claims its share, the claims are reconciled
  ``mu*_ij = (mu_ij + 1 - mu_ji) / 2`` (P1, P4);
- ``"joint"``: one joint QP over all agents and one ``mu_ij`` per pair (P5);
- ``"range"``: the best of P5's joint QPs over corridors built on public reference trajectories,
  one per candidate passing order, fixed before any report (P6, :mod:`planners.mechanism.strategyproof`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

Split = Literal["stage1", "even", "claims", "joint", "range"]


@dataclass(frozen=True)
class VariantSpec:
    """One variant of the mechanism.

    Attributes:
        name: ``"P1"`` .. ``"P6"``.
        split: how ``mu*`` is chosen (module docstring).
        transfers: Clarke-pivot transfers from leave-one-out runs (``False``: ``t = 0``).
        calls: central calls of one pipeline run with ``n`` agents, counted as the paper does
            (Stage 1, one per agent in Stage 2, one final re-solve). For ``"range"`` the count
            depends on the candidates and is made by the range allocation itself.
        stage1_orders: the candidate passing orders when ``stage1_orders`` is left at ``None``.
            P6 pays for its candidates once per scenario (the reference solves), so it searches 6
            orders (every order at N = 3); P1-P5 would pay for every candidate at every run (5-7x
            the time on the Monte Carlo draws measured), so they keep the single documented start.
        summary: one line for tables and help texts.
    """

    name: str
    split: Split
    transfers: bool
    calls: Callable[[int], int]
    stage1_orders: str | int
    summary: str

    @property
    def corridors(self) -> bool:
        """Whether the agents get corridors (and execute in them), i.e. everything but P2."""
        return self.split != "stage1"

    @property
    def in_range(self) -> bool:
        """Whether the allocation is over a report-independent range (its pivots are a few QPs on
        the range the calling process holds, so they never go to worker processes)."""
        return self.split == "range"


def _no_count(n: int) -> int:
    raise ValueError("a range allocation counts its own central calls")


VARIANT_SPECS: dict[str, VariantSpec] = {
    spec.name: spec
    for spec in (
        VariantSpec("P1", "claims", False, lambda n: n + 2, "guess", "the P4 pipeline without transfers"),
        VariantSpec("P2", "stage1", True, lambda n: 1, "guess", "Stage 1 only; agents fly the Stage-1 reference"),
        VariantSpec("P3", "even", True, lambda n: 2, "guess", "Stage 1, then the even split mu = 1/2"),
        VariantSpec("P4", "claims", True, lambda n: n + 2, "guess", "the full pipeline (the paper's proposal)"),
        VariantSpec("P5", "joint", True, lambda n: 3, "guess", "Stage 1, then one joint QP over all agents and splits"),
        VariantSpec("P6", "range", True, _no_count, 6, "strategyproof: the best joint QP over a public range"),
    )
}
#: the variants' names, in table order
VARIANTS: tuple[str, ...] = tuple(VARIANT_SPECS)
