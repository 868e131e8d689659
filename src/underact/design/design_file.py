"""Design files (``DESIGN.toml``): which MJCF elements a global design QP may change.

Any hand whose design parameters enter the joint torques linearly can be optimised by the global
QP: **fixed-tendon moment arms** (pulley radii, i.e. torque ratios; the tendon's coefficient on a
joint is ``−moment_arm``) and **joint stiffnesses**. A design file names them::

    [design]
    tendon_force = 1.0                    # [N], the normalisation δ (default 1)

    [[parameter]]
    name = "proximal_arm"
    kind = "moment_arm"                   # a fixed tendon's moment arm on a joint [m]
    entries = [["left_flexor", "left_j1"], ["right_flexor", "right_j1"]]  # shared value
    min = 0.004
    max = 0.012
    # scale = 1.0                         # optional: the MJCF gets value × scale, so a
                                          # parameter can be a ratio to a reference value

    [[parameter]]
    name = "distal_stiffness"
    kind = "stiffness"                    # [N·m/rad] (or N/m for slides)
    joints = ["left_j2", "right_j2"]
    min = 0.005
    max = 0.05

    [[equality]]                          # Σ coefficient · parameter = rhs
    terms = { proximal_arm = 1.0, distal_arm = -2.0 }
    rhs = 0.0

Everything the file does not name keeps its MJCF value. Errors name the file and the field.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from underact.exceptions import InputError
from underact.model.file_fields import read_text

__all__ = ["DesignParameter", "DesignSpace", "load_design"]

_PARAMETER_FIELDS = {"name", "kind", "entries", "joints", "min", "max", "scale"}
_TOP_FIELDS = {"design", "parameter", "equality"}


@dataclass(frozen=True, slots=True, kw_only=True)
class DesignParameter:
    """One linearly entering parameter.

    Attributes
    ----------
    name
        Unique name.
    kind
        ``"moment_arm"`` [m] or ``"stiffness"`` [N·m/rad | N/m].
    entries
        moment_arm: (tendon, joint) pairs that share the value; stiffness: (joint,) 1-tuples.
    low, high
        Bounds, low ≤ high, in the parameter's own unit (before ``scale``).
    scale
        > 0: the MJCF value is ``value × scale`` (1 for a parameter in SI units; a reference
        moment arm [m] or stiffness for a ratio such as the SDM hand's torque ratio).
    """

    name: str
    kind: str
    entries: tuple[tuple[str, ...], ...]
    low: float
    high: float
    scale: float = 1.0

    def mjcf_value(self, value: float) -> float:
        """The MJCF moment arm [m] or stiffness of a parameter value."""
        return float(value) * self.scale


@dataclass(frozen=True, slots=True, kw_only=True)
class DesignSpace:
    """The contents of a design file.

    Attributes
    ----------
    parameters
        In file order.
    equalities
        ``({name: coefficient}, rhs)`` pairs.
    tendon_force
        δ [N] > 0.
    source
        The file, for messages.
    """

    parameters: tuple[DesignParameter, ...]
    equalities: tuple[tuple[Mapping[str, float], float], ...]
    tendon_force: float
    source: str

    def of_kind(self, kind: str) -> tuple[DesignParameter, ...]:
        """The parameters of one kind, in file order."""
        return tuple(p for p in self.parameters if p.kind == kind)


def _error(source: str, where: str, message: str) -> InputError:
    return InputError(f"{source}: {where}: {message}")


def _number(raw: Mapping[str, Any], key: str, source: str, where: str) -> float:
    value = raw.get(key)
    if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
        raise _error(source, f"{where}.{key}", f"must be a finite number, got {value!r}")
    return float(value)


def _check_fields(raw: Mapping[str, Any], allowed: set[str], source: str, where: str) -> None:
    for key in raw:
        if key not in allowed:
            hint = difflib.get_close_matches(key, allowed, n=1)
            suggestion = f"; did you mean {hint[0]!r}?" if hint else ""
            raise _error(source, where, f"unknown field {key!r}{suggestion}")


def _parameter(raw: Any, index: int, source: str) -> DesignParameter:
    where = f"parameter[{index}]"
    if not isinstance(raw, dict):
        raise _error(source, where, "must be a table")
    _check_fields(raw, _PARAMETER_FIELDS, source, where)
    name, kind = raw.get("name"), raw.get("kind")
    if not isinstance(name, str) or not name:
        raise _error(source, f"{where}.name", "must be a non-empty string")
    if kind not in ("moment_arm", "stiffness"):
        raise _error(source, f"{where}.kind", f"must be 'moment_arm' or 'stiffness', got {kind!r}")
    if kind == "moment_arm":
        entries = raw.get("entries")
        if (not isinstance(entries, list) or not entries or not all(
                isinstance(e, list) and len(e) == 2 and all(isinstance(s, str) for s in e)
                for e in entries)):
            raise _error(source, f"{where}.entries", "must list [tendon, joint] pairs")
        pairs: tuple[tuple[str, ...], ...] = tuple((e[0], e[1]) for e in entries)
    else:
        joints = raw.get("joints")
        if not isinstance(joints, list) or not joints or not all(
                isinstance(j, str) for j in joints):
            raise _error(source, f"{where}.joints", "must list joint names")
        pairs = tuple((j,) for j in joints)
    low, high = _number(raw, "min", source, where), _number(raw, "max", source, where)
    if low > high:
        raise _error(source, where, f"min {low} > max {high}")
    scale = _number({"scale": raw.get("scale", 1.0)}, "scale", source, where)
    if scale <= 0:
        raise _error(source, f"{where}.scale", f"must be > 0, got {scale}")
    if kind == "stiffness" and low < 0:
        raise _error(source, f"{where}.min", f"stiffness must be ≥ 0, got {low}")
    return DesignParameter(name=name, kind=kind, entries=pairs, low=low, high=high,
                           scale=scale)


def load_design(path: str | Path) -> DesignSpace:
    """Read and validate a design file (module docstring).

    Raises
    ------
    InputError
        Missing or malformed file, unknown fields, bad bounds, duplicate or unknown names.
    """
    path = Path(path)
    source = str(path)
    try:
        document = tomllib.loads(read_text(path, "design file"))
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"{source}: invalid TOML: {err}") from err
    _check_fields(document, _TOP_FIELDS, source, "top level")
    settings = document.get("design", {})
    _check_fields(settings, {"tendon_force"}, source, "design")
    force = _number({"tendon_force": settings.get("tendon_force", 1.0)}, "tendon_force",
                    source, "design")
    if force <= 0:
        raise _error(source, "design.tendon_force", f"must be > 0 N, got {force}")
    raw_parameters = document.get("parameter", [])
    if not isinstance(raw_parameters, list) or not raw_parameters:
        raise _error(source, "parameter", "declare at least one [[parameter]]")
    parameters = tuple(_parameter(raw, i, source) for i, raw in enumerate(raw_parameters))
    names = [p.name for p in parameters]
    if len(set(names)) != len(names):
        raise _error(source, "parameter", f"duplicate names in {names}")
    _check_disjoint(parameters, source)
    equalities = tuple(_equality(raw, i, source, set(names))
                       for i, raw in enumerate(document.get("equality", [])))
    return DesignSpace(parameters=parameters, equalities=equalities, tendon_force=force,
                       source=source)


def _check_disjoint(parameters: tuple[DesignParameter, ...], source: str) -> None:
    """Each MJCF entry (a tendon's coefficient on a joint, a joint's stiffness) is one value.

    Two parameters on one entry would enter the torques as their sum, while the MJCF can hold
    only one of them.
    """
    owner: dict[tuple[str, ...], str] = {}
    for index, parameter in enumerate(parameters):
        for entry in parameter.entries:
            key = (parameter.kind, *entry)
            if key in owner:
                what = (f"the stiffness of joint {entry[0]!r}" if parameter.kind == "stiffness"
                        else f"the moment arm of tendon {entry[0]!r} on joint {entry[1]!r}")
                raise _error(source, f"parameter[{index}]",
                             f"{parameter.name!r} and {owner[key]!r} both set {what}; "
                             "an MJCF entry takes one parameter")
            owner[key] = parameter.name


def _equality(raw: Any, index: int, source: str,
              names: set[str]) -> tuple[Mapping[str, float], float]:
    where = f"equality[{index}]"
    if not isinstance(raw, dict):
        raise _error(source, where, "must be a table")
    _check_fields(raw, {"terms", "rhs"}, source, where)
    terms = raw.get("terms")
    if not isinstance(terms, dict) or not terms:
        raise _error(source, f"{where}.terms", "must map parameter names to coefficients")
    for name in terms:
        if name not in names:
            hint = difflib.get_close_matches(name, names, n=1)
            suggestion = f"; did you mean {hint[0]!r}?" if hint else ""
            raise _error(source, f"{where}.terms", f"unknown parameter {name!r}{suggestion}")
    coefficients = {name: _number(terms, name, source, f"{where}.terms") for name in terms}
    return coefficients, _number(raw, "rhs", source, where)
