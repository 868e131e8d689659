"""A Dask worker plugin for local clusters, apart so that ``distributed`` stays optional."""

from __future__ import annotations

import logging
from typing import Any

from distributed import WorkerPlugin


class DropTaskFailures(logging.Filter):
    """Drops the worker's "Compute Failed" record: the caller re-raises that exception."""

    def filter(self, record: logging.LogRecord) -> bool:
        """False for the record of a failed task."""
        return not str(record.msg).startswith("Compute Failed")


class QuietTaskFailures(WorkerPlugin):
    """Installs :class:`DropTaskFailures` on the worker's ``distributed.worker`` logger."""

    idempotent = True

    def setup(self, worker: Any) -> None:
        """Add the filter once."""
        del worker
        logger = logging.getLogger("distributed.worker")
        if not any(isinstance(f, DropTaskFailures) for f in logger.filters):
            logger.addFilter(DropTaskFailures())
