"""Contact detection in hand + object scenes, against contacts known in closed form."""

from __future__ import annotations

import numpy as np
import pytest

from underact.exceptions import GeometryError, ProblemDefinitionError
from underact.model.collision import CollisionPart
from underact.model.hand import Hand
from underact.model.household import builtin_object
from underact.model.pose import Pose
from underact.model.scene import Scene

HALF = np.array([0.02, 0.03, 0.04])  # box half extents [m]
PAD_RADIUS = 0.008


def _pinch_hand(width: float = 0.15) -> Hand:
    """Palm with two sphere pads on slide joints along x at z = −0.05 (palm frame)."""
    return Hand.from_xml_string(f"""
<mujoco>
  <custom><text name="underact:closing" data="left:+1 right:-1"/></custom>
  <worldbody>
    <body name="palm">
      <geom type="box" size="{width / 2} 0.01 0.005"/>
      <body name="left_pad" pos="-{width / 2} 0 -0.05">
        <joint name="left" type="slide" axis="1 0 0" range="0 0.07"/>
        <geom type="sphere" size="{PAD_RADIUS}"/>
      </body>
      <body name="right_pad" pos="{width / 2} 0 -0.05">
        <joint name="right" type="slide" axis="1 0 0" range="-0.07 0"/>
        <geom type="sphere" size="{PAD_RADIUS}"/>
      </body>
    </body>
  </worldbody>
</mujoco>""")


def _box_scene(hand: Hand) -> Scene:
    return Scene(hand, [CollisionPart(kind="box", size=tuple(HALF))], object_name="box")


def test_pinch_on_a_box_gives_face_points_and_inward_normals() -> None:
    hand = _pinch_hand()
    scene = _box_scene(hand)
    z = 0.01  # pads at height z, palm at z + 0.05
    gap = 0.0002  # [m] pads this far from the faces
    travel = 0.075 - HALF[0] - PAD_RADIUS - gap
    scene.place(Pose(np.array([0.0, 0.005, z + 0.05])), np.array([travel, -travel]))
    contacts = {c.body: c for c in scene.detect_contacts()}
    assert set(contacts) == {"left_pad", "right_pad"}
    left, right = contacts["left_pad"], contacts["right_pad"]
    np.testing.assert_allclose(left.point, [-HALF[0], 0.005, z], atol=1e-4)
    np.testing.assert_allclose(right.point, [HALF[0], 0.005, z], atol=1e-4)
    np.testing.assert_allclose(left.normal, [1.0, 0.0, 0.0], atol=1e-6)  # hand → object
    np.testing.assert_allclose(right.normal, [-1.0, 0.0, 0.0], atol=1e-6)
    assert left.distance == pytest.approx(gap, abs=1e-9)


def test_contacts_beyond_the_touch_distance_are_not_contacts() -> None:
    hand = _pinch_hand()
    scene = _box_scene(hand)
    travel = 0.075 - HALF[0] - PAD_RADIUS - 0.003  # 3 mm away: within margin, not touching
    scene.place(Pose(np.array([0.0, 0.0, 0.06])), np.array([travel, -travel]))
    assert scene.detect_contacts() == []
    assert np.min(scene.body_distances()) == pytest.approx(0.003, abs=1e-9)


def test_box_corner_contacts_of_a_flat_palm_are_kept_and_face_down() -> None:
    hand = _pinch_hand(width=0.03)  # palm 30 mm × 20 mm, narrower than the box top
    scene = _box_scene(hand)
    scene.place(Pose(np.array([0.0, 0.0, HALF[2] + 0.005 + 0.0001])), np.zeros(2))
    contacts = scene.detect_contacts()
    palm = [c for c in contacts if c.body == "palm"]
    assert palm, "a palm resting on the box top must touch it"
    for contact in palm:
        np.testing.assert_allclose(contact.normal, [0.0, 0.0, -1.0], atol=1e-6)
        assert contact.point[2] == pytest.approx(HALF[2], abs=1e-4)
        assert np.all(np.abs(contact.point[:2]) <= [0.015 + 1e-6, 0.01 + 1e-6])


def _ring_finger() -> Hand:
    """A palm with one thin capsule finger along y (radius 5 mm), no joints to speak of."""
    return Hand.from_xml_string("""
<mujoco><worldbody><body name="palm">
  <geom type="sphere" size="0.003"/>
  <body name="finger"><joint name="j" type="slide" axis="0 0 1" range="0 0.01"/>
    <geom type="capsule" fromto="0 -0.08 0 0 0.08 0" size="0.005"/></body>
</body></worldbody></mujoco>""")


def _mug_handle() -> tuple[np.ndarray, float, float]:
    """Centre of the handle arc, its radius and the tube radius [m], object frame.

    The mug (household docs): body radius 41 mm on the z axis of its construction frame, handle
    six capsules (tube radius 6 mm) between points every 30° on an arc of radius 24 mm about
    (x, z) = (44, 50) mm; the object frame is centred on its bounding box.
    """
    mug = builtin_object("mug")
    axis_x = mug.bounds[0, 0] + 0.041
    return np.array([axis_x + 0.044, 0.0, mug.bounds[0, 2] + 0.050]), 0.024, 0.006


def test_a_finger_through_the_mug_handle_touches_nothing_but_its_hull_would() -> None:
    mug = builtin_object("mug")
    centre, _, _ = _mug_handle()
    body_surface = centre[0] - 0.044 + 0.041
    hole = np.array([body_surface + 0.0105, 0.0, centre[2]])  # mid-way, 21 mm hole
    hand = _ring_finger()
    scene = Scene(hand, mug.collision_parts(), object_name="mug")
    scene.place(Pose(hole), np.zeros(1))
    assert scene.detect_contacts() == []
    assert np.all(scene.body_distances() > 0.002)
    hull = mug.mesh.convex_hull
    hull_part = CollisionPart(kind="mesh", vertices=np.asarray(hull.vertices),
                              faces=np.asarray(hull.faces))
    hull_scene = Scene(hand, [hull_part], object_name="mug hull")
    hull_scene.place(Pose(hole), np.zeros(1))
    assert np.min(hull_scene.body_distances()) < -0.005  # the hull fills the hole


def test_a_finger_pressed_on_the_handle_touches_its_two_inner_chords() -> None:
    """Finger axis on the arc's symmetry line, 0.2 mm from the chords at ±15°.

    The chords between the arc points at 0° and ±30° lie at 24·cos 15° from the arc centre with
    normals at ±15°; a finger axis at (centre + s, z_c) is (24 mm − s)·cos 15° from both, so
    surfaces are g apart for s = 24 mm − (6 + 5 mm + g)/cos 15°.
    """
    mug = builtin_object("mug")
    centre, arc_radius, tube = _mug_handle()
    finger_radius, gap = 0.005, 0.0002
    tilt = np.radians(15.0)
    s = arc_radius - (tube + finger_radius + gap) / np.cos(tilt)
    axis = centre + [s, 0.0, 0.0]
    scene = Scene(_ring_finger(), mug.collision_parts(), object_name="mug")
    scene.place(Pose(axis), np.zeros(1))
    contacts = sorted(scene.detect_contacts(), key=lambda c: c.normal[2])
    assert [c.body for c in contacts] == ["finger", "finger"]
    for contact, sign in zip(contacts, (-1.0, 1.0), strict=True):
        normal = np.array([np.cos(tilt), 0.0, sign * np.sin(tilt)])
        np.testing.assert_allclose(contact.normal, normal, atol=1e-6)
        expected = axis + (finger_radius + gap) * normal
        np.testing.assert_allclose(contact.point[[0, 2]], expected[[0, 2]], atol=1e-4)
        assert contact.distance == pytest.approx(gap, abs=1e-6)


def test_scene_rejects_empty_parts_and_bad_margin() -> None:
    hand = _pinch_hand()
    with pytest.raises(GeometryError, match="no collision parts"):
        Scene(hand, [], object_name="nothing")
    with pytest.raises(GeometryError, match="margin"):
        Scene(hand, [CollisionPart(kind="sphere", size=(0.01,))], object_name="s", margin=0.0)


def test_body_distances_are_exact_within_the_margin_and_never_too_large() -> None:
    """Against mj_geomDistance over every hand-geom × part pair (MuJoCo's reported contacts
    miss some pairs within the margin and overstate others; the scene must not)."""
    import mujoco

    from underact.model.builtin_hands import load_hand
    from underact.model.objects import get_object

    hand = load_hand("sdm")
    scene = Scene(hand, get_object("mug").collision_parts(), object_name="mug", margin=0.02)
    model, data = scene.model, scene.data
    body_of = np.asarray(model.geom_bodyid)
    hand_geoms = [g for g in range(model.ngeom)
                  if not scene.object_geoms[g] and model.geom_contype[g]]
    parts = np.flatnonzero(scene.object_geoms)
    fromto = np.zeros(6)
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(40):
        quaternion = rng.normal(size=4)
        pose = Pose(rng.uniform(-0.15, 0.15, 3), quaternion / np.linalg.norm(quaternion))
        scene.place(pose, rng.uniform(-0.2, 1.5, hand.nv))
        distances = scene.body_distances()
        for body in {int(body_of[g]) for g in hand_geoms}:
            true = min(mujoco.mj_geomDistance(model, data, g, int(p), 1.0, fromto)
                       for g in hand_geoms if body_of[g] == body for p in parts)
            if true < 0:
                continue  # penetrating: depths are not compared
            assert distances[body] <= true + 1e-9
            if true < scene.margin:
                assert distances[body] == pytest.approx(true, abs=1e-9)
                checked += 1
    assert checked > 10


def test_native_distances_equal_the_python_loop() -> None:
    """The compiled loop calls the same MuJoCo function: identical numbers, subsets, horizons."""
    from underact.model._native_distance import native_distances
    from underact.model.builtin_hands import load_hand
    from underact.model.objects import get_object

    if native_distances() is None:
        pytest.skip("libmujoco cannot be loaded through ctypes on this platform")
    hand = load_hand("sdm")
    scene = Scene(hand, get_object("mug").collision_parts(), object_name="mug", margin=0.02)
    rng = np.random.default_rng(11)
    compared = touching = 0
    for _ in range(60):
        quaternion = rng.normal(size=4)
        pose = Pose(rng.uniform(-0.12, 0.12, 3), quaternion / np.linalg.norm(quaternion))
        scene.place(pose, rng.uniform(-0.2, 1.5, hand.nv))
        bodies = rng.random(scene.model.nbody) < 0.6
        horizon = rng.uniform(0.0, 0.03, scene.model.nbody)
        found = []
        for native in (True, False):
            scene.native = native
            found.append((scene.body_distances(bodies, horizon), scene.body_distances(),
                          scene._touching_pairs(0.004)))
        scene.native = True
        (subset, every, pairs), (subset_py, every_py, pairs_py) = found
        np.testing.assert_array_equal(subset, subset_py)
        np.testing.assert_array_equal(every, every_py)
        for native_array, python_array in zip(pairs, pairs_py, strict=True):
            np.testing.assert_array_equal(native_array, python_array)
        compared += int(np.isfinite(every).sum())
        touching += len(pairs[1])
    assert compared > 100 and touching > 5


def test_detected_contacts_become_the_contacts_the_constructor_makes() -> None:
    """to_contact skips re-checking only arrays _merge checked and froze; hand-made ones are
    checked by the Contact constructor."""
    from underact.model.grasp import Contact
    from underact.model.scene import DetectedContact

    hand = _pinch_hand()
    scene = _box_scene(hand)
    travel = 0.075 - HALF[0] - PAD_RADIUS - 0.0002
    scene.place(Pose(np.array([0.0, 0.005, 0.06])), np.array([travel, -travel]))
    detected = scene.detect_contacts()
    assert len(detected) == 2
    for found in detected:
        assert not found.point.flags.writeable and not found.normal.flags.writeable
        fast = found.to_contact(0.7)
        checked = Contact(body=found.body, point=found.point.copy(),
                          normal=found.normal.copy(), mu=0.7)
        assert fast == checked
        assert type(fast.type) is type(checked.type) and fast.torsional_mu == 0.0
        with pytest.raises(ProblemDefinitionError, match="mu"):
            found.to_contact(-0.1)
    made = DetectedContact(body="left_pad", point=np.array([0.0, np.nan, 0.0]),
                           normal=np.array([1.0, 0.0, 0.0]), distance=0.0)
    with pytest.raises(GeometryError, match="finite"):
        made.to_contact(0.5)


def test_merging_refuses_degenerate_points_and_normals() -> None:
    from underact.model.scene import _merge

    bodies = np.array([0, 0, 1])
    normals = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    points = np.array([[0.0, 0.0, 0.0], [0.001, 0.0, 0.0], [0.1, 0.0, 0.0]])
    gaps = np.array([0.0, -0.001, 0.002])
    merged = _merge(bodies, points, normals, gaps, 0.005, ("palm", "finger"))
    assert [c.body for c in merged] == ["palm", "finger"]  # the first two share a cluster
    np.testing.assert_allclose(merged[0].point, [0.0005, 0.0, 0.0])
    assert merged[0].distance == -0.001
    for broken in (lambda p, n: p.__setitem__((2, 1), np.nan),
                   lambda p, n: n.__setitem__(2, [0.0, 0.0, 0.0]),
                   lambda p, n: n.__setitem__((2, 0), np.inf)):
        bad_points, bad_normals = points.copy(), normals.copy()
        broken(bad_points, bad_normals)
        with pytest.raises(GeometryError, match="'finger'"):
            _merge(bodies, bad_points, bad_normals, gaps, 0.005, ("palm", "finger"))


def _tilted_link(kind: str, tilt: float) -> Hand:
    """A palm high above, and one link on a slide joint along z, tilted by ``tilt`` [rad] about x.

    ``capsule``: radius 5 mm, 80 mm long; ``box``: 80 × 20 × 10 mm (half 40, 10, 5 mm).
    """
    geom = ('type="capsule" size="0.005 0.04"' if kind == "capsule"
            else 'type="box" size="0.01 0.04 0.005"')
    return Hand.from_xml_string(f"""
<mujoco><worldbody><body name="palm" pos="0 0 0.3">
  <geom type="sphere" size="0.003"/>
  <body name="link"><joint name="j" type="slide" axis="0 0 1" range="-1 1"/>
    <geom {geom} euler="{np.degrees(tilt) + (90 if kind == 'capsule' else 0)} 0 0"/></body>
</body></worldbody></mujoco>""")


def _lowest_point_height(kind: str, tilt: float) -> float:
    """[m] How far the tilted link reaches below its centre (closed form)."""
    if kind == "capsule":
        return 0.04 * np.sin(tilt) + 0.005
    return 0.04 * np.sin(tilt) + 0.005 * np.cos(tilt)


@pytest.mark.parametrize(("kind", "tilt"), [("capsule", 0.05), ("capsule", 0.12),
                                            ("box", 0.05), ("box", 0.3)])
def test_a_tilted_link_touches_where_it_is_low_with_the_face_normal(kind: str,
                                                                    tilt: float) -> None:
    """Its raised end (2–12 mm up, inside the 5 mm margin or near it) gives no contact point,
    and the normal is the object's top face normal, not the tilted link's."""
    hand = _tilted_link(kind, tilt)
    scene = Scene(hand, [CollisionPart(kind="box", size=(0.06, 0.06, 0.02))], object_name="slab")
    gap = 0.0002
    centre_height = 0.02 + gap + _lowest_point_height(kind, tilt)
    scene.place(Pose(np.array([0.0, 0.0, 0.3])), np.array([centre_height - 0.3]))
    contacts = scene.detect_contacts()
    assert contacts, "the low end is 0.2 mm from the top face"
    low_end_y = -0.04 * np.cos(tilt)  # the link's end that dips: −y for a positive tilt about x
    for contact in contacts:
        np.testing.assert_allclose(contact.normal, [0.0, 0.0, -1.0], atol=1e-6)
        assert contact.point[2] == pytest.approx(0.02, abs=1e-4)  # on the top face
        assert abs(contact.point[1] - low_end_y) < 0.006  # at the low end, not along the link


@pytest.mark.parametrize(("kind", "size", "local", "expected"), [
    ("sphere", (0.01, 0, 0), (0.0, 0.03, 0.04), 0.04),
    ("capsule", (0.005, 0.02, 0), (0.0, 0.0, 0.025), 0.0),  # inside the end cap
    ("capsule", (0.005, 0.02, 0), (0.03, 0.04, 0.01), 0.045),  # beside the segment
    ("capsule", (0.005, 0.02, 0), (0.0, 0.0, 0.03), 0.005),  # beyond the end cap
    ("cylinder", (0.01, 0.02, 0), (0.013, 0.0, 0.024), 0.005),  # off the rim: 3-4-5
    ("box", (0.01, 0.02, 0.03), (0.013, 0.024, 0.0), 0.005),  # off an edge: 3-4-5
    ("box", (0.01, 0.02, 0.03), (0.0, 0.0, 0.01), 0.0),
])
def test_point_to_geom_distance_in_closed_form(kind: str, size: tuple[float, ...],
                                               local: tuple[float, ...], expected: float) -> None:
    import mujoco

    from underact.model._native_distance import _point_geom_distance

    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, np.array([np.cos(0.3), 0.0, np.sin(0.3), 0.0]))
    centre = np.array([0.1, -0.2, 0.3])
    point = centre + rotation.reshape(3, 3) @ np.array(local)  # the geom frame, posed
    kinds = {"sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
             "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER, "box": mujoco.mjtGeom.mjGEOM_BOX}
    distance = _point_geom_distance(point, int(kinds[kind]), np.array(size, dtype=float),
                                    centre, rotation)
    assert distance == pytest.approx(expected, abs=1e-12)
