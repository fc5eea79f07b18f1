"""CasADi parameters declared once by name: the symbols a solver is built with and the numbers a call
passes come from one declaration (the way acados declares parameters), so a block added, removed
or reordered in one place cannot bind silently to the wrong values.

Three kinds of block, each with the layout CasADi gives its vector ``vec(symbol)``:

- ``vector(name, size)``: ``size`` entries, packed from any array of that size in C order;
- ``points(name, dim, count)``: a ``(dim, count)`` symbol whose columns are points, packed from an
  array ``(..., dim)`` of ``count`` points in C order (point by point);
- ``matrix(name, rows, cols)``: a ``(rows, cols)`` symbol, packed column-major from a
  ``(rows, cols)`` array.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np

from planners.problem import CONTROL_DIM, STATE_DIM

BlockKind = Literal["vector", "points", "matrix"]


@dataclass(frozen=True)
class ParameterBlock:
    """One named block of the parameter vector (``rows x cols`` entries)."""

    name: str
    kind: BlockKind
    rows: int
    cols: int

    @property
    def size(self) -> int:
        return self.rows * self.cols

    def flatten(self, value) -> np.ndarray:
        """``value`` in the order of ``vec(symbol)``; a ``ValueError`` naming the block if it does not fit."""
        array = np.asarray(value, dtype=float)
        if self.kind == "matrix":
            if array.shape != (self.rows, self.cols):
                raise ValueError(f"parameter {self.name}: expected shape {(self.rows, self.cols)}, got {array.shape}")
            return array.ravel(order="F")
        if self.kind == "points" and self.size and array.shape[-1:] != (self.rows,):
            raise ValueError(f"parameter {self.name}: expected points of dimension {self.rows}, got {array.shape}")
        if array.size != self.size:
            raise ValueError(f"parameter {self.name}: expected {self.size} entries, got {array.size}")
        return array.ravel()


class ParameterBlocks:
    """The parameter vector of one CasADi solver, declared block by block.

    ``vector``, ``points`` and ``matrix`` declare a block and return its symbol; :attr:`vector` is
    the solver's ``p``; :meth:`pack` turns ``{name: value}`` into the numbers of ``p`` (every block
    named exactly once; a block of size 0 may be left out).
    """

    def __init__(self) -> None:
        self._blocks: dict[str, ParameterBlock] = {}
        self._symbols: dict[str, ca.SX] = {}

    def _declare(self, name: str, kind: BlockKind, rows: int, cols: int) -> ca.SX:
        if name in self._blocks:
            raise ValueError(f"parameter {name} declared twice")
        self._blocks[name] = ParameterBlock(name, kind, rows, cols)
        self._symbols[name] = ca.SX.sym(name, rows, cols)
        return self._symbols[name]

    def vector(self, name: str, size: int) -> ca.SX:
        """A column of ``size`` entries."""
        return self._declare(name, "vector", size, 1)

    def points(self, name: str, dim: int, count: int) -> ca.SX:
        """``count`` points of dimension ``dim``, one per column."""
        return self._declare(name, "points", dim, count)

    def matrix(self, name: str, rows: int, cols: int) -> ca.SX:
        """A ``rows x cols`` matrix."""
        return self._declare(name, "matrix", rows, cols)

    def weights(self, prefix: str) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        """One agent's goal and weights ``(goal, Q, Qf, R)`` as blocks ``{prefix}goal``, ``{prefix}Q``, ...
        (packed by :func:`weight_values`)."""
        return (
            self.vector(f"{prefix}goal", STATE_DIM),
            self.matrix(f"{prefix}Q", STATE_DIM, STATE_DIM),
            self.matrix(f"{prefix}Qf", STATE_DIM, STATE_DIM),
            self.matrix(f"{prefix}R", CONTROL_DIM, CONTROL_DIM),
        )

    @property
    def vector_symbol(self) -> ca.SX:
        """The solver's parameter vector ``p``: every block's ``vec`` in declaration order."""
        return ca.vertcat(*(ca.vec(s) for s in self._symbols.values()))

    def pack(self, values: Mapping[str, object]) -> np.ndarray:
        """The numbers of :attr:`vector_symbol` for ``values`` (``{block name: array}``)."""
        unknown = sorted(set(values) - set(self._blocks))
        missing = sorted(name for name, block in self._blocks.items() if name not in values and block.size)
        if unknown or missing:
            raise ValueError(f"parameters: unknown {unknown}, missing {missing}")
        parts = [block.flatten(values[name]) for name, block in self._blocks.items() if name in values]
        return np.concatenate(parts) if parts else np.zeros(0)


def weight_values(prefix: str, goal: np.ndarray, weights) -> dict[str, np.ndarray]:
    """``{prefix}goal``, ``{prefix}Q``, ``{prefix}Qf``, ``{prefix}R`` of :meth:`ParameterBlocks.weights`."""
    Q, Qf, R = weights
    return {f"{prefix}goal": goal, f"{prefix}Q": Q, f"{prefix}Qf": Qf, f"{prefix}R": R}
