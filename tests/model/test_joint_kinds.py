"""Slide joints and wrapping spatial tendons, against closed forms derived here."""

from __future__ import annotations

import numpy as np
import pytest

from underact import Contact, GivenTension, Grasp, GraspObject, Hand, Verdict, analyze_grasp
from underact.model.pose import Pose

SLIDER = """
<mujoco><compiler angle="radian"/>
 <worldbody><body name="palm"><geom type="box" size=".02 .02 .02"/>
  <body name="rod"><joint name="push" type="slide" axis="1 0 0" range="0 0.1"
        stiffness="200" springref="0.01"/>
   <geom type="capsule" fromto="0 0 0 0.05 0 0" size="0.005" mass="0.01"/>
  </body></body></worldbody>
 <tendon><fixed name="cable"><joint joint="push" coef="-1"/></fixed></tendon>
</mujoco>
"""


def test_slide_joint_pushes_with_tension_minus_spring():
    """A tendon with L = −q pulls the slider forward with its tension δ; the spring resists with
    k (q − q0). A contact at the rod tip with normal +x carries f = δ − k (q − q0) [N]."""
    hand = Hand.from_xml_string(SLIDER)
    q, tension = 0.03, 9.0
    grasp = Grasp(id="push", joint_values={"push": q},
                  contacts=(Contact(body="rod", point=(q + 0.05, 0, 0), normal=(1, 0, 0),
                                    mu=0.0),),
                  object=GraspObject(name="wall", center_of_mass=(0.2, 0, 0), rho=0.05))
    result = analyze_grasp(hand, grasp, actuation=GivenTension({"cable": tension}))
    assert result.verdict is Verdict.UNBALANCED  # one contact pushes a free object
    assert result.normal_forces[0] == pytest.approx(tension - 200 * (q - 0.01), rel=1e-9)
    np.testing.assert_allclose(result.residual_force, [tension - 200 * (q - 0.01), 0, 0],
                               rtol=1e-9)
    weak = analyze_grasp(hand, grasp, actuation=GivenTension({"cable": 1.0}))
    assert weak.verdict is Verdict.SLIP  # the spring would need the contact to pull


WRAPPED = """
<mujoco><compiler angle="radian"/>
 <worldbody><body name="palm"><geom type="box" size=".02 .02 .01" pos="-0.03 0 0"/>
   <geom name="pulley" type="cylinder" fromto="0 -0.005 0 0 0.005 0" size="{r}"
         contype="0" conaffinity="0"/>
   <site name="a" pos="-0.02 0 {h}"/><site name="side" pos="0 0 {side}"/>
   <body name="link"><joint name="j" axis="0 1 0" range="0 1.5"/>
    <geom type="capsule" fromto="0 0 0 .05 0 0" size=".005" mass="0.01"/>
    <site name="b" pos="0.02 0 {h}"/>
   </body></body></worldbody>
 <tendon><spatial name="t"><site site="a"/><geom geom="pulley" sidesite="side"/>
  <site site="b"/></spatial></tendon>
</mujoco>
"""


def test_tendon_wrapped_on_a_pulley_has_the_pulley_radius_as_moment_arm(rng):
    """A tendon on the outer side of the bend wraps the cylinder: L = L0 + r q exactly, so its
    moment arm is the pulley radius r at every angle (the pulley model, here as an extensor)."""
    r = 0.008
    hand = Hand.from_xml_string(WRAPPED.format(r=r, h=r, side=2 * r))
    for q in rng.uniform(0.05, 1.4, 10):
        kin = hand.compute_kinematics(np.array([q]), base_pose=Pose(), contact_bodies=[],
                                      contact_points=np.zeros((0, 3)), limit_tolerance=0.0)
        assert kin.tendon_jacobian[0, 0] == pytest.approx(r, rel=1e-9)
