"""A real Dask cluster for tests: one ``dask scheduler`` and N ``dask worker`` subprocesses.

Everything runs on 127.0.0.1 with the interpreter running the tests (``sys.executable -m
distributed.cli.dask_scheduler`` / ``dask_worker``), without dashboards. Each worker is started
with ``--nworkers 1 --nthreads 1 --name w<i>`` (a nanny and its worker process) and with
``PYTHONPATH`` extended by every entry of this process's ``sys.path`` outside the interpreter's
own prefix, so task functions defined in test modules (and ``tests.*`` helpers) import on the
workers.

Each process is the leader of its own process group; teardown SIGKILLs every group, so nothing
is left running even when the test fails or a worker hangs. As a backstop for a test process that
is itself killed, workers exit once the scheduler has been gone ``--death-timeout`` seconds and
the scheduler exits after ``--idle-timeout`` seconds without work.

Use it as a context manager::

    from tests.dask_cluster import dask_cluster

    with dask_cluster(n_workers=2) as cluster:
        address, kill_worker = cluster        # or cluster.address, cluster.kill_worker
        ...                                   # distributed.Client(address), --scheduler address
        kill_worker(0)                        # SIGKILL worker "w0" (nanny and worker process)

or through the fixture :func:`real_dask_cluster` (function scope), imported into a test module
or a conftest (``from tests.dask_cluster import real_dask_cluster``); for a wider scope wrap
:func:`dask_cluster` in your own fixture.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import NamedTuple

import pytest

__all__ = ["DaskCluster", "dask_cluster", "real_dask_cluster"]


class DaskCluster(NamedTuple):
    """What :func:`dask_cluster` yields."""

    address: str
    """The scheduler's address, ``tcp://127.0.0.1:<port>``."""
    kill_worker: Callable[[int], None]
    """``kill_worker(i)`` SIGKILLs worker ``w<i>`` (its nanny too, so it is not restarted)."""


@contextmanager
def dask_cluster(n_workers: int = 2, *, startup_timeout: float = 60.0,
                 idle_timeout: float = 900.0) -> Iterator[DaskCluster]:
    """Start a scheduler and ``n_workers`` workers; wait until all are registered.

    Parameters
    ----------
    n_workers
        Worker processes (one thread each), named ``w0``, ``w1``, ...
    startup_timeout
        [s] for the scheduler file to appear and the workers to register; past it a
        ``RuntimeError`` carries the tail of the process logs.
    idle_timeout
        [s] the scheduler shuts itself down after this long without work (a backstop only).
    """
    processes: list[subprocess.Popen[bytes]] = []
    with tempfile.TemporaryDirectory(prefix="underact-dask-") as tmp:
        root = Path(tmp)
        try:
            scheduler_file = root / "scheduler.json"
            processes.append(_spawn(root / "scheduler.log", [
                "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
                "--scheduler-file", str(scheduler_file), "--no-dashboard",
                "--dashboard-address", "127.0.0.1:0",
                "--idle-timeout", f"{idle_timeout:g}s"]))
            deadline = time.monotonic() + startup_timeout
            address = _wait_for_address(scheduler_file, processes[0], root, deadline)
            workers = [_spawn(root / f"w{i}.log", [
                "distributed.cli.dask_worker", address, "--nworkers", "1", "--nthreads", "1",
                "--host", "127.0.0.1", "--no-dashboard", "--dashboard-address",
                "127.0.0.1:0", "--name", f"w{i}",
                "--local-directory", str(root / f"w{i}"), "--death-timeout", "60s"])
                for i in range(n_workers)]
            processes.extend(workers)
            _wait_for_workers(address, n_workers, root, deadline)

            def kill_worker(index: int) -> None:
                _kill_group(workers[index])

            yield DaskCluster(address, kill_worker)
        finally:
            for process in reversed(processes):
                _kill_group(process)


@pytest.fixture
def real_dask_cluster() -> Iterator[DaskCluster]:
    """A fresh two-worker :func:`dask_cluster` for one test."""
    with dask_cluster(n_workers=2) as cluster:
        yield cluster


def _spawn(log: Path, argv: list[str]) -> subprocess.Popen[bytes]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(_import_path()))
    with log.open("wb") as handle:  # the child keeps its own descriptor
        return subprocess.Popen([sys.executable, "-m", *argv], stdout=handle,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                                start_new_session=True)


def _import_path() -> list[str]:
    """This process's import path outside the interpreter (test folders, the repository)."""
    prefixes = {str(Path(p).resolve()) for p in (sys.prefix, sys.base_prefix, sys.exec_prefix)}
    entries = [str(Path(p or os.getcwd()).resolve()) for p in sys.path]
    extra = [p for p in entries if not any(p.startswith(prefix) for prefix in prefixes)]
    inherited = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    return list(dict.fromkeys(extra + inherited))


def _kill_group(process: subprocess.Popen[bytes]) -> None:
    try:
        os.killpg(process.pid, signal.SIGKILL)  # the group outlives a leader that exited
    except ProcessLookupError:
        pass
    process.wait(timeout=30)


def _wait_for_address(scheduler_file: Path, scheduler: subprocess.Popen[bytes], root: Path,
                      deadline: float) -> str:
    while time.monotonic() < deadline:
        if scheduler.poll() is not None:
            raise RuntimeError(f"dask scheduler exited with {scheduler.returncode}\n{_logs(root)}")
        try:
            return str(json.loads(scheduler_file.read_text())["address"])
        except (OSError, ValueError, KeyError):  # not written yet, or half written
            time.sleep(0.05)
    raise RuntimeError(f"dask scheduler did not start in time\n{_logs(root)}")


def _wait_for_workers(address: str, n_workers: int, root: Path, deadline: float) -> None:
    import distributed

    try:
        with distributed.Client(address, timeout=max(deadline - time.monotonic(), 1.0),
                                set_as_default=False) as client:
            client.wait_for_workers(n_workers, timeout=max(deadline - time.monotonic(), 1.0))
    except (OSError, TimeoutError) as err:
        raise RuntimeError(f"{n_workers} dask workers did not register in time ({err})\n"
                           f"{_logs(root)}") from err


def _logs(root: Path, tail: int = 3000) -> str:
    return "\n".join(f"--- {log.name}\n{log.read_text(errors='replace')[-tail:]}"
                     for log in sorted(root.glob("*.log")))
