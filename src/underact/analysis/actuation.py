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
from underact.typed import FloatArray

__all__ = ["ActuationMode", "GivenTension", "TensionBounds", "TotalTension",
           "resolve_forces"]


def _frozen_mapping(values: Mapping[str, float]) -> Mapping[str, float]:
    return MappingProxyType({str(k): float(v) for k, v in dict(values).items()})


@dataclass(frozen=True, slots=True)
class GivenTension:
    """Known actuator forces [N]; actuators not named pull with 0 N."""

    forces: Mapping[str, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "forces", _frozen_mapping(self.forces))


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
