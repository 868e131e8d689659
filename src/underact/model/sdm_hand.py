"""A Harvard/SDM-style hand (Dollar & Howe): four two-joint compliant fingers, one actuator.

Dimensions used (documented choices; the SDM hand's published proportions, rounded):

* palm 140 mm × 140 mm × 20 mm; fingers on a 60 mm-radius circle at 45°, 135°, 225° and 315°,
  each flexing towards the palm's centre line (two opposed pairs);
* proximal link 70 mm, distal link 45 mm, capsule radius 9 mm;
* joint ranges −15° to 90° (all joints flex with positive angles);
* spring rest angles (``springref``), the zero-force posture: proximal −15° (splayed outward, on
  its opening limit), distal +30° (curled inward), so that the open hand's fingertips span about
  130 mm — wider than the paper's objects — and an approaching finger presents its palmar side;
  the SDM hand's fingers are pre-curved in the same way;
* fixed tendons (pulley model): proximal moment arm 10 mm, distal = torque_ratio × 10 mm;
  joint springs: proximal 0.05 N·m/rad, distal = stiffness_ratio × 0.05 N·m/rad;
* one actuator ``hand`` pulling the four finger tendons through a pulley tree with ratio ¼
  each (equal tension in every finger; a blocked finger does not stop the others).

Torque convention: generalised joint torques, τ_j = r_j δ for the tendon (δ = finger tendon
tension) — not the "link torques" the original implementation mixed in. The torque ratio is
r_distal / r_proximal and the stiffness ratio k_distal / k_proximal, the paper's two design
parameters (its Fig 3 sweeps 0.2–1.0 and 0.1–1.0).
"""

from __future__ import annotations

import math

from underact.exceptions import ModelError
from underact.model.builtin import FingerSpec, planar_hand_xml

__all__ = ["FINGER_NAMES", "PROXIMAL_ARM", "PROXIMAL_STIFFNESS", "REST_ANGLES", "sdm_hand_xml"]

FINGER_NAMES = ("f1", "f2", "f3", "f4")
PROXIMAL_ARM = 0.010  # [m]
PROXIMAL_STIFFNESS = 0.05  # [N·m/rad]
_RADIUS = 0.060  # [m] finger bases on this circle
_LINKS = (0.070, 0.045)  # [m]
REST_ANGLES = (math.radians(-15.0), math.radians(30.0))  # [rad] proximal, distal springref
JOINT_RANGE = (math.radians(-15.0), math.pi / 2)  # [rad] both joints


def _finger(name: str, angle: float, torque_ratio: float, stiffness_ratio: float) -> FingerSpec:
    """A finger at ``angle`` on the base circle, hanging along −z, flexing towards the axis."""
    c, s = math.cos(angle), math.sin(angle)
    # finger frame: x = palm −z (the finger hangs down), z = radial outward, so positive angles
    # (flexion towards finger −z) close towards the palm's axis; y = z × x
    y_axis = (-s, c, 0.0)
    return FingerSpec(name=name, link_lengths=_LINKS,
                      moment_arms=(PROXIMAL_ARM, torque_ratio * PROXIMAL_ARM),
                      stiffness=(PROXIMAL_STIFFNESS, stiffness_ratio * PROXIMAL_STIFFNESS),
                      spring_reference=REST_ANGLES, joint_range=JOINT_RANGE,
                      position=(_RADIUS * c, _RADIUS * s, -0.01),
                      xyaxes=(0.0, 0.0, -1.0, *y_axis), link_radius=0.009)


def sdm_hand_xml(*, torque_ratio: float = 0.6, stiffness_ratio: float = 0.5) -> str:
    """MJCF of the SDM-style hand with the given distal/proximal ratios (module docstring).

    Raises
    ------
    ModelError
        A ratio that is not a finite number > 0.
    """
    for name, value in (("torque_ratio", torque_ratio), ("stiffness_ratio", stiffness_ratio)):
        if not (math.isfinite(value) and value > 0):
            raise ModelError(f"{name} must be a finite number > 0, got {value!r}")
    fingers = [_finger(name, math.radians(45.0 + 90.0 * i), torque_ratio, stiffness_ratio)
               for i, name in enumerate(FINGER_NAMES)]
    pairs = [(f"{a}_j{j}", f"{b}_j{j}") for a, b in (("f1", "f3"), ("f2", "f4"))
             for j in (1, 2)]
    return planar_hand_xml(fingers, tendon="fixed", coactuation=(0.25,) * 4,
                           palm_half_size=(0.07, 0.07, 0.01), model_name="sdm_hand",
                           symmetry=(pairs, (0.0, 0.0, 0.0, 1.0)))
