"""The CasADi parameter blocks (planners.solvers.parameters): the numbers a call packs bind to the
symbols the solver was built with, block by block, whatever their kind and order."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from planners.solvers.parameters import ParameterBlocks, weight_values


def bound_values(blocks: ParameterBlocks, symbols: dict[str, ca.SX], values: dict) -> dict[str, np.ndarray]:
    """What each symbol evaluates to when the solver's ``p`` is the packed ``values``."""
    p = blocks.vector_symbol
    out = {}
    for name, symbol in symbols.items():
        f = ca.Function("f", [p], [symbol])
        out[name] = np.asarray(f(blocks.pack(values)))
    return out


def test_each_symbol_receives_its_own_values():
    blocks = ParameterBlocks()
    symbols = {
        "offset": blocks.vector("offset", 6),
        "normal": blocks.points("normal", 2, 3),
        "Q": blocks.matrix("Q", 2, 3),
        "scale": blocks.vector("scale", 1),
    }
    normal = np.arange(6.0).reshape(3, 2) + 10  # three points (x, y)
    Q = np.arange(6.0).reshape(2, 3) + 100
    offset = np.arange(6.0).reshape(2, 3) + 1000  # [b][k], C order
    got = bound_values(blocks, symbols, {"Q": Q, "scale": 7.0, "offset": offset, "normal": normal})
    np.testing.assert_array_equal(got["offset"].ravel(), offset.ravel())
    np.testing.assert_array_equal(got["normal"], normal.T)  # column j is point j
    np.testing.assert_array_equal(got["Q"], Q)
    assert got["scale"].item() == 7.0


def test_weights_bind_to_the_cost_matrices():
    blocks = ParameterBlocks()
    goal, Q, Qf, R = blocks.weights("a0_")
    values = weight_values(
        "a0_", np.arange(4.0), (np.diag([1.0, 2, 3, 4]), 2 * np.eye(4), np.array([[1, 2], [3, 4.0]]))
    )
    got = bound_values(blocks, {"goal": goal, "Q": Q, "R": R}, values)
    np.testing.assert_array_equal(got["goal"].ravel(), np.arange(4.0))
    np.testing.assert_array_equal(got["Q"], np.diag([1.0, 2, 3, 4]))
    np.testing.assert_array_equal(got["R"], [[1, 2], [3, 4]])  # not its transpose


def test_a_missing_unknown_or_misshapen_block_is_named():
    blocks = ParameterBlocks()
    blocks.vector("gap", 3)
    blocks.points("normal", 2, 2)
    blocks.vector("interval_gap", 0)  # empty: may be left out
    with pytest.raises(ValueError, match=r"missing \['normal'\]"):
        blocks.pack({"gap": np.zeros(3)})
    with pytest.raises(ValueError, match=r"unknown \['gaps'\]"):
        blocks.pack({"gap": np.zeros(3), "normal": np.zeros((2, 2)), "gaps": 1.0})
    with pytest.raises(ValueError, match="parameter gap: expected 3 entries, got 4"):
        blocks.pack({"gap": np.zeros(4), "normal": np.zeros((2, 2))})
    with pytest.raises(ValueError, match="parameter normal: expected points of dimension 2"):
        blocks.pack({"gap": np.zeros(3), "normal": np.zeros((4, 1))})
    assert blocks.pack({"gap": np.ones(3), "normal": np.zeros((2, 2))}).shape == (7,)
    with pytest.raises(ValueError, match="declared twice"):
        blocks.vector("gap", 1)
