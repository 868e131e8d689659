"""The design sweep's library API: grid parsing, tasks, scoring, executors, worker caches.

The CLI side (SIGKILL and resume, Dask, bad input) is in tests/cli/test_sweep_cli.py.
"""

from __future__ import annotations

import math
import random
import threading
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import underact.design.sweep as sweep_module
from underact.design.design_file import DesignParameter, DesignSpace
from underact.design.executors import open_executor
from underact.design.store import SweepStore
from underact.design.sweep import (
    ApproachPool,
    SweepSpec,
    SweepTask,
    TouchTask,
    block_touches,
    evaluate_task,
    parse_grid,
    result_columns,
    sweep_tasks,
)
from underact.design.sweep_builtin import builtin_sweep, sdm_design_space
from underact.design.sweep_run import open_sweep_store, run_sweep, score_sweep, spec_pool
from underact.exceptions import InputError

SMALL_GRID = "torque_ratio=0.2;0.6,stiffness_ratio=0.3;1.0"


def _spec(grid: str = SMALL_GRID, objects: tuple[str, ...] = ("glass", "mug"),
          approaches: int = 4, block: int = 50) -> SweepSpec:
    spec = builtin_sweep("sdm", grid=grid, approaches_per_object=approaches, objects=objects)
    return replace(spec, block=block)


def _run(spec: SweepSpec, path: Path, *, workers: int) -> list[tuple[Any, ...]]:
    """Run ``spec`` to completion into a new store at ``path``; its rows."""
    with open_sweep_store(spec, path, resume=False) as store, \
            open_executor(workers=workers) as executor:
        run = run_sweep(spec, store, executor=executor)
        assert run.computed == run.evaluations == store.count()
        return list(store.iter_rows())


# ---------------------------------------------------------------------------- parse_grid
@pytest.fixture(scope="module")
def space() -> DesignSpace:
    return sdm_design_space()


def _values(text: str, space: DesignSpace) -> list[tuple[str, tuple[float, ...]]]:
    return [(axis.name, axis.values) for axis in parse_grid(text, space)]


def test_range_includes_its_stop_without_floating_noise(space: DesignSpace) -> None:
    # 0.2 + 2 · 0.2 is 0.6000000000000001 and (1.0 − 0.2) / 0.2 is 3.9999999999999996 in
    # floating point: the parsed grid must still be the five decimal values, stop included.
    assert _values("torque_ratio=0.2:1.0:0.2", space) == [
        ("torque_ratio", (0.2, 0.4, 0.6, 0.8, 1.0))]
    assert _values("stiffness_ratio=0.1:1.0:0.1", space) == [
        ("stiffness_ratio", (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0))]
    assert _values("stiffness_ratio=0.1:0.3:0.1", space) == [("stiffness_ratio", (0.1, 0.2, 0.3))]


def test_range_stops_at_the_last_step_inside(space: DesignSpace) -> None:
    assert _values("torque_ratio=0.2:0.9:0.3", space) == [("torque_ratio", (0.2, 0.5, 0.8))]
    assert _values("torque_ratio=0.5:0.5:0.1", space) == [("torque_ratio", (0.5,))]


def test_lists_and_several_axes_in_the_given_order(space: DesignSpace) -> None:
    assert _values(" stiffness_ratio = 0.3 ; 0.7 , torque_ratio=0.2:0.6:0.2 ", space) == [
        ("stiffness_ratio", (0.3, 0.7)), ("torque_ratio", (0.2, 0.4, 0.6))]
    assert _values("torque_ratio=0.25", space) == [("torque_ratio", (0.25,))]


def test_bound_values_are_accepted(space: DesignSpace) -> None:
    assert _values("torque_ratio=0.2;1.0,stiffness_ratio=0.1;1", space) == [
        ("torque_ratio", (0.2, 1.0)), ("stiffness_ratio", (0.1, 1.0))]


def test_unknown_parameter_lists_the_parameters(space: DesignSpace) -> None:
    with pytest.raises(InputError) as caught:
        parse_grid("finger_length=0.1;0.2", space)
    message = str(caught.value)
    assert "'finger_length'" in message
    assert "stiffness_ratio" in message and "torque_ratio" in message


@pytest.mark.parametrize(("text", "bad"), [
    ("torque_ratio=0.1;0.6", "0.1"),
    ("torque_ratio=0.2:1.2:0.2", "1.2"),
    ("stiffness_ratio=0.05", "0.05"),
    ("stiffness_ratio=-0.5", "-0.5"),
])
def test_values_outside_the_bounds_are_refused(space: DesignSpace, text: str, bad: str) -> None:
    name = text.split("=")[0]
    low, high = {p.name: (p.low, p.high) for p in space.parameters}[name]
    with pytest.raises(InputError, match="outside its bounds") as caught:
        parse_grid(text, space)
    message = str(caught.value)
    assert name in message and bad in message and f"[{low}, {high}]" in message


@pytest.mark.parametrize("text", [
    "torque_ratio",  # no '='
    "torque_ratio=",  # no value
    "=0.2",  # no name
    "torque_ratio=0.2=0.4",
    "torque_ratio=a;b",
    "torque_ratio=0.2;;0.4",
    "torque_ratio=0.2:1.0",  # two range fields
    "torque_ratio=0.2:1.0:0.2:0.1",  # four
    "torque_ratio=0.2:1.0:0",  # zero step
    "torque_ratio=0.2:1.0:-0.2",  # negative step
    "torque_ratio=1.0:0.2:0.2",  # stop < start
    "torque_ratio=0.2:inf:0.2",
    "torque_ratio=nan:1.0:0.2",
    "torque_ratio=0.2:1.0:nan",
    "torque_ratio=0.2:1.0:1e-12",  # 8e11 values: refused before any is made
    "torque_ratio=0.2:1.0:1e-320",  # the value count overflows a float
    "torque_ratio=nan",
    "torque_ratio=0.2;inf",
    "2x=0.2",
])
def test_bad_syntax_is_an_input_error_naming_the_grid(space: DesignSpace, text: str) -> None:
    with pytest.raises(InputError, match=r"grid \(--grid\): "):
        parse_grid(text, space)


@pytest.mark.parametrize("text", ["", " , ", ","])
def test_an_empty_grid_is_refused(space: DesignSpace, text: str) -> None:
    with pytest.raises(InputError, match="at least one"):
        parse_grid(text, space)


def test_a_parameter_given_twice_is_refused(space: DesignSpace) -> None:
    with pytest.raises(InputError, match="once") as caught:
        parse_grid("torque_ratio=0.2,stiffness_ratio=0.5,torque_ratio=0.4", space)
    assert "torque_ratio" in str(caught.value)


@pytest.mark.parametrize("text", ["torque_ratio=0.2;0.2", "torque_ratio=0.6;0.2",
                                  "torque_ratio=0.2;0.4;0.4;0.6"])
def test_repeated_or_decreasing_values_are_refused(space: DesignSpace, text: str) -> None:
    # They used to be accepted and the whole sweep ran, then the figure refused the axis.
    with pytest.raises(InputError, match="strictly increasing"):
        parse_grid(text, space)


def test_scale_does_not_change_the_bounds_the_grid_is_checked_against() -> None:
    arm = DesignParameter(name="arm", kind="moment_arm", entries=(("t", "j"),), low=2.0,
                          high=4.0, scale=0.001)
    space = DesignSpace(parameters=(arm,), equalities=(), tendon_force=1.0, source="test")
    assert _values("arm=2:4:1", space) == [("arm", (2.0, 3.0, 4.0))]
    with pytest.raises(InputError, match="outside"):
        parse_grid("arm=0.003", space)


# ---------------------------------------------------------------------------- tasks
def test_tasks_are_the_fixed_blocks_not_all_stored_object_major() -> None:
    spec = _spec(objects=("glass", "mug"), approaches=3, block=2)
    pool = spec_pool(spec)
    assert pool.offsets == (0, 3, 6)  # blocks per design and object: approaches (0, 1), (2,)
    done = np.zeros((len(spec.designs), pool.size), dtype=bool)
    done[1, [0, 1]] = True  # design 1, glass, block (0, 1): stored, left out
    done[1, 4] = True  # design 1, mug, block (0, 1) half stored: runs whole
    done[3, :] = True  # design 3: all stored
    expected = [(obj, design, block) for obj in (0, 1) for block in ((0, 1), (2,))
                for design in range(4)
                if design != 3 and (obj, design, block) != (0, 1, (0, 1))]
    for per_task in (1, 2, 10):
        tasks = list(sweep_tasks(spec, pool, done=done, designs_per_task=per_task))
        assert [(t.obj, d, t.approaches) for t in tasks for d in t.designs] == expected
        assert all(1 <= len(t.designs) <= per_task for t in tasks)
        assert len(tasks) == sum(-(-len(designs) // per_task) for designs in (
            [0, 2], [0, 1, 2], [0, 1, 2], [0, 1, 2]))  # pending designs per (object, block)
    for task in sweep_tasks(spec, pool):
        assert task.values == tuple(tuple(spec.designs[d]) for d in task.designs)
    for bad in (0, -1, 1.5, True):
        with pytest.raises(InputError, match="designs_per_task"):
            sweep_tasks(spec, pool, designs_per_task=bad)  # type: ignore[arg-type]
        with pytest.raises(InputError, match="slots"):
            sweep_tasks(spec, pool, slots=bad)  # type: ignore[arg-type]


def test_the_tail_is_cut_finer_for_several_workers() -> None:
    spec = _spec(objects=("glass", "mug"), approaches=3, block=2)
    pool = spec_pool(spec)
    done = np.zeros((len(spec.designs), pool.size), dtype=bool)
    done[1, [0, 1]] = True
    done[3, :] = True  # pending designs per (object, block): [0, 2], [0, 1, 2] three times
    one_slot = list(sweep_tasks(spec, pool, done=done, slots=1))
    assert [len(t.designs) for t in one_slot] == [2, 3, 3, 3]
    two_slots = list(sweep_tasks(spec, pool, done=done, slots=2))
    # 11 pairs left; each task takes ≤ ceil(left / 4) within its block: 3 (block of 2 → 2),
    # ceil(9/4) = 3, ceil(6/4) = 2, ceil(4/4) = 1, then ones
    assert [len(t.designs) for t in two_slots] == [2, 3, 2, 1, 1, 1, 1]
    assert [(t.obj, t.approaches, d) for t in two_slots for d in t.designs] == [
        (t.obj, t.approaches, d) for t in one_slot for d in t.designs]
    many = list(sweep_tasks(spec, pool, done=done, designs_per_task=1, slots=64))
    assert [len(t.designs) for t in many] == [1] * 11


def test_rows_do_not_depend_on_how_designs_are_grouped_into_tasks() -> None:
    spec = _spec(block=3)
    pool = spec_pool(spec)

    def rows(per_task: int) -> list[tuple[Any, ...]]:
        found = [r for t in sweep_tasks(spec, pool, designs_per_task=per_task)
                 for r in evaluate_task(t)]
        return sorted(_as_stored(found), key=lambda r: (r[0], r[1]))

    one = rows(1)
    assert len(one) == len(spec.designs) * pool.size
    assert rows(3) == one and rows(len(spec.designs)) == one


# ---------------------------------------------------------------------------- score_sweep
# Approaches stable throughout, per object and design (4 approaches per object, 6 designs):
STABLE: dict[str, list[set[int]]] = {
    "glass": [{2}, {0, 3}, {0, 1, 2, 3}, {0, 1, 2, 3}, set(), {1, 2}],
    "mug": [{0, 1}, {3}, set(), {2}, {1, 3}, {0, 3}],
    "flask": [set()] * 6,  # never stable: its normalised column is zero, not NaN
}


def _hand_filled_rows(spec: SweepSpec, pool: ApproachPool) -> list[tuple[Any, ...]]:
    """Rows in the layout of result_columns, with the STABLE flags and a few misses/errors."""
    rows = []
    for design, values in enumerate(spec.designs.tolist()):
        for obj, name in enumerate(pool.objects):
            for index, approach in enumerate(pool.approaches[obj]):
                stable = index in STABLE[name][design]
                verdict = "stable" if stable else "unbalanced"
                if name == "flask" and design == 0:
                    verdict = "missed"
                if name == "flask" and design == 1 and index == 0:
                    verdict = "error"
                rows.append((design, pool.offsets[obj] + index, *values, name, approach.id,
                             verdict, int(stable), 0, 2, 3, 0.5, None, 10.0,
                             "boom" if verdict == "error" else None))
    return rows


def test_score_sweep_normalises_each_object_by_its_best_design(tmp_path: Path) -> None:
    spec = _spec(grid="torque_ratio=0.2;0.6,stiffness_ratio=0.3;0.6;1.0",
                 objects=("glass", "mug", "flask"), approaches=4)
    pool = spec_pool(spec)
    assert pool.objects == ("glass", "mug", "flask") and pool.offsets == (0, 4, 8, 12)
    rows = _hand_filled_rows(spec, pool)
    assert len(rows[0]) == 2 + len(result_columns(spec))
    random.Random(7).shuffle(rows)  # the store orders them; scoring must not care
    with open_sweep_store(spec, tmp_path / "r.sqlite", resume=False) as store:
        store.write(rows[:-1])
        with pytest.raises(InputError, match="71 of 72"):
            score_sweep(spec, store, pool)
        store.write(rows[-1:])
        scores = score_sweep(spec, store, pool)

    # stable counts: glass 1 2 4 4 0 2 (best 4), mug 2 1 0 1 2 2 (best 2), flask all 0
    assert scores.stable.tolist() == [[1, 2, 0], [2, 1, 0], [4, 0, 0], [4, 1, 0], [0, 2, 0],
                                      [2, 2, 0]]
    expected = np.array([[1 / 4, 2 / 2, 0], [2 / 4, 1 / 2, 0], [4 / 4, 0 / 2, 0],
                         [4 / 4, 1 / 2, 0], [0 / 4, 2 / 2, 0], [2 / 4, 2 / 2, 0]])
    np.testing.assert_allclose(scores.normalised, expected, rtol=0, atol=1e-15)
    average = [(1 / 4 + 1) / 3, (1 / 2 + 1 / 2) / 3, 1 / 3, (1 + 1 / 2) / 3, 1 / 3,
               (1 / 2 + 1) / 3]
    np.testing.assert_allclose(scores.average, average, rtol=0, atol=1e-15)
    # designs 3 (0.6, 0.3) and 5 (0.6, 1.0) tie at 1/2: the first in grid order wins
    assert scores.average[3] == scores.average[5] == pytest.approx(0.5)
    assert scores.optimum == 3
    assert scores.best == {"torque_ratio": 0.6, "stiffness_ratio": 0.3}
    assert scores.missed.sum() == 4 and scores.missed[0, 2] == 4
    assert scores.errors.sum() == 1 and scores.errors[1, 2] == 1
    summary = scores.to_dict()
    assert summary["optimum"] == {"index": 3, "torque_ratio": 0.6, "stiffness_ratio": 0.3,
                                  "average": 0.5}
    assert summary["designs"][1] == {"torque_ratio": 0.2, "stiffness_ratio": 0.6,
                                     "average": pytest.approx(1 / 3),
                                     "stable": {"glass": 2, "mug": 1, "flask": 0}}


def test_score_sweep_with_no_stable_grasp_at_all_is_zero_not_nan(tmp_path: Path) -> None:
    spec = _spec(grid="torque_ratio=0.2;0.6", objects=("glass",), approaches=2)
    pool = spec_pool(spec)
    with open_sweep_store(spec, tmp_path / "r.sqlite", resume=False) as store:
        store.write([(d, g, v, "glass", pool.approaches[0][g].id, "slip", 0, 0, 1, 2, 0.1,
                      None, 5.0, None) for d, v in enumerate((0.2, 0.6)) for g in range(2)])
        scores = score_sweep(spec, store, pool)
    assert scores.normalised.tolist() == [[0.0], [0.0]]
    assert scores.average.tolist() == [0.0, 0.0] and scores.optimum == 0


# ---------------------------------------------------------------------------- running
def test_two_local_processes_give_the_serial_rows(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    spec = _spec(block=2)  # 16 tasks
    monkeypatch.setattr(sweep_module, "_CACHE", threading.local())  # forked workers start cold
    parallel = _run(spec, tmp_path / "parallel.sqlite", workers=2)
    serial = _run(spec, tmp_path / "serial.sqlite", workers=1)
    assert len(serial) == len(spec.designs) * 2 * 4
    assert parallel == serial


def test_threads_of_one_worker_give_the_serial_rows(tmp_path: Path) -> None:
    """A Dask worker started without ``--nthreads 1`` runs tasks in threads: each thread keeps
    its own scenes and hands (they hold MuJoCo scratch data), so the rows stay the serial ones."""
    from concurrent.futures import ThreadPoolExecutor

    spec = _spec(block=2)
    with open_sweep_store(spec, tmp_path / "threads.sqlite", resume=False) as store, \
            ThreadPoolExecutor(max_workers=3) as executor:
        run_sweep(spec, store, executor=executor)
        threaded = list(store.iter_rows())
    assert threaded == _run(spec, tmp_path / "serial.sqlite", workers=1)


def _as_stored(rows: list[tuple[Any, ...]]) -> list[tuple[Any, ...]]:
    """Rows as the store gives them back (NaN is NULL), so that == compares them."""
    return [tuple(None if isinstance(v, float) and math.isnan(v) else v for v in row)
            for row in rows]


def test_a_tasks_rows_do_not_depend_on_what_its_worker_ran_before(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # Which tasks a worker runs, and in which order, depends on the executor and on where a
    # run was interrupted; the rows must not (serial = processes = Dask = resumed).
    spec = _spec(block=2)
    pool = spec_pool(spec)
    tasks = list(sweep_tasks(spec, pool, designs_per_task=2))
    assert len(tasks) == 8  # 2 objects × 2 blocks × 2 groups of the 4 designs

    def rows_in(order: list[int]) -> dict[int, list[tuple[Any, ...]]]:
        monkeypatch.setattr(sweep_module, "_CACHE", threading.local())  # a fresh worker
        return {i: _as_stored(evaluate_task(tasks[i])) for i in order}

    forward = rows_in(list(range(len(tasks))))
    for order in (list(reversed(range(len(tasks)))), [5, 7, 0, *range(len(tasks))]):
        other = rows_in(list(dict.fromkeys(order)))
        assert [i for i in forward if other[i] != forward[i]] == [], order


def test_every_design_has_the_rest_posture_of_the_base_hand() -> None:
    """Why a block's first touches are shared by its designs: the grid sets moment arms and
    stiffnesses, which leave the zero-force posture (clipped spring references) alone."""
    from underact.analysis.closing import TendonMechanism

    spec = _spec(grid="torque_ratio=0.2;1.0,stiffness_ratio=0.1;1.0")
    base = TendonMechanism(spec.hand)
    for values in spec.designs:
        variant = sweep_module._grid_variant(spec.hand, spec.space, dict(zip(
            (a.name for a in spec.grid), values.tolist(), strict=True)))
        assert not np.array_equal(variant.joint_stiffness, spec.hand.joint_stiffness)
        np.testing.assert_array_equal(TendonMechanism(variant).rest, base.rest)


def test_first_touches_run_once_per_block_and_travel_with_the_tasks(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    spec = _spec(block=2)
    carried: list[SweepTask] = []

    def recording(task: SweepTask) -> list[tuple[Any, ...]]:
        carried.append(task)
        monkeypatch.setattr(sweep_module, "_CACHE", threading.local())  # nothing kept: a
        return evaluate_task(task)  # task without touches would have to compute them

    with open_sweep_store(spec, tmp_path / "shared.sqlite", resume=False) as store, \
            open_executor(workers=1) as executor:
        run_sweep(spec, store, executor=executor, evaluate=recording, designs_per_task=2)
        shared = list(store.iter_rows())
    assert shared == _run(spec, tmp_path / "own.sqlite", workers=1)
    with open_sweep_store(spec, tmp_path / "unshared.sqlite", resume=False) as store, \
            open_executor(workers=1) as executor:
        run_sweep(spec, store, executor=executor, first_touches=None)
        assert list(store.iter_rows()) == shared
    assert len(carried) == 8  # 2 objects × 2 blocks × 2 groups
    monkeypatch.setattr(sweep_module, "_CACHE", threading.local())
    for task in carried:  # each its own block's, as a fresh worker computes them
        assert task.touches == block_touches(TouchTask(spec, task.obj, task.approaches))
    calls: list[TouchTask] = []
    monkeypatch.setattr(sweep_module, "approach_until_contact", lambda *a, **k: calls.append(a))
    evaluate_task(carried[-1])  # carried touches: no approach is run again
    assert calls == []
    bad = replace(carried[0], touches=carried[0].touches[:1])  # type: ignore[index]
    with pytest.raises(InputError, match="carries 1 first touches for 2 approaches"):
        evaluate_task(bad)


def test_by_default_four_tasks_per_worker_are_in_flight(tmp_path: Path) -> None:
    """Whatever the executor: 3 threads keep 12 tasks submitted (before, 8 for any number of
    workers, which left most of a large cluster idle), and never more."""
    import time
    from concurrent.futures import Future, ThreadPoolExecutor

    class Counting(ThreadPoolExecutor):
        def __init__(self) -> None:
            super().__init__(max_workers=3)
            self.pending: set[Future[Any]] = set()
            self.most = 0
            self.lock = threading.Lock()

        def submit(self, fn: Any, /, *args: Any, **kwargs: Any) -> Future[Any]:
            future = super().submit(fn, *args, **kwargs)
            with self.lock:
                self.pending.add(future)
                self.most = max(self.most, len(self.pending))
            future.add_done_callback(self._finished)
            return future

        def _finished(self, future: Future[Any]) -> None:
            with self.lock:
                self.pending.discard(future)

    def slow(task: SweepTask) -> list[tuple[Any, ...]]:
        time.sleep(0.02)  # the driver submits faster than the tasks end
        return evaluate_task(task)

    spec = _spec(block=1)  # 2 objects × 4 blocks × 4 designs, one design per task: 32 tasks
    executor = Counting()
    with open_sweep_store(spec, tmp_path / "s.sqlite", resume=False) as store, executor:
        run = run_sweep(spec, store, executor=executor, evaluate=slow, designs_per_task=1)
        assert run.computed == run.evaluations == store.count()
    assert executor.most == 4 * 3


def test_resume_computes_only_the_missing_blocks(tmp_path: Path) -> None:
    spec = _spec(block=2)  # grasp g is approach g % 4 of object g // 4: block g // 2
    full = _run(spec, tmp_path / "full.sqlite", workers=1)
    kept = [row for row in full if (row[0] + row[1] // 2) % 2 == 0]  # every other block
    assert 0 < len(kept) < len(full)
    with open_sweep_store(spec, tmp_path / "part.sqlite", resume=False) as store:
        store.write(kept)
    seen: list[tuple[int, int]] = []
    with open_sweep_store(spec, tmp_path / "part.sqlite", resume=True) as store, \
            open_executor(workers=1) as executor:
        run = run_sweep(spec, store, executor=executor,
                        progress=lambda done, total: seen.append((done, total)))
        rows = list(store.iter_rows())
    assert run.evaluations == len(full) and run.computed == len(full) - len(kept)
    assert rows == full
    assert seen[0] == (len(kept), len(full)) and seen[-1] == (len(full), len(full))
    with SweepStore.open_read_only(tmp_path / "part.sqlite") as store, \
            open_executor(workers=1) as executor:
        again = run_sweep(spec, store, executor=executor)  # nothing left: no write
    assert again.computed == 0


def test_a_worker_serving_two_sweeps_in_turn_gives_each_its_own_rows(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Sweeps of the same hand, objects and pool share a worker's cache (a Dask worker serves
    # sweep after sweep). Its design entries were keyed by the grid values alone, so a sweep of
    # stiffness_ratio=0.2 after one of torque_ratio=0.2 reused the torque-ratio variant.
    monkeypatch.setattr(sweep_module, "_CACHE", threading.local())
    first = _spec(grid="torque_ratio=0.2", objects=("glass",), approaches=4)
    second = _spec(grid="stiffness_ratio=0.2", objects=("glass",), approaches=4)
    assert first.pool_inputs() == second.pool_inputs()
    _run(first, tmp_path / "first.sqlite", workers=1)
    warm = _run(second, tmp_path / "warm.sqlite", workers=1)
    monkeypatch.setattr(sweep_module, "_CACHE", threading.local())
    cold = _run(second, tmp_path / "cold.sqlite", workers=1)
    assert warm == cold


def test_tasks_pause_the_collector_and_restore_it_whatever_the_threads_do() -> None:
    import gc

    paused = sweep_module._collector_paused
    assert gc.isenabled()
    inside, release = threading.Barrier(3), threading.Event()

    def task() -> None:
        with paused():
            inside.wait()
            release.wait()

    threads = [threading.Thread(target=task) for _ in range(2)]
    for thread in threads:
        thread.start()
    inside.wait()
    assert not gc.isenabled()  # both tasks running
    release.set()
    for thread in threads:
        thread.join()
    assert gc.isenabled()
    with pytest.raises(RuntimeError), paused():
        raise RuntimeError
    assert gc.isenabled()
    gc.disable()
    try:
        with paused():
            pass
        assert not gc.isenabled()  # a collector the caller turned off stays off
    finally:
        gc.enable()


@pytest.mark.parametrize(("field", "value", "message"), [
    ("approaches_per_object", 0, "approaches per object must be 1 to"),
    ("approaches_per_object", 200_001, "approaches per object must be 1 to 200000"),
    ("rolls", 0, "rolls per face-grid point must be 1 to 360"),
    ("rolls", 361, "rolls per face-grid point must be 1 to 360"),
])
def test_a_sweep_too_large_to_be_meant_is_refused(field: str, value: int, message: str) -> None:
    """An approach file's 100 000 rolls used to hang the pool for minutes before anything."""
    with pytest.raises(InputError, match=message):
        replace(_spec(), **{field: value})


def test_an_approach_file_names_its_field_when_out_of_range(tmp_path: Path) -> None:
    import json

    from underact.design.approach_file import load_approach_file

    path = tmp_path / "approaches.json"
    for field, value in (("rolls", 361), ("per_object", 200_001)):
        path.write_text(json.dumps({"version": 1, "objects": [{"source": "glass"}],
                                    field: value}))
        with pytest.raises(InputError, match=rf"approaches.json: {field}: must be 1 to"):
            load_approach_file(path)
