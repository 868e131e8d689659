"""Grasp-analysis throughput and accuracy: underact's backends against a plain cvxpy formulation.

Run ``.venv/bin/python bench/analysis.py`` (about 1.5 min) or ``--quick`` (about 15 s); see
``bench/README.md`` for what is measured and printed. Everything runs on one core: the BLAS /
OpenMP / Rayon thread counts are forced to 1 before numpy is imported and, unless ``--no-pin``,
the process is pinned to one CPU.
"""

from __future__ import annotations

import os

for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                  "BLIS_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS",
                  "RAYON_NUM_THREADS"):
    os.environ[_variable] = "1"

import argparse  # noqa: E402
import gc  # noqa: E402
import importlib.metadata  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from collections import Counter  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from typing import Any  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import underact  # noqa: E402
from underact.analysis.actuation import ActuationMode, GivenTension, TotalTension  # noqa: E402
from underact.analysis.equilibrium import solve_equilibrium_problem  # noqa: E402
from underact.analysis.problem import (  # noqa: E402
    EquilibriumProblem,
    assemble_equilibrium_problem,
    build_equilibrium_problem,
)
from underact.analysis.result import EquilibriumResult, Verdict  # noqa: E402
from underact.model.builtin import FingerSpec, planar_hand_xml  # noqa: E402
from underact.model.grasp import Contact, Grasp, GraspObject  # noqa: E402
from underact.model.hand import Hand  # noqa: E402
from underact.solvers import QPBackend, make_backend  # noqa: E402
from underact.tolerances import DEFAULT_TOLERANCES  # noqa: E402

BACKENDS = ("nnls", "piqp", "clarabel")
DEFAULT_BACKEND = "nnls"
REFERENCE_BACKEND = "clarabel"
TOTAL_TENSION_N = 20.0
MU = 0.5
FRICTION_EDGES = 8
TARGET_RATE_SMALL = 10_000.0  # analyses/s per core, small case, assembly included
TARGET_SPEEDUP = 10.0  # × the cvxpy baseline (build + solve)
ACCURACY_REL_TOL = 1e-6  # largest accepted relative objective difference vs the reference
OBJECTIVE_FLOOR_REL = 1e-9  # objective differences are relative to max(|ref|, 1e-9·F²)
FEASIBLE_FINGER_PROB = 0.85  # chance that a finger's draw is redrawn until it can balance alone
MAX_DRAWS = 40


# --------------------------------------------------------------------------- cases


@dataclass(frozen=True, slots=True)
class CaseSpec:
    """How one benchmark case is built."""

    name: str
    fingers: tuple[FingerSpec, ...]
    coactuation: tuple[float, ...] | None
    contacts: tuple[int, int]  # (fewest, most) contacts per grasp
    palm_half_size: tuple[float, float, float]
    description: str


@dataclass(frozen=True, slots=True)
class Case:
    """A hand and its grasps, with everything precomputed that the timed loops take as given."""

    spec: CaseSpec
    hand: Hand
    grasps: tuple[Grasp, ...]
    actuation: ActuationMode
    given: ActuationMode  # the same total split evenly, for the verdict-mix contrast
    assembly_inputs: tuple[dict[str, Any], ...] = field(repr=False)


def _mirrored_finger(name: str, angle: float, radius: float, **common: Any) -> FingerSpec:
    """A finger hanging along world −z at ``angle`` around the palm normal, closing inwards.

    Finger frame x → world −z, y → (−sin a, cos a, 0), so its flexion side (frame −z) faces the
    palm axis; ``angle = π`` and ``0`` reproduce model/demo.py's left and right fingers.
    """
    c, s = math.cos(angle), math.sin(angle)
    return FingerSpec(name=name, position=(radius * c, radius * s, -0.005),
                      xyaxes=(0.0, 0.0, -1.0, -s, c, 0.0), **common)


def small_spec() -> CaseSpec:
    common = {"link_lengths": (0.045, 0.035, 0.025), "moment_arms": (0.010, 0.008, 0.006),
              "stiffness": (0.02, 0.015, 0.01), "joint_range": (0.0, 1.6), "link_radius": 0.007}
    fingers = (_mirrored_finger("left", math.pi, 0.03, **common),
               _mirrored_finger("right", 0.0, 0.03, **common))
    return CaseSpec("small", fingers, (0.5, 0.5), (4, 6), (0.04, 0.015, 0.005),
                    "2 fingers x 3 links, 6 joints, 1 actuator (coactuated), 4-6 contacts")


def large_spec() -> CaseSpec:
    common = {"link_lengths": (0.045, 0.035, 0.028, 0.022),
              "moment_arms": (0.011, 0.009, 0.007, 0.005),
              "stiffness": (0.03, 0.02, 0.015, 0.01), "joint_range": (0.0, 1.5),
              "link_radius": 0.008}
    angles = {"index": 30.0, "middle": 90.0, "ring": 150.0, "thumb": 270.0}
    fingers = tuple(_mirrored_finger(name, math.radians(deg), 0.035, **common)
                    for name, deg in angles.items())
    return CaseSpec("large", fingers, None, (12, 12), (0.045, 0.045, 0.005),
                    "4 fingers x 4 links around the palm (3-D), 16 joints, 4 actuators, "
                    "12 contacts")


def _random_joints(rng: np.random.Generator, finger: FingerSpec) -> np.ndarray:
    """Uniform in the range, with some joints exactly on a limit (limit reactions appear)."""
    lower, upper = finger.joint_range
    q = rng.uniform(lower + 0.05, upper - 0.05, finger.num_joints)
    at_limit = rng.random(finger.num_joints)
    q[at_limit < 0.08] = lower
    q[at_limit > 0.95] = upper
    return q


@dataclass(frozen=True, slots=True)
class FingerSampler:
    """Draws one finger's posture and contacts; a one-finger hand (same placement, so the same
    world frame and names) tells whether that finger alone can be in joint equilibrium."""

    finger: FingerSpec
    hand: Hand  # the finger alone on the palm
    data: mujoco.MjData

    @classmethod
    def create(cls, finger: FingerSpec, palm_half_size: Sequence[float]) -> FingerSampler:
        hand = Hand.from_xml_string(planar_hand_xml([finger], palm_half_size=palm_half_size),
                                    source=f"<bench finger {finger.name}>")
        return cls(finger, hand, mujoco.MjData(hand.mj_model))

    def draw(self, rng: np.random.Generator, count: int) -> tuple[np.ndarray, list[Contact]]:
        """Joint values and ``count`` contacts: one on the distal link, the rest on distinct
        random links, on the palmar surface at random positions, noisy palmar normals."""
        finger, model, data = self.finger, self.hand.mj_model, self.data
        q = _random_joints(rng, finger)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        links = [finger.num_joints - 1]
        links += [int(i) for i in rng.permutation(finger.num_joints - 1)[:max(count - 1, 0)]]
        contacts = []
        for link in links[:count]:
            body = finger.body_names()[link]
            body_id = self.hand.body_id(body)
            rotation = data.xmat[body_id].reshape(3, 3)
            local = np.array([rng.uniform(0.15, 0.95) * finger.link_lengths[link],
                              rng.uniform(-0.3, 0.3) * finger.link_radius, -finger.link_radius])
            normal = rotation @ (np.array([0.0, 0.0, -1.0]) + rng.normal(0.0, 0.15, 3))
            contacts.append(Contact(body=body, point=data.xpos[body_id] + rotation @ local,
                                    normal=normal / np.linalg.norm(normal),
                                    mu=MU * rng.uniform(0.9, 1.1)))
        return q, contacts

    def holds(self, q: np.ndarray, contacts: list[Contact], tension: float) -> bool:
        """Whether the finger alone meets joint equilibrium (verdict other than slip)."""
        points = np.array([c.point for c in contacts])
        grasp = Grasp(id="finger", joint_values=dict(zip(self.hand.joint_names, q, strict=True)),
                      contacts=tuple(contacts),
                      object=GraspObject(name="o", center_of_mass=points.mean(axis=0), rho=0.05))
        actuation = GivenTension({self.hand.actuator_names[0]: tension})
        result = underact.analyze_grasp(self.hand, grasp, actuation=actuation,
                                        friction_edges=FRICTION_EDGES, on_failure="record")
        return result.is_feasible


def _draw_finger(rng: np.random.Generator, sampler: FingerSampler, count: int,
                 tension: float) -> tuple[np.ndarray, list[Contact]]:
    """With probability FEASIBLE_FINGER_PROB, redraw until the finger alone can balance at
    ``tension`` (up to MAX_DRAWS tries); otherwise keep the first draw, whatever it gives."""
    q, contacts = sampler.draw(rng, count)
    if rng.random() >= FEASIBLE_FINGER_PROB:
        return q, contacts
    for _ in range(MAX_DRAWS):
        if sampler.holds(q, contacts, tension):
            break
        q, contacts = sampler.draw(rng, count)
    return q, contacts


def _make_grasp(rng: np.random.Generator, case: CaseSpec, samplers: Sequence[FingerSampler],
                finger_tension: float, index: int) -> Grasp:
    """Contacts spread evenly over the fingers (the remainder on random fingers).

    Each finger is checked at a tendon tension of ``finger_tension`` (the even split of the
    total), jittered by ±50 % when the fingers have separate actuators: TotalTension can then
    find the split, an even GivenTension often cannot.
    """
    jitter = 0.5 if case.coactuation is None else 0.0
    count = int(rng.integers(case.contacts[0], case.contacts[1] + 1))
    per_finger = np.full(len(samplers), count // len(samplers))
    per_finger[rng.permutation(len(samplers))[:count % len(samplers)]] += 1
    joints: dict[str, float] = {}
    contacts: list[Contact] = []
    for sampler, n in zip(samplers, per_finger, strict=True):
        tension = finger_tension * rng.uniform(1.0 - jitter, 1.0 + jitter)
        q, finger_contacts = _draw_finger(rng, sampler, int(n), tension)
        joints.update(zip(sampler.finger.joint_names(), q, strict=True))
        contacts += finger_contacts
    points = np.array([c.point for c in contacts])
    center = points.mean(axis=0) + rng.normal(0.0, 0.003, 3)
    rho = float(np.max(np.linalg.norm(points - center, axis=1)))
    return Grasp(id=f"{case.name}_{index:04d}", joint_values=joints, contacts=tuple(contacts),
                 object=GraspObject(name="object", center_of_mass=center, rho=rho))


def _assembly_inputs(hand: Hand, grasp: Grasp, actuation: ActuationMode) -> dict[str, Any]:
    """Keyword arguments of ``assemble_equilibrium_problem``, as ``build_equilibrium_problem``
    derives them (the MuJoCo part, ``compute_kinematics``, happens here, outside the timing)."""
    tolerances = DEFAULT_TOLERANCES
    q = hand.joint_vector(grasp.joint_values)
    kinematics = hand.compute_kinematics(
        q, base_pose=grasp.base_pose, contact_bodies=[c.body for c in grasp.contacts],
        contact_points=grasp.contact_points, limit_tolerance=tolerances.limit_contact)
    return {
        "grasp_id": grasp.id, "kinematics": kinematics,
        "contact_bodies": tuple(c.body for c in grasp.contacts),
        "contact_points": grasp.contact_points, "contact_normals": grasp.contact_normals,
        "mu": np.array([c.mu for c in grasp.contacts]),
        "torsional_mu": np.array([c.torsional_mu for c in grasp.contacts]),
        "object_center": grasp.object.center_of_mass, "rho": grasp.object.rho,
        "is_slide": np.array([t == "slide" for t in hand.joint_types]),
        "tendon_ratio": hand.actuation.tendon_ratio,
        "names": (hand.joint_names, hand.tendon_names, hand.actuator_names),
        "actuation": actuation, "friction_edges": FRICTION_EDGES, "tolerances": tolerances,
    }


def build_case(spec: CaseSpec, *, num_grasps: int, seed: int) -> Case:
    """Hand from the generator, seeded random grasps, and the assembly inputs of each."""
    xml = planar_hand_xml(spec.fingers, tendon="fixed", coactuation=spec.coactuation,
                          palm_half_size=spec.palm_half_size, model_name=f"bench_{spec.name}")
    hand = Hand.from_xml_string(xml, source=f"<bench {spec.name}>")
    rng = np.random.default_rng([seed, sum(map(ord, spec.name))])
    samplers = [FingerSampler.create(f, spec.palm_half_size) for f in spec.fingers]
    ratios = hand.actuation.tendon_ratio.sum(axis=1)  # tendon tension per unit actuator force
    names = hand.actuator_names
    finger_tension = float(np.mean(ratios)) * TOTAL_TENSION_N / len(names)
    grasps = tuple(_make_grasp(rng, spec, samplers, finger_tension, i)
                   for i in range(num_grasps))
    actuation = TotalTension(TOTAL_TENSION_N)
    given = GivenTension({name: TOTAL_TENSION_N / len(names) for name in names})
    inputs = tuple(_assembly_inputs(hand, g, actuation) for g in grasps)
    return Case(spec, hand, grasps, actuation, given, inputs)


# --------------------------------------------------------------------------- cvxpy baseline


@dataclass(frozen=True, slots=True)
class BaselineData:
    """The physical matrices a user would hand to cvxpy (unscaled, SI units).

    ``grasp_map`` (6, g) [N per unit β] (torque rows over ρ); ``hand_map`` (nv, g) ``J_cᵀ D``;
    ``tendon_map`` (nv, n_free) ``J_dᵀ R`` [m]; ``limit_map`` (nv, n_limit) the columns of the
    limit reactions in the joint rows (``−L``); ``joint_rhs`` (nv,) spring torque minus the torque
    of fixed actuator forces [N·m]; ``total`` the actuator-sum level [N] (None: forces given).
    """

    grasp_map: np.ndarray
    hand_map: np.ndarray
    tendon_map: np.ndarray
    limit_map: np.ndarray
    joint_rhs: np.ndarray
    total: float | None
    actuation_scale: float


def baseline_data(problem: EquilibriumProblem, actuation: ActuationMode) -> BaselineData:
    """Undo the row scaling of ``problem.qp`` to recover the physical matrices."""
    qp, layout, scale = problem.qp, problem.layout, problem.actuation_scale
    nv = problem.num_joints
    row = problem.joint_row_length * scale  # joint rows were divided by ℓ_j F
    joint = qp.equality_matrix[:nv] * row[:, None]
    total = actuation.total if isinstance(actuation, TotalTension) else None
    if not isinstance(actuation, TotalTension | GivenTension):
        raise ValueError("the cvxpy baseline covers TotalTension and GivenTension only")
    return BaselineData(
        grasp_map=qp.objective_matrix[:, layout.beta] * scale,
        hand_map=joint[:, layout.beta], tendon_map=joint[:, layout.actuator],
        limit_map=joint[:, layout.limit], joint_rhs=qp.equality_rhs[:nv] * row,
        total=total, actuation_scale=scale)


def build_cvxpy_problem(data: BaselineData) -> tuple[Any, Any]:
    """The formulation a user writes: min |Gβ|² s.t. joint equilibrium, Σa = total, all ≥ 0."""
    import cvxpy as cp

    beta = cp.Variable(data.hand_map.shape[1], nonneg=True)
    torque = data.hand_map @ beta
    constraints = []
    if data.tendon_map.shape[1]:
        forces = cp.Variable(data.tendon_map.shape[1], nonneg=True)
        torque = torque + data.tendon_map @ forces
        constraints.append(cp.sum(forces) == data.total)
    if data.limit_map.shape[1]:
        reactions = cp.Variable(data.limit_map.shape[1], nonneg=True)
        torque = torque + data.limit_map @ reactions
    constraints.insert(0, torque == data.joint_rhs)
    return cp.Problem(cp.Minimize(cp.sum_squares(data.grasp_map @ beta)), constraints), beta


@dataclass(frozen=True, slots=True)
class BaselineOutcome:
    """Verdict and objective [N²] of one cvxpy solve, judged with underact's tolerance."""

    verdict: Verdict
    objective: float
    residual_norm: float
    status: str


def solve_cvxpy(problem: Any, beta: Any, data: BaselineData) -> BaselineOutcome:
    """Solve with Clarabel through cvxpy (default settings) and classify like underact does."""
    import cvxpy as cp

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            problem.solve(solver=cp.CLARABEL)
        except cp.error.SolverError:
            return BaselineOutcome(Verdict.INDETERMINATE, math.nan, math.nan, "solver_error")
    status = str(problem.status)
    if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        return BaselineOutcome(Verdict.SLIP, math.nan, math.nan, status)
    if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or beta.value is None:
        return BaselineOutcome(Verdict.INDETERMINATE, math.nan, math.nan, status)
    wrench = data.grasp_map @ np.maximum(beta.value, 0.0)
    norm = float(np.linalg.norm(wrench))
    threshold = DEFAULT_TOLERANCES.stable_wrench_rel * data.actuation_scale
    verdict = Verdict.STABLE if norm <= threshold else Verdict.UNBALANCED
    return BaselineOutcome(verdict, norm**2, norm, status)


def cvxpy_build_and_solve(data: BaselineData) -> BaselineOutcome:
    """What a user pays per grasp: construct the cvxpy problem, then solve it."""
    problem, beta = build_cvxpy_problem(data)
    return solve_cvxpy(problem, beta, data)


# --------------------------------------------------------------------------- timing


@dataclass(frozen=True, slots=True)
class Timing:
    """Throughput of one method on one case (median over repetitions)."""

    case: str
    method: str
    rate: float  # analyses/s
    repetitions: list[float]  # analyses/s of each repetition
    calls: int

    @property
    def microseconds(self) -> float:
        return 1e6 / self.rate


def measure(call: Callable[[Any], object], items: Sequence[Any], *, seconds: float,
            repeats: int) -> tuple[float, list[float], int]:
    """Median analyses/s over ``repeats`` repetitions of about ``seconds / repeats`` each.

    Each repetition walks the items cyclically (continuing where the previous one stopped), so
    slow methods that cannot finish a whole pass in one repetition still see every grasp.
    """
    budget = seconds / repeats
    position, total_calls, rates = 0, 0, []
    for _ in range(repeats):
        gc.collect()
        calls = 0
        start = time.perf_counter()
        while True:
            call(items[position])
            position = (position + 1) % len(items)
            calls += 1
            elapsed = time.perf_counter() - start
            if elapsed >= budget:
                break
        rates.append(calls / elapsed)
        total_calls += calls
    return statistics.median(rates), rates, total_calls


def _full_pipeline(case: Case, backend: QPBackend) -> Callable[[Grasp], object]:
    hand, actuation = case.hand, case.actuation

    def call(grasp: Grasp) -> object:
        return underact.analyze_grasp(hand, grasp, actuation=actuation, backend=backend,
                                      friction_edges=FRICTION_EDGES, on_failure="record")
    return call


def _assembly_and_solve(backend: QPBackend) -> Callable[[dict[str, Any]], object]:
    def call(inputs: dict[str, Any]) -> object:
        problem = assemble_equilibrium_problem(**inputs)
        return solve_equilibrium_problem(problem, backend=backend, on_failure="record")
    return call


def _assembly_only(inputs: dict[str, Any]) -> object:
    return assemble_equilibrium_problem(**inputs)


def _cvxpy_resolve(item: tuple[Any, Any, BaselineData]) -> object:
    return solve_cvxpy(*item)


def time_case(case: Case, *, seconds: float, repeats: int, backends: Sequence[str],
              with_cvxpy: bool, problems: Sequence[EquilibriumProblem]) -> list[Timing]:
    """Every method of the table on one case."""
    instances = {name: make_backend(name) for name in backends}
    plans: list[tuple[str, Callable[[Any], object], Sequence[Any]]] = []
    if DEFAULT_BACKEND in instances:
        plans.append((f"full pipeline ({DEFAULT_BACKEND})",
                      _full_pipeline(case, instances[DEFAULT_BACKEND]), case.grasps))
    plans.append(("assembly only", _assembly_only, case.assembly_inputs))
    for name, instance in instances.items():
        plans.append((f"assembly + solve ({name})", _assembly_and_solve(instance),
                      case.assembly_inputs))
    if with_cvxpy:
        data = [baseline_data(p, case.actuation) for p in problems]
        plans.append(("cvxpy+clarabel build + solve", cvxpy_build_and_solve, data))
        prebuilt = [(*build_cvxpy_problem(d), d) for d in data]
        for item in prebuilt:  # first solve compiles; later solves reuse cvxpy's cache
            _cvxpy_resolve(item)
        plans.append(("cvxpy+clarabel re-solve only", _cvxpy_resolve, prebuilt))
    timings = []
    for method, call, items in plans:
        for item in items[:3]:  # warm-up (imports, caches)
            call(item)
        rate, reps, calls = measure(call, items, seconds=seconds, repeats=repeats)
        timings.append(Timing(case.spec.name, method, rate, reps, calls))
    return timings


# --------------------------------------------------------------------------- accuracy


@dataclass(frozen=True, slots=True)
class Comparison:
    """How one method's verdicts and objectives compare with another's on every grasp."""

    label: str
    agree: int
    total: int
    disagreements: list[str]
    max_rel_objective: float
    max_wrench_diff_rel: float  # max | |w|_a − |w|_b | / F over grasps feasible for both


def _objective_difference(a: float, b: float, scale: float) -> float:
    return abs(a - b) / max(abs(b), OBJECTIVE_FLOOR_REL * scale**2)


def compare(label: str, a: Sequence[Any], b: Sequence[Any], ids: Sequence[str],
            scales: Sequence[float]) -> Comparison:
    """Compare outcomes (anything with ``verdict``, ``objective``, ``residual_norm``)."""
    agree, disagreements, rel, wrench = 0, [], 0.0, 0.0
    for ra, rb, gid, scale in zip(a, b, ids, scales, strict=True):
        if ra.verdict is rb.verdict:
            agree += 1
        else:
            disagreements.append(f"{gid}: {ra.verdict.value} vs {rb.verdict.value}")
        feasible = (Verdict.STABLE, Verdict.UNBALANCED)
        if ra.verdict in feasible and rb.verdict in feasible:
            rel = max(rel, _objective_difference(ra.objective, rb.objective, scale))
            wrench = max(wrench, abs(ra.residual_norm - rb.residual_norm) / scale)
    return Comparison(label, agree, len(ids), disagreements, rel, wrench)


@dataclass(frozen=True, slots=True)
class Accuracy:
    """Per-case accuracy and verdict statistics."""

    case: str
    verdict_mix: dict[str, dict[str, int]]  # method -> verdict -> count
    comparisons: list[Comparison]
    borderline: int  # default-backend solves that fell back to PIQP
    max_joint_residual: float  # default backend's self-check, feasible grasps
    given_mix: dict[str, int]  # reference verdicts under GivenTension (same total, even split)


def _solve_all(problems: Sequence[EquilibriumProblem], backend: str) -> list[EquilibriumResult]:
    instance = make_backend(backend)
    return [solve_equilibrium_problem(p, backend=instance, on_failure="record") for p in problems]


def check_accuracy(case: Case, problems: Sequence[EquilibriumProblem], *,
                   backends: Sequence[str], with_cvxpy: bool) -> Accuracy:
    """Solve every grasp once with every method and compare with the reference."""
    results = {name: _solve_all(problems, name) for name in backends}
    outcomes: dict[str, Sequence[Any]] = dict(results)
    if with_cvxpy:
        outcomes["cvxpy"] = [cvxpy_build_and_solve(baseline_data(p, case.actuation))
                             for p in problems]
    ids = [p.grasp_id for p in problems]
    scales = [p.actuation_scale for p in problems]
    pairs = [(DEFAULT_BACKEND, REFERENCE_BACKEND), (DEFAULT_BACKEND, "cvxpy"),
             ("piqp", REFERENCE_BACKEND), (REFERENCE_BACKEND, "cvxpy")]
    comparisons = [compare(f"{a} vs {b}", outcomes[a], outcomes[b], ids, scales)
                   for a, b in pairs if a in outcomes and b in outcomes]
    default = results.get(DEFAULT_BACKEND, [])
    joint = [r.compute_residuals().joint_equilibrium for r in default if r.is_feasible]
    given = [build_equilibrium_problem(case.hand, g, actuation=case.given,
                                       friction_edges=FRICTION_EDGES) for g in case.grasps]
    given_results = _solve_all(given, REFERENCE_BACKEND if REFERENCE_BACKEND in backends
                               else backends[0])
    return Accuracy(
        case=case.spec.name,
        verdict_mix={m: dict(Counter(o.verdict.value for o in out)) for m, out in outcomes.items()},
        comparisons=comparisons,
        borderline=sum(r.solver.raw_status.startswith("borderline") for r in default),
        max_joint_residual=max(joint, default=math.nan),
        given_mix=dict(Counter(r.verdict.value for r in given_results)))


# --------------------------------------------------------------------------- reporting


def _version(package: str) -> str:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            for line in handle:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info(pinned: int | None) -> dict[str, str]:
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else "?"
    info = {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpu": _cpu_model(),
        "nproc": f"{os.cpu_count()} (pinned to cpu {pinned})" if pinned is not None
        else f"{os.cpu_count()} (affinity {affinity}, not pinned)",
    }
    for package in ("underact", "numpy", "scipy", "mujoco", "piqp", "clarabel", "cvxpy"):
        info[package] = _version(package)
    return info


def print_machine(info: dict[str, str]) -> None:
    print("machine")
    for key in ("platform", "python", "cpu", "nproc"):
        print(f"  {key:<9} {info[key]}")
    print("  versions  " + ", ".join(f"{k} {info[k]}" for k in
                                     ("underact", "numpy", "scipy", "mujoco", "piqp", "clarabel",
                                      "cvxpy")))


def print_cases(cases: Sequence[Case]) -> None:
    print(f"\ncases (TotalTension {TOTAL_TENSION_N:.0f} N, mu ~{MU:.1f}, "
          f"{FRICTION_EDGES} cone edges)")
    for case in cases:
        k = [len(g.contacts) for g in case.grasps]
        print(f"  {case.spec.name:<6} {case.spec.description}; {len(case.grasps)} grasps, "
              f"{min(k)}-{max(k)} contacts, nv={case.hand.nv}, "
              f"actuators={list(case.hand.actuator_names)}")


def _baseline_rate(timings: Sequence[Timing], case: str) -> float | None:
    for t in timings:
        if t.case == case and t.method.startswith("cvxpy") and "build" in t.method:
            return t.rate
    return None


def print_table(timings: Sequence[Timing]) -> None:
    print("\nthroughput (one core; median of repetitions; ratio = rate / cvxpy build + solve)")
    header = f"  {'case':<6} {'method':<32} {'analyses/s':>11} {'us/analysis':>12} " \
             f"{'spread':>7} {'vs cvxpy':>9}"
    print(header)
    print("  " + "-" * (len(header) - 2))
    for t in timings:
        base = _baseline_rate(timings, t.case)
        ratio = f"{t.rate / base:8.1f}x" if base else f"{'-':>9}"
        spread = (max(t.repetitions) - min(t.repetitions)) / t.rate
        print(f"  {t.case:<6} {t.method:<32} {t.rate:11.0f} {t.microseconds:12.1f} "
              f"{spread:6.1%} {ratio}")


def print_accuracy(accuracy: Sequence[Accuracy]) -> None:
    print(f"\naccuracy (objective difference |a-b| / max(|b|, {OBJECTIVE_FLOOR_REL:g}*F^2); "
          "wrench difference | |w|_a - |w|_b | / F; both over grasps feasible for both)")
    for acc in accuracy:
        mix = "; ".join(f"{m}: " + ", ".join(f"{v} {c}" for v, c in sorted(counts.items()))
                        for m, counts in acc.verdict_mix.items())
        print(f"  {acc.case}: verdict mix (TotalTension) {mix}")
        print(f"  {acc.case}: verdict mix (GivenTension, same total split evenly) "
              + ", ".join(f"{v} {c}" for v, c in sorted(acc.given_mix.items())))
        print(f"  {acc.case}: {DEFAULT_BACKEND} fell back to PIQP on {acc.borderline} grasps; "
              f"max joint-equilibrium residual (self-check) {acc.max_joint_residual:.2e}")
        for c in acc.comparisons:
            print(f"    {c.label:<22} verdicts agree {c.agree}/{c.total}   max rel objective "
                  f"diff {c.max_rel_objective:.2e}   max wrench diff {c.max_wrench_diff_rel:.2e}")
            for line in c.disagreements[:5]:
                print(f"      disagree {line}")
            if len(c.disagreements) > 5:
                print(f"      ... and {len(c.disagreements) - 5} more")


def _rate(timings: Sequence[Timing], case: str, method: str) -> float | None:
    return next((t.rate for t in timings if t.case == case and t.method == method), None)


def target_lines(timings: Sequence[Timing], accuracy: Sequence[Accuracy]) -> list[str]:
    """The issue's targets, each with its measured value and PASS / FAIL / n/a."""
    lines = []

    def verdict(ok: bool | None) -> str:
        return "n/a " if ok is None else ("PASS" if ok else "FAIL")

    method = f"assembly + solve ({DEFAULT_BACKEND})"
    rate = _rate(timings, "small", method)
    lines.append(f"{verdict(None if rate is None else rate >= TARGET_RATE_SMALL)}  small case, "
                 f"{method}: {rate or math.nan:.0f}/s >= {TARGET_RATE_SMALL:.0f}/s per core")
    full = _rate(timings, "small", f"full pipeline ({DEFAULT_BACKEND})")
    lines.append(f"{verdict(None if full is None else full >= TARGET_RATE_SMALL)}  small case, "
                 f"full pipeline incl. MuJoCo: {full or math.nan:.0f}/s >= "
                 f"{TARGET_RATE_SMALL:.0f}/s (informative)")
    for case in sorted({t.case for t in timings}):
        base, ours = _baseline_rate(timings, case), _rate(timings, case, method)
        ok = None if not base or ours is None else ours / base >= TARGET_SPEEDUP
        ratio = ours / base if base and ours else math.nan
        lines.append(f"{verdict(ok)}  {case} case, {method} vs cvxpy build + solve: "
                     f"{ratio:.1f}x >= {TARGET_SPEEDUP:.0f}x")
    for acc in accuracy:
        ref = next((c for c in acc.comparisons
                    if c.label == f"{DEFAULT_BACKEND} vs {REFERENCE_BACKEND}"), None)
        ok = None if ref is None else (ref.agree == ref.total
                                       and ref.max_rel_objective <= ACCURACY_REL_TOL)
        detail = "reference not run" if ref is None else (
            f"verdicts {ref.agree}/{ref.total}, max rel objective diff "
            f"{ref.max_rel_objective:.1e} <= {ACCURACY_REL_TOL:g}")
        lines.append(f"{verdict(ok)}  {acc.case} case, no loss of accuracy vs "
                     f"{REFERENCE_BACKEND}: {detail}")
    return lines


# --------------------------------------------------------------------------- main


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=None,
                        help="wall time per measurement [s] (default 3, --quick 0.4)")
    parser.add_argument("--repeats", type=int, default=None,
                        help="repetitions per measurement; the median is reported (default 5)")
    parser.add_argument("--grasps", type=int, default=None,
                        help="grasps per case (default 200 small / 100 large; --quick 40/20)")
    parser.add_argument("--quick", action="store_true", help="short run (about 15 s)")
    parser.add_argument("--cases", nargs="+", choices=("small", "large"),
                        default=["small", "large"])
    parser.add_argument("--backends", nargs="+", choices=BACKENDS, default=list(BACKENDS))
    parser.add_argument("--no-cvxpy", action="store_true", help="skip the cvxpy baseline")
    parser.add_argument("--seed", type=int, default=20261213)
    parser.add_argument("--no-pin", action="store_true",
                        help="do not pin the process to one CPU")
    parser.add_argument("--json", metavar="PATH", help="also write the numbers to PATH as JSON")
    args = parser.parse_args(argv)
    args.seconds = args.seconds if args.seconds is not None else (0.4 if args.quick else 3.0)
    args.repeats = args.repeats if args.repeats is not None else (3 if args.quick else 5)
    if args.seconds <= 0 or args.repeats < 1 or (args.grasps is not None and args.grasps < 1):
        parser.error("--seconds must be > 0, --repeats and --grasps >= 1")
    return args


def _pin_to_one_cpu() -> int | None:
    if not hasattr(os, "sched_setaffinity"):
        return None
    cpu = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    return cpu


def _num_grasps(args: argparse.Namespace, case: str) -> int:
    if args.grasps is not None:
        return int(args.grasps)
    return {"small": 40, "large": 20}[case] if args.quick else {"small": 200, "large": 100}[case]


def _cvxpy_available() -> bool:
    try:
        import cvxpy  # noqa: F401
    except ImportError:
        return False
    return True


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    pinned = None if args.no_pin else _pin_to_one_cpu()
    with_cvxpy = not args.no_cvxpy and _cvxpy_available()
    info = machine_info(pinned)
    print_machine(info)
    specs = {"small": small_spec, "large": large_spec}
    cases = [build_case(specs[name](), num_grasps=_num_grasps(args, name), seed=args.seed)
             for name in args.cases]
    print_cases(cases)
    if not with_cvxpy:
        print("  (cvxpy baseline skipped" + ("" if args.no_cvxpy else ": cvxpy not installed")
              + "; pip install -e '.[bench]')")
    timings, accuracy = [], []
    for case in cases:
        problems = [assemble_equilibrium_problem(**inputs) for inputs in case.assembly_inputs]
        accuracy.append(check_accuracy(case, problems, backends=args.backends,
                                       with_cvxpy=with_cvxpy))
        timings += time_case(case, seconds=args.seconds, repeats=args.repeats,
                             backends=args.backends, with_cvxpy=with_cvxpy, problems=problems)
    print_table(timings)
    print_accuracy(accuracy)
    print("\ntargets")
    for line in target_lines(timings, accuracy):
        print("  " + line)
    if args.json:
        _write_json(args.json, info, timings, accuracy)
    return 0


def _write_json(path: str, info: dict[str, str], timings: Sequence[Timing],
                accuracy: Sequence[Accuracy]) -> None:
    payload = {
        "machine": info,
        "timings": [{"case": t.case, "method": t.method, "rate_per_s": t.rate,
                     "us_per_analysis": t.microseconds, "repetitions_per_s": t.repetitions,
                     "calls": t.calls} for t in timings],
        "accuracy": [{"case": a.case, "verdict_mix": a.verdict_mix, "given_mix": a.given_mix,
                      "borderline": a.borderline, "max_joint_residual": a.max_joint_residual,
                      "comparisons": [{"label": c.label, "agree": c.agree, "total": c.total,
                                       "max_rel_objective": c.max_rel_objective,
                                       "max_wrench_diff_rel": c.max_wrench_diff_rel,
                                       "disagreements": c.disagreements}
                                      for c in a.comparisons]} for a in accuracy],
    }
    with open(path, "w", encoding="utf-8") as handle:
        json.dump(payload, handle, indent=2, allow_nan=True)
        handle.write("\n")


if __name__ == "__main__":
    sys.exit(main())
