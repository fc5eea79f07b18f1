"""Solvers built once per problem shape and reused across calls."""

from __future__ import annotations

from planners.corridor_qp import CorridorQP, CorridorShape
from planners.joint_qp import JointCorridorQP, JointShape
from planners.stage1 import CentralNLP, CentralShape
from planners.stage1_scp import CentralSCP


class SolverCache:
    """Holds one built solver per shape. Solvers keep no state between calls (every call
    passes its own initial guess), so sharing a cache never changes a result."""

    def __init__(self) -> None:
        self._central: dict[CentralShape, CentralNLP] = {}
        self._central_scp: dict[CentralShape, CentralSCP] = {}
        self._corridor: dict[CorridorShape, CorridorQP] = {}
        self._joint: dict[JointShape, JointCorridorQP] = {}

    def central(self, shape: CentralShape) -> CentralNLP:
        if shape not in self._central:
            self._central[shape] = CentralNLP(shape)
        return self._central[shape]

    def central_scp(self, shape: CentralShape) -> CentralSCP:
        if shape not in self._central_scp:
            self._central_scp[shape] = CentralSCP(shape)
        return self._central_scp[shape]

    def corridor(self, shape: CorridorShape) -> CorridorQP:
        if shape not in self._corridor:
            self._corridor[shape] = CorridorQP(shape)
        return self._corridor[shape]

    def joint(self, shape: JointShape) -> JointCorridorQP:
        if shape not in self._joint:
            self._joint[shape] = JointCorridorQP(shape)
        return self._joint[shape]

    def __len__(self) -> int:
        return len(self._central) + len(self._central_scp) + len(self._corridor) + len(self._joint)


_DEFAULT = SolverCache()


def default_cache() -> SolverCache:
    """The process-wide cache used when a caller passes none."""
    return _DEFAULT
