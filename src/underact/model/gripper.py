"""The paper's two-finger tendon gripper (Ciocarlie & Allen, §4.2, Fig 4), built from its design.

Geometry (SI units; the paper quotes mm and N·mm/rad)
-----------------------------------------------------
Each finger has three links of length ``d`` joined by revolute joints whose centre lies halfway
across a gap of ``2r`` between the links (``r``: the joint radius), so consecutive joint centres
are ``d + 2r`` apart — the kinematics follow the design, unlike the original implementation's
fixed link length. Joint 0 sits ``r`` below the palm face. The fingers hang along the palm's −z
axis, ``finger_spacing`` apart along x, and flex towards each other (joint angles θ ≥ 0).

Tendon route
------------
One spatial tendon per finger runs on the flexion side through routing sites: for joint i, the
exit site of the proximal body (the palm for i = 0) and the entry site of the distal link lie
``r`` from the joint centre along their links, offset ``l_i`` towards the flexion side (``l_i``
may be negative: the extension side). The tendon is anchored at the entry of the last link. The
segment crossing joint i has moment arm

    m_i(θ_i) = l_i·cos(θ_i/2) + r·sin(θ_i/2)        (for the derivation see ``route_matrix``)

while the two sites have not crossed, θ_i < 2·atan(r/l_i) for l_i > 0 (always for l_i ≤ 0).
One actuator ``hand`` pulls both finger tendons with ratio 1 (the paper's pulley): an actuator
force a puts tension a in each finger's tendon, and the paper's normalisation is a = 1 N.

Joint torques: ``τ = a·(B(θ) p + a(θ)) − K θ`` with ``p = [l_0 … l_5, r, d]`` (left finger
joints 0–2, right 3–5), the paper's eq 9 (its springs rest at θ = 0).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from underact.exceptions import ModelError
from underact.model.builtin import FingerSpec, planar_hand_xml
from underact.typed import FloatArray
from underact.warnings import ModelWarning

__all__ = ["GripperDesign", "gripper_xml", "route_matrix", "route_validity_limit"]

JOINTS_PER_FINGER = 3
PARAMETER_NAMES = ("l0", "l1", "l2", "l3", "l4", "l5", "r", "d")


@dataclass(frozen=True, slots=True, kw_only=True)
class GripperDesign:
    """Design parameters of the gripper (module docstring).

    Attributes
    ----------
    route_offsets
        (6,) [m], l_0 … l_5: left finger joints 0–2, then right finger joints 0–2.
    joint_radius
        r [m] > 0.
    link_length
        d [m] > 0.
    stiffness
        (6,) [N·m/rad] ≥ 0, joint springs (1 N·mm/rad = 0.001 N·m/rad), rest at θ = 0.
    joint_range
        (2,) [rad], shared by all joints.
    finger_spacing
        [m], distance between the two fingers' joint-0 centres.
    link_width, link_thickness
        [m], box size of each link across and along the flexion direction; the tendon offsets
        should stay within ±thickness/2 to lie inside the link.
    """

    route_offsets: Sequence[float] = (0.005,) * 6
    joint_radius: float = 0.005
    link_length: float = 0.020
    stiffness: Sequence[float] = (0.001,) * 6
    joint_range: tuple[float, float] = (0.0, math.pi / 2)
    finger_spacing: float = 0.10
    link_width: float = 0.02
    link_thickness: float = 0.012

    def __post_init__(self) -> None:
        offsets = np.asarray(self.route_offsets, dtype=float)
        stiffness = np.asarray(self.stiffness, dtype=float)
        if offsets.shape != (6,) or not np.all(np.isfinite(offsets)):
            raise ModelError(f"route_offsets needs 6 finite values [m], got {self.route_offsets}")
        if stiffness.shape != (6,) or not np.all(np.isfinite(stiffness)) or np.any(
                stiffness < 0):
            raise ModelError(f"stiffness needs 6 values ≥ 0 [N·m/rad], got {self.stiffness}")
        for name in ("joint_radius", "link_length", "finger_spacing", "link_width",
                     "link_thickness"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ModelError(f"{name} must be > 0 m, got {value!r}")
        low, high = self.joint_range
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise ModelError(f"joint_range must be finite with low < high, got "
                             f"{self.joint_range}")

    @classmethod
    def ad_hoc(cls) -> GripperDesign:
        """The paper's ad-hoc baseline: l_i = 5 mm, k_i = 1 N·mm/rad, r = 5 mm, d = 20 mm."""
        return cls()

    @property
    def parameters(self) -> FloatArray:
        """(8,) [m], p = [l_0 … l_5, r, d] of eq 9."""
        return np.array([*self.route_offsets, self.joint_radius, self.link_length], dtype=float)


def route_validity_limit(offset: float, joint_radius: float) -> float:
    """[rad]: the largest joint angle at which the route across a joint is valid.

    The entry and exit sites cross at ``θ = 2·atan(r / l)`` when ``l > 0``; never otherwise.
    """
    return 2.0 * math.atan2(joint_radius, offset) if offset > 0 else math.pi


def gripper_xml(design: GripperDesign, *, model_name: str = "paper_gripper") -> str:
    """MJCF of the gripper (module docstring), loadable by :class:`~underact.model.hand.Hand`.

    Warns (:class:`~underact.warnings.ModelWarning`) when the joint range exceeds a route's
    validity limit (the sites would cross before the joint limit).
    """
    _warn_invalid_routes(design)
    r, d = design.joint_radius, design.link_length
    palm_half = (0.5 * design.finger_spacing + design.link_width, design.link_width,
                 0.005)
    fingers = []
    for index, (name, side) in enumerate((("left", -1.0), ("right", 1.0))):
        rows = slice(JOINTS_PER_FINGER * index, JOINTS_PER_FINGER * (index + 1))
        fingers.append(FingerSpec(
            name=name, link_lengths=(d + 2 * r,) * JOINTS_PER_FINGER,
            moment_arms=tuple(design.route_offsets[rows]),
            stiffness=tuple(design.stiffness[rows]), joint_range=design.joint_range,
            position=(side * 0.5 * design.finger_spacing, 0.0, -palm_half[2] - r),
            xyaxes=(0, 0, -1, 0, side, 0), site_spacing=r,
            link_box=(0.5 * design.link_width, 0.5 * design.link_thickness), link_gap=r))
    pairs = list(zip(fingers[0].joint_names(), fingers[1].joint_names(), strict=True))
    return planar_hand_xml(fingers, tendon="spatial", coactuation=(1.0, 1.0),
                           palm_half_size=palm_half, model_name=model_name,
                           symmetry=(pairs, (0.0, 0.0, 0.0, 1.0)))


def route_matrix(joint_values: FloatArray) -> tuple[FloatArray, FloatArray]:
    """B(θ) and a(θ) of eq 9: tendon joint torques per unit tendon tension, ``B p + a``.

    Derivation: across joint i (centre at the origin, proximal link along +x, flexion side +y)
    the exit site is ``P1 = (−r, l)`` and the entry site ``P2 = R(θ)(r, l)``. The tendon pulls
    P2 towards P1, so the flexion torque per unit tension is ``(P2 × P1)_z / |P1 − P2|`` with
    ``P2 × P1 = 2 (r c − l s)(l c + r s)`` and ``|P1 − P2| = 2 (r c − l s)``, c = cos(θ/2),
    s = sin(θ/2): the moment arm ``l c + r s``, linear in (l, r) and independent of d. (The
    paper's link-by-link sum over entry, exit and direction-change forces, eq 17–20, reduces to
    the same once the internal tendon forces of each rigid link cancel.)

    Parameters
    ----------
    joint_values
        (6,) float, [rad]: θ_0 … θ_5 in the order of ``route_offsets``.

    Returns
    -------
    B
        (6, 8) float: columns l_0 … l_5 [dimensionless], r, d.
    a
        (6,) float, [m]: zero for this route model (kept for eq 9's form).
    """
    theta = np.asarray(joint_values, dtype=float)
    if theta.shape != (6,):
        raise ModelError(f"joint_values needs 6 angles, got shape {theta.shape}")
    matrix = np.zeros((6, 8))
    matrix[np.arange(6), np.arange(6)] = np.cos(0.5 * theta)
    matrix[:, 6] = np.sin(0.5 * theta)
    return matrix, np.zeros(6)


def _warn_invalid_routes(design: GripperDesign) -> None:
    high = design.joint_range[1]
    for index, offset in enumerate(design.route_offsets):
        limit = route_validity_limit(float(offset), design.joint_radius)
        if high > limit + 1e-6:  # [rad]; optimised offsets sit on their bounds to ~1e-9
            warnings.warn(f"gripper joint {index}: route offset {offset * 1e3:.3g} mm with "
                          f"joint radius {design.joint_radius * 1e3:.3g} mm is valid up to "
                          f"{math.degrees(limit):.1f}°, but the joint range reaches "
                          f"{math.degrees(high):.1f}°", ModelWarning, stacklevel=3)
