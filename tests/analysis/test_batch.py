"""The batched problem builder gives exactly the per-grasp problems."""

from __future__ import annotations

import numpy as np

from underact import GivenTension, TotalTension, analyze_grasp, analyze_grasps, load_demo
from underact.analysis import build_equilibrium_problem, build_equilibrium_problems


def test_batched_problems_equal_single_problems():
    hand, grasps = load_demo()
    for actuation in (GivenTension({"hand": 20.0}), TotalTension(15.0)):
        batch = build_equilibrium_problems(hand, grasps, actuation=actuation)
        for grasp, problem in zip(grasps, batch, strict=True):
            single = build_equilibrium_problem(hand, grasp, actuation=actuation)
            np.testing.assert_array_equal(problem.qp.equality_matrix, single.qp.equality_matrix)
            np.testing.assert_array_equal(problem.qp.objective_matrix,
                                          single.qp.objective_matrix)
            np.testing.assert_array_equal(problem.qp.equality_rhs, single.qp.equality_rhs)
            np.testing.assert_array_equal(problem.contact_index, single.contact_index)


def test_analyze_grasps_matches_analyze_grasp_in_any_chunking():
    hand, grasps = load_demo()
    many = grasps * 5
    actuation = GivenTension({"hand": 20.0})
    expected = [analyze_grasp(hand, g, actuation=actuation) for g in many]
    for chunk in (1, 2, 7, 256):
        got = analyze_grasps(hand, many, actuation=actuation, chunk_size=chunk)
        assert [r.verdict for r in got] == [r.verdict for r in expected]
        for a, b in zip(got, expected, strict=True):
            np.testing.assert_allclose(a.normal_forces, b.normal_forces, equal_nan=True)
