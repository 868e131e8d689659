"""The three ways of treating the actuator forces in the equilibrium analysis (paper §3).

========================= ===================================================================
mode                      meaning
========================= ===================================================================
:class:`GivenTension`     actuator forces known: "does this actuation hold the grasp?"
:class:`TotalTension`     forces unknown, ``Σ a = total``: the paper's "sum to a prespecified
                          level" — "which actuation balances this grasp best?"
:class:`TensionBounds`    forces unknown within ``lower ≤ a ≤ upper``
========================= ===================================================================

Actuator forces are in N and are nonnegative: tendons only pull. Names are the hand's actuator
names (:attr:`underact.model.hand.Hand.actuator_names`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from underact.exceptions import ModelError, ProblemDefinitionError, format_choices
from underact.typed import FloatArray, IntArray

__all__ = ["ActuationBlocks", "ActuationMode", "GivenTension", "TensionBounds", "TotalTension",
           "build_actuation_blocks", "resolve_forces"]


def _frozen_mapping(values: Mapping[str, float]) -> Mapping[str, float]:
    return MappingProxyType({str(k): float(v) for k, v in dict(values).items()})


@dataclass(frozen=True, slots=True)
class GivenTension:
    """Known actuator forces [N]; actuators not named pull with 0 N."""

    forces: Mapping[str, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "forces", _frozen_mapping(self.forces))

    def __reduce__(self) -> tuple[object, tuple[object, ...]]:
        return (GivenTension, (dict(self.forces),))


@dataclass(frozen=True, slots=True)
class TotalTension:
    """Unknown actuator forces [N] that sum to ``total`` > 0."""

    total: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.total) and self.total > 0):
            raise ProblemDefinitionError(f"total tension must be finite and > 0 N, "
                                         f"got {self.total}")


@dataclass(frozen=True, slots=True)
class TensionBounds:
    """Unknown actuator forces within bounds [N]; defaults lower 0, upper +inf."""

    lower: Mapping[str, float] = field(default_factory=dict)
    upper: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "lower", _frozen_mapping(self.lower))
        object.__setattr__(self, "upper", _frozen_mapping(self.upper))

    def __reduce__(self) -> tuple[object, tuple[object, ...]]:
        return (TensionBounds, (dict(self.lower), dict(self.upper)))


ActuationMode = GivenTension | TotalTension | TensionBounds


def resolve_forces(values: Mapping[str, float], names: Sequence[str], *, default: float,
                   what: str) -> FloatArray:
    """Order an actuator-name mapping into an (n_actuator,) vector.

    Raises
    ------
    ModelError
        An unknown actuator name (the message lists the valid ones).
    ProblemDefinitionError
        A NaN or negative force.
    """
    unknown = sorted(set(values) - set(names))
    if unknown:
        raise ModelError(f"{what}: unknown actuators {unknown}; valid actuators: "
                         f"{format_choices(names)}")
    vector = np.array([values.get(name, default) for name in names], dtype=float)
    bad = [n for n, v in zip(names, vector, strict=True) if np.isnan(v) or v < 0]
    if bad:
        raise ProblemDefinitionError(f"{what}: forces must be >= 0 N (tendons only pull); "
                                     f"check {bad}")
    return vector


@dataclass(frozen=True, slots=True)
class ActuationBlocks:
    """The actuation part of the equilibrium problem (see :mod:`underact.analysis.problem`)."""

    mode: str
    num_free: int
    offset: FloatArray  # (n_actuator,) a_0 [N], or (B, n_actuator) per grasp (given tensions)
    extra_actuator: FloatArray  # (r, n_free) coefficients of a' in the extra rows
    extra_rhs: FloatArray  # (r,) [N]
    slack_rows: IntArray  # actuators with a finite upper bound (last rows of the extra block)
    tension_scale: float | FloatArray  # [N], or (B,) per grasp
    tension_floor: float | FloatArray  # [N] least total tension any admissible actuation
    # applies, or (B,) per grasp


def build_grasp_actuation_blocks(actuations: Sequence[ActuationMode], names: tuple[str, ...],
                                 ratio: FloatArray) -> ActuationBlocks:
    """Blocks of a batch whose grasps each have their own given tensions (offset (B, n_act)).

    Raises
    ------
    ProblemDefinitionError
        A mode other than :class:`GivenTension` (their variables differ per mode), or as
        :func:`build_actuation_blocks`.
    """
    others = sorted({type(a).__name__ for a in actuations if not isinstance(a, GivenTension)})
    if others:
        raise ProblemDefinitionError("per-grasp actuations must all be GivenTension; got "
                                     f"{others}")
    known = set(names)
    forces = [a.forces for a in actuations if isinstance(a, GivenTension)]
    offsets = np.array([[f.get(n, 0.0) for n in names] for f in forces],
                       dtype=float).reshape(len(forces), len(names))
    bad = [i for i, f in enumerate(forces) if not f.keys() <= known]
    bad += np.flatnonzero(~(np.isfinite(offsets) & (offsets >= 0)).all(axis=1)).tolist()
    if bad:  # the single-mode checks give the message
        build_actuation_blocks(actuations[min(bad)], names, ratio)
    tension = offsets @ (ratio.sum(axis=0) if len(names) else np.zeros(0))
    return ActuationBlocks("given", 0, offsets, np.zeros((0, 0)), np.zeros(0),
                           np.zeros(0, dtype=np.intp), tension, tension.copy())


def build_actuation_blocks(actuation: ActuationMode, names: tuple[str, ...],
                           ratio: FloatArray) -> ActuationBlocks:
    """Actuation rows, offsets and scales of the equilibrium QP for one actuation mode.

    Raises
    ------
    ModelError
        Unknown actuator names.
    ProblemDefinitionError
        Negative, NaN or crossed forces/bounds, or free forces on a hand without actuators.
    """
    n_act = len(names)
    column_sum = ratio.sum(axis=0) if n_act else np.zeros(0)
    none = np.zeros(0, dtype=np.intp)
    if isinstance(actuation, GivenTension):
        forces = resolve_forces(actuation.forces, names, default=0.0, what="given tension")
        if not np.all(np.isfinite(forces)):
            raise ProblemDefinitionError("given tensions must be finite")
        tension = float(column_sum @ forces)
        return ActuationBlocks("given", 0, forces, np.zeros((0, 0)), np.zeros(0), none,
                                tension, tension)
    if n_act == 0:
        raise ProblemDefinitionError("the hand has no actuators, so its forces cannot be free")
    if isinstance(actuation, TotalTension):
        return ActuationBlocks("total", n_act, np.zeros(n_act), np.ones((1, n_act)),
                                np.array([actuation.total]), none,
                                float(actuation.total * column_sum.max()),
                                float(actuation.total * column_sum.min()))
    if isinstance(actuation, TensionBounds):
        return _bounds_blocks(actuation, names, column_sum)
    raise ProblemDefinitionError(f"unknown actuation mode {actuation!r}")


def _bounds_blocks(actuation: TensionBounds, names: tuple[str, ...],
                   column_sum: FloatArray) -> ActuationBlocks:
    lower = resolve_forces(actuation.lower, names, default=0.0, what="lower tension bounds")
    upper = resolve_forces(actuation.upper, names, default=np.inf, what="upper tension bounds")
    if not np.all(np.isfinite(lower)):
        raise ProblemDefinitionError("lower tension bounds must be finite")
    crossed = [n for n, lo, hi in zip(names, lower, upper, strict=True) if lo > hi]
    if crossed:
        raise ProblemDefinitionError(f"tension bounds: lower > upper for {crossed}")
    finite = np.flatnonzero(np.isfinite(upper))
    rows = np.zeros((finite.size, len(names)))
    rows[np.arange(finite.size), finite] = 1.0
    reach = np.where(np.isfinite(upper), upper, lower)
    return ActuationBlocks("bounds", len(names), lower, rows, upper[finite] - lower[finite],
                            finite.astype(np.intp), float(column_sum @ reach),
                            float(column_sum @ lower))
