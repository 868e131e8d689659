"""Grasp pools: approach grid → move in → fully actuated closing → contacts → quality filter.

:func:`generate_pool` runs, for every object, every approach of
:func:`~underact.analysis.approach.sample_approaches`; an approach that touches the object is
closed with :func:`~underact.analysis.autograsp.close_fully_actuated`, its contacts become a
:class:`~underact.model.grasp.Grasp` (μ = the object's, point contacts) and it is kept when its
wrench space has force closure and ε_L1 ≥ ``min_epsilon`` (:mod:`underact.analysis.quality`).

Work is split into chunks of approaches of one object and may run on any
``concurrent.futures.Executor`` (processes, or a Dask client's executor); each worker builds its
scene once per object. The pool is assembled in approach order whatever ran it, so the same
inputs always give the same pool, byte for byte once saved.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from underact.analysis.approach import Approach, approach_count, sample_approaches
from underact.analysis.autograsp import (
    ClosingSettings,
    approach_until_contact,
    close_fully_actuated,
    hand_reach,
)
from underact.analysis.quality import quality_of_grasp
from underact.exceptions import InputError
from underact.model.annotations import HandAnnotations
from underact.model.grasp import Grasp, GraspObject
from underact.model.hand import Hand
from underact.model.pool import GraspRecord, ObjectRef, QualityRecord
from underact.model.pose import Pose
from underact.model.scene import Scene

if TYPE_CHECKING:
    from underact.model.objects import MeshObject

__all__ = ["MAX_APPROACHES_PER_OBJECT", "PoolResult", "PoolSettings", "PoolStats",
           "generate_pool"]

MAX_APPROACHES_PER_OBJECT = 200_000  # hours of generation; the built-ins take hundreds

_CLEARANCE = 0.01  # [m] start this far beyond the hand's reach from the face


@dataclass(frozen=True, slots=True, kw_only=True)
class PoolSettings:
    """How a pool is generated.

    Attributes
    ----------
    spacing
        [m] > 0, approach grid spacing on each bounding-box face.
    rolls
        ≥ 1, roll angles per grid point (see :mod:`underact.analysis.approach`).
    min_epsilon
        Keep grasps with force closure and ε_L1 ≥ this (0: force closure only).
    friction_edges
        Edges of the friction polygons used for ε.
    epsilon_linf
        Also compute ε_∞ of kept grasps (≈ 70 % of the generation time); else recorded as null.
    closing
        Step sizes and tolerances of approach and closing.
    chunk_size
        Approaches per task.
    """

    spacing: float = 0.03
    rolls: int = 2
    min_epsilon: float = 0.0
    friction_edges: int = 8
    epsilon_linf: bool = True
    closing: ClosingSettings = field(default_factory=ClosingSettings)
    chunk_size: int = 32

    def __post_init__(self) -> None:
        if not (np.isfinite(self.min_epsilon) and self.min_epsilon >= 0):
            raise InputError(f"min_epsilon must be a finite number ≥ 0, got "
                             f"{self.min_epsilon!r}")
        if self.chunk_size < 1:
            raise InputError(f"chunk_size must be ≥ 1, got {self.chunk_size!r}")

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON parameters for the pool's provenance."""
        return {"spacing": self.spacing, "rolls": self.rolls, "min_epsilon": self.min_epsilon,
                "friction_edges": self.friction_edges, "epsilon_linf": self.epsilon_linf,
                "joint_step": self.closing.joint_step,
                "touch_distance": self.closing.touch_distance}


@dataclass(frozen=True, slots=True, kw_only=True)
class PoolStats:
    """Counts of what happened to the approaches of one object.

    Attributes
    ----------
    approaches
        Approaches tried.
    missed
        Approaches that never touched the object.
    rejected
        Closed grasps without contacts (a grazing first touch), without force closure, or
        below ``min_epsilon``.
    kept
        Grasps in the pool.
    """

    approaches: int = 0
    missed: int = 0
    rejected: int = 0
    kept: int = 0


@dataclass(frozen=True, slots=True, kw_only=True)
class PoolResult:
    """A generated pool.

    Attributes
    ----------
    grasps
        Kept grasps, object by object in approach order.
    records
        Per grasp id: quality and approach.
    objects
        The objects by name.
    stats
        Per object name.
    seconds
        Wall time of the generation.
    """

    grasps: tuple[Grasp, ...]
    records: dict[str, GraspRecord]
    objects: dict[str, ObjectRef]
    stats: dict[str, PoolStats]
    seconds: float

    def __repr__(self) -> str:
        """One line: grasps per object and the time (the grasps are an attribute)."""
        per_object = ", ".join(f"{name}: {sum(g.object.name == name for g in self.grasps)}"
                               for name in self.objects)
        return (f"PoolResult({len(self.grasps)} grasps ({per_object}) in "
                f"{self.seconds:.3g} s)")


@dataclass(frozen=True, slots=True)
class _Task:
    hand: Hand
    obj: MeshObject
    approaches: tuple[Approach, ...]
    settings: PoolSettings
    cache_dir: Path | None


@dataclass(frozen=True, slots=True)
class _Outcome:
    grasps: tuple[Grasp, ...]
    records: tuple[GraspRecord, ...]
    missed: int
    rejected: int
    approaches: int


def generate_pool(hand: Hand, objects: Sequence[MeshObject], *,
                  settings: PoolSettings | None = None, executor: Executor | None = None,
                  progress: Callable[[int, int], None] | None = None,
                  cache_dir: Path | None = None) -> PoolResult:
    """Generate the pool of ``hand`` on ``objects`` (module docstring).

    Parameters
    ----------
    executor
        Runs the chunks; None runs them in this process.
    progress
        Called as ``progress(done, total)`` (approaches) after every chunk.
    cache_dir
        Convex-decomposition cache (default: the user cache, see ``underact.model.decompose``).

    Raises
    ------
    InputError
        Duplicate object names, bad settings, or more than
        :data:`MAX_APPROACHES_PER_OBJECT` approaches on an object.
    """
    settings = settings or PoolSettings()
    from underact.model.objects import MeshObject  # trimesh: imported when a pool is made

    for index, obj in enumerate(objects):
        if not isinstance(obj, MeshObject):
            raise InputError(f"objects[{index}] must be a MeshObject (underact.load_object, "
                             f"or builtin_object for a built-in), got {obj!r}")
    names = [obj.name for obj in objects]
    if len(set(names)) != len(names):
        raise InputError(f"object names must be unique, got {names}")
    for obj in objects:  # a mesh read in the wrong unit asks for millions: refuse it up front
        count = approach_count(obj.bounds, spacing=settings.spacing, rolls=settings.rolls)
        if count > MAX_APPROACHES_PER_OBJECT:
            extent = float(np.max(obj.bounds[1] - obj.bounds[0]))
            raise InputError(f"object {obj.name!r} ({extent:.3g} m across) would take {count} "
                             f"approaches at spacing {settings.spacing:g} m, more than "
                             f"{MAX_APPROACHES_PER_OBJECT}: is its unit right (--unit mm for a "
                             "millimetre mesh)? else use a coarser spacing")
    start = time.perf_counter()
    annotations = HandAnnotations.of(hand)
    tasks = list(_tasks(hand, objects, annotations, settings, cache_dir))
    total = sum(len(t.approaches) for t in tasks)
    outcomes = _run(tasks, executor, progress, total)
    return _collect(objects, tasks, outcomes, time.perf_counter() - start)


def _tasks(hand: Hand, objects: Sequence[MeshObject], annotations: HandAnnotations,
           settings: PoolSettings, cache_dir: Path | None) -> Iterator[_Task]:
    for obj in objects:
        approaches = sample_approaches(obj.bounds, annotations, spacing=settings.spacing,
                                       rolls=settings.rolls)
        for first in range(0, len(approaches), settings.chunk_size):
            yield _Task(hand, obj, tuple(approaches[first:first + settings.chunk_size]),
                        settings, cache_dir)


def _run(tasks: Sequence[_Task], executor: Executor | None,
         progress: Callable[[int, int], None] | None, total: int) -> list[_Outcome]:
    done = 0
    outcomes: list[_Outcome] = []
    results = (map(_run_task, tasks) if executor is None
               else executor.map(_run_task, tasks))
    for outcome in results:  # executor.map yields in task order
        outcomes.append(outcome)
        done += outcome.approaches
        if progress is not None:
            progress(done, total)
    return outcomes


_SCENES: dict[tuple[str, str, str], tuple[Scene, HandAnnotations, float]] = {}


def _scene(task: _Task) -> tuple[Scene, HandAnnotations, float]:
    """The worker's scene for this hand and object, built once per process."""
    key = (task.hand.fingerprint, task.obj.name, task.obj.sha256)
    if key not in _SCENES:
        if len(_SCENES) > 8:
            _SCENES.clear()
        scene = Scene(task.hand, task.obj.collision_parts(cache_dir=task.cache_dir),
                      object_name=task.obj.name)
        annotations = HandAnnotations.of(task.hand)
        _SCENES[key] = (scene, annotations, hand_reach(scene, annotations))
    return _SCENES[key]


def _run_task(task: _Task) -> _Outcome:
    scene, annotations, reach = _scene(task)
    obj, settings = task.obj, task.settings
    grasp_object = GraspObject(name=obj.name, center_of_mass=obj.center_of_mass,
                               rho=obj.characteristic_length)
    depth = float(np.max(obj.bounds[1] - obj.bounds[0]))
    grasps, records, missed, rejected = [], [], 0, 0
    for approach in task.approaches:
        standoff = reach + _CLEARANCE
        pose = approach_until_contact(scene, approach.start_pose(standoff), approach.direction,
                                      annotations.open_posture,
                                      max_travel=standoff + depth + reach,
                                      settings=settings.closing)
        if pose is None:
            missed += 1
            continue
        kept = _close(scene, pose, annotations, approach, obj, grasp_object, settings)
        if kept is None:
            rejected += 1
            continue
        grasps.append(kept[0])
        records.append(kept[1])
    return _Outcome(tuple(grasps), tuple(records), missed, rejected, len(task.approaches))


def _close(scene: Scene, pose: Pose, annotations: HandAnnotations, approach: Approach,
           obj: MeshObject, grasp_object: GraspObject,
           settings: PoolSettings) -> tuple[Grasp, GraspRecord] | None:
    """The closed grasp and its record, or None when it has no force closure (or no contact)."""
    closed = close_fully_actuated(scene, pose, annotations, settings=settings.closing)
    if not closed.contacts:  # e.g. a grazing first touch that the closing fingers leave
        return None
    hand = scene.hand
    grasp = Grasp(id=f"{obj.name}_{approach.id}",
                  joint_values=dict(zip(hand.joint_names, closed.joint_values.tolist(),
                                        strict=True)),
                  object=grasp_object, base_pose=closed.base_pose,
                  contacts=tuple(c.to_contact(obj.mu) for c in closed.contacts))
    quality = quality_of_grasp(grasp, num_edges=settings.friction_edges,
                               linf=settings.epsilon_linf,
                               linf_min_epsilon_l1=settings.min_epsilon)
    if not quality.force_closure or quality.epsilon_l1 < settings.min_epsilon:
        return None
    record = GraspRecord(quality=QualityRecord(force_closure=True,
                                               epsilon_l1=quality.epsilon_l1,
                                               epsilon_linf=quality.epsilon_linf),
                         approach={**approach.to_dict(), "mode": "fully_actuated"})
    return grasp, record


def _collect(objects: Sequence[MeshObject], tasks: Sequence[_Task],
             outcomes: Sequence[_Outcome], seconds: float) -> PoolResult:
    grasps: list[Grasp] = []
    records: dict[str, GraspRecord] = {}
    counts = {obj.name: [0, 0, 0, 0] for obj in objects}
    for task, outcome in zip(tasks, outcomes, strict=True):
        grasps.extend(outcome.grasps)
        records.update({g.id: r for g, r in zip(outcome.grasps, outcome.records, strict=True)})
        row = counts[task.obj.name]
        for i, value in enumerate((outcome.approaches, outcome.missed, outcome.rejected,
                                   len(outcome.grasps))):
            row[i] += value
    stats = {name: PoolStats(approaches=a, missed=m, rejected=r, kept=k)
             for name, (a, m, r, k) in counts.items()}
    refs = {obj.name: object_ref(obj) for obj in objects}
    return PoolResult(grasps=tuple(grasps), records=records, objects=refs, stats=stats,
                      seconds=seconds)


def object_ref(obj: MeshObject) -> ObjectRef:
    """The pool-file reference of an object placed at the world origin."""
    return ObjectRef(name=obj.name, source=obj.source, sha256=obj.sha256, unit=obj.unit,
                     pose=Pose.identity(), center_of_mass=np.asarray(obj.center_of_mass),
                     rho=float(obj.characteristic_length), mu=float(obj.mu),
                     size_mm=np.asarray(obj.size_mm, dtype=float))
