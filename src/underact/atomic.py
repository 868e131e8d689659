"""Atomic file writes: a reader (or a crash) sees the old file or the new one, never half."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

from underact.exceptions import InputError

__all__ = ["write_json_atomic", "write_text_atomic"]


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write to a temporary file in the same folder, fsync, then rename over ``path``.

    Raises
    ------
    InputError
        The folder does not exist or is not writable (the message names the path).
    """
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as err:
        raise InputError(f"{path}: cannot write here: {err.strerror or err}") from err
    replaced = False
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
        replaced = True
    except OSError as err:
        raise InputError(f"{path}: cannot write: {err.strerror or err}") from err
    finally:
        if not replaced:
            Path(tmp).unlink(missing_ok=True)


def write_json_atomic(path: str | Path, document: Any) -> None:
    """Serialise ``document`` (no NaN allowed) and write it atomically."""
    write_text_atomic(path, json.dumps(document, indent=2, allow_nan=False) + "\n")
