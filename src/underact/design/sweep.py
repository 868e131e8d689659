"""Numerical design search: every design of a grid × every approach of a pool (paper §4.1).

For each design (a point of the grid over design-file parameters) and each approach pose, the hand
(that design) moves in along the approach at its zero-force posture until it touches, then closes
underactuated as the tendon force rises (:mod:`underact.analysis.closing`), with the equilibrium
analysis at every contact event and at full force. One evaluation = one (design, approach) pair =
one row in the results store.

The approach's first touch does not depend on the design (design-file parameters change moment
arms and stiffnesses, not geometry or rest angles), so :func:`~underact.design.sweep_run.run_sweep`
computes each block's once, as a task of its own (:func:`block_touches`), and every evaluation
task of the block carries them.

Score (the paper's Fig 3): for each object, the number of approaches *stable throughout* per
design, divided by that object's largest count over the designs (so each object's map spans
0–1); the average over objects is the overall score, and the optimum is its maximiser (the first
in grid order on ties).

Work is split into tasks of up to :data:`DESIGNS_PER_TASK` designs × one object × a block of
approaches; a task carries only the small :class:`SweepSpec`, indices and the block's first
touches (poses), and workers rebuild hands, scenes and approaches from them (cached per
process).
"""

from __future__ import annotations

import gc
import itertools
import math
import re
import threading
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from underact.analysis.actuation import GivenTension
from underact.analysis.approach import Approach, approach_count, sample_approaches
from underact.analysis.autograsp import ClosingSettings, approach_until_contact, hand_reach
from underact.analysis.closing import (
    ClosingTrace,
    TendonClosing,
    TendonClosingSettings,
    TendonMechanism,
    analyze_prepared,
    closing_force,
    closing_grasps,
    trace_closing,
)
from underact.analysis.pools import MAX_APPROACHES_PER_OBJECT
from underact.analysis.result import Verdict
from underact.design.design_file import DesignParameter, DesignSpace
from underact.design.linear_design import design_variant
from underact.exceptions import InputError, UnderactError
from underact.model.annotations import HandAnnotations
from underact.model.grasp import Grasp, GraspObject
from underact.model.hand import Hand
from underact.model.objects import MeshObject, Unit, get_object
from underact.model.pose import Pose
from underact.model.scene import Scene
from underact.typed import FloatArray

__all__ = ["DESIGNS_PER_TASK", "RESULT_FIELDS", "ApproachPool", "GridAxis", "ObjectSpec",
           "SweepSpec", "SweepTask", "TouchTask", "approach_pool", "block_touches", "check_designs",
           "design_grid", "evaluate_task", "grid_space", "missed_outcome", "parse_grid",
           "result_columns", "row_grasp_id", "row_grasps", "row_is_stable", "row_outcome",
           "sweep_tasks", "touch_tasks"]

_CLEARANCE = 0.01  # [m] approaches start this far beyond the hand's reach from the face
_MAX_AXIS_VALUES = 10_000  # per grid axis: a mistyped step must not exhaust memory
_SCENE_MARGIN = 0.02  # [m] detection margin of closing scenes (measured fastest of 5, 10, 20 mm)


@dataclass(frozen=True, slots=True)
class GridAxis:
    """One design parameter's grid values (in the parameter's own unit)."""

    name: str
    values: tuple[float, ...]


_RANGE = re.compile(r"^\s*([A-Za-z_][\w.-]*)\s*=\s*([^,=]+?)\s*$")


def parse_grid(text: str, space: DesignSpace) -> tuple[GridAxis, ...]:
    """Parse ``"name=start:stop:step,name=v1;v2;v3"`` into grid axes (stop inclusive).

    Raises
    ------
    InputError
        Malformed text, a name that is not a parameter of the design space, a non-positive step,
        more than 10 000 values on an axis, values not strictly increasing, or a value outside
        the parameter's bounds (the message names the parameter).
    """
    parameters = {p.name: p for p in space.parameters}
    axes = []
    for item in filter(None, (part.strip() for part in text.split(","))):
        match = _RANGE.match(item)
        if match is None:
            raise InputError(f"grid (--grid): cannot read {item!r}; write NAME=START:STOP:STEP or "
                             "NAME=V1;V2;...")
        name, body = match.groups()
        if name not in parameters:
            raise InputError(f"grid (--grid): {name!r} is not a parameter of {space.source}; "
                             f"parameters: {sorted(parameters)}")
        values = _grid_values(name, body)
        low, high = parameters[name].low, parameters[name].high
        outside = [v for v in values if not low - 1e-12 <= v <= high + 1e-12]
        if outside:
            raise InputError(f"grid (--grid): {name} values {outside} are outside its bounds "
                             f"[{low}, {high}] in {space.source}")
        axes.append(GridAxis(name, values))
    names = [a.name for a in axes]
    if not axes or len(set(names)) != len(names):
        raise InputError(f"grid (--grid): give each parameter once, at least one; got {names}")
    return tuple(axes)


def _grid_values(name: str, body: str) -> tuple[float, ...]:
    try:
        if ":" in body:
            start, stop, step = (float(x) for x in body.split(":"))
            if not (math.isfinite(start) and math.isfinite(stop) and step > 0
                    and stop >= start and (stop - start) / step < _MAX_AXIS_VALUES):
                raise ValueError
            count = int(math.floor((stop - start) / step + 1e-9)) + 1
            return tuple(round(start + i * step, 12) for i in range(count))
        values = tuple(float(x) for x in body.split(";"))
    except ValueError:
        raise InputError(f"grid (--grid): {name}={body!r}: need START:STOP:STEP with STEP > 0, "
                         f"STOP ≥ START and at most {_MAX_AXIS_VALUES} values, or values "
                         "separated by ';'") from None
    if not all(math.isfinite(v) for v in values):
        raise InputError(f"grid (--grid): {name} values must be finite, got {values}")
    if any(b <= a for a, b in itertools.pairwise(values)):  # fig3 needs increasing axes
        raise InputError(f"grid (--grid): {name} values must be strictly increasing (no repeats), "
                         f"got {values}")
    return values


def design_grid(axes: Sequence[GridAxis]) -> FloatArray:
    """(n_designs, n_axes) float: the grid points, the last axis varying fastest."""
    return np.array(list(itertools.product(*(a.values for a in axes))), dtype=float)


@dataclass(frozen=True, slots=True, kw_only=True)
class ObjectSpec:
    """How a worker rebuilds an object: a built-in name or a mesh file (with its unit)."""

    source: str
    sha256: str
    unit: Unit = "m"
    mu: float | None = None

    @classmethod
    def of(cls, obj: MeshObject, source: str) -> ObjectSpec:
        """The spec of a loaded object (``source``: the name or path it was loaded from).

        A mesh file's path is made absolute, so that a worker in another folder, a resume from
        another folder and the run's replays find the same file.
        """
        from underact.model.household import builtin_names

        if source not in builtin_names() and Path(source).is_file():
            source = str(Path(source).resolve())
        return cls(source=source, sha256=obj.sha256, unit=obj.unit, mu=obj.mu)

    def load(self) -> MeshObject:
        """The object (see :func:`underact.model.objects.get_object`).

        Raises
        ------
        InputError
            The mesh changed since the sweep started (its sha256 differs).
        """
        obj = get_object(self.source, unit=self.unit, mu=self.mu)
        if obj.sha256 != self.sha256:
            raise InputError(f"{self.source}: the mesh changed since the sweep started "
                             f"(sha256 {obj.sha256[:12]}…, expected {self.sha256[:12]}…)")
        return obj


MAX_ROLLS = 360
"""Most roll angles per face-grid point of a sweep's approaches."""


@dataclass(frozen=True, slots=True, kw_only=True)
class SweepSpec:
    """Everything a sweep's evaluation depends on (hashed into the store's run hash).

    Attributes
    ----------
    hand
        The base hand (parameters not on the grid keep its MJCF values).
    space
        The design space the grid's names come from.
    grid
        The grid axes.
    objects
        The pool's objects.
    approaches_per_object
        Approach poses per object (an even subset of the face grid, :func:`approach_pool`).
    rolls
        Roll angles per face-grid point.
    force
        [N], closing force of every design (default: :func:`closing_force` of the base hand).
    closing
        Closing step sizes and analysis options.
    block
        Approaches per task (:func:`sweep_tasks`).
    """

    hand: Hand
    space: DesignSpace
    grid: tuple[GridAxis, ...]
    objects: tuple[ObjectSpec, ...]
    approaches_per_object: int = 400
    rolls: int = 2
    force: float | None = None
    closing: TendonClosingSettings = field(default_factory=TendonClosingSettings)
    block: int = 50

    def __post_init__(self) -> None:
        if self.block < 1:
            raise InputError(f"block must be ≥ 1 approach, got {self.block}")
        if not 1 <= self.approaches_per_object <= MAX_APPROACHES_PER_OBJECT:
            raise InputError(f"approaches per object must be 1 to {MAX_APPROACHES_PER_OBJECT} "
                             f"(the paper used 400), got {self.approaches_per_object}")
        if not 1 <= self.rolls <= MAX_ROLLS:
            raise InputError(f"rolls per face-grid point must be 1 to {MAX_ROLLS} (one per "
                             f"degree), got {self.rolls}")
        names = [o.source for o in self.objects]
        if not names or len(set(names)) != len(names):
            raise InputError(f"sweep objects must be unique and at least one, got {names}")
        if self.space.equalities:
            raise InputError(
                f"{self.space.source}: [[equality]] constraints are not supported by a sweep or "
                "a search (only by 'underact optimize'); remove them, or tie parameters by "
                "listing their entries under one [[parameter]]")
        if self.force is not None and not (isinstance(self.force, int | float)
                                           and math.isfinite(self.force) and self.force > 0):
            raise InputError(f"force: the closing force must be a finite number > 0 N, got "
                             f"{self.force!r}")
        if self.force is None:  # resolved once: every task and the inputs hash read it
            object.__setattr__(self, "force", closing_force(TendonMechanism(self.hand)))

    @property
    def designs(self) -> FloatArray:
        """(n_designs, n_axes) grid points."""
        return design_grid(self.grid)

    def closing_force(self) -> float:
        """[N]: the force every design closes with (resolved at construction)."""
        assert self.force is not None
        return self.force

    def inputs(self) -> dict[str, Any]:
        """The inputs as plain JSON (hashed by the store; compared on resume)."""
        return {**self.pool_inputs(), "grid": {a.name: list(a.values) for a in self.grid}}

    def pool_inputs(self) -> dict[str, Any]:
        """The inputs that fix hand, approaches and closing, not the designs (worker caches)."""
        return {
            "hand": {"source": _absolute(self.hand.source),
                     "fingerprint": self.hand.fingerprint},
            "design_space": {"source": _absolute(self.space.source),
                             "parameters": [{"name": p.name, "kind": p.kind,
                                             "entries": [list(e) for e in p.entries],
                                             "min": p.low, "max": p.high, "scale": p.scale}
                                            for p in self.space.parameters]},
            "objects": [{"source": o.source, "sha256": o.sha256, "unit": o.unit, "mu": o.mu}
                        for o in self.objects],
            "approaches_per_object": self.approaches_per_object,
            "rolls": self.rolls,
            "force": self.closing_force(),
            "closing": {name: getattr(self.closing, name) for name in (
                "joint_step", "min_move", "touch_distance", "bisection_iterations",
                "balance_tolerance", "balance_iterations", "friction_edges", "backend")},
            "scene_margin": _SCENE_MARGIN,
            "block": self.block,
        }


def _absolute(source: str) -> str:
    """A file's path made absolute (inputs do not depend on the folder a run started in)."""
    return str(Path(source).resolve()) if Path(source).is_file() else source


# ---------------------------------------------------------------------------- approaches
@dataclass(frozen=True, slots=True)
class ApproachPool:
    """The approaches of every object, in object order; a grasp index runs over all of them."""

    objects: tuple[str, ...]
    approaches: tuple[tuple[Approach, ...], ...]

    @property
    def offsets(self) -> tuple[int, ...]:
        """First grasp index of each object, then the total."""
        return tuple(itertools.accumulate((len(a) for a in self.approaches), initial=0))

    @property
    def size(self) -> int:
        """Total number of approaches."""
        return self.offsets[-1]


def approach_pool(hand: Hand, objects: Sequence[MeshObject], *, per_object: int,
                  rolls: int) -> ApproachPool:
    """``per_object`` approaches per object, evenly chosen from the finest face grid needed.

    The face-grid spacing is the largest (to 0.1 mm) that gives at least ``per_object``
    approaches; from those, ``per_object`` are taken at evenly spaced indices.

    Raises
    ------
    InputError
        Two objects have the same name.
    """
    names = [o.name for o in objects]
    for name in names:
        if names.count(name) > 1:
            raise InputError(f"two objects of the sweep are both named {name!r} (a mesh file's "
                             "name is its file name without the extension); results are keyed "
                             "by object name, so rename one of the files")
    annotations = HandAnnotations.of(hand)
    chosen = []
    for obj in objects:
        approaches = _enough_approaches(obj, annotations, per_object, rolls)
        indices = np.unique(np.round(np.linspace(0, len(approaches) - 1, per_object)).astype(int))
        chosen.append(tuple(approaches[i] for i in indices))
    return ApproachPool(tuple(o.name for o in objects), tuple(chosen))


def _enough_approaches(obj: MeshObject, annotations: HandAnnotations, count: int,
                       rolls: int) -> list[Approach]:
    def enough(spacing_mm: int) -> bool:
        return approach_count(obj.bounds, spacing=spacing_mm * 1e-4, rolls=rolls) >= count

    size_mm = int(np.ceil(np.max(obj.bounds[1] - obj.bounds[0]) * 1e4)) + 1  # [0.1 mm]
    low, high = 1, size_mm  # spacing 'low' is the densest we allow; find the largest enough
    if enough(high):
        low = high
    while high - low > 1:
        middle = (low + high) // 2
        if enough(middle):
            low = middle
        else:
            high = middle
    return sample_approaches(obj.bounds, annotations, spacing=low * 1e-4, rolls=rolls)


# ---------------------------------------------------------------------------- evaluation
RESULT_FIELDS = (("object", "text"), ("approach", "text"), ("verdict", "text"),
                 ("stable_throughout", "integer"), ("slipped", "integer"),
                 ("events", "integer"), ("contacts", "integer"),
                 ("max_unbalanced", "real"), ("final_residual", "real"), ("force", "real"),
                 ("error", "text"))


def row_is_stable(row: Sequence[Any], spec: SweepSpec) -> bool:
    """The ``stable_throughout`` value of a row of :func:`evaluate_task`."""
    return bool(row[2 + len(spec.grid) + 3])


def result_columns(spec: SweepSpec) -> tuple[tuple[str, str], ...]:
    """(name, kind) of the value columns: the design's parameter values, then the outcome.

    ``verdict`` is ``stable | unbalanced | slip | indeterminate`` (the final analysis),
    ``missed`` (the approach touched nothing), ``open`` (nothing touches at the end) or
    ``error`` (an analysis could not be answered: the ``error`` column says why).
    ``max_unbalanced`` and ``final_residual`` are residual wrench norms [N]; ``force`` [N].
    """
    return tuple((a.name, "real") for a in spec.grid) + RESULT_FIELDS


@dataclass(frozen=True, slots=True)
class SweepTask:
    """Some designs × one object × a block of that object's approaches (indices in the object).

    ``designs`` are the row keys; ``values`` each design's parameter values (grid-axis order);
    ``touches`` the block's first touches (:func:`block_touches`, one per approach) when the
    driver has them, else None and the worker computes them (and keeps them for its next task).
    """

    spec: SweepSpec
    designs: tuple[int, ...]
    values: tuple[tuple[float, ...], ...]
    obj: int
    approaches: tuple[int, ...]
    touches: tuple[Pose | None, ...] | None = None

    def __repr__(self) -> str:
        span = f"{self.approaches[0]}–{self.approaches[-1]}" if self.approaches else "none"
        return (f"SweepTask(designs={list(self.designs)}, object={self.obj}, "
                f"approaches {span})")


DESIGNS_PER_TASK = 10
"""Designs a sweep task runs on its block (at most)."""


def sweep_tasks(spec: SweepSpec, pool: ApproachPool, *, done: np.ndarray | None = None,
                designs_per_task: int = DESIGNS_PER_TASK, slots: int = 1) -> Iterator[SweepTask]:
    """The tasks still to run (``done``: (n_designs, n_grasps) bool of stored rows).

    Tasks are the fixed blocks of ``spec.block`` consecutive approaches of one object, each with
    up to ``designs_per_task`` designs in grid order, object-major then block (a worker keeps one
    scene hot). A (design, block) runs whole
    or not at all — the analyses of a design's block are batched, so its composition is part of
    the result (to the last bit) — and is left out when every row of it is stored; a run writes
    each task in one transaction, so a resumed run recomputes nothing that was stored. How
    designs are grouped into tasks does not change any row (tested).

    ``slots`` is how many tasks run at once (:func:`~underact.design.executors.executor_slots`).
    With more than one, the tail of the sweep is cut finer, as in guided self-scheduling: a task
    takes at most ``ceil(remaining / (2 · slots))`` of the (design, block) pairs not yet handed
    out, so the last tasks hold one design each and the workers finish together instead of one
    of them running a full task while the others wait.
    """
    for name, value in (("designs_per_task", designs_per_task), ("slots", slots)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise InputError(f"{name} must be an integer ≥ 1, got {value!r}")
    return _tasks(spec, pool, done, designs_per_task, slots)


def touch_tasks(spec: SweepSpec, pool: ApproachPool, *, done: np.ndarray | None = None,
                ) -> Iterator[TouchTask]:
    """The first-touch tasks of the blocks with a row still to compute, in task order.

    ``done``: as for :func:`sweep_tasks`.
    """
    for obj, block, _ in _pending_blocks(spec, pool, done):
        yield TouchTask(spec, obj, block)


def _tasks(spec: SweepSpec, pool: ApproachPool, done: np.ndarray | None,
           designs_per_task: int, slots: int) -> Iterator[SweepTask]:
    designs = spec.designs
    remaining = sum(len(pending) for *_, pending in _pending_blocks(spec, pool, done))
    for obj, block, pending in _pending_blocks(spec, pool, done):
        head = 0
        while head < len(pending):
            size = designs_per_task if slots == 1 else max(1, min(
                designs_per_task, -(-remaining // (2 * slots))))
            group = pending[head:head + size]
            head += len(group)
            remaining -= len(group)
            yield SweepTask(spec, group, tuple(tuple(float(v) for v in designs[d]) for d in group),
                            obj, block)


def _pending_blocks(spec: SweepSpec, pool: ApproachPool, done: np.ndarray | None,
                    ) -> Iterator[tuple[int, tuple[int, ...], tuple[int, ...]]]:
    """(object, block's approach indices, designs with a row of it not stored), in task order."""
    for obj in range(len(pool.objects)):
        count = len(pool.approaches[obj])
        start = pool.offsets[obj]
        for first in range(0, count, spec.block):
            last = min(first + spec.block, count)
            pending = tuple(d for d in range(len(spec.designs))
                            if done is None or not done[d, start + first:start + last].all())
            if pending:
                yield obj, tuple(range(first, last)), pending


@dataclass
class _WorkerCache:
    """Per-process state rebuilt from a spec (a worker serves one sweep at a time)."""

    key: str
    pool: ApproachPool
    objects: list[MeshObject]
    scenes: dict[int, tuple[Scene, float]] = field(default_factory=dict)
    touches: dict[tuple[int, int], Pose | None] = field(default_factory=dict)
    rest: FloatArray | None = None  # the zero-force posture, the same for every design
    designs: dict[tuple[tuple[str, ...], tuple[float, ...]], TendonMechanism] = field(
        default_factory=dict)  # keyed by the grid's names too: sweeps share a cache


_CACHE = threading.local()  # per thread: scenes and hands are not thread-safe (a Dask worker
# started without --nthreads 1 runs tasks in several threads)


def _cache(spec: SweepSpec) -> _WorkerCache:
    from underact.design.store import canonical_json

    key = canonical_json(spec.pool_inputs())
    current: _WorkerCache | None = getattr(_CACHE, "cache", None)
    if current is None or current.key != key:
        objects = [o.load() for o in spec.objects]
        pool = approach_pool(spec.hand, objects, per_object=spec.approaches_per_object,
                             rolls=spec.rolls)
        current = _CACHE.cache = _WorkerCache(key, pool, objects)
    return current


def evaluate_task(task: SweepTask) -> list[tuple[Any, ...]]:
    """Run one task; returns its store rows ``(design, grasp, *values)``."""
    with _collector_paused():
        return _evaluate(task)


class _CollectorPause:
    """Tasks running with the collector paused, and whether it was enabled before them."""

    lock = threading.Lock()
    running = 0
    was_enabled = False


@contextmanager
def _collector_paused() -> Iterator[None]:
    """Pause Python's cyclic garbage collector while a task runs (thread-safe, nestable).

    A task allocates many short-lived objects; each full collection would walk the worker's
    long-lived caches (scenes, hands, first touches), which cost about 5 % of a task. Reference
    counting still frees each object that is not in a cycle as soon as it is unused; cycles
    wait for the next collection after the last running task ends.
    """
    with _CollectorPause.lock:
        if _CollectorPause.running == 0:
            _CollectorPause.was_enabled = gc.isenabled()
            gc.disable()
        _CollectorPause.running += 1
    try:
        yield
    finally:
        with _CollectorPause.lock:
            _CollectorPause.running -= 1
            if _CollectorPause.running == 0 and _CollectorPause.was_enabled:
                gc.enable()


@dataclass(frozen=True, slots=True)
class TouchTask:
    """The first touches of one block of one object's approaches (:func:`block_touches`)."""

    spec: SweepSpec
    obj: int
    approaches: tuple[int, ...]


def block_touches(task: TouchTask) -> tuple[Pose | None, ...]:
    """Where each approach of the block first touches the object (None: it passes by).

    At the hand's zero-force posture, the same for every design: moment arms and stiffnesses
    leave the rest posture alone. What :func:`evaluate_task` computes when a task has none.
    """
    spec = task.spec
    cache = _cache(spec)
    scene, reach = _scene(cache, spec, task.obj)
    if cache.rest is None:
        cache.rest = TendonMechanism(spec.hand).rest
    obj = cache.objects[task.obj]
    return tuple(_first_touch(cache, scene, reach, cache.rest, obj, (task.obj, i),
                              cache.pool.approaches[task.obj][i], spec.closing.touch_distance)
                 for i in task.approaches)


def _evaluate(task: SweepTask) -> list[tuple[Any, ...]]:
    spec = task.spec
    cache = _cache(spec)
    scene, _ = _scene(cache, spec, task.obj)
    obj = cache.objects[task.obj]
    approaches = [cache.pool.approaches[task.obj][i] for i in task.approaches]
    if not task.designs:
        return []
    touches = task.touches if task.touches is not None else block_touches(
        TouchTask(spec, task.obj, task.approaches))
    if len(touches) != len(approaches):
        raise InputError(f"{task!r} carries {len(touches)} first touches for "
                         f"{len(approaches)} approaches")
    offset = cache.pool.offsets[task.obj]
    rows: list[tuple[Any, ...]] = []
    for design, values in zip(task.designs, task.values, strict=True):
        outcomes = _design_outcomes(spec, scene, _mechanism(cache, spec, values), obj, design,
                                    approaches, touches)
        rows += [(design, offset + i, *values, obj.name, approach.id, *outcome)
                 for i, approach, outcome in zip(task.approaches, approaches, outcomes,
                                                 strict=True)]
    return rows


def _design_outcomes(spec: SweepSpec, scene: Scene, mechanism: TendonMechanism,
                     obj: MeshObject, design: int, approaches: Sequence[Approach],
                     touches: Sequence[Pose | None]) -> list[tuple[Any, ...]]:
    """One design's row outcomes on a block: closings, then their analyses in one batch."""
    force = spec.closing_force()
    outcomes: list[tuple[Any, ...]] = [missed_outcome(force)] * len(touches)
    traced, prepared = [], []
    for k, touch in enumerate(touches):
        if touch is None:
            continue
        grasp_id = row_grasp_id(obj, approaches[k], design)
        try:  # an input the analysis refuses (e.g. a degenerate contact) fails this row only
            trace = trace_closing(scene, touch, mechanism, force=force, settings=spec.closing)
            prepared.append(row_grasps(trace, mechanism, obj, grasp_id))
        except UnderactError as err:
            outcomes[k] = ("error", 0, 0, 0, 0, None, None, force,
                           f"{grasp_id}: {type(err).__name__}: {err}")
            continue
        traced.append((k, trace))
    closings = analyze_prepared(mechanism.hand, [t for _, t in traced], prepared,
                                settings=spec.closing)
    for (k, _), closing in zip(traced, closings, strict=True):
        outcomes[k] = row_outcome(closing, force)
    return outcomes


def row_grasp_id(obj: MeshObject, approach: Approach, design: int) -> str:
    """The id prefix of a row's analysed grasps (object, approach, design index)."""
    return f"{obj.name}_{approach.id}_d{design}"


def row_grasps(trace: ClosingTrace, mechanism: TendonMechanism, obj: MeshObject,
               grasp_id: str) -> tuple[list[Grasp], list[GivenTension]]:
    """The grasps and forces a row analyses (:func:`closing_grasps` on the object)."""
    return closing_grasps(trace, mechanism.hand, grasp_object=GraspObject(
        name=obj.name, center_of_mass=obj.center_of_mass, rho=obj.characteristic_length),
        mu=obj.mu, grasp_id=grasp_id)


def missed_outcome(force: float) -> tuple[Any, ...]:
    """The outcome values of a row whose approach touched nothing (``force`` [N])."""
    return ("missed", 0, 0, 0, 0, 0.0, None, force, None)


def row_outcome(closing: TendonClosing, force: float) -> tuple[Any, ...]:
    """The outcome values of a row (:data:`RESULT_FIELDS` from ``verdict`` on)."""
    final = closing.final
    failed = [r for r in (*closing.event_results, *((final,) if final else ()))
              if r.verdict is Verdict.INDETERMINATE]
    error = None
    if failed:
        report = failed[0].solver
        error = (f"{failed[0].grasp_id}: backend {report.backend!r} gave no answer "
                 f"({report.status.value}) {report.message}".rstrip())
    verdict = "error" if failed else (str(closing.verdict) if final is not None else "open")
    return (verdict, int(closing.stable_throughout), int(closing.slipped),
            len(closing.event_results), len(closing.contacts), closing.max_unbalanced,
            None if final is None else final.residual_norm, force, error)


def _scene(cache: _WorkerCache, spec: SweepSpec, obj: int) -> tuple[Scene, float]:
    if obj not in cache.scenes:
        mesh = cache.objects[obj]
        scene = Scene(spec.hand, mesh.collision_parts(), object_name=mesh.name,
                      margin=_SCENE_MARGIN)
        cache.scenes[obj] = (scene, hand_reach(scene, HandAnnotations.of(spec.hand)))
    return cache.scenes[obj]


def _mechanism(cache: _WorkerCache, spec: SweepSpec,
               design: tuple[float, ...]) -> TendonMechanism:
    names = tuple(a.name for a in spec.grid)
    if (names, design) not in cache.designs:
        if len(cache.designs) > 64:
            cache.designs.clear()
        values = dict(zip(names, design, strict=True))
        cache.designs[names, design] = TendonMechanism(
            _grid_variant(spec.hand, spec.space, values))
    return cache.designs[names, design]


def check_designs(spec: SweepSpec) -> None:
    """Try every parameter of the design file on the hand, and every grid value.

    Run before a sweep or search stores anything, so that a design the hand cannot take (a
    tendon or joint the design file names but the MJCF lacks, a zero stiffness) is refused
    up front rather than by the first worker. First every parameter's names, each on its own,
    on the grid or not (off the grid it keeps its MJCF value); then the grid's first design;
    then each grid value with the other axes at their first value. So an error names the
    parameter that is wrong. (A search's grid holds the bounds it searches between.)

    Raises
    ------
    InputError
        Naming the design file, the parameter and its field (``entries``/``joints``) or grid
        value.
    """
    for parameter in spec.space.parameters:
        _check_names(spec, parameter)
    first = {a.name: a.values[0] for a in spec.grid}
    _check_design(spec, first, "")
    for axis in spec.grid:
        for value in axis.values[1:]:
            _check_design(spec, {**first, axis.name: value}, axis.name)


def _check_names(spec: SweepSpec, parameter: DesignParameter) -> None:
    """The tendons and joints ``parameter`` names exist on the hand (it alone set)."""
    field = "joints" if parameter.kind == "stiffness" else "entries"
    try:
        _grid_variant(spec.hand, spec.space, {parameter.name: parameter.low})
    except UnderactError as err:
        raise InputError(f"{spec.space.source}: parameter {parameter.name!r} ({field}): "
                         f"{err}") from err


def _check_design(spec: SweepSpec, values: Mapping[str, float], varied: str) -> None:
    """The hand at ``values`` can close, or an InputError naming ``varied`` and its value.

    For the first design (``varied`` empty) it names the value that fails on its own, if one
    does, else the whole design.
    """
    err = _closing_error(spec, values)
    if err is None:
        return
    if not varied:
        varied = next((name for name in values if _closing_error(spec, {name: values[name]})),
                      "")
    where = f"parameter {varied!r} = {values[varied]:g}" if varied else f"the design {dict(values)}"
    raise InputError(f"{spec.space.source}: {where}: {err}") from err


def _closing_error(spec: SweepSpec, values: Mapping[str, float]) -> UnderactError | None:
    """Why the hand at ``values`` cannot close (None: it can)."""
    try:
        TendonMechanism(_grid_variant(spec.hand, spec.space, values))
    except UnderactError as err:
        return err
    return None


def grid_space(spec: SweepSpec) -> DesignSpace:
    """The parameters of the spec's design space that its grid sets, in design-file order."""
    names = {a.name for a in spec.grid}
    return _gridded(spec.space, names)


def _gridded(space: DesignSpace, names: Iterable[str]) -> DesignSpace:
    kept = set(names)
    return DesignSpace(parameters=tuple(p for p in space.parameters if p.name in kept),
                       equalities=(), tendon_force=space.tendon_force, source=space.source)


def _grid_variant(hand: Hand, space: DesignSpace, values: Mapping[str, float]) -> Hand:
    """``hand`` with the grid's parameters set (the others keep the MJCF values)."""
    gridded = _gridded(space, values)
    return design_variant(hand, gridded, [values[p.name] for p in gridded.parameters])


def _first_touch(cache: _WorkerCache, scene: Scene, reach: float, rest: FloatArray,
                 obj: MeshObject, key: tuple[int, int], approach: Approach,
                 touch_distance: float) -> Pose | None:
    """The approach's first touch at the zero-force posture ``rest`` (design-independent)."""
    if key not in cache.touches:
        standoff = reach + _CLEARANCE
        depth = float(np.max(obj.bounds[1] - obj.bounds[0]))
        cache.touches[key] = approach_until_contact(
            scene, approach.start_pose(standoff), approach.direction, rest,
            max_travel=standoff + depth + reach,
            settings=ClosingSettings(touch_distance=touch_distance))
    return cache.touches[key]
