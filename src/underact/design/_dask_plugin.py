"""A Dask worker plugin for local clusters, apart so that ``distributed`` stays optional."""

from __future__ import annotations

import logging
import signal
import threading
from typing import Any

from distributed import WorkerPlugin

_DROPPED = {
    # a failed task: the driver re-raises its exception
    "distributed.worker": ("Compute Failed",
                           # the driver closing the scheduler while a heartbeat is out (after
                           # a Ctrl-C, about once in 40 runs); a scheduler that failed
                           # otherwise fails the driver itself, which reports it
                           "Failed to communicate with scheduler"),
    # a task the driver cancelled
    "distributed.worker.state_machine": ("ended with CancelledError",),
}
"""Logger → fragments of the records the workers of a local cluster drop."""


class DropRecords(logging.Filter):
    """Drops the records whose message contains one of ``fragments``."""

    def __init__(self, fragments: tuple[str, ...]) -> None:
        super().__init__()
        self.fragments = fragments

    def filter(self, record: logging.LogRecord) -> bool:
        """False for a record to drop."""
        message = record.getMessage()
        return not any(fragment in message for fragment in self.fragments)


class LocalWorkerManners(WorkerPlugin):
    """What the workers of ``open_executor(local_cluster=True)`` do differently.

    * They ignore Ctrl-C. A terminal's Ctrl-C reaches the whole process group, these workers
      included; each one hit died printing two tracebacks. The driver stops them instead, as
      it stops its local process pool.
    * They drop the log records of :data:`_DROPPED`: what the driver reports itself, or the
      noise of its own shutdown.
    """

    idempotent = True

    def setup(self, worker: Any) -> None:
        """Ignore SIGINT (where this is the process's main thread) and add the filters once."""
        del worker
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        for name, fragments in _DROPPED.items():
            logger = logging.getLogger(name)
            if not any(isinstance(f, DropRecords) for f in logger.filters):
                logger.addFilter(DropRecords(fragments))
