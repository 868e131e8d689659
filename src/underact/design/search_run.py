"""The sweep's evaluation as a continuous-search objective, stored and resumable (paper §4.1).

:class:`SweepObjective` scores a batch of designs the way a sweep scores its grid points: every
approach of the pool is closed and analysed with the design, in the sweep's own tasks (one
design on one block of an object's approaches, :func:`~underact.design.sweep.evaluate_task`),
so the rows of a design equal the rows a sweep computes for the same parameter values (and
each block's first touches, which every design shares, are computed once per search). The
score is the stable fraction averaged over objects,

    score = mean over objects o of (approaches of o stable throughout) / (approaches of o),

where an evaluation the analysis could not answer (verdict ``error``) counts as not stable and
is counted in :attr:`DesignScore.errors`.

Rows go into a :class:`~underact.design.store.SweepStore` as each task completes, keyed by
(evaluation index, grasp). A search is deterministic for its inputs, method, seed, budget and
options, so a resumed search replays the same designs in the same order: :func:`run_search`
takes what the store holds and computes only the rest, and an interrupted search (Ctrl-C,
SIGKILL) resumed finishes with the history and rows of an uninterrupted one. A stored
evaluation whose parameter values differ from the design the search asks for is an error,
never reused.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from concurrent.futures import Executor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from underact.design.executors import executor_slots, stream_results
from underact.design.search import (
    SearchMethod,
    SearchResult,
    SearchSpace,
    check_search,
    search,
)
from underact.design.store import Column, SweepStore, inputs_hash
from underact.design.sweep import (
    ApproachPool,
    SweepSpec,
    SweepTask,
    TouchTask,
    block_touches,
    check_designs,
    evaluate_task,
    result_columns,
)
from underact.exceptions import InputError
from underact.model.pose import Pose
from underact.typed import FloatArray

__all__ = ["DesignScore", "SearchRun", "SweepObjective", "open_search_store", "run_search",
           "search_space"]


@dataclass(frozen=True, slots=True, kw_only=True)
class DesignScore:
    """One evaluated design.

    Attributes
    ----------
    index
        Evaluation index (the store's ``design`` key; history order).
    values
        The design's parameter values (search-space order, parameter units).
    stable
        Per object (pool order): approaches stable throughout.
    errors
        Evaluations of this design whose analysis gave no answer (counted as not stable).
    score
        Mean over objects of stable / approaches (module docstring).
    """

    index: int
    values: tuple[float, ...]
    stable: tuple[int, ...]
    errors: int
    score: float


def search_space(spec: SweepSpec) -> SearchSpace:
    """The box searched: the spec's grid parameters, each over [min, max] of its definition."""
    parameters = {p.name: p for p in spec.space.parameters}
    names = tuple(a.name for a in spec.grid)
    return SearchSpace(names, np.array([parameters[n].low for n in names]),
                       np.array([parameters[n].high for n in names]))


def open_search_store(spec: SweepSpec, path: Path, *, method: str, seed: int,
                      max_evaluations: int, resume: bool,
                      options: Mapping[str, float] | None = None) -> SweepStore:
    """The store of one search (new, or resumed when inputs, method, seed, budget, options match).

    ``options``: the method's settings, as given to :func:`run_search`. The budget is part of
    the run: annealing's schedule depends on it, so another budget would ask for other designs.
    The seed is part of an annealing run only (the other methods draw no random numbers).
    Method, budget, seed and every grid value are checked before the store is created.
    """
    check_search(method, len(spec.grid), max_evaluations=max_evaluations, seed=seed,
                 options=options)
    check_designs(spec)
    inputs = _search_inputs(spec, method, seed, max_evaluations, options)
    columns = [Column(name, kind) for name, kind in result_columns(spec)]  # type: ignore[arg-type]
    return SweepStore.open(path, run_hash=inputs_hash(inputs), inputs=inputs, columns=columns,
                           resume=resume)


def _search_inputs(spec: SweepSpec, method: str, seed: int, max_evaluations: int,
                   options: Mapping[str, float] | None) -> dict[str, Any]:
    """What a search store records and hashes (:func:`open_search_store`)."""
    return {**spec.inputs(), "search": {
        "method": method, "seed": int(seed) if method == "anneal" else None,  # else unused
        "max_evaluations": int(max_evaluations),
        "options": dict(sorted((options or {}).items()))}}


class SweepObjective:
    """A search objective (:data:`~underact.design.search.Objective`) that closes and analyses.

    Call it with an (n, d) batch of designs in :func:`search_space` order; it returns the (n,)
    scores (module docstring), evaluating the batch's tasks on ``executor`` and writing their
    rows to ``store``. Designs are numbered in call order from 0 (the store's ``design`` key);
    rows already in the store are read back instead of computed. ``progress(evaluations)`` is
    called as evaluations are computed or read back, ``on_batch(scores)`` after each batch with
    the scores of every design evaluated so far.

    Attributes
    ----------
    scores
        :class:`DesignScore` of every design evaluated, in order.
    computed
        Evaluations computed (not read back from the store).
    """

    def __init__(self, spec: SweepSpec, store: SweepStore, pool: ApproachPool, *,
                 executor: Executor, max_in_flight: int | None = None,
                 progress: Callable[[int], None] | None = None,
                 on_batch: Callable[[list[DesignScore]], None] | None = None) -> None:
        self.spec, self.store, self.pool, self.executor = spec, store, pool, executor
        self.max_in_flight = max_in_flight or 4 * executor_slots(executor)
        self.progress, self.on_batch = progress, on_batch
        self.scores: list[DesignScore] = []
        self.computed = 0
        self._object_of = np.repeat(np.arange(len(pool.objects)), np.diff(pool.offsets))
        self._touches: dict[tuple[int, tuple[int, ...]], tuple[Pose | None, ...]] = {}

    def __call__(self, designs: FloatArray) -> FloatArray:
        """(n, d) designs [parameter units] → (n,) scores; their rows end up in the store."""
        first = len(self.scores)
        values = [tuple(float(v) for v in d) for d in np.atleast_2d(designs)]
        stored = [self._stored(first + i, v) for i, v in enumerate(values)]
        tasks = self._with_touches([task for i, v in enumerate(values)
                                    for task in self._tasks(first + i, v, stored[i])])
        for _, rows in stream_results(self.executor, evaluate_task, tasks,
                                      max_in_flight=self.max_in_flight):
            self.store.write(rows)
            self.computed += len(rows)
            if self.progress is not None:
                self.progress(len(rows))
        for i, v in enumerate(values):
            self.scores.append(self._score(first + i, v))
        if self.on_batch is not None:
            self.on_batch(list(self.scores))
        return np.array([s.score for s in self.scores[first:]], dtype=float)

    def _stored(self, index: int, values: tuple[float, ...]) -> set[int]:
        """The grasps of evaluation ``index`` already stored (checked to be of ``values``)."""
        rows = self.store.design_rows(index)
        width = len(values)
        for row in rows:
            if tuple(row[2:2 + width]) != values:  # a row: design, grasp, grid values, ...
                names = [a.name for a in self.spec.grid]
                raise InputError(
                    f"{self.store.path}: evaluation {index} is stored for design "
                    f"{dict(zip(names, row[2:2 + width], strict=True))}, but the search now "
                    f"asks for {dict(zip(names, values, strict=True))}; the store belongs to "
                    "another search (choose another --out)")
        if rows and self.progress is not None:
            self.progress(len(rows))
        return {int(row[1]) for row in rows}

    def _tasks(self, index: int, values: tuple[float, ...], stored: set[int],
               ) -> list[SweepTask]:
        """The blocks of design ``index`` with a row not stored (the sweep's task layout)."""
        tasks = []
        for obj, approaches in enumerate(self.pool.approaches):
            start = self.pool.offsets[obj]
            for first in range(0, len(approaches), self.spec.block):
                block = tuple(range(first, min(first + self.spec.block, len(approaches))))
                if any(start + i not in stored for i in block):
                    tasks.append(SweepTask(self.spec, (index,), (values,), obj, block))
        return tasks

    def _with_touches(self, tasks: list[SweepTask]) -> list[SweepTask]:
        """``tasks`` carrying their blocks' first touches, computed once per search (as tasks)."""
        missing = {(t.obj, t.approaches): TouchTask(self.spec, t.obj, t.approaches)
                   for t in tasks if (t.obj, t.approaches) not in self._touches}
        for block, found in stream_results(self.executor, block_touches, missing.values(),
                                           max_in_flight=self.max_in_flight):
            self._touches[block.obj, block.approaches] = found
        return [replace(t, touches=self._touches[t.obj, t.approaches]) for t in tasks]

    def _score(self, index: int, values: tuple[float, ...]) -> DesignScore:
        rows = self.store.design_rows(index)
        if len(rows) != self.pool.size:
            raise InputError(f"{self.store.path}: evaluation {index} has {len(rows)} of "
                             f"{self.pool.size} rows after its tasks ran")
        names = self.store.column_names
        verdict, stable_at = names.index("verdict"), names.index("stable_throughout")
        stable = np.zeros(len(self.pool.objects), dtype=np.int64)
        errors = 0
        for row in rows:
            stable[self._object_of[int(row[1])]] += int(row[stable_at])
            errors += row[verdict] == "error"
        counts = np.array([len(a) for a in self.pool.approaches], dtype=float)
        return DesignScore(index=index, values=values, stable=tuple(int(s) for s in stable),
                           errors=errors, score=float(np.mean(stable / counts)))


@dataclass(frozen=True, slots=True, kw_only=True)
class SearchRun:
    """What :func:`run_search` did.

    Attributes
    ----------
    result
        The search's outcome (history, best design, stop reason).
    objects
        The pool's object names (the order of :attr:`DesignScore.stable`).
    scores
        Every evaluated design's counts, in history order.
    computed
        Evaluations (design × approach) computed by this call; the rest were stored.
    seconds
        Wall time of this call.
    """

    result: SearchResult
    objects: tuple[str, ...]
    scores: tuple[DesignScore, ...]
    computed: int
    seconds: float

    @property
    def errors(self) -> int:
        """Evaluations whose analysis gave no answer, over all designs."""
        return sum(s.errors for s in self.scores)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON: the search result and each design's per-object stable counts."""
        return {"result": self.result.to_dict(), "objects": list(self.objects),
                "designs": [{"index": s.index, "values": list(s.values),
                             "stable": list(s.stable), "errors": s.errors, "score": s.score}
                            for s in self.scores],
                "errors": self.errors, "computed_now": self.computed,
                "seconds_now": round(self.seconds, 3)}


def run_search(spec: SweepSpec, store: SweepStore, pool: ApproachPool, *, executor: Executor,
               method: SearchMethod, seed: int, max_evaluations: int,
               options: Mapping[str, float] | None = None,
               progress: Callable[[int], None] | None = None,
               on_batch: Callable[[list[DesignScore]], None] | None = None) -> SearchRun:
    """Search the spec's design box (:func:`search_space`), storing every evaluation.

    ``options`` are the method's settings (:func:`~underact.design.search.search`). ``store``
    comes from :func:`open_search_store` with the same method, seed, budget and options; what
    it holds is read back, not recomputed (module docstring). ``progress`` and ``on_batch``:
    as for :class:`SweepObjective`.

    Raises
    ------
    InputError
        ``store`` records another search (spec, method, seed, budget or options): its rows
        would not be this search's.
    """
    if inputs_hash(_search_inputs(spec, method, seed, max_evaluations, options)) != store.run_hash:
        recorded = store.inputs.get("search", {})
        raise InputError(f"{store.path}: the store records another search ({recorded}); open "
                         "it with open_search_store() with the spec, method, seed, budget and "
                         "options given here")
    start = time.perf_counter()
    settings: dict[str, Any] = dict(options or {})
    objective = SweepObjective(spec, store, pool, executor=executor, progress=progress,
                               on_batch=on_batch)
    result = search(objective, search_space(spec), method=method, seed=seed,
                    max_evaluations=max_evaluations, **settings)
    return SearchRun(result=result, objects=pool.objects, scores=tuple(objective.scores),
                     computed=objective.computed, seconds=time.perf_counter() - start)
