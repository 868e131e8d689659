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
import hashlib  # noqa: E402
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
from scipy.optimize import nnls  # noqa: E402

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
from underact.solvers import (  # noqa: E402
    QPBackend,
    available_backends,
    make_backend,
    resolve_backend_name,
)
from underact.tolerances import DEFAULT_TOLERANCES  # noqa: E402

BACKENDS = ("active-set", "nnls", "piqp", "clarabel")  # the default --backends
OPTIONAL_BACKENDS = ("active-set",)  # skipped with a note when numba does not import
DEFAULT_BACKEND = resolve_backend_name("auto")  # what underact uses when not told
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
VERSIONED = ("underact", "numpy", "scipy", "mujoco", "piqp", "clarabel", "cvxpy", "numba")
SUPPORT_REL = 1e-7  # polishing: entries above this × max(x) form the support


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
        """Whether the finger alone can meet joint equilibrium at ``tension``.

        Decided by scipy's NNLS on ``min_{x≥0} |Ax − b|`` of the assembled problem rather than
        by an underact backend, so that the grasp set does not change while the backends do.
        """
        points = np.array([c.point for c in contacts])
        grasp = Grasp(id="finger", joint_values=dict(zip(self.hand.joint_names, q, strict=True)),
                      contacts=tuple(contacts),
                      object=GraspObject(name="o", center_of_mass=points.mean(axis=0), rho=0.05))
        actuation = GivenTension({self.hand.actuator_names[0]: tension})
        qp = build_equilibrium_problem(self.hand, grasp, actuation=actuation,
                                       friction_edges=FRICTION_EDGES).qp
        _, residual = nnls(qp.equality_matrix, qp.equality_rhs)
        return bool(residual <= 1e-9 * max(1.0, float(np.linalg.norm(qp.equality_rhs))))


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


def run_for(call: Callable[[Any], object], items: Sequence[Any], *, budget: float,
            position: int) -> tuple[float, int, int]:
    """Call ``call`` on the items cyclically from ``position`` for about ``budget`` seconds.

    Returns (analyses/s, calls, next position): a repetition continues where the previous one
    stopped, so slow methods that cannot finish a pass in one repetition still see every grasp.
    """
    gc.collect()
    calls = 0
    start = time.perf_counter()
    while True:
        call(items[position])
        position = (position + 1) % len(items)
        calls += 1
        elapsed = time.perf_counter() - start
        if elapsed >= budget:
            return calls / elapsed, calls, position


def _full_pipeline(case: Case, backend: QPBackend) -> Callable[[Grasp], object]:
    hand, actuation = case.hand, case.actuation

    def call(grasp: Grasp) -> object:
        return underact.analyze_grasp(hand, grasp, actuation=actuation, backend=backend,
                                      friction_edges=FRICTION_EDGES, on_failure="record")
    return call


BATCH = 50  # grasps per analyze_grasps call in the batch row


def _batch_pipeline(case: Case, backend: str) -> Callable[[Sequence[Grasp]], object]:
    hand, actuation = case.hand, case.actuation

    def call(grasps: Sequence[Grasp]) -> object:
        return underact.analyze_grasps(hand, grasps, actuation=actuation, backend=backend,
                                       friction_edges=FRICTION_EDGES, chunk_size=BATCH)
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
    batches = [case.grasps[i:i + BATCH] for i in range(0, len(case.grasps) - BATCH + 1, BATCH)]
    if DEFAULT_BACKEND in instances:
        plans.append((f"full pipeline ({DEFAULT_BACKEND})",
                      _full_pipeline(case, instances[DEFAULT_BACKEND]), case.grasps))
    for name in instances:
        if batches and name in (DEFAULT_BACKEND, "active-set", "nnls"):
            plans.append((f"batch pipeline ({name}, x{BATCH})", _batch_pipeline(case, name),
                          batches))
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
    for _, call, items in plans:
        for item in items[:3]:  # warm-up (imports, JIT, caches)
            call(item)
    # Repetitions are interleaved across methods, so a burst of load from elsewhere on the
    # machine hits every method alike and the ratios stay meaningful.
    rates: list[list[float]] = [[] for _ in plans]
    calls, positions = [0] * len(plans), [0] * len(plans)
    for _ in range(repeats):
        for i, (_, call, items) in enumerate(plans):
            rate, count, positions[i] = run_for(call, items, budget=seconds / repeats,
                                                position=positions[i])
            per_call = len(items[0]) if plans[i][0].startswith("batch") else 1
            rates[i].append(rate * per_call)
            calls[i] += count * per_call
    return [Timing(case.spec.name, method, statistics.median(rates[i]), rates[i], calls[i])
            for i, (method, _, _) in enumerate(plans)]


# --------------------------------------------------------------------------- accuracy


@dataclass(frozen=True, slots=True)
class Comparison:
    """How one method's verdicts and objectives compare with another's on every grasp."""

    label: str
    agree: int
    total: int
    disagreements: list[str]
    max_rel_objective: float  # over grasps feasible for both
    median_rel_objective: float


def _objective_difference(a: float, b: float, scale: float) -> float:
    """|a − b| / max(|b|, 1e-9·F²): objectives [N²] relative, floored near zero."""
    return abs(a - b) / max(abs(b), OBJECTIVE_FLOOR_REL * scale**2)


def compare(label: str, a: Sequence[Any], b: Sequence[Any], ids: Sequence[str],
            scales: Sequence[float]) -> Comparison:
    """Compare outcomes (anything with ``verdict`` and ``objective`` [N²])."""
    agree, disagreements, rel = 0, [], []
    feasible = (Verdict.STABLE, Verdict.UNBALANCED)
    for ra, rb, gid, scale in zip(a, b, ids, scales, strict=True):
        if ra.verdict is rb.verdict:
            agree += 1
        else:
            disagreements.append(f"{gid}: {ra.verdict.value} vs {rb.verdict.value}")
        if ra.verdict in feasible and rb.verdict in feasible:
            rel.append(_objective_difference(ra.objective, rb.objective, scale))
    return Comparison(label, agree, len(ids), disagreements, max(rel, default=math.nan),
                      statistics.median(rel) if rel else math.nan)


def polish_optimum(problem: EquilibriumProblem, x: np.ndarray, *,
                   support_rel: float = SUPPORT_REL) -> float | None:
    """Exact optimum [N²] from the support of an approximate solution, or None if not proven.

    Solves the KKT system of ``min ½|M x|²`` s.t. ``A x = b`` on the support S of x (x = 0
    elsewhere) by least squares, then accepts it only as a verified KKT point of the full problem:
    x_S ≥ 0, ``|Ax − b| ≤ 1e-10`` (scaled rows) and ``MᵀMx + Aᵀν ≥ 0`` off the support. A convex
    problem's KKT point is its global optimum, so this is a reference independent of every
    solver's stopping tolerance.
    """
    if not np.all(np.isfinite(x)):
        return None
    m, a, b = problem.qp.objective_matrix, problem.qp.equality_matrix, problem.qp.equality_rhs
    support = x > support_rel * max(float(x.max()), 1e-300)
    ms, as_ = m[:, support], a[:, support]
    ns, q = int(support.sum()), a.shape[0]
    kkt = np.block([[ms.T @ ms, as_.T], [as_, np.zeros((q, q))]])
    solution = np.linalg.lstsq(kkt, np.concatenate((np.zeros(ns), b)), rcond=None)[0]
    xs, nu = solution[:ns], solution[ns:]
    if xs.size and xs.min() < -1e-12 * max(float(np.abs(xs).max()), 1.0):
        return None
    full = np.zeros_like(x)
    full[support] = np.maximum(xs, 0.0)
    if np.max(np.abs(a @ full - b), initial=0.0) > 1e-10:
        return None
    gradient, dual = m.T @ (m @ full), a.T @ nu
    reduced = gradient + dual
    size = max(float(np.abs(gradient).max(initial=0.0)), float(np.abs(dual).max(initial=0.0)),
               1e-300)
    if np.min(reduced[~support], initial=0.0) < -1e-8 * size:
        return None
    return float(np.sum((m @ full) ** 2)) * problem.actuation_scale**2


@dataclass(frozen=True, slots=True)
class Optimum:
    """The polished optimum of one grasp as an outcome (``verdict`` / ``objective``)."""

    verdict: Verdict
    objective: float


def _weighted_nnls(problem: EquilibriumProblem, weight: float) -> np.ndarray:
    """scipy's active-set NNLS on ``[M; w·A] x ≈ [0; w·b]``: an exact support to polish from,
    independent of the underact backends under test."""
    m, a, b = problem.qp.objective_matrix, problem.qp.equality_matrix, problem.qp.equality_rhs
    x, _ = nnls(np.vstack((m, weight * a)), np.concatenate((np.zeros(m.shape[0]), weight * b)),
                maxiter=50 * a.shape[1])
    return np.asarray(x, dtype=float)


def exact_optima(problems: Sequence[EquilibriumProblem],
                 results: dict[str, list[EquilibriumResult]]) -> list[Optimum | None]:
    """Per grasp: the lowest verified polished optimum over several supports.

    Supports come from scipy's weighted NNLS (two weights) and from every backend's solution
    (two thresholds, for interior-point solutions with small nonzero entries). Any verified KKT
    point is the optimum, so more candidates only raise the number of grasps verified.
    """
    optima: list[Optimum | None] = []
    for i, problem in enumerate(problems):
        if not any(r[i].is_feasible for r in results.values()):
            optima.append(None)
            continue
        starts = [(_weighted_nnls(problem, w), SUPPORT_REL) for w in (1e6, 1e3)]
        starts += [(r[i].x, rel) for r in results.values() if r[i].is_feasible
                   for rel in (SUPPORT_REL, 1e-4)]
        values = [v for x, rel in starts
                  if (v := polish_optimum(problem, x, support_rel=rel)) is not None]
        if not values:
            optima.append(None)
            continue
        best = min(values)
        stable = math.sqrt(best) <= DEFAULT_TOLERANCES.stable_wrench_rel * problem.actuation_scale
        optima.append(Optimum(Verdict.STABLE if stable else Verdict.UNBALANCED, best))
    return optima


@dataclass(frozen=True, slots=True)
class Accuracy:
    """Per-case accuracy and verdict statistics."""

    case: str
    verdict_mix: dict[str, dict[str, int]]  # method -> verdict -> count
    comparisons: list[Comparison]
    optimum_error: dict[str, float]  # method -> max rel objective error vs the polished optimum
    polished: int  # feasible grasps with a verified polished optimum
    feasible: int  # grasps the reference found feasible
    borderline: int  # default-backend solves that fell back to PIQP
    max_joint_residual: float  # default backend's self-check, feasible grasps
    given_mix: dict[str, int]  # reference verdicts under GivenTension (same total, even split)


def _solve_all(problems: Sequence[EquilibriumProblem], backend: str) -> list[EquilibriumResult]:
    instance = make_backend(backend)
    return [solve_equilibrium_problem(p, backend=instance, on_failure="record") for p in problems]


def _optimum_errors(outcomes: dict[str, Sequence[Any]], optima: Sequence[Optimum | None],
                    scales: Sequence[float]) -> dict[str, float]:
    errors = {}
    for method, outs in outcomes.items():
        rel = [_objective_difference(o.objective, opt.objective, scale)
               for o, opt, scale in zip(outs, optima, scales, strict=True)
               if opt is not None and o.verdict in (Verdict.STABLE, Verdict.UNBALANCED)]
        errors[method] = max(rel, default=math.nan)
    return errors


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
    optima = exact_optima(problems, results)
    default = results.get(DEFAULT_BACKEND, [])
    joint = [r.compute_residuals().joint_equilibrium for r in default if r.is_feasible]
    reference = results.get(REFERENCE_BACKEND, next(iter(results.values())))
    given = [build_equilibrium_problem(case.hand, g, actuation=case.given,
                                       friction_edges=FRICTION_EDGES) for g in case.grasps]
    given_results = _solve_all(given, REFERENCE_BACKEND if REFERENCE_BACKEND in backends
                               else backends[0])
    return Accuracy(
        case=case.spec.name,
        verdict_mix={m: dict(Counter(o.verdict.value for o in out)) for m, out in outcomes.items()},
        comparisons=comparisons, optimum_error=_optimum_errors(outcomes, optima, scales),
        polished=sum(o is not None for o in optima),
        feasible=sum(r.is_feasible for r in reference),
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
    for package in VERSIONED:
        info[package] = _version(package)
    return info


def print_machine(info: dict[str, str]) -> None:
    print("machine")
    for key in ("platform", "python", "cpu", "nproc"):
        print(f"  {key:<9} {info[key]}")
    print("  versions  " + ", ".join(f"{k} {info[k]}" for k in VERSIONED))


def fingerprint(case: Case) -> str:
    """Short hash of the grasp set (joint values, contact points and normals, object)."""
    digest = hashlib.sha256()
    for grasp in case.grasps:
        for array in (np.array(list(grasp.joint_values.values())), grasp.contact_points,
                      grasp.contact_normals, grasp.object.center_of_mass):
            digest.update(np.round(array, 12).tobytes())
    return digest.hexdigest()[:12]


def print_cases(cases: Sequence[Case]) -> None:
    print(f"\ncases (TotalTension {TOTAL_TENSION_N:.0f} N, mu ~{MU:.1f}, "
          f"{FRICTION_EDGES} cone edges)")
    for case in cases:
        k = [len(g.contacts) for g in case.grasps]
        print(f"  {case.spec.name:<6} {case.spec.description}")
        print(f"  {'':<6} {len(case.grasps)} grasps ({min(k)}-{max(k)} contacts), "
              f"nv={case.hand.nv}, actuators {', '.join(case.hand.actuator_names)}; "
              f"grasp set {fingerprint(case)}")


def _baseline_rate(timings: Sequence[Timing], case: str) -> float | None:
    for t in timings:
        if t.case == case and t.method.startswith("cvxpy") and "build" in t.method:
            return t.rate
    return None


def print_table(timings: Sequence[Timing]) -> None:
    print("\nthroughput (one core; median over repetitions; best = fastest repetition; "
          "vs cvxpy = rate / cvxpy build + solve)")
    header = (f"  {'case':<6} {'method':<30} {'analyses/s':>10} {'us/analysis':>11} "
              f"{'best us':>8} {'spread':>7} {'vs cvxpy':>9}")
    print(header)
    print("  " + "-" * (len(header) - 2))
    for t in timings:
        base = _baseline_rate(timings, t.case)
        ratio = f"{t.rate / base:8.1f}x" if base else f"{'-':>9}"
        spread = (max(t.repetitions) - min(t.repetitions)) / t.rate
        print(f"  {t.case:<6} {t.method:<30} {t.rate:10.0f} {t.microseconds:11.1f} "
              f"{1e6 / max(t.repetitions):8.1f} {spread:6.0%} {ratio}")


def _mix(counts: dict[str, int]) -> str:
    return ", ".join(f"{verdict} {count}" for verdict, count in sorted(counts.items()))


def print_accuracy(accuracy: Sequence[Accuracy]) -> None:
    print(f"\naccuracy (rel objective difference = |a - b| / max(|b|, {OBJECTIVE_FLOOR_REL:g} F^2),"
          " over grasps feasible for both; objectives in N^2)")
    for acc in accuracy:
        print(f"  {acc.case}:")
        print(f"    verdict mix, TotalTension: {_mix(acc.verdict_mix.get(REFERENCE_BACKEND, {}))}"
              f"   (GivenTension, same total split evenly: {_mix(acc.given_mix)})")
        others = [m for m, counts in acc.verdict_mix.items()
                  if counts != acc.verdict_mix.get(REFERENCE_BACKEND)]
        if others:
            print("    verdict mixes that differ: " + "; ".join(
                f"{m}: {_mix(acc.verdict_mix[m])}" for m in others))
        print(f"    {DEFAULT_BACKEND}: fell back to PIQP on {acc.borderline} grasps; max "
              f"joint-equilibrium residual (self-check) {acc.max_joint_residual:.1e}")
        for c in acc.comparisons:
            print(f"    {c.label:<20} verdicts agree {c.agree:>4}/{c.total:<4} rel objective "
                  f"diff max {c.max_rel_objective:.1e}, median {c.median_rel_objective:.1e}")
            for line in c.disagreements[:5]:
                print(f"      disagree {line}")
            if len(c.disagreements) > 5:
                print(f"      ... and {len(c.disagreements) - 5} more")
        errors = ", ".join(f"{m} {e:.1e}" for m, e in acc.optimum_error.items())
        print(f"    max rel objective error vs the KKT-polished optimum ({acc.polished} of "
              f"{acc.feasible} feasible grasps verified): {errors}")


def _rate(timings: Sequence[Timing], case: str, method: str) -> float | None:
    return next((t.rate for t in timings if t.case == case and t.method == method), None)


def _mark(ok: bool | None) -> str:
    return "n/a " if ok is None else ("PASS" if ok else "FAIL")


def _speed_lines(timings: Sequence[Timing]) -> list[str]:
    method = f"assembly + solve ({DEFAULT_BACKEND})"
    rate = _rate(timings, "small", method)
    full = _rate(timings, "small", f"full pipeline ({DEFAULT_BACKEND})")
    batch_method = f"batch pipeline ({DEFAULT_BACKEND}, x{BATCH})"
    batch = _rate(timings, "small", batch_method)
    other = "nnls" if DEFAULT_BACKEND != "nnls" else "active-set"
    alternative = _rate(timings, "small", f"batch pipeline ({other}, x{BATCH})")
    lines = [] if alternative is None else [
        f"{_mark(alternative >= TARGET_RATE_SMALL)}  small, batch pipeline ({other}, x{BATCH}), "
        f"not the default (informative): {alternative:.0f}/s >= {TARGET_RATE_SMALL:.0f}/s"]
    lines += [
        f"{_mark(None if batch is None else batch >= TARGET_RATE_SMALL)}  small, {batch_method} "
        f"(kinematics + assembly + solve + results): {batch or math.nan:.0f}/s >= "
        f"{TARGET_RATE_SMALL:.0f}/s per core",
        f"{_mark(None if rate is None else rate >= TARGET_RATE_SMALL)}  small, {method}: "
        f"{rate or math.nan:.0f}/s >= {TARGET_RATE_SMALL:.0f}/s per core",
        f"{_mark(None if full is None else full >= TARGET_RATE_SMALL)}  small, full pipeline "
        f"(+ MuJoCo kinematics): {full or math.nan:.0f}/s >= {TARGET_RATE_SMALL:.0f}/s "
        "(informative)",
    ]
    for case in dict.fromkeys(t.case for t in timings):
        base = _baseline_rate(timings, case)
        ours = _rate(timings, case, batch_method) or _rate(timings, case, method)
        ok = None if not base or ours is None else ours / base >= TARGET_SPEEDUP
        ratio = ours / base if base and ours else math.nan
        lines.append(f"{_mark(ok)}  {case}, {batch_method} vs cvxpy build + solve: "
                     f"{ratio:.2f}x >= {TARGET_SPEEDUP:.0f}x")
    return lines


def _accuracy_line(acc: Accuracy) -> str:
    ref = next((c for c in acc.comparisons
                if c.label == f"{DEFAULT_BACKEND} vs {REFERENCE_BACKEND}"), None)
    if ref is None:
        return (f"n/a   {acc.case}, no loss of accuracy: {DEFAULT_BACKEND} or {REFERENCE_BACKEND} "
                "not run")
    ours = acc.optimum_error.get(DEFAULT_BACKEND, math.nan)
    theirs = acc.optimum_error.get(REFERENCE_BACKEND, math.nan)
    allowed = max(ACCURACY_REL_TOL, theirs) if math.isfinite(theirs) else ACCURACY_REL_TOL
    ok = ref.agree == ref.total and (not math.isfinite(ours) or ours <= allowed)
    return (f"{_mark(ok)}  {acc.case}, no loss of accuracy vs {REFERENCE_BACKEND}: verdicts "
            f"{ref.agree}/{ref.total}; objective error vs exact optimum {DEFAULT_BACKEND} "
            f"{ours:.1e} <= max({ACCURACY_REL_TOL:g}, {REFERENCE_BACKEND} {theirs:.1e})")


def target_lines(timings: Sequence[Timing], accuracy: Sequence[Accuracy]) -> list[str]:
    """The issue's targets, each with its measured value and PASS / FAIL / n/a."""
    return _speed_lines(timings) + [_accuracy_line(acc) for acc in accuracy]


# --------------------------------------------------------------------------- main


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=None,
                        help="wall time per measurement [s] (default 3, --quick 0.4)")
    parser.add_argument("--repeats", type=int, default=None,
                        help="repetitions per measurement; the median is reported (default 7, "
                        "--quick 3)")
    parser.add_argument("--grasps", type=int, default=None,
                        help="grasps per case (default 200 small / 100 large; --quick 40/20)")
    parser.add_argument("--quick", action="store_true", help="short run (about 15 s)")
    parser.add_argument("--cases", nargs="+", choices=("small", "large"),
                        default=["small", "large"])
    parser.add_argument("--backends", nargs="+", choices=BACKENDS,
                        default=list(BACKENDS))
    parser.add_argument("--no-cvxpy", action="store_true", help="skip the cvxpy baseline")
    parser.add_argument("--seed", type=int, default=20261213)
    parser.add_argument("--no-pin", action="store_true",
                        help="do not pin the process to one CPU")
    parser.add_argument("--json", metavar="PATH", help="also write the numbers to PATH as JSON")
    args = parser.parse_args(argv)
    args.seconds = args.seconds if args.seconds is not None else (0.4 if args.quick else 3.0)
    args.repeats = args.repeats if args.repeats is not None else (3 if args.quick else 7)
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
    installed = set(available_backends())
    missing = [name for name in args.backends if name not in installed]
    for name in missing:
        print(f"  (backend {name} skipped: not installed; active-set needs numba)")
    args.backends = [name for name in args.backends if name in installed]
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
                      "optimum_error": a.optimum_error, "polished": a.polished,
                      "feasible": a.feasible,
                      "comparisons": [{"label": c.label, "agree": c.agree, "total": c.total,
                                       "max_rel_objective": c.max_rel_objective,
                                       "median_rel_objective": c.median_rel_objective,
                                       "disagreements": c.disagreements}
                                      for c in a.comparisons]} for a in accuracy],
    }
    with open(path, "w", encoding="utf-8") as handle:
        json.dump(payload, handle, indent=2, allow_nan=True)
        handle.write("\n")


if __name__ == "__main__":
    sys.exit(main())
