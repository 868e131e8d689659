"""Default and reference backends agree on verdicts and objectives on random instances, and every
result passes its own optimality self-check."""

from __future__ import annotations

import numpy as np
import pytest
from tests.random_grasps import mixed_instance, random_actuation, random_grasp, random_hand

from underact import Verdict, analyze_grasp
from underact.solvers import make_backend


def compare(count: int, seed: int) -> dict[str, int]:
    rng = np.random.default_rng(seed)
    default, reference = make_backend("nnls"), make_backend("clarabel")
    tally = {"compared": 0, "feasible": 0, "slip": 0, "reference_less_accurate": 0}
    for i in range(count):
        hand, grasp, actuation = mixed_instance(rng, i)
        a = analyze_grasp(hand, grasp, actuation=actuation, backend=default)
        b = analyze_grasp(hand, grasp, actuation=actuation, backend=reference)
        scale2 = a.actuation_scale ** 2
        tally["compared"] += 1
        if Verdict.SLIP in (a.verdict, b.verdict):
            assert a.verdict is b.verdict, (i, a.verdict, b.verdict, a.infeasibility_margin,
                                            b.infeasibility_margin)
            tally["slip"] += 1
            assert a.compute_residuals().certificate <= 1.0
            assert b.compute_residuals().certificate <= 1.0
            continue
        tally["feasible"] += 1
        floor = 1e-9 * scale2
        for result in (a, b):
            check = result.compute_residuals()
            assert check.joint_equilibrium <= 1e-6, (i, result.solver.backend, check)
            assert check.nonnegativity <= 1e-9
            assert check.objective <= 1e-9
        if abs(a.objective - b.objective) > 1e-6 * max(b.objective, floor):
            # Only acceptable when the default is the better answer and provably optimal:
            # feasible to rounding and KKT-stationary (sufficient for this convex QP).
            tally["reference_less_accurate"] += 1
            check = a.compute_residuals()
            assert check.joint_equilibrium <= 1e-8 and check.stationarity <= 1e-6, (i, check)
            assert check.complementarity <= 1e-6 * max(a.objective / scale2, 1e-9), (i, check)
            if b.objective < a.objective:
                # a KKT point of this convex QP is its optimum: a lower reference value can only
                # come from the reference's own equality violation (ill-conditioned instance)
                reference_check = b.compute_residuals()
                assert reference_check.joint_equilibrium > check.joint_equilibrium, (
                    i, reference_check)
        stable_line = a.problem.tolerances.stable_wrench_rel * a.actuation_scale
        if abs(b.residual_norm - stable_line) > 1e-3 * stable_line:
            assert a.verdict is b.verdict, (i, a.verdict, b.verdict, a.residual_norm)
    return tally


def test_backends_agree_on_random_instances():
    tally = compare(40, seed=7)
    assert tally["feasible"] >= 8 and tally["slip"] >= 8, tally
    assert tally["reference_less_accurate"] <= 0.05 * tally["feasible"], tally


@pytest.mark.slow
def test_backends_agree_on_many_random_instances():
    tally = compare(600, seed=11)
    assert tally["feasible"] >= 100 and tally["slip"] >= 100, tally
    assert tally["reference_less_accurate"] <= 0.05 * tally["feasible"], tally


def test_piqp_agrees_with_clarabel_on_random_instances():
    rng = np.random.default_rng(3)
    piqp, clarabel = make_backend("piqp"), make_backend("clarabel")
    for i in range(20):
        hand, specs = random_hand(rng, fingers=2, links=3, coactuated=True)
        grasp = random_grasp(rng, hand, specs, 4, f"p{i}")
        actuation = random_actuation(rng, hand)
        a = analyze_grasp(hand, grasp, actuation=actuation, backend=piqp)
        b = analyze_grasp(hand, grasp, actuation=actuation, backend=clarabel)
        assert a.verdict is b.verdict or Verdict.SLIP not in (a.verdict, b.verdict)
        if a.is_feasible:
            assert a.objective == pytest.approx(b.objective, rel=1e-6,
                                                abs=1e-9 * a.actuation_scale**2)
            check = a.compute_residuals()
            assert check.stationarity <= 1e-6 and check.complementarity <= 1e-6, check
