"""Underactuated closing against postures and contact orders derived by hand.

Test finger (planar, palm frame = world frame, palm at the origin): the base of finger ``f`` is at
B = (0.05, 0, 0); its links point along u(α) = (cos α, 0, −sin α) for absolute link angle α and
flex towards n(α) = du/dα = (−sin α, 0, −cos α). A free joint j with constant moment arm r_j,
stiffness k_j and rest 0 sits at θ_j = r_j a / k_j under tendon tension a (clamped to its range).
A sphere of radius R centred at P + (ρ + R) n(α) touches the capsule (radius ρ) at the point P of
its axis exactly when the link reaches angle α.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from underact.analysis.closing import (
    TendonClosingSettings,
    TendonMechanism,
    close_underactuated,
    closing_force,
    trace_closing,
)
from underact.design.sweep import _grid_variant
from underact.design.sweep_builtin import sdm_design_space
from underact.exceptions import ModelError, ProblemDefinitionError
from underact.model.builtin import FingerSpec, planar_hand_xml
from underact.model.builtin_hands import load_hand
from underact.model.collision import CollisionPart
from underact.model.grasp import GraspObject
from underact.model.hand import Hand
from underact.model.pose import Pose
from underact.model.scene import Scene
from underact.model.sdm_hand import PROXIMAL_ARM, PROXIMAL_STIFFNESS, REST_ANGLES

L1, L2, RADIUS, SPHERE = 0.05, 0.03, 0.006, 0.005  # [m]
R1, R2, K1, K2 = 0.01, 0.005, 0.05, 0.05  # [m], [N·m/rad]
RANGE = (-0.2, 1.6)  # [rad]
SETTINGS = TendonClosingSettings(touch_distance=1e-4)
OBJECT = GraspObject(name="spheres", center_of_mass=np.zeros(3), rho=0.05)


def _u(angle: float, side: float = 1.0) -> np.ndarray:
    return np.array([side * math.cos(angle), 0.0, -math.sin(angle)])


def _n(angle: float, side: float = 1.0) -> np.ndarray:
    return np.array([-side * math.sin(angle), 0.0, -math.cos(angle)])


def _finger(name: str, side: float, arms: tuple[float, float] = (R1, R2),
            stiffness: tuple[float, float] = (K1, K2)) -> FingerSpec:
    axes = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0) if side > 0 else (-1.0, 0.0, 0.0, 0.0, -1.0, 0.0)
    return FingerSpec(name=name, link_lengths=(L1, L2), moment_arms=arms, stiffness=stiffness,
                      spring_reference=(0.0, 0.0), joint_range=RANGE,
                      position=(0.05 * side, 0.0, 0.0), xyaxes=axes, link_radius=RADIUS)


def _hand(fingers: list[FingerSpec], tendon: str = "fixed") -> Hand:
    return Hand.from_xml_string(planar_hand_xml(fingers, tendon=tendon,  # type: ignore[arg-type]
                                                coactuation=(1.0,) * len(fingers)))


def _sphere_touching(base: np.ndarray, link_angle: float, along: float,
                     side: float = 1.0) -> CollisionPart:
    centre = base + along * _u(link_angle, side) + (RADIUS + SPHERE) * _n(link_angle, side)
    return CollisionPart(kind="sphere", size=(SPHERE,), position=centre)


FAR = CollisionPart(kind="sphere", size=(0.01,), position=np.array([0.0, 0.0, 1.0]))


def _close(hand: Hand, parts: list[CollisionPart], force: float | None,
           settings: TendonClosingSettings = SETTINGS):
    scene = Scene(hand, parts, object_name="spheres")
    return close_underactuated(scene, Pose.identity(), TendonMechanism(hand),
                               grasp_object=OBJECT, mu=0.5, force=force, settings=settings)


def test_free_finger_settles_at_the_spring_tendon_balance() -> None:
    hand = _hand([_finger("f", 1.0, arms=(0.01, 0.006), stiffness=(0.05, 0.02))])
    closing = _close(hand, [FAR], force=3.0)
    # θ = K⁻¹ Rᵀ δ: 0.01·3/0.05 and 0.006·3/0.02
    np.testing.assert_allclose(closing.joint_values, [0.6, 0.9], atol=1e-3)
    assert closing.final is None and not closing.trace.events
    assert closing.verdict is None and not closing.stable_throughout


def test_closing_force_closes_the_free_hand_exactly() -> None:
    hand = _hand([_finger("f", 1.0, arms=(0.01, 0.006), stiffness=(0.05, 0.02))])
    mechanism = TendonMechanism(hand)
    # smallest a with r_j a / k_j ≥ 1.6 for both joints: max(0.05·1.6/0.01, 0.02·1.6/0.006)
    assert closing_force(mechanism) == pytest.approx(8.0, rel=1e-12)
    np.testing.assert_allclose(_close(hand, [FAR], force=None).joint_values, [1.6, 1.6],
                               atol=1e-9)
    below = _close(hand, [FAR], force=7.5).joint_values
    np.testing.assert_allclose(below, [0.01 * 7.5 / 0.05, 1.6], atol=1e-3)


def test_a_closing_joint_without_a_limit_has_no_closing_force() -> None:
    """No finite force takes an unlimited joint to its limit: refused, naming the joint (it
    used to come back as inf N and fail later as non-JSON sweep inputs)."""
    text = planar_hand_xml([_finger("f", 1.0, arms=(0.01, 0.006), stiffness=(0.05, 0.02))],
                           tendon="fixed", coactuation=(1.0,))
    assert text.count('range="-0.2 1.6"') == 2
    hand = Hand.from_xml_string(text.replace('range="-0.2 1.6"', "", 1))  # f_j1 loses its range
    with pytest.raises(ModelError, match=r"\['f_j1'\] close without a limit.*--force"):
        closing_force(TendonMechanism(hand))
    np.testing.assert_allclose(_close(hand, [FAR], force=3.0).joint_values, [0.6, 0.9],
                               atol=1e-3)  # a given force still closes it: θ = K⁻¹ Rᵀ δ


def test_spatial_tendon_finger_settles_where_its_moment_arms_balance() -> None:
    spacing, offsets, stiffness, force = 0.015, (0.008, 0.006), (0.05, 0.05), 4.0
    finger = FingerSpec(name="f", link_lengths=(L1, L2), moment_arms=offsets,
                        stiffness=stiffness, spring_reference=(0.0, 0.0), joint_range=(0.0, 2.0),
                        position=(0.05, 0.0, 0.0), link_radius=RADIUS, site_spacing=spacing)
    hand = _hand([finger], tendon="spatial")
    closing = _close(hand, [FAR], force=force)
    # k q = a (s sin(q/2) + h cos(q/2)), the routing-point moment arm, solved independently
    expected = [brentq(lambda q, h=h, k=k: k * q - force * (spacing * math.sin(q / 2)
                                                             + h * math.cos(q / 2)), 0.0, 2.0)
                for h, k in zip(offsets, stiffness, strict=True)]
    np.testing.assert_allclose(closing.joint_values, expected, atol=1e-3)


def test_blocked_proximal_link_stops_and_the_distal_joint_keeps_closing() -> None:
    base = np.array([0.05, 0.0, 0.0])
    hand = _hand([_finger("f", 1.0)])
    phi = 0.6  # the proximal link meets the sphere at θ1 = 0.6 rad
    closing = _close(hand, [_sphere_touching(base, phi, 0.02)], force=10.0)
    # θ1 stops at φ; θ2 = r2 a / k2 = 1.0 rad as if nothing happened
    tolerance = SETTINGS.touch_distance / 0.02 + 1e-6
    assert closing.joint_values[0] == pytest.approx(phi, abs=tolerance)
    assert closing.joint_values[1] == pytest.approx(R2 * 10.0 / K2, abs=1e-9)
    (event,) = closing.trace.events
    assert event.touched == ("f_1",)
    # touch when r1 a s / k1 = φ
    assert event.ramp == pytest.approx(K1 * phi / (R1 * 10.0), abs=tolerance * K1 / R1 / 10)
    assert [c.body for c in closing.contacts] == ["f_1"]


def _settled_angle(joint: np.ndarray, centre: np.ndarray, side: float, guess: float) -> float:
    """Absolute link angle α at which the link through ``joint`` along u(α) is at gap g (the
    settle gap, touch/2) from the sphere at ``centre``: |(c − joint) × u(α)| − (ρ + R) = g,
    solved just before the touching angle ``guess`` (the link approaches from below)."""
    gap = 0.5 * SETTINGS.touch_distance
    offset = centre - joint

    def excess(alpha: float) -> float:
        return float(np.linalg.norm(np.cross(offset, _u(alpha, side)))) - RADIUS - SPHERE - gap

    return float(brentq(excess, guess - 0.05, guess))


def test_contact_order_on_three_spheres_is_the_hand_derived_one() -> None:
    force = 10.0  # every free joint moves at dθ/ds = r a / k: 2 rad proximal, 1 rad distal
    f_base, g_base = np.array([0.05, 0.0, 0.0]), np.array([-0.05, 0.0, 0.0])
    phi_a, phi_c, psi_b = 0.6, 1.0, 0.7
    sphere_a = _sphere_touching(f_base, phi_a, 0.02)  # f proximal at s ≈ 0.3
    sphere_c = _sphere_touching(g_base, phi_c, 0.02, side=-1.0)  # g proximal at s ≈ 0.5
    joint_2 = f_base + L1 * _u(phi_a)
    centre_b = joint_2 + 0.02 * _u(phi_a + psi_b) + (RADIUS + SPHERE) * _n(phi_a + psi_b)
    sphere_b = CollisionPart(kind="sphere", size=(SPHERE,), position=centre_b)  # f distal
    hand = _hand([_finger("f", 1.0), _finger("g", -1.0)])
    closing = _close(hand, [sphere_a, sphere_b, sphere_c], force=force)
    events = closing.trace.events
    assert [e.touched for e in events] == [("f_1",), ("g_1",), ("f_2",)]
    # every touch settles at gap touch/2: solve each link's settling angle from the geometry
    theta_a = _settled_angle(f_base, sphere_a.position, 1.0, phi_a)
    theta_c = _settled_angle(g_base, sphere_c.position, -1.0, phi_c)
    stopped_joint_2 = f_base + L1 * _u(theta_a)
    theta_b = _settled_angle(stopped_joint_2, centre_b, 1.0, theta_a + psi_b + 0.01) - theta_a
    # the settle band is ± 5 % of touch/2 in gap: ≤ 2.5e-6 m over levers ≥ 0.02 m
    tolerance = 0.05 * SETTINGS.touch_distance / 0.02 + 1e-9
    np.testing.assert_allclose([e.ramp for e in events], [theta_a / 2, theta_c / 2, theta_b],
                               atol=tolerance)
    expected = [theta_a, theta_b, theta_c, 1.0]  # f: both stopped; g: distal free to r2 a / k2
    np.testing.assert_allclose(closing.joint_values, expected, atol=tolerance)
    assert len(closing.event_results) == 3 and closing.final is not None
    for event in events:  # every event carries the force it happened at
        np.testing.assert_allclose(event.forces, [force * event.ramp])


def test_no_link_sinks_into_the_object() -> None:
    base = np.array([0.05, 0.0, 0.0])
    hand = _hand([_finger("f", 1.0)])
    scene = Scene(hand, [_sphere_touching(base, 0.6, 0.02)], object_name="spheres")
    settings = TendonClosingSettings(record_trajectory=True)
    trace = trace_closing(scene, Pose.identity(), TendonMechanism(hand), force=10.0,
                          settings=settings)
    assert trace.trajectory is not None
    for q in trace.trajectory[1]:
        scene.place(Pose.identity(), q)
        assert float(np.min(scene.body_distances())) >= 0.0


@pytest.mark.parametrize(("torque_ratio", "stiffness_ratio"),
                         [(0.2, 0.1), (0.6, 0.3), (1.0, 1.0), (0.4, 0.8)])
def test_sdm_ratios_shape_the_pre_contact_posture_as_the_closed_form(
        torque_ratio: float, stiffness_ratio: float) -> None:
    base = load_hand("sdm")
    hand = _grid_variant(base, sdm_design_space(),
                         {"torque_ratio": torque_ratio, "stiffness_ratio": stiffness_ratio})
    force = 8.0  # [N] actuator; each finger's tendon pulls a/4
    scene = Scene(hand, [FAR], object_name="far")
    closing = close_underactuated(scene, Pose(np.array([0.0, 0.0, 0.5]),
                                              np.array([1.0, 0.0, 0.0, 0.0])),
                                  TendonMechanism(hand), grasp_object=OBJECT, mu=0.5,
                                  force=force)
    tension = force / 4
    proximal = REST_ANGLES[0] + PROXIMAL_ARM * tension / PROXIMAL_STIFFNESS
    distal = REST_ANGLES[1] + (torque_ratio * PROXIMAL_ARM * tension
                               / (stiffness_ratio * PROXIMAL_STIFFNESS))
    np.testing.assert_allclose(closing.joint_values, [proximal, distal] * 4, atol=1e-9)


def test_limp_joint_and_bad_force_are_refused() -> None:
    hand = _hand([_finger("f", 1.0, stiffness=(0.05, 0.0))])
    with pytest.raises(ModelError, match="f_j2"):
        TendonMechanism(hand)
    good = _hand([_finger("f", 1.0)])
    with pytest.raises(ProblemDefinitionError, match="force"):
        _close(good, [FAR], force=-1.0)
    with pytest.raises(ProblemDefinitionError, match="joint_step"):
        TendonClosingSettings(joint_step=0.0)


def test_compiled_closing_equals_the_python_stepping() -> None:
    """The numba loop runs Closer.step's algorithm through MuJoCo's C functions: the same
    events (to the bit), postures, touched links, query counts and final contacts."""
    from underact.analysis._closing_native import native_path
    from underact.analysis.closing_steps import Closer
    from underact.design import sweep as sweep_module
    from underact.design.sweep_builtin import builtin_sweep
    from underact.model._native_distance import native_distances

    if native_distances() is None:
        pytest.skip("libmujoco cannot be loaded through ctypes on this platform")
    spec = builtin_sweep("sdm", grid="torque_ratio=0.2;1.0,stiffness_ratio=0.1;1.0",
                         approaches_per_object=6)
    cache = sweep_module._cache(spec)
    compared = events = 0
    for obj in (2, 4):  # toy plane and telephone receiver: several events per closing
        scene, reach = sweep_module._scene(cache, spec, obj)
        for design in spec.designs:
            mechanism = sweep_module._mechanism(cache, spec, tuple(float(v) for v in design))
            for index, approach in enumerate(cache.pool.approaches[obj]):
                touch = sweep_module._first_touch(cache, scene, reach, mechanism.rest,
                                                  cache.objects[obj], (obj, index), approach,
                                                  spec.closing.touch_distance)
                if touch is None:
                    continue
                traces = []
                for native in (True, False):
                    scene.native = native
                    traces.append(trace_closing(scene, touch, mechanism,
                                                force=spec.closing_force(),
                                                settings=spec.closing))
                scene.native = True
                compiled, python = traces
                assert compiled.steps == python.steps
                assert len(compiled.events) == len(python.events)
                for a, b in zip((*compiled.events, compiled.final),
                                (*python.events, python.final), strict=True):
                    assert a.ramp == b.ramp and a.touched == b.touched
                    np.testing.assert_array_equal(a.joint_values, b.joint_values)
                    assert [c.body for c in a.contacts] == [c.body for c in b.contacts]
                    for c, d in zip(a.contacts, b.contacts, strict=True):
                        np.testing.assert_array_equal(c.point, d.point)
                        np.testing.assert_array_equal(c.normal, d.normal)
                compared += 1
                events += len(python.events)
    assert compared >= 10 and events >= 10
    scene.native = False
    assert native_path(Closer(scene, touch, mechanism, np.ones(1), spec.closing)) is None


@pytest.mark.parametrize("mu", [-0.5, math.nan])
def test_bad_mu_is_refused_before_the_closing_runs(mu: float) -> None:
    hand = _hand([_finger("f", 1.0, arms=(0.01, 0.006), stiffness=(0.05, 0.02))])
    scene = Scene(hand, [FAR], object_name="spheres")
    with pytest.raises(ProblemDefinitionError, match="^mu must be finite"):
        close_underactuated(scene, Pose.identity(), TendonMechanism(hand),
                            grasp_object=OBJECT, mu=mu, force=3.0)
