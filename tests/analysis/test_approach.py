"""The approach grid on the bounding-box faces."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from underact.analysis.approach import approach_count, sample_approaches
from underact.exceptions import InputError
from underact.model.annotations import HandAnnotations
from underact.model.builtin_hands import load_hand
from underact.model.pose import quaternion_to_matrix

BOUNDS = np.array([[-0.02, -0.03, -0.04], [0.02, 0.03, 0.04]])
AXES = {"x": 0, "y": 1, "z": 2}


@pytest.fixture(scope="module")
def annotations() -> HandAnnotations:
    return HandAnnotations.of(load_hand("two-finger"))


def test_grid_counts_follow_the_face_extents(annotations: HandAnnotations) -> None:
    approaches = sample_approaches(BOUNDS, annotations, spacing=0.02, rolls=2)
    per_face = Counter(a.face for a in approaches)
    # ⌊extent/spacing⌋ + 1 points per face axis: x 3, y 4, z 5
    assert per_face == {"px": 2 * 20, "nx": 2 * 20, "py": 2 * 15, "ny": 2 * 15,
                        "pz": 2 * 12, "nz": 2 * 12}
    assert len({a.id for a in approaches}) == len(approaches)


@pytest.mark.parametrize(("bounds", "spacing", "rolls"), [
    (BOUNDS, 0.02, 2), (BOUNDS, 0.013, 3), (BOUNDS, 1.0, 1),  # one point per face
    ([[0, 0, 0], [0.05, 0.05, 0.0]], 0.01, 2),  # a flat box: its z faces are the grid, x/y lines
    ([[0, 0, 0], [0.04, 0.02, 0.06]], 0.01, 1),  # extents that are multiples of the spacing
])
def test_the_count_is_the_number_sampled(annotations: HandAnnotations, bounds: object,
                                         spacing: float, rolls: int) -> None:
    box = np.array(bounds, dtype=float)
    extents = box[1] - box[0]
    points = [int(np.floor(e / spacing + 1e-9)) + 1 for e in extents]  # per axis, derived here
    faces = 2 * (points[1] * points[2] + points[0] * points[2] + points[0] * points[1])
    assert approach_count(box, spacing=spacing, rolls=rolls) == rolls * faces == len(
        sample_approaches(box, annotations, spacing=spacing, rolls=rolls))
    with pytest.raises(InputError, match="spacing"):
        approach_count(box, spacing=0.0, rolls=rolls)


def test_points_lie_on_their_face_centred_and_spaced(annotations: HandAnnotations) -> None:
    approaches = sample_approaches(BOUNDS, annotations, spacing=0.02, rolls=1)
    for label in ("px", "nx", "py", "ny", "pz", "nz"):
        axis = AXES[label[1]]
        outward = 1.0 if label[0] == "p" else -1.0
        points = np.array([a.point for a in approaches if a.face == label])
        face_coordinate = BOUNDS[1 if outward > 0 else 0, axis]
        np.testing.assert_allclose(points[:, axis], face_coordinate)
        centre = BOUNDS.mean(axis=0)
        tangent = [t for t in range(3) if t != axis]
        np.testing.assert_allclose(points[:, tangent].mean(axis=0), centre[tangent], atol=1e-12)
        for t in tangent:
            steps = np.diff(np.unique(np.round(points[:, t], 12)))
            np.testing.assert_allclose(steps, 0.02)
        for a in (a for a in approaches if a.face == label):
            expected = np.zeros(3)
            expected[axis] = -outward  # inward
            np.testing.assert_array_equal(a.direction, expected)


def test_orientation_points_the_approach_axis_inward_and_rolls_the_spread_axis(
        annotations: HandAnnotations) -> None:
    rolls = 3
    approaches = sample_approaches(BOUNDS, annotations, spacing=0.05, rolls=rolls)
    for approach in approaches:
        rotation = quaternion_to_matrix(approach.orientation)
        np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(rotation) == pytest.approx(1.0)
        np.testing.assert_allclose(rotation @ annotations.approach_axis, approach.direction,
                                   atol=1e-12)
        k = int(approach.id.rsplit("_r", 1)[1])
        assert approach.roll == pytest.approx(k * math.pi / rolls)
        axis = AXES[approach.face[1]]
        first_tangent = np.zeros(3)
        first_tangent[min(t for t in range(3) if t != axis)] = 1.0
        spread = rotation @ annotations.spread_axis
        assert spread @ first_tangent == pytest.approx(math.cos(approach.roll), abs=1e-12)
        assert spread @ approach.direction == pytest.approx(0.0, abs=1e-12)


def test_start_pose_is_standoff_outside_along_the_line(annotations: HandAnnotations) -> None:
    approach = sample_approaches(BOUNDS, annotations, spacing=0.05, rolls=1)[0]
    pose = approach.start_pose(0.2)
    np.testing.assert_allclose(pose.position, approach.point - 0.2 * approach.direction)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"spacing": 0.0, "rolls": 1}, "spacing"),
    ({"spacing": float("nan"), "rolls": 1}, "spacing"),
    ({"spacing": 0.01, "rolls": 0}, "rolls"),
])
def test_bad_grid_parameters(annotations: HandAnnotations, kwargs: dict[str, float],
                             match: str) -> None:
    with pytest.raises(InputError, match=match):
        sample_approaches(BOUNDS, annotations, **kwargs)  # type: ignore[arg-type]


def test_inverted_bounds_are_rejected(annotations: HandAnnotations) -> None:
    with pytest.raises(InputError, match="bounds"):
        sample_approaches(BOUNDS[::-1], annotations, spacing=0.01, rolls=1)
