"""Running a sweep into its results store, resuming it, and scoring it (paper Fig 3).

:func:`run_sweep` opens (or resumes) the SQLite store, submits only the (design, approach) pairs
not stored yet, and writes each task's rows as it completes, so the driver holds no results in
memory and an interrupted run — Ctrl-C or SIGKILL at any point — resumes with exactly the rows of
an uninterrupted one (rows are keyed by (design, grasp) and inserted once). :func:`score_sweep`
then reads the store in batches.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from underact.design.design_file import DesignSpace, load_design
from underact.design.executors import executor_slots, stream_results
from underact.design.store import Column, SweepStore, inputs_hash
from underact.design.sweep import (
    DESIGNS_PER_TASK,
    ApproachPool,
    GridAxis,
    ObjectSpec,
    SweepSpec,
    SweepTask,
    TouchTask,
    approach_pool,
    block_touches,
    check_designs,
    evaluate_task,
    parse_grid,
    result_columns,
    sweep_tasks,
    touch_tasks,
)
from underact.exceptions import InputError
from underact.model.builtin_hands import load_hand
from underact.model.hand import Hand
from underact.model.objects import MeshObject, get_object
from underact.model.pose import Pose
from underact.typed import FloatArray, IntArray

__all__ = ["SweepRun", "SweepScores", "open_sweep_store", "run_sweep", "score_sweep", "spec_pool",
           "sweep_spec"]


@dataclass(frozen=True, slots=True, kw_only=True)
class SweepRun:
    """What one call of :func:`run_sweep` did.

    Attributes
    ----------
    evaluations
        Evaluations of the whole sweep (designs × approaches).
    computed
        Evaluations computed by this call (the rest were already stored).
    seconds
        Wall time of this call.
    """

    evaluations: int
    computed: int
    seconds: float

    @property
    def rate(self) -> float:
        """Evaluations per second computed by this call."""
        return self.computed / self.seconds if self.seconds > 0 else float("nan")


@dataclass(frozen=True, slots=True, kw_only=True)
class SweepScores:
    """Stable-grasp counts per design and object, normalised as in the paper's Fig 3.

    Attributes
    ----------
    names
        Grid parameter names.
    designs
        (n_designs, n_axes) grid points.
    objects
        Object names.
    stable
        (n_designs, n_objects) int: approaches stable throughout.
    missed, errors
        (n_designs, n_objects) int: approaches that touched nothing; evaluations whose analysis
        could not be answered.
    normalised
        (n_designs, n_objects): stable / the object's largest count (0 where an object has no
        stable grasp under any design).
    average
        (n_designs,): mean of ``normalised`` over objects.
    optimum
        Index of the best design (largest average; the first in grid order on ties).
    """

    names: tuple[str, ...]
    designs: FloatArray
    objects: tuple[str, ...]
    stable: IntArray
    missed: IntArray
    errors: IntArray
    normalised: FloatArray
    average: FloatArray
    optimum: int

    @property
    def best(self) -> dict[str, float]:
        """The optimum's parameter values."""
        return dict(zip(self.names, self.designs[self.optimum].tolist(), strict=True))

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON (``summary.json``)."""
        return {"parameters": list(self.names), "objects": list(self.objects),
                "optimum": {"index": self.optimum, **self.best,
                            "average": float(self.average[self.optimum])},
                "designs": [{**dict(zip(self.names, d.tolist(), strict=True)),
                             "average": float(self.average[i]),
                             "stable": dict(zip(self.objects, self.stable[i].tolist(),
                                                strict=True))}
                            for i, d in enumerate(self.designs)],
                "missed": int(self.missed.sum()), "errors": int(self.errors.sum())}


def sweep_spec(hand: Hand | str | Path, design: DesignSpace | str | Path,
               grid: str | Sequence[GridAxis],
               objects: Sequence[str | Path | MeshObject | ObjectSpec], **options: Any,
               ) -> SweepSpec:
    """The :class:`SweepSpec` of a hand's sweep, from files or loaded objects, in one call.

    What ``underact sweep HAND.xml --design DESIGN.toml --grid GRID --objects A,B`` builds::

        spec = sweep_spec("hand.xml", "design.toml", "distal_arm=0.004:0.008:0.002",
                          ["can", "mug.stl"], approaches_per_object=50)

    Parameters
    ----------
    hand
        A :class:`~underact.model.hand.Hand`, its MJCF/URDF file, or a built-in hand's name
        (:func:`~underact.model.builtin_hands.load_hand`).
    design
        A :class:`~underact.design.design_file.DesignSpace`, or its TOML file.
    grid
        A grid text (``"name=START:STOP:STEP,other=A;B"``, :func:`parse_grid`) or its axes.
    objects
        Built-in names, mesh files (metres; load a millimetre mesh with
        ``get_object(path, unit="mm")`` and pass the object), loaded objects or specs.
    options
        The other :class:`SweepSpec` fields (``approaches_per_object``, ``rolls``, ``force``,
        ``closing``, ``block``).

    Raises
    ------
    InputError
        A file that does not load, a grid that does not fit the design space, an unknown
        object, no objects, or an unknown option (each message names it).
    """
    fields = set(SweepSpec.__dataclass_fields__) - {"hand", "space", "grid", "objects"}
    unknown = sorted(set(options) - fields)
    if unknown:
        raise InputError(f"sweep_spec: unknown option(s) {unknown}; use {sorted(fields)}")
    if isinstance(objects, str | Path | MeshObject | ObjectSpec):
        raise InputError("sweep_spec: objects must be a list of names, files or objects, "
                         f"got one {type(objects).__name__}")
    hand = hand if isinstance(hand, Hand) else load_hand(hand)
    space = design if isinstance(design, DesignSpace) else load_design(design)
    axes = parse_grid(grid, space) if isinstance(grid, str) else tuple(grid)
    return SweepSpec(hand=hand, space=space, grid=axes,
                     objects=tuple(_object_spec(o) for o in objects), **options)


def _object_spec(given: str | Path | MeshObject | ObjectSpec) -> ObjectSpec:
    """A sweep object: built-in name or mesh file (loaded to hash it), object or spec."""
    if isinstance(given, ObjectSpec):
        return given
    if isinstance(given, MeshObject):
        return ObjectSpec.of(given, given.source.removeprefix("builtin:"))
    if not isinstance(given, str | Path):
        raise InputError(f"sweep_spec: an object is a built-in name, a mesh file, a MeshObject "
                         f"or an ObjectSpec, got {type(given).__name__}")
    return ObjectSpec.of(get_object(given), str(given))


def open_sweep_store(spec: SweepSpec, path: Path, *, resume: bool) -> SweepStore:
    """The store of ``spec`` at ``path`` (new, or resumed when the inputs match).

    Every grid value is tried on the hand first (:func:`~underact.design.sweep.check_designs`),
    so a design the hand cannot take is refused before anything is written.
    """
    check_designs(spec)
    inputs = spec.inputs()
    columns = [Column(name, kind) for name, kind in result_columns(spec)]  # type: ignore[arg-type]
    return SweepStore.open(path, run_hash=inputs_hash(inputs), inputs=inputs, columns=columns,
                           resume=resume)


def run_sweep(spec: SweepSpec, store: SweepStore, *, executor: Executor,
              pool: ApproachPool | None = None, max_in_flight: int | None = None,
              progress: Callable[[int, int], None] | None = None,
              evaluate: Callable[[SweepTask], list[tuple[Any, ...]]] = evaluate_task,
              designs_per_task: int = DESIGNS_PER_TASK,
              first_touches: Callable[[TouchTask], tuple[Pose | None, ...]] | None = block_touches,
              ) -> SweepRun:
    """Compute every evaluation of ``spec`` not yet in ``store`` (module docstring).

    Parameters
    ----------
    executor
        Runs the tasks (:func:`underact.design.executors.open_executor`); with more than one
        worker (:func:`~underact.design.executors.executor_slots`) the last tasks are cut finer,
        so that the workers finish together.
    pool
        The approaches (default: :func:`approach_pool` of the spec's objects).
    max_in_flight
        Tasks submitted at once (memory stays flat); default 4 per worker
        (:func:`~underact.design.executors.executor_slots`, counted at the start).
    progress
        ``progress(done, total)`` in evaluations, after every task and once at the start.
    evaluate
        The task function (a picklable module-level function; the default closes and
        analyses; benchmarks substitute a stub to measure the driver alone).
    designs_per_task
        ≥ 1: designs per task (:func:`~underact.design.sweep.sweep_tasks`); the rows do not
        depend on it.
    first_touches
        The first touches of a block (:func:`~underact.design.sweep.block_touches`), which all
        its designs share: they run first, one task per block with rows still to compute, and
        each evaluation task carries its block's, so that no worker computes them again. None:
        each task computes them on its worker (the rows are the same either way, tested).
    """
    start = time.perf_counter()
    slots = executor_slots(executor)
    if max_in_flight is None:
        max_in_flight = 4 * slots
    pool = pool or spec_pool(spec)
    n_designs = len(spec.designs)
    total = n_designs * pool.size
    done = store.done_mask(n_designs, pool.size)
    finished = int(done.sum())
    if progress is not None:
        progress(finished, total)
    computed = 0
    touches = {} if first_touches is None else {
        (block.obj, block.approaches): found for block, found in stream_results(
            executor, first_touches, touch_tasks(spec, pool, done=done),
            max_in_flight=max_in_flight)}
    tasks = (replace(task, touches=touches.get((task.obj, task.approaches)))
             for task in sweep_tasks(spec, pool, done=done, designs_per_task=designs_per_task,
                                     slots=slots))
    del done
    for _, rows in stream_results(executor, evaluate, tasks, max_in_flight=max_in_flight):
        store.write(rows)
        computed += len(rows)
        if progress is not None:
            progress(finished + computed, total)
    return SweepRun(evaluations=total, computed=computed, seconds=time.perf_counter() - start)


def spec_pool(spec: SweepSpec) -> ApproachPool:
    """The spec's approach pool, built in this process."""
    return approach_pool(spec.hand, [o.load() for o in spec.objects],
                         per_object=spec.approaches_per_object, rolls=spec.rolls)


def score_sweep(spec: SweepSpec, store: SweepStore, pool: ApproachPool) -> SweepScores:
    """Counts and Fig-3 scores from the store (module docstring of :mod:`sweep`).

    Raises
    ------
    InputError
        The store lacks evaluations (run or resume the sweep first).
    """
    from underact.exceptions import InputError

    designs = spec.designs
    shape = (len(designs), len(pool.objects))
    stable, missed, errors = (np.zeros(shape, dtype=np.int64) for _ in range(3))
    seen = 0
    names = store.column_names
    at = {name: names.index(name) for name in ("design", "grasp", "verdict",
                                               "stable_throughout")}
    object_of = np.repeat(np.arange(len(pool.objects)), np.diff(pool.offsets))
    for row in store.iter_rows():
        design, obj = int(row[at["design"]]), int(object_of[int(row[at["grasp"]])])
        seen += 1
        stable[design, obj] += int(row[at["stable_throughout"]])
        verdict = row[at["verdict"]]
        missed[design, obj] += verdict == "missed"
        errors[design, obj] += verdict == "error"
    if seen != shape[0] * pool.size:
        raise InputError(f"the store holds {seen} of {shape[0] * pool.size} evaluations; "
                         "run the sweep (or --resume it) to completion first")
    best = stable.max(axis=0)
    normalised = np.divide(stable, best, out=np.zeros(shape), where=best > 0)
    average = normalised.mean(axis=1)
    return SweepScores(names=tuple(a.name for a in spec.grid), designs=designs,
                       objects=pool.objects, stable=stable, missed=missed, errors=errors,
                       normalised=normalised, average=average, optimum=int(np.argmax(average)))
