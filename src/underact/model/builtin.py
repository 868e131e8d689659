"""Analytic test hands: planar tendon–pulley fingers generated as MJCF.

Each finger is a chain of hinge joints whose links lie along the finger frame's +x axis and flex
towards its −z axis (positive joint angle), all joint axes along the finger frame's +y axis. A
finger is placed with its base position and ``xyaxes`` (MJCF orientation: images of the finger
frame's x and y axes in the palm frame).

Tendon models
-------------
``"fixed"``
    One MuJoCo fixed tendon per finger, ``L = −Σ r_j q_j``: constant moment arms r_j [m], the
    pulley model. A tension δ gives joint torques ``r_j δ`` (flexion).
``"spatial"``
    One MuJoCo spatial tendon per finger through routing sites on the palmar side: for joint j a
    site at ``(−s, 0, −h_j)`` before the joint (in the proximal link) and ``(s, 0, −h_j)`` after it
    (in the distal link), ``s = site_spacing``, ``h_j = moment_arms[j]``. The segment crossing
    joint j has moment arm ``s·sin(q_j/2) + h_j·cos(q_j/2)`` (the routing-point model of the
    paper's Fig 1), equal to the pulley model's ``r_j = h_j`` at ``q_j = 0``. The route is valid
    while the two sites have not crossed, ``q_j < 2·atan(s/h_j)`` (the tendon length
    ``2(s cos(q/2) − h sin(q/2))`` stays positive).

Coactuation: with ``coactuation`` given, one actuator named ``"hand"`` pulls all finger tendons with
those ratios (a pulley tree), declared as ``<custom><text name="underact:coactuation:hand">``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from underact.exceptions import ModelError
from underact.typed import FloatArray

__all__ = ["FingerSpec", "finger_link_frames", "planar_hand_xml"]

TendonModel = Literal["fixed", "spatial"]


@dataclass(frozen=True, slots=True, kw_only=True)
class FingerSpec:
    """One planar finger.

    Attributes
    ----------
    name
        Prefix of the finger's bodies (``NAME_1``, ``NAME_2``, …), joints (``NAME_j1``, …) and
        tendon (``NAME_flexor``).
    link_lengths
        (n,) [m], joint-to-joint (last: joint to tip) distances.
    moment_arms
        (n,) [m], r_j of the pulley model (route offset h_j of the spatial model).
    stiffness
        (n,) [N·m/rad], joint spring stiffness.
    spring_reference
        (n,) [rad], spring rest angles.
    joint_range
        (2,) [rad], limits shared by all joints of the finger.
    position
        (3,) [m], finger base in the palm frame.
    xyaxes
        (6,), finger frame x and y axes in the palm frame.
    link_radius
        [m], capsule radius of the link geoms (visual/collision only).
    link_box
        ``(half_width, half_thickness)`` [m]: box link geoms instead of capsules, spanning
        ``[link_gap, length − link_gap]`` along the link, ``half_width`` along the joint axis.
    link_gap
        [m], free space each side of a joint when ``link_box`` is set (the paper's joint radius r).
    site_spacing
        [m], distance s of spatial routing sites from the joint along the link.
    """

    name: str
    link_lengths: Sequence[float]
    moment_arms: Sequence[float]
    stiffness: Sequence[float]
    spring_reference: Sequence[float] | None = None
    joint_range: tuple[float, float] = (0.0, 1.6)
    position: Sequence[float] = (0.0, 0.0, 0.0)
    xyaxes: Sequence[float] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)
    link_radius: float = 0.006
    link_box: tuple[float, float] | None = None
    link_gap: float = 0.0
    site_spacing: float = 0.015
    _n: int = field(init=False, default=0)

    def __post_init__(self) -> None:
        n = len(self.link_lengths)
        if n == 0 or len(self.moment_arms) != n or len(self.stiffness) != n:
            raise ModelError(f"finger {self.name!r}: link_lengths, moment_arms and stiffness "
                             "must be non-empty and of equal length")
        if self.spring_reference is not None and len(self.spring_reference) != n:
            raise ModelError(f"finger {self.name!r}: spring_reference needs {n} values")
        object.__setattr__(self, "_n", n)

    @property
    def num_joints(self) -> int:
        """Number of joints (= links) of the finger."""
        return self._n

    def joint_names(self) -> list[str]:
        """MJCF joint names in chain order."""
        return [f"{self.name}_j{j + 1}" for j in range(self._n)]

    def body_names(self) -> list[str]:
        """MJCF body names in chain order."""
        return [f"{self.name}_{j + 1}" for j in range(self._n)]


def _fmt(values: Sequence[float] | FloatArray) -> str:
    return " ".join(f"{float(v):.12g}" for v in values)


def _finger_bodies(finger: FingerSpec, tendon: TendonModel, indent: str) -> list[str]:
    lines: list[str] = []
    rest = finger.spring_reference or [0.0] * finger.num_joints
    for j in range(finger.num_joints):
        pad = indent + "  " * j
        pos = _fmt(finger.position) if j == 0 else _fmt([finger.link_lengths[j - 1], 0, 0])
        orient = f' xyaxes="{_fmt(finger.xyaxes)}"' if j == 0 else ""
        length = finger.link_lengths[j]
        lines.append(f'{pad}<body name="{finger.name}_{j + 1}" pos="{pos}"{orient}>')
        lines.append(
            f'{pad}  <joint name="{finger.name}_j{j + 1}" type="hinge" axis="0 1 0" '
            f'range="{_fmt(finger.joint_range)}" stiffness="{finger.stiffness[j]:.12g}" '
            f'springref="{rest[j]:.12g}"/>'
        )
        lines.append(pad + "  " + _link_geom(finger, length))
        if tendon == "spatial":
            s = finger.site_spacing
            lines.append(f'{pad}  <site name="{finger.name}_in{j + 1}" '
                         f'pos="{s:.12g} 0 {-finger.moment_arms[j]:.12g}" size="0.001"/>')
            if j + 1 < finger.num_joints:
                lines.append(
                    f'{pad}  <site name="{finger.name}_out{j + 1}" '
                    f'pos="{length - s:.12g} 0 {-finger.moment_arms[j + 1]:.12g}" size="0.001"/>'
                )
    for j in reversed(range(finger.num_joints)):
        lines.append(indent + "  " * j + "</body>")
    return lines


def _link_geom(finger: FingerSpec, length: float) -> str:
    if finger.link_box is None:
        return (f'<geom type="capsule" fromto="0 0 0 {length:.12g} 0 0" '
                f'size="{finger.link_radius:.12g}" mass="0.01"/>')
    half_length = 0.5 * length - finger.link_gap
    if half_length <= 0:
        raise ModelError(f"finger {finger.name!r}: link_gap {finger.link_gap} leaves no link "
                         f"of length {length}")
    width, thickness = finger.link_box
    return (f'<geom type="box" pos="{0.5 * length:.12g} 0 0" '
            f'size="{half_length:.12g} {width:.12g} {thickness:.12g}" mass="0.01"/>')


def _base_sites(finger: FingerSpec, indent: str) -> list[str]:
    """Routing site in the palm, at distance s before the finger's first joint."""
    x_axis = np.array(finger.xyaxes[:3], dtype=float)
    y_axis = np.array(finger.xyaxes[3:], dtype=float)
    x_axis /= np.linalg.norm(x_axis)
    z_axis = np.cross(x_axis, y_axis - (y_axis @ x_axis) * x_axis)
    z_axis /= np.linalg.norm(z_axis)
    site = (np.asarray(finger.position, dtype=float) - finger.site_spacing * x_axis
            - finger.moment_arms[0] * z_axis)
    return [f'{indent}<site name="{finger.name}_out0" pos="{_fmt(site)}" size="0.001"/>']


def _tendon_block(fingers: Sequence[FingerSpec], tendon: TendonModel) -> list[str]:
    lines = ["  <tendon>"]
    for finger in fingers:
        if tendon == "fixed":
            lines.append(f'    <fixed name="{finger.name}_flexor">')
            for joint, arm in zip(finger.joint_names(), finger.moment_arms, strict=True):
                lines.append(f'      <joint joint="{joint}" coef="{-float(arm):.12g}"/>')
            lines.append("    </fixed>")
        else:
            lines.append(f'    <spatial name="{finger.name}_flexor" width="0.0008">')
            lines.append(f'      <site site="{finger.name}_out0"/>')
            for j in range(finger.num_joints):
                lines.append(f'      <site site="{finger.name}_in{j + 1}"/>')
                if j + 1 < finger.num_joints:
                    lines.append(f'      <site site="{finger.name}_out{j + 1}"/>')
            lines.append("    </spatial>")
    lines.append("  </tendon>")
    return lines


def planar_hand_xml(
    fingers: Sequence[FingerSpec],
    *,
    tendon: TendonModel = "fixed",
    coactuation: Sequence[float] | None = None,
    palm_half_size: Sequence[float] = (0.03, 0.015, 0.005),
    model_name: str = "planar_hand",
    symmetry: tuple[Sequence[tuple[str, str]], Sequence[float]] | None = None,
) -> str:
    """MJCF text of a palm (the base body ``palm``) carrying planar tendon fingers.

    Parameters
    ----------
    fingers
        Finger specifications; names must be unique.
    tendon
        ``"fixed"`` (constant moment arms) or ``"spatial"`` (routing sites), see module docs.
    coactuation
        Ratios, one per finger: a single actuator ``"hand"`` pulls finger i's tendon with
        ``tension_i = ratio_i × a``. None: each tendon is its own actuator.
    palm_half_size
        (3,) [m], half-extents of the palm box geom.
    model_name
        MJCF model name.
    symmetry
        ``(joint pairs, quaternion)`` declared as the hand's symmetry for transposes
        (:mod:`underact.model.annotations`), or None.
    """
    names = [f.name for f in fingers]
    if len(set(names)) != len(names):
        raise ModelError(f"finger names must be unique, got {names}")
    if coactuation is not None and len(coactuation) != len(fingers):
        raise ModelError("coactuation needs one ratio per finger")
    lines = [f'<mujoco model="{model_name}">', '  <compiler angle="radian" autolimits="true"/>',
             "  <option gravity=\"0 0 0\"/>"]
    custom = []
    if coactuation is not None:
        data = " ".join(f"{f.name}_flexor:{float(r):.12g}"
                        for f, r in zip(fingers, coactuation, strict=True))
        custom.append(f'    <text name="underact:coactuation:hand" data="{data}"/>')
    if symmetry is not None:
        pairs = " ".join(f"{a}:{b}" for a, b in symmetry[0])
        custom += [f'    <text name="underact:symmetry:joints" data="{pairs}"/>',
                   f'    <numeric name="underact:symmetry:rotation" data="{_fmt(symmetry[1])}"/>']
    if custom:
        lines += ["  <custom>", *custom, "  </custom>"]
    lines += ["  <worldbody>", '    <body name="palm">',
              f'      <geom name="palm" type="box" size="{_fmt(palm_half_size)}" mass="0.1"/>']
    for finger in fingers:
        if tendon == "spatial":
            lines += _base_sites(finger, "      ")
        lines += _finger_bodies(finger, tendon, "      ")
    lines += ["    </body>", "  </worldbody>"]
    lines += _tendon_block(fingers, tendon)
    lines.append("</mujoco>")
    return "\n".join(lines) + "\n"


def finger_link_frames(finger: FingerSpec, joint_values: Sequence[float] | FloatArray) -> tuple[
        FloatArray, FloatArray]:
    """Closed-form planar kinematics of a finger, in the finger frame's x–z plane.

    Independent of MuJoCo, for tests and for building example grasps.

    Returns
    -------
    origins
        (n, 2) float, [m]: joint positions (x, z) in the finger frame.
    directions
        (n, 2) float: unit link directions (x, z); link j points along
        ``(cos φ_j, −sin φ_j)`` with ``φ_j = q_1 + … + q_j``.
    """
    q = np.asarray(joint_values, dtype=float)
    phi = np.cumsum(q)
    directions = np.column_stack((np.cos(phi), -np.sin(phi)))
    origins = np.zeros((finger.num_joints, 2))
    for j in range(1, finger.num_joints):
        origins[j] = origins[j - 1] + finger.link_lengths[j - 1] * directions[j - 1]
    return origins, directions
