"""A Dask worker plugin for local clusters, apart so that ``distributed`` stays optional."""

from __future__ import annotations

import logging
import signal
import threading
from typing import Any

from distributed import WorkerPlugin


class DropTaskFailures(logging.Filter):
    """Drops the worker's "Compute Failed" record: the caller re-raises that exception."""

    def filter(self, record: logging.LogRecord) -> bool:
        """False for the record of a failed task."""
        return not str(record.msg).startswith("Compute Failed")


class DropCancellations(logging.Filter):
    """Drops the warning that a task the driver cancelled "ended with CancelledError"."""

    def filter(self, record: logging.LogRecord) -> bool:
        """False for the record of a cancelled task."""
        return "ended with CancelledError" not in record.getMessage()


class DropLostScheduler(logging.Filter):
    """Drops a worker's "Failed to communicate with scheduler during heartbeat" record.

    A local cluster's scheduler lives in the driver, which is closing it when a worker's
    heartbeat finds it gone (after a Ctrl-C, the race shows about once in 40 runs); a scheduler
    that failed otherwise fails the driver itself, which reports it.
    """

    def filter(self, record: logging.LogRecord) -> bool:
        """False for the record of a failed heartbeat."""
        return not str(record.msg).startswith("Failed to communicate with scheduler")


class LocalWorkerManners(WorkerPlugin):
    """What the workers of ``open_executor(local_cluster=True)`` do differently.

    * They ignore Ctrl-C. A terminal's Ctrl-C reaches the whole process group, these workers
      included; each one hit died printing two tracebacks. The driver stops them instead, as
      it stops its local process pool.
    * They drop the "Compute Failed" record of a failed task (:class:`DropTaskFailures`), the
      warnings of the tasks the driver cancelled (:class:`DropCancellations`) and a heartbeat's
      failure while the driver closes the scheduler (:class:`DropLostScheduler`): the driver
      reports what matters of each.
    """

    idempotent = True

    def setup(self, worker: Any) -> None:
        """Ignore SIGINT (where this is the process's main thread) and add the filters once."""
        del worker
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        for name, kind in (("distributed.worker", DropTaskFailures),
                           ("distributed.worker", DropLostScheduler),
                           ("distributed.worker.state_machine", DropCancellations)):
            logger = logging.getLogger(name)
            if not any(isinstance(f, kind) for f in logger.filters):
                logger.addFilter(kind())
