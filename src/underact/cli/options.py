"""Parsing of CLI option values into library objects (kept apart so it is unit-testable)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import typer

from underact.analysis.actuation import ActuationMode, GivenTension, TensionBounds, TotalTension
from underact.exceptions import ProblemDefinitionError

__all__ = ["parse_actuation"]


def _parse_number(text: str, option: str, item: str) -> float:
    try:
        value = float(text)
    except ValueError as err:
        raise ProblemDefinitionError(f"{option} {item!r}: {text!r} is not a number") from err
    if math.isnan(value):
        raise ProblemDefinitionError(f"{option} {item!r}: NaN is not a force")
    return value


def _split(item: str, option: str, form: str) -> tuple[str, str]:
    name, sep, value = item.partition("=")
    if not sep or not name:
        raise ProblemDefinitionError(f"{option} {item!r}: expected {form}")
    return name.strip(), value.strip()


def parse_actuation(*, tendon_forces: Sequence[str], total_tension: float | None,
                    tension_bounds: Sequence[str]) -> ActuationMode:
    """Turn ``--tendon-force``, ``--total-tension`` and ``--tension-bounds`` into a mode.

    Raises
    ------
    typer.BadParameter
        No mode or several modes given: a usage error (exit code 2, with the usage line).
    ProblemDefinitionError
        A malformed item.
    """
    given = sum(bool(x) for x in (tendon_forces, total_tension is not None, tension_bounds))
    if given != 1:
        raise typer.BadParameter(
            "choose exactly one: --tendon-force NAME=N (known forces), "
            "--total-tension N (free forces summing to N) or --tension-bounds NAME=LO:HI "
            "(free forces within bounds)", param_hint="the actuation")
    if total_tension is not None:
        return TotalTension(total_tension)
    if tendon_forces:
        forces: dict[str, float] = {}
        for item in tendon_forces:
            name, value = _split(item, "--tendon-force", "NAME=NEWTONS")
            _once(name, forces, "--tendon-force")
            forces[name] = _parse_number(value, "--tendon-force", item)
            if forces[name] < 0:
                raise ProblemDefinitionError(f"--tendon-force {item!r}: a tendon force must be "
                                             "≥ 0 N (tendons only pull)")
        return GivenTension(forces)
    lower: dict[str, float] = {}
    upper: dict[str, float] = {}
    seen: dict[str, str] = {}
    for item in tension_bounds:
        name, value = _split(item, "--tension-bounds", "NAME=LO:HI (either may be empty)")
        _once(name, seen, "--tension-bounds")
        seen[name] = item
        lo, sep, hi = value.partition(":")
        if not sep:
            raise ProblemDefinitionError(f"--tension-bounds {item!r}: expected NAME=LO:HI")
        if lo:
            lower[name] = _parse_number(lo, "--tension-bounds", item)
        if hi:
            upper[name] = _parse_number(hi, "--tension-bounds", item)
        if lo and hi and lower[name] > upper[name]:
            raise ProblemDefinitionError(f"--tension-bounds {item!r}: the lower bound exceeds "
                                         "the upper one")
    return TensionBounds(lower=lower, upper=upper)


def _once(name: str, given: Mapping[str, object], option: str) -> None:
    if name in given:
        raise ProblemDefinitionError(f"{option}: {name!r} is given twice; give each actuator "
                                     "once")
