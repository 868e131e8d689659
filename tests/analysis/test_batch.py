"""The batched problem builder gives exactly the per-grasp problems."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from underact import (
    GivenTension,
    TensionBounds,
    TotalTension,
    Verdict,
    analyze_grasp,
    analyze_grasps,
    load_demo,
)
from underact.analysis import build_equilibrium_problem, build_equilibrium_problems
from underact.exceptions import ModelError, ProblemDefinitionError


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


# --------------------------------------------------------------------------- random grasps

FIELDS = ("contact_forces", "normal_forces", "tangential_forces", "torsional_moments",
          "actuator_forces", "tendon_tensions", "limit_torques", "residual_force",
          "residual_torque", "x", "multipliers", "certificate")


def random_batch(seed: int, count: int):
    """One random hand and many random grasps: soft and frictionless contacts, palm contacts,
    joints on limits and fingers without a distal contact (empty equality rows). Random
    postures almost never balance: these grasps slip."""
    from tests.random_grasps import random_actuation, random_grasp, random_hand

    rng = np.random.default_rng(seed)
    hand, specs = random_hand(rng, fingers=3, links=3, coactuated=False)
    grasps = [random_grasp(rng, hand, specs, int(rng.integers(0, 5)), f"g{i}")
              for i in range(count)]
    return hand, grasps, [random_actuation(rng, hand) for _ in range(3)]


def demo_variants(seed: int, count: int):
    """The demo grasps (stable, unbalanced, slip) with perturbed normals, friction, contact
    types and object centre: a batch of one hand with every verdict."""
    from underact import Contact, ContactType, GraspObject

    rng = np.random.default_rng(seed)
    hand, grasps = load_demo()
    variants = []
    for i in range(count):
        grasp = grasps[i % len(grasps)]
        contacts = []
        for contact in grasp.contacts:
            normal = np.asarray(contact.normal) + rng.normal(scale=0.03, size=3)
            soft = rng.random() < 0.3
            contacts.append(Contact(
                body=contact.body, point=contact.point, normal=normal / np.linalg.norm(normal),
                mu=contact.mu * float(rng.uniform(0.8, 1.2)),
                type=ContactType.SOFT if soft else ContactType.POINT,
                torsional_mu=float(rng.uniform(0.001, 0.005)) if soft else 0.0))
        center = grasp.object.center_of_mass + rng.normal(scale=0.002, size=3)
        variants.append(dataclasses.replace(
            grasp, id=f"{grasp.id}_{i}", contacts=tuple(contacts),
            object=GraspObject(name="o", center_of_mass=center, rho=grasp.object.rho)))
    return hand, variants, [GivenTension({"hand": 20.0}), TotalTension(15.0),
                            TensionBounds(lower={"hand": 5.0}, upper={"hand": 25.0})]


REPORTED = (*FIELDS, "residual_norm", "objective", "infeasibility_margin",
            "certified_force_bound", "actuation_scale")


def assert_same_results(got, want) -> None:  # type: ignore[no-untyped-def]
    """Equal to the last bit: sweeps compare stored rows across executors and batchings."""
    assert [r.grasp_id for r in got] == [r.grasp_id for r in want]
    for many, one in zip(got, want, strict=True):
        assert many.verdict is one.verdict, one.grasp_id
        assert many.solver.status is one.solver.status
        assert many.solver.raw_status == one.solver.raw_status
        assert many.contact_bodies == one.contact_bodies
        for name in REPORTED:
            np.testing.assert_array_equal(getattr(many, name), getattr(one, name),
                                          err_msg=f"{one.grasp_id}: {name}")
        assert many.to_dict().keys() == one.to_dict().keys()


@pytest.mark.parametrize("make", [random_batch, demo_variants])
def test_batch_results_equal_single_results(make):
    """Every number of a batch result equals the one-grasp result (which solves, checks and
    interprets each grasp on its own), in chunks that mix presolved and batched grasps."""
    hand, grasps, actuations = make(11, 30)
    verdicts = set()
    for actuation in actuations:
        single = [analyze_grasp(hand, g, actuation=actuation, on_failure="record")
                  for g in grasps]
        assert_same_results(analyze_grasps(hand, grasps, actuation=actuation, chunk_size=7),
                            single)
        verdicts |= {r.verdict for r in single}
    assert Verdict.SLIP in verdicts
    if make is demo_variants:
        assert {Verdict.STABLE, Verdict.UNBALANCED} <= verdicts


def test_a_grasps_result_does_not_depend_on_its_batch():
    """Two-contact grasps alone, after five-contact ones (wider padding) and in another order
    give the same numbers."""
    hand, grasps, actuations = demo_variants(15, 18)
    narrow = [g for g in grasps if len(g.contacts) == 2]
    wide = [g for g in grasps if len(g.contacts) == 5]
    assert narrow and wide
    for actuation in actuations:
        alone = analyze_grasps(hand, narrow, actuation=actuation)
        after = analyze_grasps(hand, [*wide, *narrow], actuation=actuation)[len(wide):]
        backwards = analyze_grasps(hand, narrow[::-1], actuation=actuation)[::-1]
        assert_same_results(after, alone)
        assert_same_results(backwards, alone)
        assert any(r.is_feasible for r in alone) and any(not r.is_feasible for r in alone)


def test_batch_results_agree_with_a_second_solver_and_check_themselves():
    """Objectives of the batch path against Clarabel (an interior-point solver that shares no
    code with the active-set kernel), and each result's own KKT recheck."""
    pytest.importorskip("clarabel")
    for hand, grasps, actuations in (random_batch(12, 20), demo_variants(12, 30)):
        check_against_clarabel(hand, grasps, actuations)


def check_against_clarabel(hand, grasps, actuations):  # type: ignore[no-untyped-def]
    for actuation in actuations:
        ours = analyze_grasps(hand, grasps, actuation=actuation, chunk_size=9)
        reference = analyze_grasps(hand, grasps, actuation=actuation, backend="clarabel")
        for mine, theirs in zip(ours, reference, strict=True):
            assert mine.verdict is theirs.verdict, mine.grasp_id
            residuals = mine.compute_residuals()
            if mine.is_feasible:
                scale2 = mine.actuation_scale**2
                assert mine.objective == pytest.approx(theirs.objective, rel=1e-6,
                                                       abs=1e-9 * scale2)
                assert residuals.joint_equilibrium <= 1e-9
                assert residuals.nonnegativity == 0.0
                assert residuals.objective <= 1e-12
            elif mine.verdict is Verdict.SLIP:
                assert residuals.certificate <= 1.0


def test_contact_maps_match_the_per_generator_formulas():
    """The grouped contact algebra (one matmul per contact) against the formulas of
    ``mechanics.cones`` and ``mechanics.wrench`` written out here generator by generator."""
    from underact.mechanics import build_contact_maps

    rng = np.random.default_rng(4)
    k, nv = 9, 5
    normals = rng.normal(size=(k, 3))
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    points, centers = rng.normal(size=(k, 3)), rng.normal(size=(k, 3))
    mu = np.where(np.arange(k) % 4 == 0, 0.0, rng.uniform(0.2, 1.0, k))
    torsion = np.where(np.arange(k) % 3 == 1, rng.uniform(0.001, 0.01, k), 0.0)
    rhos, jacobians = rng.uniform(0.02, 0.1, k), rng.normal(size=(k, 6, nv))
    maps = build_contact_maps(normals=normals, points=points, mu=mu, torsional_mu=torsion,
                              jacobians=jacobians, object_centers=centers, rhos=rhos,
                              num_edges=6)
    expected, owners = [], []
    for i in range(k):
        n = normals[i]
        e = np.eye(3)[np.argmin(np.abs(n))]
        t1 = np.cross(e, n) / np.linalg.norm(np.cross(e, n))
        t2 = np.cross(n, t1)
        edges = [np.concatenate((n + mu[i] * (np.cos(phi) * t1 + np.sin(phi) * t2),
                                 np.zeros(3)))
                 for phi in 2 * np.pi * np.arange(6) / 6] if mu[i] > 0 else [
            np.concatenate((n, np.zeros(3)))]
        if torsion[i] > 0:
            edges += [np.concatenate((n, torsion[i] * n)), np.concatenate((n, -torsion[i] * n))]
        expected += edges
        owners += [i] * len(edges)
    generators = np.array(expected)
    np.testing.assert_allclose(maps.generators, generators, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(maps.contact_index, owners)
    for g, (i, generator) in enumerate(zip(owners, generators, strict=True)):
        force, moment = generator[:3], generator[3:]
        torque = np.cross(points[i] - centers[i], force) + moment
        np.testing.assert_allclose(maps.grasp_map[:, g],
                                   np.concatenate((force, torque / rhos[i])), atol=1e-14)
        np.testing.assert_allclose(maps.hand_map[:, g], jacobians[i].T @ generator,
                                   atol=1e-14)


def test_a_batch_downgrades_only_the_claims_that_fail_their_checks(monkeypatch):
    """A backend that lies about some grasps of a batch: those become indeterminate with the
    reason, the others keep the real backend's answers."""
    import underact.analysis.equilibrium as equilibrium
    from underact.solvers.base import QPSolution, SolverStatus

    real = equilibrium.make_backend("clarabel")

    class Liar:
        name = "liar"

        def __init__(self) -> None:
            self.calls = 0

        def solve(self, problem):  # type: ignore[no-untyped-def]
            self.calls += 1
            answer = real.solve(problem)
            if self.calls % 4 == 0 and answer.report.status is SolverStatus.OPTIMAL:
                return QPSolution(report=answer.report, x=answer.x - 1.0,
                                  multipliers=answer.multipliers)
            if self.calls % 4 == 1 and answer.report.status is SolverStatus.INFEASIBLE:
                return QPSolution(report=answer.report, x=answer.x,
                                  multipliers=answer.multipliers,
                                  certificate=np.zeros_like(answer.certificate))
            return answer

    hand, grasps, actuations = demo_variants(13, 24)
    monkeypatch.setattr(equilibrium, "make_backend", lambda name, **_: Liar())
    lied = analyze_grasps(hand, grasps, actuation=actuations[1])
    monkeypatch.undo()
    honest = analyze_grasps(hand, grasps, actuation=actuations[1], backend="clarabel")
    downgraded = 0
    for got, want in zip(lied, honest, strict=True):
        if got.verdict is Verdict.INDETERMINATE:
            downgraded += 1
            assert got.solver.status is SolverStatus.NUMERICAL_ERROR
            assert ("negative amplitudes" in got.solver.message
                    or "Farkas certificate" in got.solver.message), got.solver.message
            assert np.all(np.isnan(got.x)) and np.all(np.isnan(got.contact_forces))
        else:
            assert got.verdict is want.verdict
            np.testing.assert_allclose(got.normal_forces, want.normal_forces, equal_nan=True)
    assert 0 < downgraded < len(grasps)


def test_forces_are_nan_wherever_no_optimum_is_claimed(monkeypatch):
    """A backend may leave numbers in x next to a (true) infeasibility claim; results show no
    forces for it, in the single and the batch path alike."""
    import underact.analysis.equilibrium as equilibrium
    from underact.solvers.base import QPSolution, SolverStatus

    real = equilibrium.make_backend("clarabel")

    class Sloppy:
        name = "sloppy"

        def solve(self, problem):  # type: ignore[no-untyped-def]
            answer = real.solve(problem)
            if answer.report.status is SolverStatus.INFEASIBLE:
                return QPSolution(report=answer.report, x=np.ones_like(answer.x),
                                  multipliers=answer.multipliers,
                                  certificate=answer.certificate)
            return answer

    hand, grasps, actuations = random_batch(14, 12)
    monkeypatch.setattr(equilibrium, "make_backend", lambda name, **_: Sloppy())
    batch = analyze_grasps(hand, grasps, actuation=actuations[0])
    single = [analyze_grasp(hand, g, actuation=actuations[0], backend=Sloppy()) for g in grasps]
    slipping = 0
    for results in (batch, single):
        for result in results:
            if result.verdict is Verdict.SLIP:
                slipping += result.solver.raw_status != "presolve"  # certified by the backend
                assert np.all(np.isnan(result.x))
                assert np.all(np.isnan(result.contact_forces))
                assert np.all(np.isnan(result.residual_force))
            else:
                assert np.all(np.isfinite(result.x))
    assert slipping >= 2


def test_per_grasp_given_tensions_equal_each_grasps_own_analysis():
    """One GivenTension per grasp (the instants of a closing): every number as if alone."""
    hand, grasps, _ = demo_variants(5, 24)
    forces = [GivenTension({"hand": 5.0 + 1.5 * i}) for i in range(len(grasps))]
    single = [analyze_grasp(hand, g, actuation=a, on_failure="record")
              for g, a in zip(grasps, forces, strict=True)]
    assert_same_results(analyze_grasps(hand, grasps, actuation=forces, chunk_size=7), single)
    assert len({r.verdict for r in single}) > 1


def test_per_grasp_actuations_must_be_given_tensions_one_per_grasp():
    hand, grasps, _ = random_batch(3, 4)
    name = hand.actuator_names[0]
    with pytest.raises(ProblemDefinitionError, match="3 actuations for 4 grasps"):
        analyze_grasps(hand, grasps, actuation=[GivenTension({name: 1.0})] * 3)
    with pytest.raises(ProblemDefinitionError, match="GivenTension.*TotalTension"):
        analyze_grasps(hand, grasps, actuation=[GivenTension({name: 1.0})] * 3
                       + [TotalTension(2.0)])
    with pytest.raises(ProblemDefinitionError, match=">= 0 N"):
        analyze_grasps(hand, grasps, actuation=[GivenTension({name: 1.0})] * 3
                       + [GivenTension({name: -1.0})])
    with pytest.raises(ModelError, match="unknown actuators.*'nope'"):
        analyze_grasps(hand, grasps, actuation=[GivenTension({"nope": 1.0})] * 4)
