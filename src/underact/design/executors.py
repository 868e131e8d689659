"""Where sweep tasks run: in this process, in local processes, or on a Dask cluster.

:func:`open_executor` yields a ``concurrent.futures.Executor`` and closes it (and any cluster it
started) on exit; :func:`stream_results` feeds it an iterable of tasks with a bounded number in
flight and yields ``(task, result)`` pairs as they complete::

    with open_executor(workers=8) as executor:
        for task, row in stream_results(executor, evaluate, tasks, max_in_flight=32):
            ...

Task functions and tasks must pickle (module-level functions; plain data). With Dask the
workers import the function's module, so it must be importable there.

When a Dask worker dies (killed, out of memory), the scheduler reschedules the tasks it held on
the other workers; the future of :meth:`distributed.Client.get_executor` stays pending
meanwhile and completes normally, so no task is lost (tests/design/test_executors.py checks
this with a real scheduler). A task that kills several workers in turn fails with
``distributed.KilledWorker`` (Dask's ``distributed.scheduler.allowed-failures``, default 3).

A task's exception reaches the caller once, re-raised by :func:`stream_results`; the workers of a
local Dask cluster, whose logs share the caller's terminal, do not also log it ("Compute
Failed"). Workers of a scheduler you started log as you configured them.
"""

from __future__ import annotations

import os
import queue
import signal
import threading
import time
from collections.abc import Callable, Generator, Iterable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor
from contextlib import contextmanager
from typing import Any, ParamSpec, TypeVar

from underact.exceptions import InputError, MissingDependency

__all__ = ["SerialExecutor", "describe_executor", "executor_slots", "local_processes",
           "open_executor", "process_pool", "stream_results"]

P = ParamSpec("P")
R = TypeVar("R")
T = TypeVar("T")

_CLOSE_TIMEOUT = 10.0  # [s] for closing a Dask client or local cluster
_ORPHAN_POLL = 1.0  # [s] how often a local worker checks that its driver is still alive
_TASK_REPR = 200  # characters of a task's repr in an error note


class SerialExecutor(Executor):
    """Runs each task in this process, at submit: deterministic and easy to debug.

    ``submit`` returns a future that is already done (with the result, or with the exception the
    task raised).
    """

    def __init__(self) -> None:
        self._shutdown = False

    def submit(self, fn: Callable[P, R], /, *args: P.args, **kwargs: P.kwargs) -> Future[R]:
        """Run ``fn(*args, **kwargs)`` now and return its finished future."""
        if self._shutdown:
            raise RuntimeError("cannot schedule new futures after shutdown")
        future: Future[R] = Future()
        future.set_running_or_notify_cancel()
        try:
            result = fn(*args, **kwargs)
        except Exception as exc:  # delivered through the future, as other executors do
            future.set_exception(exc)
        else:
            future.set_result(result)
        return future

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Refuse further tasks (nothing is ever pending)."""
        self._shutdown = True


@contextmanager
def open_executor(*, workers: int = 1, scheduler: str | None = None,
                  local_cluster: bool = False, timeout: float = 10.0) -> Iterator[Executor]:
    """An executor for the sweep, closed with everything it started on exit.

    Parameters
    ----------
    workers
        ≥ 1. Local processes (1: :class:`SerialExecutor`, in this process), or the workers of
        the local Dask cluster. Ignored with ``scheduler``.
    scheduler
        Address of a running Dask scheduler (``tcp://host:8786``): its client's executor.
    local_cluster
        Start a Dask ``LocalCluster`` of ``workers`` single-threaded worker processes.
    timeout
        [s] > 0, how long to try to reach ``scheduler``.

    Yields
    ------
    concurrent.futures.Executor
        On a normal exit it waits for submitted tasks; on an exception (KeyboardInterrupt
        included) it cancels pending tasks and stops the local worker processes without waiting
        for running ones.

    Raises
    ------
    InputError
        Bad arguments, or the scheduler cannot be reached within ``timeout`` (the message names
        the address).
    MissingDependency
        Dask is requested but ``distributed`` is not installed (``pip install 'underact[dask]'``).
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError(f"workers must be an integer ≥ 1, got {workers!r}")
    if scheduler is not None and local_cluster:
        raise InputError("give either a scheduler address or local_cluster, not both")
    if not timeout > 0:
        raise InputError(f"timeout must be > 0 [s], got {timeout!r}")
    if scheduler is not None or local_cluster:
        with _dask_executor(workers=workers, scheduler=scheduler, timeout=timeout) as executor:
            yield executor
    elif workers == 1:
        serial = SerialExecutor()
        try:
            yield serial
        finally:
            serial.shutdown()
    else:
        with local_processes(workers) as pool:
            yield pool


def process_pool(workers: int) -> ProcessPoolExecutor:
    """``workers`` local worker processes that leave Ctrl-C to the driver and end with it.

    * A terminal's Ctrl-C reaches the whole process group; a worker hit while idle would die and
      print a traceback, and one hit in a task would send a KeyboardInterrupt back as its
      result. The workers ignore it; the driver stops them.
    * A driver killed on its own (``kill PID``, SIGKILL, the out-of-memory killer) cannot stop
      them: each worker checks every second that the driver is still there, and exits when it
      is not, so no orphan keeps computing (or holding files open). POSIX only.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError(f"workers must be an integer ≥ 1, got {workers!r}")
    return ProcessPoolExecutor(max_workers=workers, initializer=_start_worker,
                               initargs=(os.getpid(),))


def _start_worker(driver: int) -> None:
    """Worker initializer (:func:`process_pool`): ignore Ctrl-C, exit when ``driver`` dies.

    The parent of a worker is the driver (``fork``, ``spawn``) or a fork server (Python 3.14's
    default on Linux), so the check watches both: the parent it started with, and the driver.
    On Windows (no reparenting, and ``os.kill`` terminates) there is no such check.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if os.name == "posix":
        threading.Thread(target=_exit_when_orphaned, args=(driver, os.getppid()),
                         name="underact-orphan-check", daemon=True).start()


def _exit_when_orphaned(driver: int, parent: int) -> None:
    while os.getppid() == parent and _alive(driver):
        time.sleep(_ORPHAN_POLL)
    os._exit(70)  # EX_SOFTWARE: the driver is gone, nobody will read this worker's results


def _alive(pid: int) -> bool:
    """Whether process ``pid`` exists (POSIX: signal 0 only checks)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, as another user's process
        return True
    return True


@contextmanager
def local_processes(workers: int) -> Iterator[ProcessPoolExecutor]:
    """:func:`process_pool`, shut down on exit (at once on an exception).

    On a normal exit it waits for the tasks; on an exception (a Ctrl-C included) it cancels
    them and stops the workers without waiting for the running ones.
    """
    pool = process_pool(workers)
    clean = False
    try:
        yield pool
        clean = True
    finally:
        if clean:
            pool.shutdown(wait=True)
        else:
            _abort_pool(pool)


def _abort_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel pending tasks and stop the worker processes (running tasks cannot be cancelled).

    Then wait for the pool's manager thread to end: it closes its wake-up pipe as it goes, and
    at interpreter exit CPython (3.11) writes to that pipe unguarded, so an exit racing the
    close printed ``OSError: [Errno 9] Bad file descriptor`` after a Ctrl-C.
    """
    processes = list((getattr(pool, "_processes", None) or {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    deadline = time.monotonic() + _CLOSE_TIMEOUT
    for process in processes:
        process.join(timeout=max(0.0, deadline - time.monotonic()))
        while process.is_alive() and time.monotonic() < deadline:
            time.sleep(0.01)  # the pool's manager thread may have reaped it first: let it
            # record the exit status (until then the process only looks alive)
    if manager is not None:
        manager.join(timeout=max(0.0, deadline - time.monotonic()))


@contextmanager
def _dask_executor(*, workers: int, scheduler: str | None,
                   timeout: float) -> Iterator[Executor]:
    distributed = _import_distributed()
    cluster = None
    try:
        if scheduler is None:
            cluster = distributed.LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                scheduler_kwargs={"dashboard_address": ":0"})  # its HTTP server: any free port
        client = _connect(distributed, scheduler, cluster, timeout)
        try:
            if cluster is not None:
                from underact.design._dask_plugin import LocalWorkerManners
                client.register_plugin(LocalWorkerManners(), name="underact-local-workers")
            executor: Executor = client.get_executor(pure=False)
            clean = False
            try:
                yield executor
                clean = True
            finally:
                executor.shutdown(wait=clean)  # wait=False cancels what is still pending
        finally:
            client.close(timeout=_CLOSE_TIMEOUT)
    finally:
        if cluster is not None:
            cluster.close(timeout=_CLOSE_TIMEOUT)


def _connect(distributed: Any, scheduler: str | None, cluster: Any, timeout: float) -> Any:
    if cluster is not None:
        return distributed.Client(cluster, set_as_default=False)
    _check_address(distributed, scheduler)
    try:
        return distributed.Client(scheduler, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as err:
        raise InputError(f"cannot reach the Dask scheduler at {scheduler!r} within {timeout:g} s"
                         f" ({type(err).__name__}: {err}); is `dask scheduler` running there? "
                         "Check --scheduler") from err


def _check_address(distributed: Any, scheduler: str | None) -> None:
    """Refuse a malformed TCP/TLS address before a Client (whose failed start is slow) exists."""
    if not isinstance(scheduler, str):
        raise InputError(f"the scheduler address must be a string, got {scheduler!r}")
    protocol, _ = distributed.comm.parse_address(scheduler)
    if protocol not in ("tcp", "tls"):
        return
    try:
        distributed.comm.get_address_host_port(scheduler)
    except ValueError as err:
        raise InputError(f"{scheduler!r} is not a Dask scheduler address ({err}); expected "
                         "tcp://HOST:PORT, e.g. tcp://127.0.0.1:8786") from err


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError as err:
        raise MissingDependency("running on Dask needs distributed: "
                                "pip install 'underact[dask]'") from err
    return distributed


def stream_results(executor: Executor, fn: Callable[[T], R], tasks: Iterable[T], *,
                   max_in_flight: int) -> Generator[tuple[T, R], None, None]:
    """Run ``fn(task)`` for every task; yield ``(task, result)`` in completion order.

    At most ``max_in_flight`` tasks are submitted and not yet yielded at any time, and ``tasks``
    is consumed lazily, so memory stays flat for any number of tasks. With
    :class:`SerialExecutor` the order is the task order and each result is yielded as soon as
    its task ends (one in flight: running ahead would only delay the results).

    Parameters
    ----------
    max_in_flight
        ≥ 1; a few times the number of workers keeps them busy.

    Raises
    ------
    InputError
        ``max_in_flight`` < 1 (raised at the call, before any task runs).
    Exception
        Whatever a task raised, re-raised unchanged (same type) with a note naming the task,
        after the pending tasks are cancelled. Pending tasks are also cancelled when the
        consumer stops early (``close()`` of the iterator, KeyboardInterrupt).
    """
    if isinstance(max_in_flight, bool) or not isinstance(max_in_flight, int) or max_in_flight < 1:
        raise InputError(f"max_in_flight must be an integer ≥ 1, got {max_in_flight!r}")
    if isinstance(executor, SerialExecutor):
        max_in_flight = 1
    return _stream(executor, fn, iter(tasks), max_in_flight)


def _stream(executor: Executor, fn: Callable[[T], R], tasks: Iterator[T],
            max_in_flight: int) -> Generator[tuple[T, R], None, None]:
    finished: queue.SimpleQueue[Future[R]] = queue.SimpleQueue()
    pending: dict[Future[R], T] = {}
    exhausted = False
    try:
        while True:
            while not exhausted and len(pending) < max_in_flight:
                try:
                    task = next(tasks)
                except StopIteration:
                    exhausted = True
                    break
                future = executor.submit(fn, task)
                pending[future] = task
                future.add_done_callback(finished.put)
            if not pending:
                return
            future = finished.get()  # O(1) per task, whatever max_in_flight is
            task = pending.pop(future)
            try:
                result = future.result()
            except Exception as exc:
                exc.add_note(f"raised by the task {_short_repr(task)}")
                raise
            yield task, result
    finally:
        for future in pending:
            future.cancel()


def _short_repr(task: object) -> str:
    text = repr(task)
    return text if len(text) <= _TASK_REPR else text[:_TASK_REPR] + "…"


def describe_executor(executor: Executor) -> str:
    """One line for logs: ``"serial"``, ``"4 local processes"``, ``"dask tcp://… (N workers)"``."""
    if isinstance(executor, SerialExecutor):
        return "serial"
    if isinstance(executor, ProcessPoolExecutor):
        return _count(getattr(executor, "_max_workers", 0), "local process", "local processes")
    if isinstance(executor, ThreadPoolExecutor):
        return _count(getattr(executor, "_max_workers", 0), "local thread", "local threads")
    client = getattr(executor, "_client", None)  # distributed's ClientExecutor
    if client is not None and type(executor).__name__ == "ClientExecutor":
        where = "local cluster " if client.cluster is not None else ""
        workers = _count(len(client.nthreads()), "worker", "workers")
        return f"dask {where}{client.scheduler.address} ({workers})"
    return type(executor).__name__


def executor_slots(executor: Executor) -> int:
    """How many tasks the executor runs at once (1 when it cannot tell)."""
    if isinstance(executor, ProcessPoolExecutor | ThreadPoolExecutor):
        return max(1, int(getattr(executor, "_max_workers", 1)))
    client = getattr(executor, "_client", None)
    if client is not None and type(executor).__name__ == "ClientExecutor":
        return max(1, int(sum(client.nthreads().values())))
    return 1


def _count(count: int, one: str, many: str) -> str:
    return f"{count} {one if count == 1 else many}"
