"""Approach and fully actuated closing, against stopping postures derived in closed form."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from underact.analysis.autograsp import (
    ClosingSettings,
    approach_until_contact,
    close_fully_actuated,
    hand_reach,
)
from underact.exceptions import InputError
from underact.model.annotations import HandAnnotations
from underact.model.collision import CollisionPart
from underact.model.hand import Hand
from underact.model.pose import Pose
from underact.model.scene import Scene

A = 0.02  # box half extent along x [m]; the box is 2A × 0.1 × 0.2 m at the origin
X0 = 0.07  # hinge of the finger at x = X0 (right of the box)
L1, L2 = 0.05, 0.04
SETTINGS = ClosingSettings()
TOUCH = SETTINGS.touch_distance


def _finger(r1: float, r2: float, j2_closing: str, j2_range: str) -> Hand:
    """One two-joint finger hanging along −z; positive angles swing its pads towards −x."""
    return Hand.from_xml_string(f"""
<mujoco>
  <compiler angle="radian"/>
  <custom><text name="underact:closing" data="j1:+1 j2:{j2_closing}"/></custom>
  <worldbody><body name="palm"><geom type="sphere" size="0.002" pos="0 0 0.3"/>
    <body name="link1" pos="{X0} 0 0">
      <joint name="j1" type="hinge" axis="0 1 0" range="0 1.5"/>
      <geom type="sphere" size="{r1}" pos="0 0 -{L1}"/>
      <body name="link2" pos="0 0 -{L1}">
        <joint name="j2" type="hinge" axis="0 1 0" range="{j2_range}"/>
        <geom type="sphere" size="{r2}" pos="0 0 -{L2}"/>
      </body>
    </body>
  </body></worldbody>
</mujoco>""")


def _pad_x(q1: float, q2: float) -> tuple[float, float]:
    """x of the two pad centres (rotation about +y by q swings −z towards −x)."""
    return X0 - L1 * np.sin(q1), X0 - L1 * np.sin(q1) - L2 * np.sin(q1 + q2)


def _close(hand: Hand) -> np.ndarray:
    scene = Scene(hand, [CollisionPart(kind="box", size=(A, 0.05, 0.2))], object_name="box")
    closed = close_fully_actuated(scene, Pose.identity(), HandAnnotations.of(hand),
                                  settings=SETTINGS)
    return closed.joint_values


def test_a_touching_proximal_link_stops_its_joint_while_the_distal_joint_closes_on() -> None:
    r1 = 0.01
    q1, q2 = _close(_finger(r1, 0.004, "-1", "-1.5 0"))  # j2 swings its pad away
    gap1 = _pad_x(q1, q2)[0] - r1 - A
    assert -1e-9 <= gap1 <= TOUCH  # proximal pad on the face, not in it
    q1_touch = np.arcsin((X0 - A - r1) / L1)  # x0 − L1 sin q1 − r1 = A
    assert q1 == pytest.approx(q1_touch, abs=TOUCH / (L1 * np.cos(q1_touch)))
    assert q2 == pytest.approx(-1.5)  # the distal joint went on to its limit


def test_a_touching_distal_link_stops_every_joint_proximal_to_it() -> None:
    r2 = 0.012
    q1, q2 = _close(_finger(0.004, r2, "+1", "0 1.5"))
    assert q1 == pytest.approx(q2)  # both closed at the same rate until the distal touch

    def gap(theta: float) -> float:
        return _pad_x(theta, theta)[1] - r2 - A

    theta = brentq(gap, 0.0, 1.0)
    assert -1e-9 <= gap(q1) <= TOUCH
    assert q1 == pytest.approx(theta, abs=0.01)
    assert _pad_x(q1, q2)[0] - 0.004 - A > TOUCH  # the proximal pad never reached the box


def test_joints_close_to_their_limits_when_nothing_is_in_the_way() -> None:
    hand = _finger(0.004, 0.004, "+1", "0 0.3")
    scene = Scene(hand, [CollisionPart(kind="sphere", size=(0.01,), position=np.array(
        [0.0, 0.0, -0.5]))], object_name="far")
    q = close_fully_actuated(scene, Pose.identity(), HandAnnotations.of(hand),
                             settings=SETTINGS).joint_values
    np.testing.assert_allclose(q, [1.5, 0.3])


def _pinch_hand() -> Hand:
    return Hand.from_xml_string("""
<mujoco>
  <custom><text name="underact:closing" data="left:+1 right:-1"/></custom>
  <worldbody><body name="palm"><geom type="box" size="0.075 0.01 0.005"/>
    <body name="left_pad" pos="-0.075 0 -0.05">
      <joint name="left" type="slide" axis="1 0 0" range="0 0.07"/>
      <geom type="sphere" size="0.008"/></body>
    <body name="right_pad" pos="0.075 0 -0.05">
      <joint name="right" type="slide" axis="1 0 0" range="-0.07 0"/>
      <geom type="sphere" size="0.008"/></body>
  </body></worldbody>
</mujoco>""")


def test_the_hand_moves_in_until_the_palm_touches_then_the_pads_pinch() -> None:
    hand = _pinch_hand()
    half_z = 0.04
    scene = Scene(hand, [CollisionPart(kind="box", size=(A, 0.03, half_z))], object_name="box")
    annotations = HandAnnotations.of(hand)
    reach = hand_reach(scene, annotations)
    start = Pose(np.array([0.0, 0.0, half_z + reach + 0.01]))
    pose = approach_until_contact(scene, start, np.array([0.0, 0.0, -1.0]),
                                  annotations.open_posture, max_travel=0.5, settings=SETTINGS)
    assert pose is not None
    palm_gap = pose.position[2] - 0.005 - half_z
    assert 0.0 <= palm_gap <= TOUCH
    closed = close_fully_actuated(scene, pose, annotations, settings=SETTINGS)
    left, right = closed.joint_values
    assert 0.0 <= 0.075 - left - 0.008 - A <= TOUCH
    assert right == pytest.approx(-left, abs=TOUCH)
    bodies = {c.body for c in closed.contacts}
    assert bodies == {"palm", "left_pad", "right_pad"}


def test_an_approach_that_misses_the_object_returns_none() -> None:
    hand = _pinch_hand()
    scene = Scene(hand, [CollisionPart(kind="box", size=(A, 0.03, 0.04))], object_name="box")
    annotations = HandAnnotations.of(hand)
    start = Pose(np.array([0.5, 0.0, 0.3]))  # the line x = 0.5 passes far beside the box
    assert approach_until_contact(scene, start, np.array([0.0, 0.0, -1.0]),
                                  annotations.open_posture, max_travel=0.6,
                                  settings=SETTINGS) is None


@pytest.mark.parametrize("field", ["joint_step", "touch_distance"])
def test_closing_settings_must_be_positive(field: str) -> None:
    with pytest.raises(InputError, match=field):
        ClosingSettings(**{field: 0.0})


def test_a_pad_sliding_past_the_object_at_a_small_gap_does_not_stall_the_approach() -> None:
    """Conservative advancement alone would move by gap − touch/2 = 0.35 mm per step here."""
    hand = _pinch_hand()
    half_z = 0.04
    scene = Scene(hand, [CollisionPart(kind="box", size=(A, 0.03, half_z))], object_name="box")
    pad_gap = TOUCH + 0.0001  # the left pad slides down the −x face this far from it
    travel = 0.075 - 0.008 - A - pad_gap
    posture = np.array([travel, 0.0])
    start = Pose(np.array([0.0, 0.0, half_z + 0.005 + 0.15]))  # palm 150 mm above the top
    settings = ClosingSettings(max_approach_moves=100)  # the last 50 mm: 143 moves of 0.35 mm
    pose = approach_until_contact(scene, start, np.array([0.0, 0.0, -1.0]), posture,
                                  max_travel=0.5, settings=settings)
    assert pose is not None
    assert 0.0 <= pose.position[2] - 0.005 - half_z <= TOUCH  # stopped by the palm
