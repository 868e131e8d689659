"""The SDM-style hand: its ratios as MuJoCo sees them, its symmetry, and a global-QP case."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from underact.analysis.pools import PoolSettings, generate_pool
from underact.design.design_file import load_design
from underact.design.global_qp import DesignBounds, solve_global_design
from underact.design.linear_design import design_blocks, design_bounds
from underact.exceptions import ModelError
from underact.model.annotations import HandAnnotations
from underact.model.hand import Hand
from underact.model.household import builtin_object
from underact.model.pose import Pose
from underact.model.sdm_hand import FINGER_NAMES, PROXIMAL_ARM, PROXIMAL_STIFFNESS, sdm_hand_xml
from underact.model.transpose import symmetry_error


def _kinematics(hand: Hand, q: np.ndarray):  # noqa: ANN202
    return hand.compute_kinematics(q, base_pose=Pose(), contact_bodies=(),
                                   contact_points=np.zeros((0, 3)), limit_tolerance=0.0)


def test_torque_and_stiffness_ratios_are_what_mujoco_sees() -> None:
    hand = Hand.from_xml_string(sdm_hand_xml(torque_ratio=0.4, stiffness_ratio=0.3))
    assert len(hand.joint_names) == 8 and hand.actuator_names == ("hand",)
    np.testing.assert_allclose(hand.actuation.tendon_ratio[:, 0], 0.25)
    arms = -_kinematics(hand, np.full(8, 0.7)).tendon_jacobian
    for t, finger in enumerate(FINGER_NAMES):
        proximal = hand.joint_names.index(f"{finger}_j1")
        distal = hand.joint_names.index(f"{finger}_j2")
        assert arms[t, proximal] == pytest.approx(PROXIMAL_ARM)
        assert arms[t, distal] / arms[t, proximal] == pytest.approx(0.4)
        stiffness = hand.mj_model.jnt_stiffness
        assert stiffness[proximal] == pytest.approx(PROXIMAL_STIFFNESS)
        assert stiffness[distal] / stiffness[proximal] == pytest.approx(0.3)


def test_fingers_flex_towards_the_palm_axis_and_the_hand_is_symmetric() -> None:
    hand = Hand.from_xml_string(sdm_hand_xml())
    model = hand.mj_model
    import mujoco

    data = mujoco.MjData(model)
    for q, expect_closer in ((np.zeros(8), False), (np.full(8, 0.8), True)):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        tips = [data.xpos[hand.body_id(f"{f}_2")] for f in FINGER_NAMES]
        radial = [np.hypot(*tip[:2]) for tip in tips]
        if expect_closer:
            assert all(r < 0.060 for r in radial)
        else:
            np.testing.assert_allclose(radial, 0.060, atol=1e-12)
    symmetry = HandAnnotations.of(hand).symmetry
    assert symmetry is not None
    assert symmetry_error(hand, symmetry, np.linspace(0.1, 1.2, 8)) < 1e-12


def test_bad_ratios_are_model_errors() -> None:
    with pytest.raises(ModelError, match="torque_ratio"):
        sdm_hand_xml(torque_ratio=0.0)


def test_the_sdm_ratios_are_a_global_qp_case(tmp_path: Path) -> None:
    hand_file = tmp_path / "sdm.xml"
    hand_file.write_text(sdm_hand_xml())
    hand = Hand.from_file(hand_file)
    pool = generate_pool(hand, [builtin_object("can")],
                         settings=PoolSettings(spacing=0.03, epsilon_linf=False))
    assert pool.grasps
    entries = ", ".join(f'["{f}_flexor", "{f}_j2"]' for f in FINGER_NAMES)
    joints = ", ".join(f'"{f}_j2"' for f in FINGER_NAMES)
    design = tmp_path / "design.toml"
    design.write_text(f"""
[[parameter]]
name = "distal_arm"          # torque ratio × 10 mm
kind = "moment_arm"
entries = [{entries}]
min = 0.002
max = 0.010

[[parameter]]
name = "distal_stiffness"    # stiffness ratio × 0.05 N·m/rad
kind = "stiffness"
joints = [{joints}]
min = 0.005
max = 0.05
""")
    space = load_design(design)
    blocks, bounds = design_blocks(hand, list(pool.grasps), space), design_bounds(space)
    result = solve_global_design(blocks, bounds)
    assert result.p.shape == result.k.shape == (1,)
    # a second solver agrees, and no design of a 5 × 5 grid over the box does better (at a
    # fixed design each grasp's forces are a QP of their own)
    second = solve_global_design(blocks, bounds, backend="clarabel")
    assert second.objective == pytest.approx(result.objective, rel=1e-4, abs=1e-12)
    grid = [solve_global_design(blocks, DesignBounds(p_min=[arm], p_max=[arm], k_min=[k],
                                                     k_max=[k])).objective
            for arm in np.linspace(bounds.p_min[0], bounds.p_max[0], 5)
            for k in np.linspace(bounds.k_min[0], bounds.k_max[0], 5)]
    assert result.objective <= min(grid) * (1 + 1e-6) + 1e-12
    assert max(grid) > 1.01 * result.objective  # the design matters on this pool
