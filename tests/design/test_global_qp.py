"""The global design QP: recovery of a known design, bounds and equalities, symmetry, and the
agreement of its backends (block-ipm, PIQP, Clarabel)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from underact.analysis.pools import PoolSettings, generate_pool
from underact.design import _global_qp_ipm as global_qp_ipm
from underact.design.global_qp import DesignBounds, GraspBlocks, solve_global_design
from underact.design.gripper_design import MM, N_MM_PER_RAD, gripper_blocks, protocol_bounds
from underact.exceptions import ProblemDefinitionError, SolverError
from underact.model.annotations import HandAnnotations
from underact.model.builtin_hands import load_hand
from underact.model.gripper import route_matrix
from underact.model.household import builtin_object
from underact.model.transpose import transpose_grasp

TRUE_P = np.array([4.0, -2.0, 1.5, 3.0, 0.5, -1.0, 6.0, 20.0]) * MM  # l_0…l_5, r, d


def _ray_grasp(rng: np.random.Generator, index: int) -> GraspBlocks:
    """Two amplitudes forced equal by G (β_1 = β_2) whose joint torques sum to 2·τ*.

    With Σβ = 1 the contact torque is exactly τ* = B(θ) p*, so the residual vanishes at p* and
    only there once enough postures pin the six offsets and r down.
    """
    theta = rng.uniform(0.1, 1.4, size=6)
    matrix, offset = route_matrix(theta)
    target = matrix @ TRUE_P + offset
    first = rng.normal(scale=0.01, size=6)
    grasp_map = np.zeros((6, 2))
    grasp_map[0] = [1.0, -1.0]
    return GraspBlocks(id=f"g{index}", hand_map=np.column_stack((first, 2 * target - first)),
                       grasp_map=grasp_map, limit_map=np.zeros((6, 0)), route_matrix=matrix,
                       route_offset=offset, spring_matrix=-np.diag(theta))


def _free_bounds() -> DesignBounds:
    low = np.array([-5 * MM] * 6 + [3 * MM, 20 * MM])
    high = np.array([5 * MM] * 6 + [10 * MM, 20 * MM])  # d does not enter: fixed
    return DesignBounds(p_min=low, p_max=high, k_min=np.zeros(6), k_max=np.zeros(6))


def test_the_global_qp_recovers_the_design_the_pool_was_built_for() -> None:
    rng = np.random.default_rng(5)
    blocks = [_ray_grasp(rng, i) for i in range(6)]
    result = solve_global_design(blocks, _free_bounds())
    np.testing.assert_allclose(result.p, TRUE_P, atol=1e-6 * MM)
    assert result.objective < 1e-12
    np.testing.assert_allclose(result.unbalanced_torque, 0.0, atol=1e-8)


def test_a_design_outside_the_bounds_is_clipped_and_leaves_a_residual() -> None:
    rng = np.random.default_rng(6)
    blocks = [_ray_grasp(rng, i) for i in range(6)]
    bounds = _free_bounds()
    tight = DesignBounds(p_min=bounds.p_min, p_max=np.where(np.arange(8) == 0, 2 * MM,
                                                           bounds.p_max),
                         k_min=bounds.k_min, k_max=bounds.k_max)
    result = solve_global_design(blocks, tight)
    assert result.p[0] == pytest.approx(2 * MM, abs=1e-6 * MM)  # l_0* = 4 mm is cut at 2 mm
    assert result.objective > 1e-9


@pytest.fixture(scope="module")
def symmetric_pool() -> tuple[list[GraspBlocks], list[GraspBlocks]]:
    hand = load_hand("paper-gripper")
    pool = generate_pool(hand, [builtin_object("can"), builtin_object("box")],
                         settings=PoolSettings(spacing=0.04, epsilon_linf=False))
    symmetry = HandAnnotations.of(hand).symmetry
    assert symmetry is not None and len(pool.grasps) >= 8
    grasps = list(pool.grasps)
    images = [transpose_grasp(g, hand, symmetry) for g in grasps]
    return gripper_blocks(hand, grasps), gripper_blocks(hand, grasps + images)


@pytest.mark.parametrize(("stage", "optimisation"), [(1, 1), (1, 2), (2, 1), (2, 2)])
def test_bounds_and_equalities_hold_in_every_solution(
        symmetric_pool: tuple[list[GraspBlocks], list[GraspBlocks]], stage: int,
        optimisation: int) -> None:
    blocks = symmetric_pool[0]
    routes = np.full(6, 4 * MM)
    bounds = protocol_bounds(stage=stage, optimisation=optimisation, routes=routes)
    result = solve_global_design(blocks, bounds)
    slack = 1e-7 * MM
    assert np.all(result.p >= bounds.p_min - slack) and np.all(result.p <= bounds.p_max + slack)
    assert np.all(result.k >= bounds.k_min - 1e-10) and np.all(result.k <= bounds.k_max + 1e-10)
    assert bounds.p_equality is not None and bounds.p_rhs is not None
    np.testing.assert_allclose(bounds.p_equality @ result.p, bounds.p_rhs, atol=1e-7 * MM)
    if optimisation == 2:
        assert result.p[6] + result.p[7] == pytest.approx(25 * MM, abs=1e-7 * MM)
    if stage == 2:
        np.testing.assert_allclose(result.p[:6], routes, atol=1e-9)
        np.testing.assert_allclose(result.k[:3], result.k[3:], atol=1e-9)


def test_a_pool_closed_under_transposes_needs_no_symmetry_constraint(
        symmetric_pool: tuple[list[GraspBlocks], list[GraspBlocks]]) -> None:
    """Mirroring any optimum is optimal; their mean is symmetric and, by convexity, optimal."""
    blocks = symmetric_pool[1]
    free = solve_global_design(blocks, protocol_bounds(stage=1, optimisation=2,
                                                       symmetric=False))
    tied = solve_global_design(blocks, protocol_bounds(stage=1, optimisation=2,
                                                       symmetric=True))
    assert tied.objective == pytest.approx(free.objective, rel=1e-5)
    mirrored = np.concatenate((free.p[3:6], free.p[:3], free.p[6:]))
    np.testing.assert_allclose(free.p, mirrored, atol=1e-3 * MM)  # here the optimum is unique


def test_bad_problems_are_rejected() -> None:
    rng = np.random.default_rng(1)
    block = _ray_grasp(rng, 0)
    bounds = _free_bounds()
    with pytest.raises(ProblemDefinitionError, match="at least one grasp"):
        solve_global_design([], bounds)
    crossed = DesignBounds(p_min=bounds.p_max, p_max=bounds.p_min, k_min=bounds.k_min,
                           k_max=bounds.k_max)
    with pytest.raises(ProblemDefinitionError, match="cross"):
        solve_global_design([block], crossed)
    wrong = DesignBounds(p_min=bounds.p_min[:7], p_max=bounds.p_max[:7], k_min=bounds.k_min,
                         k_max=bounds.k_max)
    with pytest.raises(ProblemDefinitionError, match="route_matrix"):
        solve_global_design([block], wrong)
    with pytest.raises(ProblemDefinitionError, match="amplitude_sum"):
        solve_global_design([block], bounds, amplitude_sum=0.0)
    with pytest.raises(ProblemDefinitionError, match="tendon_force"):
        solve_global_design([block], bounds, tendon_force=-1.0)


def test_optimised_routes_stay_valid_at_every_pool_posture(
        symmetric_pool: tuple[list[GraspBlocks], list[GraspBlocks]]) -> None:
    """r·cos(θ/2) − l·sin(θ/2) ≥ 0: the routing sites never cross (the route model holds)."""
    blocks = symmetric_pool[0]
    postures = np.array([-np.diag(b.spring_matrix) for b in blocks])  # S = −diag(θ)
    unconstrained = solve_global_design(blocks, protocol_bounds(stage=1, optimisation=2))
    result = solve_global_design(blocks, protocol_bounds(stage=1, optimisation=2,
                                                         postures=postures))
    half = 0.5 * postures
    slack = result.p[6] * np.cos(half) - result.p[:6] * np.sin(half)
    assert np.all(slack >= -1e-9 * MM)
    assert result.objective >= unconstrained.objective * (1 - 1e-6)  # a constraint never helps


@pytest.mark.parametrize("backend", ["block-ipm", "piqp"])
def test_backends_agree_with_clarabel(
        symmetric_pool: tuple[list[GraspBlocks], list[GraspBlocks]], backend: str) -> None:
    blocks = symmetric_pool[1]
    postures = np.array([-np.diag(b.spring_matrix) for b in blocks])
    bounds = protocol_bounds(stage=1, optimisation=2, postures=postures)
    fast = solve_global_design(blocks, bounds, backend=backend)
    reference = solve_global_design(blocks, bounds, backend="clarabel")
    assert fast.status.startswith(f"solved ({backend}")
    assert fast.objective == pytest.approx(reference.objective, rel=1e-6)
    np.testing.assert_allclose(fast.p, reference.p, atol=1e-4 * MM)


@pytest.fixture(scope="module")
def real_pool() -> tuple[list[GraspBlocks], np.ndarray]:
    """A small real pool (box and mug) and its postures (N, 6) [rad]."""
    hand = load_hand("paper-gripper")
    pool = generate_pool(hand, [builtin_object("box"), builtin_object("mug")],
                         settings=PoolSettings(spacing=0.04, epsilon_linf=False))
    grasps = list(pool.grasps)
    assert len(grasps) >= 16
    return gripper_blocks(hand, grasps), np.array([hand.joint_vector(g.joint_values)
                                                   for g in grasps])


def _torques_fixed_by_equilibrium(block: GraspBlocks) -> GraspBlocks:
    """The grasp with H projected onto the row space of [G; 1ᵀ]: H = T [G; 1ᵀ] for some T.

    Its joint torques Hβ are then the same for every balancing β (the object's equilibrium
    fixes them), as for the four-contact screwdriver and toy-plane grasps of the default pool.
    """
    balance = np.vstack((block.grasp_map, np.ones(block.grasp_map.shape[1])))
    left, singular, _ = np.linalg.svd(balance.T, full_matrices=False)
    basis = left[:, singular > 1e-10 * singular.max()]
    return dataclasses.replace(block, hand_map=block.hand_map @ basis @ basis.T)


@pytest.mark.parametrize("every", [8, 1], ids=["some grasps", "every grasp"])
@pytest.mark.parametrize("optimisation", [1, 2])
def test_block_ipm_solves_pools_with_grasps_whose_torques_equilibrium_fixes(
        real_pool: tuple[list[GraspBlocks], np.ndarray], optimisation: int,
        every: int) -> None:
    """The stage-1 route solve (springs off, route-validity rows) agrees with Clarabel.

    Regression: such a grasp's least-norm dual is zero, and block-ipm's start left it at an
    absolute floor far below the pool's complementarity; the first step then broke down
    (step lengths 2e-12 … 1e-10 on this pool) and ``auto`` fell back to PIQP.
    """
    blocks, postures = real_pool
    blocks = [_torques_fixed_by_equilibrium(b) if j % every == 0 else b
              for j, b in enumerate(blocks)]
    assert all(b.limit_map.shape[1] == 0 for b in blocks[::every])
    bounds = protocol_bounds(stage=1, optimisation=optimisation, postures=postures)
    fast = solve_global_design(blocks, bounds)
    reference = solve_global_design(blocks, bounds, backend="clarabel")
    assert fast.status.startswith("solved (block-ipm, ")  # auto did not fall back
    assert fast.objective == pytest.approx(reference.objective, rel=1e-7)
    span = np.where(bounds.p_max > bounds.p_min, bounds.p_max - bounds.p_min, 1.0)
    np.testing.assert_allclose(fast.p / span, reference.p / span, rtol=0, atol=1e-6)


def _with_limits(blocks: list[GraspBlocks], seed: int) -> list[GraspBlocks]:
    """Joint-limit reactions (λ columns ±e_j) on some joints of some grasps.

    Each joint at most once: a joint at both its limits (+e_j and −e_j) would make λ free
    along a ray, an unbounded optimal set (block-ipm then stops at its iteration limit).
    """
    rng = np.random.default_rng(seed)
    out = []
    for block in blocks:
        count = int(rng.integers(0, 3))
        limits = np.zeros((6, count))
        limits[rng.choice(6, size=count, replace=False), np.arange(count)] = rng.choice(
            [-1.0, 1.0], size=count)
        out.append(dataclasses.replace(block, limit_map=limits))
    return out


@pytest.mark.parametrize("case", ["springs", "limits", "free amplitudes", "fixed torque",
                                  "tendon force"])
def test_block_ipm_matches_clarabel_across_the_formulation(
        symmetric_pool: tuple[list[GraspBlocks], list[GraspBlocks]], case: str) -> None:
    """Stage 2 (stiffness free, k equalities), limit reactions, no amplitude normalisation,
    torques the design leaves fixed and a tendon force other than 1 N."""
    blocks = symmetric_pool[1]
    routes = np.full(6, 4 * MM)
    bounds = protocol_bounds(stage=2, optimisation=1, routes=routes)
    options: dict[str, float | None] = {}
    if case == "limits":
        blocks = _with_limits(blocks, seed=3)
    elif case == "free amplitudes":
        bounds = protocol_bounds(stage=1, optimisation=2)
        options["amplitude_sum"] = None
    elif case == "fixed torque":
        rng = np.random.default_rng(4)
        blocks = [dataclasses.replace(b, fixed_torque=rng.normal(scale=2e-3, size=6))
                  for b in blocks]
    elif case == "tendon force":
        options["tendon_force"] = 2.5
    fast = solve_global_design(blocks, bounds, backend="block-ipm", **options)
    reference = solve_global_design(blocks, bounds, backend="clarabel", **options)
    assert fast.objective == pytest.approx(reference.objective, rel=1e-6, abs=1e-12)
    np.testing.assert_allclose(fast.unbalanced_torque, reference.unbalanced_torque,
                               rtol=1e-3, atol=1e-7)
    np.testing.assert_allclose(fast.k, reference.k, atol=1e-6 * N_MM_PER_RAD)


def test_auto_uses_block_ipm_and_falls_back_to_piqp(
        symmetric_pool: tuple[list[GraspBlocks], list[GraspBlocks]],
        monkeypatch: pytest.MonkeyPatch) -> None:
    blocks = symmetric_pool[0]
    bounds = protocol_bounds(stage=1, optimisation=2)
    first = solve_global_design(blocks, bounds)
    assert (first.backend, first.fallbacks, first.reduced_accuracy) == ("block-ipm", (), False)
    assert first.status == f"solved (block-ipm, {first.iterations} iterations)"

    def broken(*args: object, **kwargs: object) -> None:
        raise SolverError("global design QP: block-ipm reached 60 iterations")

    monkeypatch.setattr(global_qp_ipm, "solve_block_qp", broken)
    result = solve_global_design(blocks, bounds)
    failure = "block-ipm failed: global design QP: block-ipm reached 60 iterations"
    assert (result.backend, result.fallbacks) == ("piqp", (failure,))
    assert result.iterations > 0
    assert result.status == f"solved (piqp, {result.iterations} iterations); {failure}"
    assert result.to_dict()["fallbacks"] == [failure]
    with pytest.raises(SolverError, match="60 iterations"):
        solve_global_design(blocks, bounds, backend="block-ipm")


def test_a_reduced_accuracy_stop_is_reported_as_such(
        symmetric_pool: tuple[list[GraspBlocks], list[GraspBlocks]],
        monkeypatch: pytest.MonkeyPatch) -> None:
    """block-ipm's looser stop reaches the result's flag, its status and its JSON."""
    blocks = symmetric_pool[0]
    bounds = protocol_bounds(stage=1, optimisation=2)
    real = global_qp_ipm.solve_block_qp

    def loose(*args: Any, **kwargs: Any) -> Any:
        return dataclasses.replace(real(*args, **kwargs), status="solved to reduced accuracy")

    monkeypatch.setattr(global_qp_ipm, "solve_block_qp", loose)
    result = solve_global_design(blocks, bounds)
    assert result.reduced_accuracy and result.backend == "block-ipm"
    assert result.status.startswith("solved to reduced accuracy (block-ipm, ")
    assert result.to_dict()["reduced_accuracy"] is True


def test_a_grasp_without_force_closure_is_a_solver_error() -> None:
    """Two amplitudes whose grasp map forbids any positive balance: Σβ = 1 cannot hold."""
    rng = np.random.default_rng(7)
    blocks = [_ray_grasp(rng, i) for i in range(6)]
    grasp_map = np.zeros((6, 2))
    grasp_map[0] = [1.0, 1.0]  # β_1 + β_2 = 0 and β_1 + β_2 = 1
    blocks[2] = dataclasses.replace(blocks[2], grasp_map=grasp_map)
    with pytest.raises(SolverError, match="block-ipm"):
        solve_global_design(blocks, _free_bounds(), backend="block-ipm")
    with pytest.raises(SolverError, match="block-ipm failed.*piqp failed"):
        solve_global_design(blocks, _free_bounds())


def test_an_unknown_backend_lists_the_valid_ones() -> None:
    rng = np.random.default_rng(1)
    with pytest.raises(ProblemDefinitionError, match="'auto', 'block-ipm', 'piqp', 'clarabel'"):
        solve_global_design([_ray_grasp(rng, 0)], _free_bounds(), backend="osqp")


def test_a_fixed_design_decouples_into_independent_grasps(
        symmetric_pool: tuple[list[GraspBlocks], list[GraspBlocks]]) -> None:
    """With every parameter fixed, the pool's QP is N separate grasp QPs."""
    blocks = symmetric_pool[0][:6]
    p = np.array([5.0] * 6 + [5.0, 20.0]) * MM
    k = np.full(6, 1e-3)
    fixed = DesignBounds(p_min=p, p_max=p, k_min=k, k_max=k)
    together = solve_global_design(blocks, fixed)
    alone = [solve_global_design([b], fixed).unbalanced_torque[0] for b in blocks]
    np.testing.assert_allclose(together.unbalanced_torque, alone, rtol=1e-5, atol=1e-9)
    np.testing.assert_array_equal(together.p, p)
    np.testing.assert_array_equal(together.k, k)


def test_an_equality_broken_by_fixed_parameters_is_an_error() -> None:
    rng = np.random.default_rng(2)
    bounds = _free_bounds()
    broken = DesignBounds(p_min=bounds.p_min, p_max=bounds.p_max, k_min=bounds.k_min,
                          k_max=bounds.k_max, p_equality=np.eye(8)[[7]],
                          p_rhs=np.array([21 * MM]))  # d is fixed at 20 mm
    with pytest.raises(ProblemDefinitionError, match="cannot hold"):
        solve_global_design([_ray_grasp(rng, 0)], broken)


def test_the_result_prints_one_line_and_serialises() -> None:
    import json

    rng = np.random.default_rng(6)
    blocks = [_ray_grasp(rng, i) for i in range(6)]
    bounds = _free_bounds()  # l_0 cut at 2 mm (l_0* = 4 mm): every grasp keeps a residual
    tight = DesignBounds(p_min=bounds.p_min, p_max=np.where(np.arange(8) == 0, 2 * MM,
                                                           bounds.p_max),
                         k_min=bounds.k_min, k_max=bounds.k_max)
    result = solve_global_design(blocks, tight)
    text = repr(result)
    assert "\n" not in text and len(text) < 400 and result.status in text
    document = json.loads(json.dumps(result.to_dict()))
    np.testing.assert_array_equal(document["p_m"], result.p)
    assert list(document["unbalanced_torque_N_m"]) == [b.id for b in blocks]
    # at a fixed design the grasps decouple: each one's residual is its own QP's optimum
    fixed = DesignBounds(p_min=result.p, p_max=result.p, k_min=result.k, k_max=result.k)
    alone = [solve_global_design([b], fixed).objective for b in blocks]
    assert min(alone) > 1e-12
    residuals = document["unbalanced_torque_N_m"].values()
    np.testing.assert_allclose([v ** 2 for v in residuals], alone, rtol=1e-4)
    assert document["objective_N2m2"] == pytest.approx(sum(alone), rel=1e-4)
