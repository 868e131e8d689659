"""Pool generation on a primitive object, checked against the object's analytic surface."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from underact.analysis.pools import PoolResult, PoolSettings, generate_pool
from underact.analysis.quality import contact_wrenches
from underact.exceptions import InputError
from underact.model.builtin_hands import load_hand
from underact.model.grasp_file import load_grasps, save_grasps
from underact.model.household import builtin_object
from underact.model.scene import Scene

SETTINGS = PoolSettings(spacing=0.03, rolls=2, chunk_size=16)


@pytest.fixture(scope="module")
def can_pool() -> PoolResult:
    result = generate_pool(load_hand("two-finger"), [builtin_object("can")], settings=SETTINGS)
    assert len(result.grasps) >= 10  # the tests below loop over its grasps
    return result


def _save(path: Path, result: PoolResult) -> bytes:
    save_grasps(path, result.grasps, objects=result.objects, records=result.records,
                provenance={"parameters": SETTINGS.to_dict()})
    return path.read_bytes()


def test_the_pool_has_grasps_and_its_counts_add_up(can_pool: PoolResult) -> None:
    stats = can_pool.stats["can"]
    assert stats.kept == len(can_pool.grasps) > 0
    assert stats.kept + stats.missed + stats.rejected == stats.approaches
    assert set(can_pool.records) == {g.id for g in can_pool.grasps}


def test_contacts_lie_on_the_can_with_normals_into_it(can_pool: PoolResult) -> None:
    can = builtin_object("can")
    (cylinder,) = can.collision_parts()
    radius, half_height = cylinder.size
    for grasp in can_pool.grasps:
        for contact in grasp.contacts:
            p, n = contact.point - cylinder.position, contact.normal
            radial = np.hypot(p[0], p[1])
            on_side = abs(radial - radius) < 1e-4 and abs(p[2]) <= half_height + 1e-4
            on_cap = abs(abs(p[2]) - half_height) < 1e-4 and radial <= radius + 1e-4
            assert on_side or on_cap, (grasp.id, contact.point)
            if on_side and not on_cap:  # inward radial normal
                np.testing.assert_allclose(n, [-p[0] / radial, -p[1] / radial, 0.0], atol=1e-3)
            elif on_cap and not on_side:
                np.testing.assert_allclose(n, [0.0, 0.0, -np.sign(p[2])], atol=1e-3)


def test_kept_grasps_resist_every_sampled_wrench_direction(can_pool: PoolResult) -> None:
    """Force closure implies every direction u has an edge wrench w with u·w > 0."""
    rng = np.random.default_rng(7)
    directions = rng.normal(size=(500, 6))
    can = builtin_object("can")
    for grasp in can_pool.grasps:
        wrenches = contact_wrenches(grasp.contact_points, grasp.contact_normals, grasp.contact_mu,
                                    center_of_mass=can.center_of_mass,
                                    rho=can.characteristic_length).reshape(-1, 6)
        assert np.all(np.max(directions @ wrenches.T, axis=1) > 0.0), grasp.id
        assert can_pool.records[grasp.id].quality is not None


def test_no_link_sinks_into_the_object(can_pool: PoolResult) -> None:
    hand = load_hand("two-finger")
    scene = Scene(hand, builtin_object("can").collision_parts(), object_name="can")
    for grasp in can_pool.grasps:
        scene.place(grasp.base_pose, hand.joint_vector(grasp.joint_values))
        assert np.min(scene.body_distances()) >= -1e-9, grasp.id


def test_the_same_inputs_give_the_same_pool_file_whoever_runs_it(
        can_pool: PoolResult, tmp_path: Path) -> None:
    serial = _save(tmp_path / "serial.json", can_pool)
    again = generate_pool(load_hand("two-finger"), [builtin_object("can")], settings=SETTINGS)
    assert _save(tmp_path / "again.json", again) == serial
    with ProcessPoolExecutor(max_workers=2) as executor:
        parallel = generate_pool(load_hand("two-finger"), [builtin_object("can")],
                                 settings=SETTINGS, executor=executor)
    assert _save(tmp_path / "parallel.json", parallel) == serial
    loaded = load_grasps(tmp_path / "serial.json")
    assert loaded.grasps == can_pool.grasps


def test_min_epsilon_filters_and_duplicate_objects_are_rejected(can_pool: PoolResult) -> None:
    epsilons = sorted(r.quality.epsilon_l1 for r in can_pool.records.values()
                      if r.quality is not None)
    threshold = epsilons[len(epsilons) // 2]
    strict = generate_pool(load_hand("two-finger"), [builtin_object("can")],
                           settings=PoolSettings(spacing=0.03, rolls=2, min_epsilon=threshold))
    assert {g.id for g in strict.grasps} == {
        g.id for g in can_pool.grasps
        if (q := can_pool.records[g.id].quality) is not None and q.epsilon_l1 >= threshold}
    with pytest.raises(InputError, match="unique"):
        generate_pool(load_hand("two-finger"), [builtin_object("can")] * 2, settings=SETTINGS)


def test_skipping_epsilon_linf_keeps_the_same_grasps_and_l1(can_pool: PoolResult) -> None:
    fast = generate_pool(load_hand("two-finger"), [builtin_object("can")],
                         settings=PoolSettings(spacing=0.03, rolls=2, epsilon_linf=False))
    assert fast.grasps == can_pool.grasps
    for grasp_id, record in fast.records.items():
        full = can_pool.records[grasp_id].quality
        assert record.quality is not None and full is not None
        assert record.quality.epsilon_linf is None and full.epsilon_linf is not None
        assert record.quality.epsilon_l1 == full.epsilon_l1
        assert full.epsilon_linf >= full.epsilon_l1
