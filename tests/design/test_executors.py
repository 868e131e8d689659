from __future__ import annotations

import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest
from tests.dask_cluster import DaskCluster, dask_cluster

from underact.design.executors import (
    SerialExecutor,
    describe_executor,
    open_executor,
    stream_results,
)
from underact.exceptions import InputError, MissingDependency

# Task functions live at module level: process pools and Dask workers import this module (the
# Dask workers of tests.dask_cluster get this folder on their PYTHONPATH).


def cpu_task(n: int) -> int:
    """Deterministic CPU work."""
    total = 0
    for i in range(5000 + 10 * n):
        total = (total * 31 + i * n + 7) % 1_000_003
    return total


def failing_task(n: int) -> int:
    if n == 7:
        raise ValueError(f"bad input {n}")
    if n > 7:  # the failure's report (a formatted traceback) must not be outrun by tiny tasks
        time.sleep(0.005)
    return n


def marked_task(task: tuple[int, str]) -> tuple[int, str]:
    """Leave a marker ``<n>.<worker name>`` when starting, run 0.4 s, return (n², worker)."""
    import distributed

    n, folder = task
    name = str(distributed.get_worker().name)
    Path(folder, f"{n}.{name}").touch()
    time.sleep(0.4)
    return n * n, name


TASKS = list(range(40))
EXPECTED = {n: cpu_task(n) for n in TASKS}


@pytest.fixture(scope="module")
def cluster() -> Iterator[DaskCluster]:
    with dask_cluster(n_workers=2) as running:
        yield running


class Counted:
    """An iterable of tasks that records how many were drawn."""

    def __init__(self, tasks: list[int]) -> None:
        self.tasks = tasks
        self.drawn = 0

    def __iter__(self) -> Iterator[int]:
        for task in self.tasks:
            self.drawn += 1
            yield task


def test_serial_executor_runs_in_task_order() -> None:
    with open_executor() as executor:
        assert isinstance(executor, SerialExecutor)
        assert describe_executor(executor) == "serial"
        pairs = list(stream_results(executor, cpu_task, TASKS, max_in_flight=3))
    assert pairs == list(EXPECTED.items())
    with pytest.raises(RuntimeError, match="shutdown"):
        executor.submit(cpu_task, 1)


def test_process_pool_gives_the_same_results() -> None:
    with open_executor(workers=2) as executor:
        assert describe_executor(executor) == "2 local processes"
        pairs = list(stream_results(executor, cpu_task, TASKS, max_in_flight=4))
    assert len(pairs) == len(TASKS) and dict(pairs) == EXPECTED


def test_real_scheduler_gives_the_same_results(cluster: DaskCluster) -> None:
    with open_executor(scheduler=cluster.address) as executor:
        assert describe_executor(executor) == f"dask {cluster.address} (2 workers)"
        pairs = list(stream_results(executor, cpu_task, TASKS, max_in_flight=4))
        assert len(pairs) == len(TASKS) and dict(pairs) == EXPECTED
        with pytest.raises(ValueError, match="bad input 7") as info:
            list(stream_results(executor, failing_task, range(20), max_in_flight=4))
    assert "raised by the task 7" in info.value.__notes__


@pytest.mark.slow
def test_local_cluster_gives_the_same_results() -> None:
    with open_executor(workers=2, local_cluster=True) as executor:
        assert describe_executor(executor).startswith("dask local cluster tcp://127.0.0.1:")
        assert describe_executor(executor).endswith("(2 workers)")
        pairs = list(stream_results(executor, cpu_task, TASKS, max_in_flight=4))
    assert len(pairs) == len(TASKS) and dict(pairs) == EXPECTED


@pytest.mark.slow
def test_killed_worker_loses_no_task(tmp_path: Path) -> None:
    tasks = [(n, str(tmp_path)) for n in range(12)]
    seen: list[tuple[int, int, str]] = []
    with dask_cluster(n_workers=2) as running, open_executor(scheduler=running.address) as ex:
        killed = False
        for (n, _), (square, worker) in stream_results(ex, marked_task, tasks, max_in_flight=6):
            seen.append((n, square, worker))
            if not killed and worker == "w0":
                time.sleep(0.1)  # w0 is 0.1 s into its next task
                running.kill_worker(0)
                killed = True
        assert describe_executor(ex).endswith("(1 worker)")
    assert sorted(n for n, _, _ in seen) == list(range(12))  # every task exactly once
    assert all(square == n * n for n, square, _ in seen)
    finished_on = {n: worker for n, _, worker in seen}
    started_on_w0 = {int(p.name.split(".")[0]) for p in tmp_path.glob("*.w0")}
    rerun = {n for n in started_on_w0 if finished_on[n] == "w1"}
    assert rerun, "the task running on w0 when it was killed was not rescheduled on w1"
    assert all((tmp_path / f"{n}.w1").exists() for n in rerun)


def _thread_pool() -> Executor:
    return ThreadPoolExecutor(max_workers=8)


def _serial() -> Executor:
    return SerialExecutor()


@pytest.mark.parametrize("make", [_serial, _thread_pool], ids=["serial", "threads"])
def test_tasks_are_drawn_lazily(make: Callable[[], Executor]) -> None:
    tasks = Counted(list(range(100)))
    with make() as executor:
        for yielded, _ in enumerate(stream_results(executor, cpu_task, tasks, max_in_flight=5),
                                    start=1):
            assert tasks.drawn - yielded <= 4  # in flight after this one was yielded
    assert tasks.drawn == 100


def test_in_flight_is_bounded() -> None:
    lock, running, peak = threading.Lock(), [0], [0]

    def task(n: int) -> int:
        with lock:
            running[0] += 1
            peak[0] = max(peak[0], running[0])
        time.sleep(0.01)
        with lock:
            running[0] -= 1
        return n

    with ThreadPoolExecutor(max_workers=8) as executor:
        assert describe_executor(executor) == "8 local threads"
        results = sorted(r for _, r in stream_results(executor, task, range(60), max_in_flight=3))
    assert results == list(range(60))
    assert peak[0] == 3


@pytest.mark.parametrize("workers", [1, 2], ids=["serial", "processes"])
def test_task_exception_propagates_naming_the_task(workers: int) -> None:
    tasks = Counted(list(range(1000)))
    yielded = 0
    with open_executor(workers=workers) as executor:
        with pytest.raises(ValueError, match="bad input 7") as info:
            for _ in stream_results(executor, failing_task, tasks, max_in_flight=4):
                yielded += 1
    assert "raised by the task 7" in info.value.__notes__
    assert tasks.drawn <= yielded + 4 < 100  # the rest were never submitted
    if workers == 1:
        assert yielded == 7


@pytest.mark.slow
def test_local_cluster_reports_a_task_failure_once(capfd: pytest.CaptureFixture[str]) -> None:
    """The re-raised exception is the report: the local workers do not also log a traceback."""
    with open_executor(workers=2, local_cluster=True) as executor:
        with pytest.raises(ValueError, match="bad input 7") as info:
            list(stream_results(executor, failing_task, range(10), max_in_flight=4))
    assert "raised by the task 7" in info.value.__notes__
    stderr = capfd.readouterr().err
    assert "Compute Failed" not in stderr and "bad input" not in stderr


def test_stopping_early_cancels_pending_tasks() -> None:
    submitted: list[Future[Any]] = []

    class Recording(ThreadPoolExecutor):
        def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
            future = super().submit(fn, *args, **kwargs)
            submitted.append(future)
            return future

    with Recording(max_workers=1) as executor:
        stream = stream_results(executor, time.sleep, [0.05] * 20, max_in_flight=6)
        next(stream)
        stream.close()
    assert len(submitted) == 6 and sum(f.cancelled() for f in submitted) >= 4


def test_keyboard_interrupt_stops_running_processes_without_waiting() -> None:
    """And winds the pool down before it returns: its manager thread has ended (when it was
    still closing its wake-up pipe at interpreter exit, CPython printed "Bad file descriptor")."""
    start = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        with open_executor(workers=2) as executor:
            futures = [executor.submit(time.sleep, 60) for _ in range(4)]
            time.sleep(0.5)  # let two of them start
            processes = list(executor._processes.values())  # type: ignore[attr-defined]
            manager = executor._executor_manager_thread  # type: ignore[attr-defined]
            raise KeyboardInterrupt
    assert time.monotonic() - start < 10
    assert not manager.is_alive()
    assert all(f.done() for f in futures)
    assert not any(p.is_alive() for p in processes)


def test_unreachable_scheduler_fails_fast_naming_the_address() -> None:
    with socket.socket() as probe:  # a port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    start = time.monotonic()
    with pytest.raises(InputError, match="cannot reach the Dask scheduler") as info:
        with open_executor(scheduler=address, timeout=2):
            pass
    assert time.monotonic() - start < 6
    assert address in str(info.value)


def test_malformed_scheduler_address() -> None:
    with pytest.raises(InputError, match="not a Dask scheduler address"):
        with open_executor(scheduler="tcp://localhost"):
            pass


def test_missing_distributed_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)
    for kwargs in ({"scheduler": "tcp://127.0.0.1:8786"}, {"local_cluster": True}):
        with pytest.raises(MissingDependency, match=r"pip install 'underact\[dask\]'"):
            with open_executor(**kwargs):
                pass


def test_bad_arguments() -> None:
    with pytest.raises(InputError, match="workers"):
        with open_executor(workers=0):
            pass
    with pytest.raises(InputError, match="not both"):
        with open_executor(scheduler="tcp://127.0.0.1:8786", local_cluster=True):
            pass
    with pytest.raises(InputError, match="max_in_flight"):
        stream_results(SerialExecutor(), cpu_task, [1], max_in_flight=0)


def test_serial_stream_yields_each_result_before_running_the_next_task() -> None:
    ran: list[int] = []

    def task(n: int) -> int:
        ran.append(n)
        return n * n

    with open_executor(workers=1) as executor:
        assert isinstance(executor, SerialExecutor)
        yielded = []
        for n, square in stream_results(executor, task, range(5), max_in_flight=4):
            assert ran == list(range(n + 1)) and square == n * n  # nothing ran ahead
            yielded.append(n)
    assert yielded == ran == list(range(5))


@pytest.mark.parametrize("method", ["fork", "forkserver", "spawn"])
def test_local_workers_live_under_every_start_method(method: str) -> None:
    """A fork server is the workers' parent (Python 3.14's default on Linux): the orphan
    check must still see a live driver, past a few of its one-second polls."""
    import multiprocessing
    import os
    from concurrent.futures import ProcessPoolExecutor

    from underact.design import executors

    if method not in multiprocessing.get_all_start_methods():
        pytest.skip(f"no {method} here")
    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context(method),
                             initializer=executors._start_worker,
                             initargs=(os.getpid(),)) as pool:
        assert pool.submit(time.sleep, 2.5).result(timeout=60) is None
        assert pool.submit(os.getpid).result(timeout=60) > 0
