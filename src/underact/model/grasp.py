"""Grasp description: posture, base pose, object reference and contacts (all world frame).

A grasp is purely geometric (the paper's pool grasps): it does not know the actuation. The
analysis combines it with a :class:`~underact.model.hand.Hand`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from types import MappingProxyType
from typing import Any

import numpy as np

from underact.exceptions import GeometryError, ProblemDefinitionError
from underact.model.pose import Pose, _frozen, fields_equal
from underact.typed import FloatArray

__all__ = ["Contact", "ContactType", "Grasp", "GraspObject", "NORMAL_UNIT_TOL"]

NORMAL_UNIT_TOL = 1e-3
"""A contact normal is accepted when ``| |n| − 1 | ≤ NORMAL_UNIT_TOL``, then renormalised."""


_RENORMALISE_ABOVE = 1e-12


class ContactType(StrEnum):
    """Contact model.

    ``point``: point contact with Coulomb friction (force only).
    ``soft``: soft finger: adds a torsional moment about the normal, |m| ≤ torsional_mu·f_n.
    """

    POINT = "point"
    SOFT = "soft"


def _check_coefficient(value: float, what: str) -> float:
    value = float(value)
    if not math.isfinite(value) or value < 0.0:
        raise ProblemDefinitionError(f"{what} must be finite and >= 0, got {value}")
    return value


def _contact_type(value: str, body: str) -> ContactType:
    try:
        return ContactType(value)
    except ValueError:
        raise ProblemDefinitionError(
            f"contact on {body!r}: type must be one of {[t.value for t in ContactType]}, "
            f"got {value!r}") from None


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Contact:
    """One hand–object contact.

    Attributes
    ----------
    body
        Name of the hand body (link or palm) that touches the object.
    point
        (3,) float, [m], world frame: contact location.
    normal
        (3,) float, unit, world frame: points **from the hand into the object**.
    mu
        Coulomb friction coefficient (≥ 0, dimensionless).
    type
        :class:`ContactType`.
    torsional_mu
        [m], soft-finger torsional coefficient: |moment about n| ≤ torsional_mu × normal force.
        Must be 0 for point contacts.
    """

    body: str
    point: FloatArray
    normal: FloatArray
    mu: float
    type: ContactType = ContactType.POINT
    torsional_mu: float = 0.0

    __eq__ = fields_equal
    __hash__ = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        point = _frozen(self.point, (3,), f"contact on {self.body!r}: point")
        normal = _frozen(self.normal, (3,), f"contact on {self.body!r}: normal")
        norm = math.sqrt(float(normal @ normal))
        if abs(norm - 1.0) > NORMAL_UNIT_TOL:
            raise GeometryError(
                f"contact on {self.body!r}: normal must be a unit vector, got norm {norm:.6g}"
            )
        if abs(norm - 1.0) > _RENORMALISE_ABOVE:
            normal = normal / norm  # leave exact-enough unit vectors bit-for-bit (round trips)
            normal.setflags(write=False)
        object.__setattr__(self, "point", point)
        object.__setattr__(self, "normal", normal)
        object.__setattr__(self, "mu", _check_coefficient(self.mu, f"contact on {self.body!r}: mu"))
        object.__setattr__(self, "type", _contact_type(self.type, self.body))
        torsional = _check_coefficient(self.torsional_mu,
                                       f"contact on {self.body!r}: torsional_mu")
        if self.type is ContactType.POINT and torsional != 0.0:
            raise ProblemDefinitionError(
                f"contact on {self.body!r}: torsional_mu={torsional} needs type 'soft'"
            )
        object.__setattr__(self, "torsional_mu", torsional)

    @classmethod
    def from_checked(cls, body: str, point: FloatArray, normal: FloatArray,
                     mu: float) -> Contact:
        """A point contact from arrays the caller has already checked, without re-checking.

        For contacts made by underact itself (:class:`~underact.model.scene.DetectedContact`):
        ``point`` and ``normal`` must be read-only (3,) float arrays, finite, the normal of
        unit length within ``NORMAL_UNIT_TOL``; ``mu`` is still checked (it comes from the
        caller). Anything else: use the constructor.
        """
        mu = float(mu)
        if not (math.isfinite(mu) and mu >= 0.0):
            _check_coefficient(mu, f"contact on {body!r}: mu")  # raises, with the message
        contact = object.__new__(cls)
        for name, value in (("body", body), ("point", point), ("normal", normal), ("mu", mu),
                            ("type", ContactType.POINT), ("torsional_mu", 0.0)):
            object.__setattr__(contact, name, value)
        return contact


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class GraspObject:
    """The grasped object as the analysis sees it.

    Attributes
    ----------
    name
        Free-form label (a built-in name or a mesh path).
    center_of_mass
        (3,) float, [m], world frame: reference point of the object wrench.
    rho
        [m], characteristic length: object torques are divided by ρ so that they weigh like
        forces (max distance from the centre of mass to the surface, for meshes).
    """

    name: str
    center_of_mass: FloatArray
    rho: float

    __eq__ = fields_equal
    __hash__ = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        object.__setattr__(self, "center_of_mass",
                           _frozen(self.center_of_mass, (3,), "object center_of_mass"))
        rho = float(self.rho)
        if not np.isfinite(rho) or rho <= 0.0:
            raise ProblemDefinitionError(f"object rho must be finite and > 0 [m], got {rho}")
        object.__setattr__(self, "rho", rho)


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Grasp:
    """A hand posture in contact with an object.

    Attributes
    ----------
    id
        Identifier, unique within a grasp file.
    joint_values
        Joint name → value [rad for hinges, m for slides]; must name every hand joint.
    object
        :class:`GraspObject`.
    contacts
        Contacts in file order (results keep this order).
    base_pose
        Pose of the hand's base body in the world.
    """

    id: str
    joint_values: Mapping[str, float]
    object: GraspObject
    contacts: tuple[Contact, ...]
    base_pose: Pose = field(default_factory=Pose.identity)
    _arrays: tuple[FloatArray, ...] = field(init=False, repr=False, default=())
    _bodies: tuple[str, ...] = field(init=False, repr=False, default=())

    __eq__ = fields_equal
    __hash__ = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        values = {}
        for name, value in dict(self.joint_values).items():
            value = float(value)
            if not math.isfinite(value):
                raise ProblemDefinitionError(f"grasp {self.id!r}: joint {name!r} is {value}")
            values[str(name)] = value
        object.__setattr__(self, "joint_values", MappingProxyType(values))
        object.__setattr__(self, "contacts", tuple(self.contacts))
        for index, contact in enumerate(self.contacts):
            if not isinstance(contact, Contact):
                raise ProblemDefinitionError(
                    f"grasp {self.id!r}: contacts[{index}] must be a Contact, got "
                    f"{type(contact).__name__}")
        if not self.contacts:
            raise ProblemDefinitionError(f"grasp {self.id!r} has no contacts")
        arrays = (np.array([c.point for c in self.contacts]),
                  np.array([c.normal for c in self.contacts]),
                  np.array([c.mu for c in self.contacts]),
                  np.array([c.torsional_mu for c in self.contacts]))
        for array in arrays:
            array.setflags(write=False)
        object.__setattr__(self, "_arrays", arrays)
        object.__setattr__(self, "_bodies", tuple(c.body for c in self.contacts))

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        # the read-only joint mapping does not pickle; rebuild from a plain dict
        return (_rebuild_grasp, (self.id, dict(self.joint_values), self.object, self.contacts,
                                 self.base_pose))

    @property
    def contact_bodies(self) -> tuple[str, ...]:
        """(k,) hand body of each contact."""
        return self._bodies

    @property
    def contact_points(self) -> FloatArray:
        """(k, 3) float, [m], world frame, read-only."""
        return self._arrays[0]

    @property
    def contact_normals(self) -> FloatArray:
        """(k, 3) float, unit, world frame, hand → object, read-only."""
        return self._arrays[1]

    @property
    def contact_mu(self) -> FloatArray:
        """(k,) float: Coulomb coefficients, read-only."""
        return self._arrays[2]

    @property
    def contact_torsional_mu(self) -> FloatArray:
        """(k,) float, [m]: soft-finger torsion coefficients (0 for point contacts), read-only."""
        return self._arrays[3]


def _rebuild_grasp(grasp_id: str, joint_values: dict[str, float], obj: GraspObject,
                   contacts: tuple[Contact, ...], base_pose: Pose) -> Grasp:
    return Grasp(id=grasp_id, joint_values=joint_values, object=obj, contacts=contacts,
                 base_pose=base_pose)
