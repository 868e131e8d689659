"""Bad input through the Python API: each mistake raises the documented exception type.

Also the failure contract of the analysis: a backend that gives no answer is an error (or an
``indeterminate`` verdict on request), never a physical verdict.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import time
from pathlib import Path

import numpy as np
import pytest

import underact
import underact.exceptions
import underact.warnings
from underact import SolverStatus, Verdict
from underact.solvers.base import NonnegativeQP, QPSolution, build_solution

# ----------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def demo() -> tuple[underact.Hand, list[underact.Grasp]]:
    return underact.load_demo()


@pytest.fixture(scope="module")
def hand(demo: tuple[underact.Hand, list[underact.Grasp]]) -> underact.Hand:
    return demo[0]


@pytest.fixture(scope="module")
def pinch(demo: tuple[underact.Hand, list[underact.Grasp]]) -> underact.Grasp:
    """The demo's fingertip pinch: joints at 0.3 / 1.1 rad, springs loaded."""
    return next(g for g in demo[1] if g.id == "fingertip_pinch")


DEMO_JOINTS = ("left_j1", "left_j2", "right_j1", "right_j2")  # documented in model/demo.py
DEMO_BODIES = ("palm", "left_1", "left_2", "right_1", "right_2")
GIVEN = underact.GivenTension({"hand": 20.0})


def _at_rest(grasp: underact.Grasp) -> underact.Grasp:
    """The same contacts with every joint at its spring rest angle (0 rad in the demo)."""
    return dataclasses.replace(grasp, joint_values=dict.fromkeys(DEMO_JOINTS, 0.0))


# ----------------------------------------------------------------------------- exception tree


EXCEPTIONS = [getattr(underact.exceptions, name) for name in underact.exceptions.__all__]
INPUT_ERRORS = [underact.InputError, underact.ModelError, underact.GeometryError,
                underact.ProblemDefinitionError, underact.GraspFileError]


@pytest.mark.parametrize("cls", EXCEPTIONS, ids=lambda c: c.__name__)
def test_every_exception_derives_from_underact_error(cls: type) -> None:
    assert inspect.isclass(cls)
    assert issubclass(cls, underact.UnderactError)


def test_the_exception_module_exports_the_whole_documented_tree() -> None:
    assert set(EXCEPTIONS) >= {*INPUT_ERRORS, underact.UnderactError, underact.SolverError,
                               underact.SolverNotAvailable, underact.MissingDependency}


@pytest.mark.parametrize("cls", INPUT_ERRORS, ids=lambda c: c.__name__)
def test_input_errors_are_value_errors(cls: type) -> None:
    assert issubclass(cls, ValueError)


@pytest.mark.parametrize("cls", [underact.SolverError, underact.SolverNotAvailable],
                         ids=lambda c: c.__name__)
def test_solver_errors_are_not_input_errors(cls: type) -> None:
    assert not issubclass(cls, ValueError)
    assert not issubclass(cls, underact.InputError)


def test_missing_dependency_is_an_import_error() -> None:
    assert issubclass(underact.MissingDependency, ImportError)


def test_underact_error_is_not_a_runtime_error() -> None:
    """``typer.Exit`` is a RuntimeError; the CLI boundary must not confuse the two."""
    assert not issubclass(underact.UnderactError, RuntimeError)


# ----------------------------------------------------------------------------- malformed MJCF

_FINGER = """
      <body name="link" pos="0 0 -0.01">
        <joint name="j1" type="hinge" axis="0 1 0" range="0 1.6" stiffness="0.01"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.04" size="0.006" mass="0.01"/>
      </body>"""
_BAD_HANDS = {
    "xml-syntax": '<mujoco><worldbody><body name="palm"><geom size="0.01"/></worldbody>'
                  "</mujoco>",
    "free-joint": f"""<mujoco><worldbody>
    <body name="palm"><freejoint name="float"/><geom type="box" size="0.03 0.01 0.005"/>{_FINGER}
    </body></worldbody></mujoco>""",
    "ball-joint": """<mujoco><worldbody>
    <body name="palm"><geom type="box" size="0.03 0.01 0.005"/>
      <body name="link" pos="0 0 -0.01"><joint name="wrist" type="ball"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.04" size="0.006" mass="0.01"/>
      </body>
    </body></worldbody></mujoco>""",
    "two-bases": f"""<mujoco><worldbody>
    <body name="palm"><geom type="box" size="0.03 0.01 0.005"/>{_FINGER}</body>
    <body name="table" pos="0 0 -1"><geom type="box" size="1 1 0.01"/></body>
    </worldbody></mujoco>""",
    "jointed-base": f"""<mujoco><worldbody>
    <body name="palm"><joint name="slider" type="slide" axis="1 0 0"/>
      <geom type="box" size="0.03 0.01 0.005"/>{_FINGER}
    </body></worldbody></mujoco>""",
}
_BAD_HAND_WORDS = {"xml-syntax": ("compile",), "free-joint": ("free", "float"),
                   "ball-joint": ("ball", "wrist"), "two-bases": ("'palm'", "'table'", "2"),
                   "jointed-base": ("'palm'", "joint")}


def test_good_hand_file_loads(tmp_path: Path) -> None:
    """Precondition: the bad hands differ from a loadable one only by their defect."""
    path = tmp_path / "good.xml"
    path.write_text(f'<mujoco><worldbody><body name="palm"><geom type="box" '
                    f'size="0.03 0.01 0.005"/>{_FINGER}</body></worldbody></mujoco>')
    hand = underact.Hand.from_file(path)
    assert hand.joint_names == ("j1",)
    assert hand.base_body == "palm"


@pytest.mark.parametrize("case", sorted(_BAD_HANDS))
def test_malformed_mjcf_raises_model_error_naming_the_file(tmp_path: Path, case: str) -> None:
    path = tmp_path / f"{case} hand.xml"
    path.write_text(_BAD_HANDS[case])
    with pytest.raises(underact.ModelError) as info:
        underact.Hand.from_file(path)
    message = str(info.value)
    assert str(path) in message
    for word in _BAD_HAND_WORDS[case]:
        assert word in message.lower() or word in message, f"{word!r} not in {message!r}"


def test_missing_hand_file_raises_model_error_naming_it(tmp_path: Path) -> None:
    path = tmp_path / "nowhere" / "hand.xml"
    with pytest.raises(underact.ModelError, match="not found") as info:
        underact.Hand.from_file(path)
    assert str(path) in str(info.value)


def test_malformed_mjcf_string_names_its_source() -> None:
    with pytest.raises(underact.ModelError, match="<my hand>"):
        underact.Hand.from_xml_string(_BAD_HANDS["free-joint"], source="<my hand>")


PUBLIC_HAND_ATTRIBUTES = ("source", "base_body", "joint_names", "joint_types", "body_names",
                          "tendon_names", "actuation")


@pytest.mark.parametrize("name", PUBLIC_HAND_ATTRIBUTES)
def test_a_loaded_hands_attributes_are_read_only(hand: underact.Hand, pinch: underact.Grasp,
                                                 name: str) -> None:
    """A hand is shared by pickled tasks and caches, so an edit would leak into other work."""
    before = getattr(hand, name)
    with pytest.raises(AttributeError, match=f"Hand.{name} is read-only"):
        setattr(hand, name, ())
    with pytest.raises(AttributeError, match="read-only"):
        delattr(hand, name)
    assert getattr(hand, name) is before
    with pytest.raises(AttributeError, match="read-only"):
        hand.new_attribute = 1  # type: ignore[attr-defined]
    fresh = underact.load_demo()[0]
    after, reference = (underact.analyze_grasp(h, pinch, actuation=GIVEN) for h in (hand, fresh))
    assert after.verdict is reference.verdict
    np.testing.assert_array_equal(after.contact_forces, reference.contact_forces)


def test_a_loaded_hands_arrays_are_read_only(hand: underact.Hand) -> None:
    for array in (hand.joint_ranges, hand.joint_stiffness, hand.spring_reference):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 0.0
    variant = hand.with_parameters(stiffness={DEMO_JOINTS[0]: 2 * hand.joint_stiffness[0]})
    assert variant.joint_stiffness[0] == 2 * hand.joint_stiffness[0]


# ----------------------------------------------------------------------------- names


def test_unknown_joint_lists_valid_joints(hand: underact.Hand, pinch: underact.Grasp) -> None:
    grasp = dataclasses.replace(pinch, joint_values={**pinch.joint_values, "thumb_j1": 0.2})
    with pytest.raises(underact.ModelError) as info:
        underact.analyze_grasp(hand, grasp, actuation=GIVEN)
    message = str(info.value)
    assert "thumb_j1" in message
    assert "fingertip_pinch" in message
    for name in DEMO_JOINTS:
        assert repr(name) in message


def test_missing_joint_is_named(hand: underact.Hand, pinch: underact.Grasp) -> None:
    values = {k: v for k, v in pinch.joint_values.items() if k != "right_j2"}
    grasp = dataclasses.replace(pinch, joint_values=values)
    with pytest.raises(underact.ModelError, match="right_j2") as info:
        underact.analyze_grasp(hand, grasp, actuation=GIVEN)
    assert "missing" in str(info.value)


def test_unknown_contact_body_lists_valid_bodies(hand: underact.Hand,
                                                 pinch: underact.Grasp) -> None:
    contacts = (dataclasses.replace(pinch.contacts[0], body="left_3"), *pinch.contacts[1:])
    grasp = dataclasses.replace(pinch, contacts=contacts)
    with pytest.raises(underact.ModelError) as info:
        underact.analyze_grasp(hand, grasp, actuation=GIVEN)
    message = str(info.value)
    assert "'left_3'" in message
    for name in DEMO_BODIES:
        assert repr(name) in message


@pytest.mark.parametrize("actuation", [
    underact.GivenTension({"nope": 3.0}),
    underact.GivenTension({"hand": 3.0, "nope": 3.0}),
    underact.TensionBounds(lower={"nope": 1.0}),
    underact.TensionBounds(upper={"nope": 1.0}),
], ids=["given", "given-extra", "bounds-lower", "bounds-upper"])
def test_unknown_actuator_lists_valid_actuators(hand: underact.Hand, pinch: underact.Grasp,
                                                actuation: object) -> None:
    with pytest.raises(underact.ModelError) as info:
        underact.analyze_grasp(hand, pinch, actuation=actuation)  # type: ignore[arg-type]
    message = str(info.value)
    assert "'nope'" in message
    assert "'hand'" in message


# ----------------------------------------------------------------------------- tensions


@pytest.mark.parametrize("actuation", [
    underact.GivenTension({"hand": -1.0}),
    underact.GivenTension({"hand": math.nan}),
    underact.GivenTension({"hand": math.inf}),
    underact.TensionBounds(lower={"hand": -1.0}),
    underact.TensionBounds(lower={"hand": math.nan}),
    underact.TensionBounds(upper={"hand": -1.0}),
    underact.TensionBounds(upper={"hand": math.nan}),
    underact.TensionBounds(lower={"hand": math.inf}),
], ids=["given-negative", "given-nan", "given-inf", "lower-negative", "lower-nan",
        "upper-negative", "upper-nan", "lower-inf"])
def test_bad_tension_values_are_problem_definition_errors(
        hand: underact.Hand, pinch: underact.Grasp, actuation: object) -> None:
    with pytest.raises(underact.ProblemDefinitionError):
        underact.analyze_grasp(hand, pinch, actuation=actuation)  # type: ignore[arg-type]


@pytest.mark.parametrize("total", [0.0, -5.0, math.nan, math.inf])
def test_bad_total_tension_is_rejected_at_construction(total: float) -> None:
    with pytest.raises(underact.ProblemDefinitionError, match="total"):
        underact.TotalTension(total)


def test_crossed_tension_bounds(hand: underact.Hand, pinch: underact.Grasp) -> None:
    actuation = underact.TensionBounds(lower={"hand": 10.0}, upper={"hand": 5.0})
    with pytest.raises(underact.ProblemDefinitionError, match="lower > upper") as info:
        underact.analyze_grasp(hand, pinch, actuation=actuation)
    assert "hand" in str(info.value)


@pytest.mark.parametrize("actuation", [
    underact.GivenTension({"hand": 0.0}),
    underact.GivenTension({}),
    underact.TensionBounds(),
    underact.TensionBounds(upper={"hand": 10.0}),
    underact.TensionBounds(lower={"hand": 0.0}, upper={"hand": 0.0}),
], ids=["given-zero", "given-empty", "bounds-default", "bounds-upper-only", "bounds-zero"])
def test_trivial_all_zero_solution_is_rejected(hand: underact.Hand, pinch: underact.Grasp,
                                               actuation: object) -> None:
    """No force required and the springs at rest: x = 0 would 'balance' every grasp."""
    with pytest.raises(underact.ProblemDefinitionError, match="trivial"):
        underact.analyze_grasp(hand, _at_rest(pinch), actuation=actuation)  # type: ignore[arg-type]


@pytest.mark.parametrize(("actuation", "at_rest"), [
    (underact.GivenTension({"hand": 0.0}), False),  # zero tension but loaded springs
    (underact.TensionBounds(lower={"hand": 1.0}), True),  # at rest but a positive floor
    (underact.TotalTension(5.0), True),
    (underact.GivenTension({"hand": 5.0}), True),
], ids=["zero-tension-loaded-springs", "rest-positive-lower", "rest-total", "rest-given"])
def test_non_trivial_problems_are_accepted(hand: underact.Hand, pinch: underact.Grasp,
                                           actuation: object, at_rest: bool) -> None:
    """Counterpart of the test above: the trivial-solution check is not over-broad. Each one
    is answered, and a second backend gives the same verdict and residual."""
    grasp = _at_rest(pinch) if at_rest else pinch
    results = [underact.analyze_grasp(hand, grasp, actuation=actuation,  # type: ignore[arg-type]
                                      backend=backend, check_fit=False)  # postures moved to rest
               for backend in ("auto", "clarabel")]
    assert results[0].verdict is results[1].verdict is not underact.Verdict.INDETERMINATE
    assert results[0].residual_norm == pytest.approx(results[1].residual_norm, rel=1e-4,
                                                     abs=1e-7, nan_ok=True)  # nan: a slip


# ----------------------------------------------------------------------------- contacts


def test_nan_normal_is_a_geometry_error() -> None:
    with pytest.raises(underact.GeometryError, match="normal"):
        underact.Contact(body="left_2", point=[0.0, 0.0, 0.0], normal=[math.nan, 0.0, 1.0],
                         mu=0.5)


@pytest.mark.parametrize("point", [[0.0, math.inf, 0.0], [0.0, 0.0], "here"],
                         ids=["inf", "two-numbers", "string"])
def test_bad_point_is_a_geometry_error(point: object) -> None:
    with pytest.raises(underact.GeometryError, match="point"):
        underact.Contact(body="left_2", point=point, normal=[0.0, 0.0, 1.0],  # type: ignore[arg-type]
                         mu=0.5)


@pytest.mark.parametrize("normal", [[0.0, 0.0, 0.0], [0.0, 0.0, 2.0], [0.0, 0.0, 0.99]],
                         ids=["zero", "long", "short"])
def test_non_unit_normal_is_a_geometry_error(normal: list[float]) -> None:
    with pytest.raises(underact.GeometryError, match="unit"):
        underact.Contact(body="left_2", point=[0.0, 0.0, 0.0], normal=normal, mu=0.5)


@pytest.mark.parametrize("mu", [-0.1, math.nan, math.inf])
def test_bad_mu_is_a_problem_definition_error(mu: float) -> None:
    with pytest.raises(underact.ProblemDefinitionError, match="mu"):
        underact.Contact(body="left_2", point=[0.0, 0.0, 0.0], normal=[0.0, 0.0, 1.0], mu=mu)


def test_torsional_mu_needs_a_soft_contact() -> None:
    with pytest.raises(underact.ProblemDefinitionError, match="soft"):
        underact.Contact(body="left_2", point=[0.0, 0.0, 0.0], normal=[0.0, 0.0, 1.0], mu=0.5,
                         torsional_mu=0.002)


@pytest.mark.parametrize("edges", [2, 0, -4])
def test_too_few_friction_edges(hand: underact.Hand, pinch: underact.Grasp,
                                edges: int) -> None:
    with pytest.raises(underact.ProblemDefinitionError, match="3"):
        underact.analyze_grasp(hand, pinch, actuation=GIVEN, friction_edges=edges)


def test_three_friction_edges_are_enough(hand: underact.Hand, pinch: underact.Grasp) -> None:
    problem = underact.build_equilibrium_problem(hand, pinch, actuation=GIVEN, friction_edges=3)
    assert problem.generators.shape == (3 * len(pinch.contacts), 6)


def test_grasp_without_contacts(pinch: underact.Grasp) -> None:
    with pytest.raises(underact.ProblemDefinitionError, match="no contacts"):
        dataclasses.replace(pinch, contacts=())


@pytest.mark.parametrize("rho", [0.0, -0.01, math.nan])
def test_bad_rho(rho: float) -> None:
    with pytest.raises(underact.ProblemDefinitionError, match="rho"):
        underact.GraspObject(name="o", center_of_mass=[0.0, 0.0, 0.0], rho=rho)


# ----------------------------------------------------------------------------- overflow


def test_forces_that_overflow_in_newtons_are_no_verdict(hand: underact.Hand,
                                                        pinch: underact.Grasp) -> None:
    """The QP is solved relative to F; near the float range x·F overflows, and an inf
    residual used to be reported as ``unbalanced``."""
    def at(force: float, **kwargs: object) -> underact.EquilibriumResult:
        return underact.analyze_grasp(hand, pinch, actuation=underact.GivenTension(
            {"hand": force}), **kwargs)  # type: ignore[arg-type]

    # far above the springs the problem is homogeneous in F: the same verdict, |w|/F alike
    low, high = at(1e100), at(1e120)
    assert low.verdict is high.verdict
    assert high.residual_norm / 1e120 == pytest.approx(low.residual_norm / 1e100, rel=1e-6)
    with pytest.raises(underact.SolverError, match="overflow"):
        at(1e200)
    recorded = at(1e200, on_failure="record")
    assert recorded.verdict is Verdict.INDETERMINATE
    assert "overflow" in recorded.solver.message


def test_a_grasp_whose_loads_overflow_is_named(hand: underact.Hand,
                                               pinch: underact.Grasp) -> None:
    far = dataclasses.replace(pinch, id="far", contacts=tuple(
        dataclasses.replace(c, point=np.array([1e308, 1e308, 0.0])) if i == 0 else c
        for i, c in enumerate(pinch.contacts)))
    with pytest.raises(underact.ProblemDefinitionError, match=r"\['far'\].*NaN or inf"):
        underact.analyze_grasps(hand, [pinch, far], actuation=GIVEN, check_fit=False)


# ----------------------------------------------------------------------------- backends


def test_unknown_backend_lists_valid_names(hand: underact.Hand, pinch: underact.Grasp) -> None:
    with pytest.raises(underact.SolverNotAvailable) as info:
        underact.analyze_grasp(hand, pinch, actuation=GIVEN, backend="gurobi")
    message = str(info.value)
    assert "'gurobi'" in message
    for name in ("nnls", "piqp", "clarabel"):
        assert repr(name) in message


def test_unknown_backend_in_batch_analysis(hand: underact.Hand, pinch: underact.Grasp) -> None:
    with pytest.raises(underact.SolverNotAvailable, match="'nnls'"):
        underact.analyze_grasps(hand, [pinch], actuation=GIVEN, backend="osqp")


class _NoAnswerBackend:
    """Stops without an answer, like a solver that hit its iteration limit."""

    name = "fake"

    def __init__(self, status: SolverStatus = SolverStatus.ITERATION_LIMIT) -> None:
        self.status = status
        self.calls = 0

    def solve(self, problem: NonnegativeQP) -> QPSolution:
        self.calls += 1
        return build_solution(problem, backend="fake", status=self.status, raw_status="x",
                              iterations=1, started_at=time.perf_counter())


class _CrashingBackend:
    name = "crashing"

    def solve(self, problem: NonnegativeQP) -> QPSolution:
        raise RuntimeError("segfault-ish: factorisation failed")


NO_ANSWER = [SolverStatus.ITERATION_LIMIT, SolverStatus.NUMERICAL_ERROR]


@pytest.mark.parametrize("status", NO_ANSWER, ids=lambda s: s.value)
def test_no_answer_raises_solver_error_by_default(hand: underact.Hand, pinch: underact.Grasp,
                                                  status: SolverStatus) -> None:
    backend = _NoAnswerBackend(status)
    with pytest.raises(underact.SolverError) as info:
        underact.analyze_grasp(hand, pinch, actuation=GIVEN, backend=backend)
    assert backend.calls == 1
    message = str(info.value)
    assert "fingertip_pinch" in message
    assert "fake" in message
    assert status.value in message


@pytest.mark.parametrize("status", NO_ANSWER, ids=lambda s: s.value)
@pytest.mark.parametrize("grasp_id", ["envelope_palm", "fingertip_pinch"])
def test_no_answer_is_recorded_as_indeterminate_never_slip(
        hand: underact.Hand, demo: tuple[underact.Hand, list[underact.Grasp]],
        status: SolverStatus, grasp_id: str) -> None:
    grasp = next(g for g in demo[1] if g.id == grasp_id)
    backend = _NoAnswerBackend(status)
    result = underact.analyze_grasp(hand, grasp, actuation=GIVEN, backend=backend,
                                    on_failure="record")
    assert backend.calls == 1
    assert result.verdict is Verdict.INDETERMINATE
    assert not result.is_feasible
    assert not result.is_stable
    assert result.solver.status is status
    assert result.solver.backend == "fake"
    assert result.grasp_id == grasp_id
    assert np.all(np.isnan(result.contact_forces))
    assert math.isinf(result.compute_residuals().joint_equilibrium)
    assert result.to_dict()["verdict"] == "indeterminate"


def test_the_pinch_is_feasible_with_a_real_backend(hand: underact.Hand,
                                                   pinch: underact.Grasp) -> None:
    """Contrast for the test above: 'indeterminate' there comes from the fake backend."""
    assert underact.analyze_grasp(hand, pinch, actuation=GIVEN).verdict in (
        Verdict.STABLE, Verdict.UNBALANCED)


def test_batch_analysis_records_no_answer(hand: underact.Hand,
                                          demo: tuple[underact.Hand, list[underact.Grasp]],
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """``analyze_grasps`` records failures by default instead of aborting the batch."""
    import underact.analysis.equilibrium as equilibrium

    backend = _NoAnswerBackend()
    monkeypatch.setattr(equilibrium, "make_backend", lambda name, **_: backend)
    grasps = [g for g in demo[1] if g.id in ("envelope_palm", "fingertip_pinch")]
    results = underact.analyze_grasps(hand, grasps, actuation=GIVEN)
    assert backend.calls == len(grasps)
    assert [r.grasp_id for r in results] == [g.id for g in grasps]
    assert [r.verdict for r in results] == [Verdict.INDETERMINATE] * len(grasps)


@pytest.mark.parametrize("on_failure", ["raise", "record"])
def test_backend_crash_is_a_chained_solver_error(hand: underact.Hand, pinch: underact.Grasp,
                                                 on_failure: str) -> None:
    with pytest.raises(underact.SolverError) as info:
        underact.analyze_grasp(hand, pinch, actuation=GIVEN, backend=_CrashingBackend(),
                               on_failure=on_failure)  # type: ignore[arg-type]
    assert isinstance(info.value.__cause__, RuntimeError)
    assert "factorisation failed" in str(info.value.__cause__)
    assert "crashing" in str(info.value)
    assert "fingertip_pinch" in str(info.value)


class _ClaimsInfeasibleBackend:
    """Claims a certified infeasibility but hands over no (NaN) certificate."""

    name = "liar"
    calls = 0

    def solve(self, problem: NonnegativeQP) -> QPSolution:
        self.calls += 1
        return build_solution(problem, backend="liar", status=SolverStatus.INFEASIBLE,
                              raw_status="infeasible?", iterations=1,
                              started_at=time.perf_counter())


class _ClaimsOptimalBackend:
    """Claims optimality for x = 0, which violates joint equilibrium (springs are loaded)."""

    name = "liar"
    calls = 0

    def solve(self, problem: NonnegativeQP) -> QPSolution:
        self.calls += 1
        return build_solution(problem, backend="liar", status=SolverStatus.OPTIMAL,
                              raw_status="optimal?", iterations=1,
                              started_at=time.perf_counter(),
                              x=np.zeros(problem.num_variables))


def test_unverified_infeasibility_claim_is_not_slip(hand: underact.Hand,
                                                    pinch: underact.Grasp) -> None:
    backend = _ClaimsInfeasibleBackend()
    result = underact.analyze_grasp(hand, pinch, actuation=GIVEN, backend=backend,
                                    on_failure="record")
    assert backend.calls == 1
    assert result.verdict is Verdict.INDETERMINATE


def test_optimal_claim_that_violates_equilibrium_is_not_stable(
        hand: underact.Hand, pinch: underact.Grasp) -> None:
    problem = underact.build_equilibrium_problem(hand, pinch, actuation=GIVEN)
    qp = problem.qp
    violation = float(np.max(np.abs(qp.equality_matrix @ np.zeros(qp.num_variables)
                                    - qp.equality_rhs)))
    assert violation > 1e3 * qp.feasibility_tol  # x = 0 is far from feasible
    backend = _ClaimsOptimalBackend()
    result = underact.solve_equilibrium_problem(problem, backend=backend, on_failure="record")
    assert backend.calls == 1
    assert result.verdict is Verdict.INDETERMINATE


# ----------------------------------------------------------------------------- API arguments


@pytest.mark.parametrize("on_failure", ["ignore", "raises", None])
def test_unknown_on_failure_is_refused(hand: underact.Hand, pinch: underact.Grasp,
                                       on_failure: object) -> None:
    with pytest.raises(underact.ProblemDefinitionError, match="on_failure must be 'raise' or"):
        underact.analyze_grasp(hand, pinch, actuation=GIVEN, on_failure=on_failure)  # type: ignore[arg-type]
    with pytest.raises(underact.ProblemDefinitionError, match="on_failure"):
        underact.analyze_grasps(hand, [pinch], actuation=GIVEN, on_failure=on_failure)  # type: ignore[arg-type]


@pytest.mark.parametrize("chunk_size", [0, -1, 2.5, True])
def test_bad_chunk_size_is_refused(hand: underact.Hand, pinch: underact.Grasp,
                                   chunk_size: object) -> None:
    with pytest.raises(underact.ProblemDefinitionError, match="chunk_size"):
        underact.analyze_grasps(hand, [pinch], actuation=GIVEN, chunk_size=chunk_size)  # type: ignore[arg-type]


def test_one_grasp_given_to_the_batch_analysis(hand: underact.Hand,
                                               pinch: underact.Grasp) -> None:
    with pytest.raises(underact.ProblemDefinitionError, match="call analyze_grasp"):
        underact.analyze_grasps(hand, pinch, actuation=GIVEN)  # type: ignore[arg-type]


def test_batch_analysis_takes_a_backend_instance(hand: underact.Hand,
                                                 pinch: underact.Grasp) -> None:
    """As analyze_grasp does: the instance solves the batch (a liar's answers are refused)."""
    backend = _ClaimsInfeasibleBackend()
    results = underact.analyze_grasps(hand, [pinch, pinch], actuation=GIVEN, backend=backend)
    assert backend.calls >= 1
    assert [r.verdict for r in results] == [Verdict.INDETERMINATE] * 2


@pytest.mark.parametrize("edges", [4.5, "8", True])
def test_non_integer_friction_edges(hand: underact.Hand, pinch: underact.Grasp,
                                    edges: object) -> None:
    with pytest.raises(underact.ProblemDefinitionError, match="friction_edges"):
        underact.analyze_grasp(hand, pinch, actuation=GIVEN, friction_edges=edges)  # type: ignore[arg-type]


def test_unknown_contact_type_lists_the_types(pinch: underact.Grasp) -> None:
    contact = pinch.contacts[0]
    with pytest.raises(underact.ProblemDefinitionError, match=r"\['point', 'soft'\]"):
        underact.Contact(body=contact.body, point=contact.point, normal=contact.normal,
                         mu=0.5, type="sticky")  # type: ignore[arg-type]


def test_contacts_must_be_contact_objects(pinch: underact.Grasp) -> None:
    with pytest.raises(underact.ProblemDefinitionError, match=r"contacts\[1\] must be a Contact"):
        dataclasses.replace(pinch, contacts=(pinch.contacts[0], {"body": "left_2"}))


@pytest.mark.parametrize(("field", "value"), [
    ("bisection_iterations", -3), ("balance_iterations", 0), ("friction_edges", 2),
    ("friction_edges", 8.0), ("backend", "osqp")])
def test_bad_closing_settings_are_refused_at_construction(field: str, value: object) -> None:
    from underact.analysis.closing import TendonClosingSettings

    with pytest.raises(underact.ProblemDefinitionError, match=f"closing setting {field}"):
        TendonClosingSettings(**{field: value})  # type: ignore[arg-type]


def test_pool_objects_must_be_mesh_objects(hand: underact.Hand) -> None:
    from underact.analysis.pools import generate_pool

    with pytest.raises(underact.InputError, match=r"objects\[0\] must be a MeshObject"):
        generate_pool(hand, ["can"])  # type: ignore[list-item]


def test_protocol_bounds_stage_is_checked() -> None:
    from underact.design.gripper_design import protocol_bounds

    with pytest.raises(underact.InputError, match="stage and optimisation are 1 or 2"):
        protocol_bounds(stage=3, optimisation=1)
    with pytest.raises(underact.InputError, match="routes="):
        protocol_bounds(stage=2, optimisation=1)


def test_run_folders_may_be_given_as_strings(tmp_path: Path) -> None:
    from underact.design.sweep_replay import is_search_run, spec_from_run

    assert not is_search_run(str(tmp_path))
    with pytest.raises(underact.InputError, match=str(tmp_path)):
        spec_from_run(str(tmp_path))


# ----------------------------------------------------------------- grasps that do not fit


def test_joint_values_in_degrees_warn_naming_the_joint(hand: underact.Hand,
                                                       pinch: underact.Grasp) -> None:
    degrees = dataclasses.replace(pinch, joint_values={
        name: math.degrees(value) for name, value in pinch.joint_values.items()})
    low, high = hand.joint_ranges[hand.joint_names.index("left_j2")]
    assert not low <= math.degrees(pinch.joint_values["left_j2"]) <= high  # 63° is past 1.6 rad
    with pytest.warns(underact.warnings.GraspFitWarning, match=r"left_j2 = 63\.03? outside"):
        result = underact.analyze_grasp(hand, degrees, actuation=GIVEN)
    assert result.grasp_id == pinch.id  # analysed as given
    with pytest.warns(underact.warnings.GraspFitWarning, match=r"grasps\[1\]"):
        underact.analyze_grasps(hand, [pinch, degrees], actuation=GIVEN)


def test_contact_points_in_millimetres_warn_naming_the_contact(hand: underact.Hand,
                                                               pinch: underact.Grasp) -> None:
    millimetres = dataclasses.replace(pinch, contacts=tuple(
        dataclasses.replace(c, point=1e3 * c.point) for c in pinch.contacts))
    with pytest.warns(underact.warnings.GraspFitWarning, match=r"contacts\[0\] \d+ mm off"):
        underact.analyze_grasp(hand, millimetres, actuation=GIVEN, on_failure="record")


def test_a_grasp_that_fits_warns_nothing(hand: underact.Hand, pinch: underact.Grasp) -> None:
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        underact.analyze_grasp(hand, pinch, actuation=GIVEN)
        underact.analyze_grasp(hand, dataclasses.replace(pinch, joint_values={
            name: math.degrees(v) for name, v in pinch.joint_values.items()}),
            actuation=GIVEN, check_fit=False)
