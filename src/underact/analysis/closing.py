"""Underactuated closing: a compliant tendon hand closing on a fixed object as tension rises.

Method: quasistatic stepping of the actuator force
--------------------------------------------------
The actuator forces rise together, ``a(s) = s · a_max`` for a ramp parameter ``s`` from 0 to 1.
Every joint is, at each instant, in one of three states:

* **free**: it sits at the spring/tendon balance ``K_j (θ_j − θ_rest,j) = τ_j(θ, a)`` with
  ``τ = −J_dᵀ δ`` and tendon tensions ``δ = R a`` (DESIGN.md's convention), clamped to its joint
  range (a joint driven past a limit rests on it). With constant moment arms (fixed tendons, the
  pulley model) this is the closed form ``θ = θ_rest + K⁻¹ Rᵀ δ``; with spatial tendons the
  moment arms depend on θ and the balance is found by fixed-point iteration.
* **blocked**: a body it moves (its own link or any link distal to it) touches the object; the
  joint stops where it is, its load now carried by contact forces. Links distal to a touching link
  keep flexing: their joints are still free (the passive adaptation of the paper, §3).
* joints never un-block: the tension only rises, pressing a touching link further in.

Why quasistatic stepping rather than MuJoCo dynamics run to rest: the paper's model is quasistatic
(springs and tendons in balance, no inertia), stepping is deterministic to the bit (no
integrator, no solver warm starts), costs one collision query per step, and places every touch
exactly, by bisection on ``s``, within ``[0, touch_distance]`` of the surface — a link never sinks
into the object (MuJoCo's distance is exact for primitives and convex parts).

Steps are conservative advancement in ``s``: each moves every link by less than its distance to
the object (MuJoCo's distance, or the detection margin when nothing is closer), bounded through
the joints' rates dθ/ds and a lever bound per link and joint; a step moves at least ``min_move``
(no creeping) and no joint by more than ``joint_step``, and one that ends within the touch
distance (or in penetration) is bisected back until the first touch is **settled** at a gap of
half the touch distance (± 5 %). Settling every touch at the same gap, rather than anywhere within
the touch distance, keeps the outcome from depending on the step sequence (and so on the
detection margin): a link that passes the object within a hair's breadth touches it or not the
same way whatever steps led there. Touches found at one settled posture are one *contact event*.

At every contact event, and at the end at full tension (``s = 1``), the equilibrium analysis
(eq 7–8) runs with the contacts detected at that posture and the actuator forces ``a(s)`` given
(:class:`~underact.analysis.actuation.GivenTension`); joints resting on a limit get their
one-sided reaction as usual. Contacts present before any tension (the approach's first touch, at
``s = 0``) load nothing and are not analysed on their own.

Outcome
-------
``stable_throughout`` is True when the final verdict is ``stable`` and no contact event was
``slip`` (the paper's "stable throughout their execution"). ``max_unbalanced`` is the largest
residual object wrench norm ``sqrt(|f|² + |τ/ρ|²)`` [N] over all analyses.

The closing force
-----------------
``a_max`` defaults to :func:`closing_force`: the smallest force that brings the unobstructed hand
to its fully closed posture (every joint at its closing limit), so a finger that meets nothing
ends closed and a finger that meets the object is loaded by the full force.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from underact.analysis._closing_native import native_path
from underact.analysis.actuation import GivenTension
from underact.analysis.closing_steps import Closer, ClosingSnapshot, State, lever_bounds
from underact.analysis.equilibrium import analyze_grasp, analyze_grasps
from underact.analysis.result import EquilibriumResult, Verdict
from underact.exceptions import ModelError, ProblemDefinitionError, format_choices
from underact.model.annotations import HandAnnotations
from underact.model.grasp import Grasp, GraspObject
from underact.model.hand import Hand
from underact.model.pose import Pose
from underact.model.scene import DEFAULT_TOUCH_DISTANCE, DetectedContact, Scene
from underact.solvers import BACKENDS
from underact.typed import BoolArray, FloatArray

__all__ = ["ClosingSnapshot", "ClosingTrace", "TendonClosing", "TendonClosingSettings",
           "TendonMechanism", "analyze_prepared", "analyze_traces", "close_underactuated",
           "closing_force", "closing_grasps", "closing_outcome", "lever_bounds",
           "trace_closing"]


@dataclass(frozen=True, slots=True, kw_only=True)
class TendonClosingSettings:
    """Step sizes and tolerances of the underactuated closing.

    Attributes
    ----------
    joint_step
        [rad | m] > 0, largest joint increment of a free joint per step.
    min_move
        [m] > 0, smallest conservative-advancement move (no creeping near the surface).
    touch_distance
        [m] > 0, a link this close to the object touches it.
    bisection_iterations
        Halvings of a step allowed to place a touch within ``[0, touch_distance]``.
    balance_tolerance
        [rad | m] > 0, convergence of the fixed-point balance (spatial tendons only).
    balance_iterations
        Fixed-point iterations allowed before the balance is declared not converged.
    friction_edges
        Cone edges of the equilibrium analyses.
    backend
        QP backend of the analyses.
    record_trajectory
        Keep ``(s, θ)`` of every step.
    """

    joint_step: float = 0.5
    min_move: float = 0.001
    touch_distance: float = DEFAULT_TOUCH_DISTANCE
    bisection_iterations: int = 30
    balance_tolerance: float = 1e-10
    balance_iterations: int = 100
    friction_edges: int = 8
    backend: str = "auto"
    record_trajectory: bool = False

    def __post_init__(self) -> None:
        for name in ("joint_step", "min_move", "touch_distance", "balance_tolerance"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ProblemDefinitionError(f"closing setting {name} must be > 0, "
                                             f"got {value!r}")
        for name, least in (("bisection_iterations", 0), ("balance_iterations", 1),
                            ("friction_edges", 3)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ProblemDefinitionError(f"closing setting {name} must be an integer "
                                             f"≥ {least}, got {value!r}")
        if self.backend != "auto" and self.backend not in BACKENDS:
            raise ProblemDefinitionError(
                f"closing setting backend must be one of {format_choices([*BACKENDS, 'auto'])},"
                f" got {self.backend!r}")


class TendonMechanism:
    """The spring/tendon balance of one hand design: where its free joints sit at a force.

    Parameters
    ----------
    hand
        The design (its MJCF stiffnesses, rest angles, tendons, actuators).
    annotations
        Its closing directions (default: read from the hand).

    Raises
    ------
    ModelError
        A joint without a spring (``stiffness`` ≤ 0) has no quasistatic posture.
    """

    def __init__(self, hand: Hand, annotations: HandAnnotations | None = None) -> None:
        self.hand = hand
        self.annotations = annotations or HandAnnotations.of(hand)
        self.stiffness: FloatArray = np.asarray(hand.joint_stiffness, dtype=float)  # (nv,)
        limp = [n for n, k in zip(hand.joint_names, self.stiffness, strict=True) if not k > 0]
        if limp:
            raise ModelError(f"{hand.source}: underactuated closing needs a spring on every "
                             f"joint (stiffness > 0); joints without one: {limp}")
        self.ranges: FloatArray = np.asarray(hand.joint_ranges, dtype=float)  # (nv, 2)
        rest = np.asarray(hand.spring_reference, dtype=float)
        self.rest: FloatArray = np.clip(rest, self.ranges[:, 0], self.ranges[:, 1])
        model = hand.mj_model
        self.constant_arms = bool(np.all(np.asarray(model.wrap_type)
                                         == int(mujoco.mjtWrap.mjWRAP_JOINT)))
        self._unit_torques: FloatArray | None = (
            self._torques_per_force(self.rest) if self.constant_arms else None)

    def _torques_per_force(self, q: FloatArray) -> FloatArray:
        """(nv, n_actuator): joint torque per N of each actuator at posture q."""
        kinematics = self.hand.compute_kinematics(
            q, base_pose=Pose.identity(), contact_bodies=(), contact_points=np.zeros((0, 3)),
            limit_tolerance=0.0)
        torques: FloatArray = -kinematics.tendon_jacobian.T @ self.hand.actuation.tendon_ratio
        return torques

    def torques(self, q: FloatArray, forces: FloatArray) -> FloatArray:
        """(nv,) [N·m | N]: tendon joint torques at posture q under actuator forces (n_act,)."""
        unit = self._unit_torques if self._unit_torques is not None else \
            self._torques_per_force(q)
        result: FloatArray = unit @ forces
        return result

    def balance(self, forces: FloatArray, q: FloatArray, free: BoolArray, *,
                settings: TendonClosingSettings) -> FloatArray:
        """(nv,): q with its free joints moved to the spring/tendon balance under ``forces``."""
        q = np.array(q, dtype=float)
        for _ in range(settings.balance_iterations):
            target = np.clip(self.rest + self.torques(q, forces) / self.stiffness,
                             self.ranges[:, 0], self.ranges[:, 1])
            moved = np.where(free, target, q)
            if self.constant_arms or np.max(np.abs(moved - q), initial=0.0) <= \
                    settings.balance_tolerance:
                return moved
            q = moved
        raise ModelError(f"{self.hand.source}: the spring/tendon balance did not converge in "
                         f"{settings.balance_iterations} iterations at forces {forces.tolist()} N")


def closing_force(mechanism: TendonMechanism) -> float:
    """[N]: smallest common actuator force closing the unobstructed hand fully.

    For each joint with a closing tendon torque, the force at which its balance reaches the
    closing limit (torques evaluated at the closed posture, exact for constant moment arms); the
    largest of these. Every actuator pulls with this force.

    Raises
    ------
    ModelError
        No tendon closes any joint, or a joint it closes has no limit in its closing direction
        (no finite force closes it: give the force explicitly).
    """
    sign = mechanism.annotations.closing_sign
    limit = np.where(sign > 0, mechanism.ranges[:, 1], mechanism.ranges[:, 0])
    ones = np.ones(len(mechanism.hand.actuator_names))
    bounded = np.isfinite(limit)
    pulled = mechanism.torques(mechanism.rest, ones) * sign > 1e-12  # at rest, per N
    unlimited = [n for n, b, p in zip(mechanism.hand.joint_names, bounded, pulled, strict=True)
                 if p and not b]
    if unlimited:
        raise ModelError(f"{mechanism.hand.source}: joint(s) {unlimited} close without a limit "
                         "(no range), so no force closes the hand fully; give the closing "
                         "force (force=, --force N) or a range")
    torque = mechanism.torques(np.where(bounded, limit, mechanism.rest), ones) * sign
    closing = bounded & (torque > 1e-12)
    if not closing.any():
        raise ModelError(f"{mechanism.hand.source}: no tendon closes any joint")
    needed = sign * (limit - mechanism.rest) * mechanism.stiffness
    return float(np.max(needed[closing] / torque[closing]))


@dataclass(frozen=True, slots=True, kw_only=True)
class ClosingTrace:
    """The geometry of one closing, before any equilibrium analysis.

    The trace does not depend on the analyses (touching links stop whatever the forces), so the
    analyses of many traces can run afterwards in one batch.

    Attributes
    ----------
    base_pose
        The palm pose (fixed during the closing).
    events
        Contact events in order.
    final
        The hand at full force.
    trajectory
        ``(s (n,), θ (n, nv))`` of every step when requested, else None.
    steps
        Collision queries made.
    """

    base_pose: Pose
    events: tuple[ClosingSnapshot, ...]
    final: ClosingSnapshot
    trajectory: tuple[FloatArray, FloatArray] | None
    steps: int

    @property
    def analysed_events(self) -> tuple[ClosingSnapshot, ...]:
        """The events with contacts to analyse.

        A grazing touch that the bisection could not place within the touch distance blocks
        its link but may show no contact.
        """
        return tuple(e for e in self.events if e.contacts)

    def snapshots_to_analyze(self) -> tuple[ClosingSnapshot, ...]:
        """The analysed events, then the final state when anything touches there."""
        return self.analysed_events + ((self.final,) if self.final.contacts else ())


@dataclass(frozen=True, slots=True, kw_only=True)
class TendonClosing:
    """Outcome of one underactuated closing (module docstring).

    Attributes
    ----------
    trace
        The closing's geometry.
    event_results
        The analysis of each contact event with contacts (:attr:`ClosingTrace.analysed_events`),
        in order.
    final
        The analysis at full force; None when the hand ends touching nothing.
    stable_throughout
        Final verdict stable and no event ``slip``.
    slipped
        Some event's verdict was ``slip``.
    max_unbalanced
        [N], largest residual wrench norm over the analyses that have one (``slip`` and
        ``indeterminate`` have none); 0 when there is none.
    """

    trace: ClosingTrace
    event_results: tuple[EquilibriumResult, ...]
    final: EquilibriumResult | None
    stable_throughout: bool
    slipped: bool
    max_unbalanced: float

    def __repr__(self) -> str:
        """One line: final verdict, events, contacts (the trace and analyses are attributes)."""
        verdict = "touching nothing" if self.final is None else self.final.verdict.value
        return (f"TendonClosing({verdict}, stable_throughout={self.stable_throughout}, "
                f"slipped={self.slipped}, {len(self.event_results)} analysed events, "
                f"max_unbalanced={self.max_unbalanced:.3g} N)")

    @property
    def verdict(self) -> Verdict | None:
        """The final verdict; None when nothing touches at the end."""
        return None if self.final is None else self.final.verdict

    @property
    def joint_values(self) -> FloatArray:
        """(nv,) [rad | m], the final posture."""
        return self.trace.final.joint_values

    @property
    def contacts(self) -> tuple[DetectedContact, ...]:
        """Hand–object contacts at the end."""
        return self.trace.final.contacts


def close_underactuated(scene: Scene, base_pose: Pose, mechanism: TendonMechanism, *,
                        grasp_object: GraspObject, mu: float, force: float | None = None,
                        settings: TendonClosingSettings | None = None,
                        grasp_id: str = "closing") -> TendonClosing:
    """Close the hand on the scene's object and analyse every contact event and the end.

    Parameters
    ----------
    scene, base_pose, mechanism, force, settings
        As :func:`trace_closing`.
    grasp_object
        Object centre of mass and ρ for the analyses.
    mu
        Friction coefficient of the contacts.
    grasp_id
        Prefix of the analysed grasps' ids.
    """
    if not (math.isfinite(mu) and mu >= 0):
        raise ProblemDefinitionError(f"mu must be finite and ≥ 0, got {mu!r}")
    settings = settings or TendonClosingSettings()
    trace = trace_closing(scene, base_pose, mechanism, force=force, settings=settings)
    grasps, actuations = closing_grasps(trace, mechanism.hand, grasp_object=grasp_object,
                                        mu=mu, grasp_id=grasp_id)
    results = [analyze_grasp(mechanism.hand, grasp, actuation=actuation,
                             backend=settings.backend, friction_edges=settings.friction_edges,
                             check_fit=False)  # made on the hand by the closing
               for grasp, actuation in zip(grasps, actuations, strict=True)]
    return closing_outcome(trace, results)


def trace_closing(scene: Scene, base_pose: Pose, mechanism: TendonMechanism, *,
                  force: float | None = None,
                  settings: TendonClosingSettings | None = None) -> ClosingTrace:
    """Ramp the force from 0 to ``force`` and record the contact events (module docstring).

    Parameters
    ----------
    scene
        Hand geometry and the fixed object (the mechanism's hand may be another design of the
        same geometry: joint order and body names must match).
    base_pose
        Palm pose, e.g. the first touch of an approach.
    mechanism
        The design's spring/tendon balance.
    force
        [N] > 0, ``a_max`` for every actuator (default :func:`closing_force`).
    settings
        Step sizes.
    """
    settings = settings or TendonClosingSettings()
    if scene.hand.joint_names != mechanism.hand.joint_names:
        raise ModelError("the scene's hand and the closing mechanism have different joints")
    a_max = closing_force(mechanism) if force is None else float(force)
    if not (np.isfinite(a_max) and a_max > 0):
        raise ProblemDefinitionError(f"closing force must be > 0 N, got {force!r}")
    forces = np.full(len(mechanism.hand.actuator_names), a_max)
    closer = Closer(scene, base_pose, mechanism, forces, settings)
    native = None if settings.record_trajectory else native_path(closer)
    if native is not None:
        return ClosingTrace(
            base_pose=base_pose,
            events=tuple(closer.record(float(ramp), q, touched) for ramp, q, touched
                         in zip(native.ramps, native.postures, native.touched, strict=True)),
            final=closer.record(native.ramp, native.posture,
                                np.zeros(scene.model.nbody, dtype=bool)),
            trajectory=None, steps=native.queries)
    events: list[ClosingSnapshot] = []
    state = State(ramp=0.0, q=mechanism.rest.copy(),
                   blocked=np.zeros(len(mechanism.rest), dtype=bool))
    closer.place(state.q)
    closer.block(state, closer.touching())
    trajectory: list[tuple[float, FloatArray]] = [(0.0, state.q.copy())]
    while state.ramp < 1.0:
        touched = closer.step(state)
        if settings.record_trajectory:
            trajectory.append((state.ramp, state.q.copy()))
        if touched.any():
            closer.block(state, touched)
            events.append(closer.snapshot(state, touched))
    final = closer.snapshot(state, np.zeros(scene.model.nbody, dtype=bool))
    path = None
    if settings.record_trajectory:
        path = (np.array([r for r, _ in trajectory]), np.array([q for _, q in trajectory]))
    return ClosingTrace(base_pose=base_pose, events=tuple(events), final=final,
                        trajectory=path, steps=closer.queries)


def analyze_traces(hand: Hand, traces: Sequence[ClosingTrace], *, grasp_object: GraspObject,
                   mu: float, grasp_ids: Sequence[str],
                   settings: TendonClosingSettings | None = None) -> list[TendonClosing]:
    """Analyse many traces of one hand on one object in one batch.

    Every instant's analysis (:func:`~underact.analysis.equilibrium.analyze_grasps`, each with
    its own actuator forces) runs in one batch; an analysis that cannot be answered is recorded
    as ``indeterminate`` (never raised), its report saying why.
    """
    prepared = [closing_grasps(trace, hand, grasp_object=grasp_object, mu=mu, grasp_id=grasp_id)
                for trace, grasp_id in zip(traces, grasp_ids, strict=True)]
    return analyze_prepared(hand, traces, prepared, settings=settings)


def analyze_prepared(hand: Hand, traces: Sequence[ClosingTrace],
                     prepared: Sequence[tuple[list[Grasp], list[GivenTension]]], *,
                     settings: TendonClosingSettings | None = None) -> list[TendonClosing]:
    """:func:`analyze_traces` with each trace's :func:`closing_grasps` already built."""
    settings = settings or TendonClosingSettings()
    grasps = [g for trace_grasps, _ in prepared for g in trace_grasps]
    actuations = [a for _, trace_actuations in prepared for a in trace_actuations]
    results = analyze_grasps(hand, grasps, actuation=actuations, backend=settings.backend,
                             friction_edges=settings.friction_edges, on_failure="record",
                             check_fit=False) if grasps else []  # made on the hand
    outcomes, first = [], 0
    for trace, (trace_grasps, _) in zip(traces, prepared, strict=True):
        outcomes.append(closing_outcome(trace, results[first:first + len(trace_grasps)]))
        first += len(trace_grasps)
    return outcomes


def closing_grasps(trace: ClosingTrace, hand: Hand, *, grasp_object: GraspObject, mu: float,
                   grasp_id: str) -> tuple[list[Grasp], list[GivenTension]]:
    """The grasps and actuator forces to analyse for a trace (events, then the end)."""
    grasps, actuations = [], []
    snapshots = trace.snapshots_to_analyze()
    for index, snapshot in enumerate(snapshots):
        suffix = "final" if index == len(trace.analysed_events) else f"event{index}"
        grasps.append(Grasp(
            id=f"{grasp_id}_{suffix}",
            joint_values=dict(zip(hand.joint_names, snapshot.joint_values.tolist(), strict=True)),
            object=grasp_object, base_pose=trace.base_pose,
            contacts=tuple(c.to_contact(mu) for c in snapshot.contacts)))
        actuations.append(GivenTension(dict(zip(hand.actuator_names, snapshot.forces.tolist(),
                                                strict=True))))
    return grasps, actuations


def closing_outcome(trace: ClosingTrace, results: Sequence[EquilibriumResult]) -> TendonClosing:
    """Combine a trace with the analyses of :func:`closing_grasps`, in that order."""
    expected = len(trace.snapshots_to_analyze())
    if len(results) != expected:
        raise ProblemDefinitionError(f"a closing with {expected} analysed instants got "
                                     f"{len(results)} results")
    analysed = len(trace.analysed_events)
    event_results = tuple(results[:analysed])
    final = results[analysed] if trace.final.contacts else None
    slipped = any(r.verdict is Verdict.SLIP for r in event_results)
    return TendonClosing(
        trace=trace, event_results=event_results, final=final,
        stable_throughout=bool(final is not None and final.verdict is Verdict.STABLE
                               and not slipped),
        slipped=slipped,
        max_unbalanced=float(max((r.residual_norm for r in results
                                  if np.isfinite(r.residual_norm)), default=0.0)))
