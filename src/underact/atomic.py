"""Atomic file writes: a reader (or a crash) sees the old file or the new one, never half."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

from underact.exceptions import InputError

__all__ = ["discard_temporary", "sibling_temp_file", "write_json_atomic", "write_text_atomic"]


def _file_mode() -> int:
    """The mode ``open()`` gives a new file now: 0o666 less the process's umask."""
    return 0o666 & ~_umask()


def _umask() -> int:
    try:  # Linux states it; reading it elsewhere means setting it (briefly) and putting it back
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    umask = os.umask(0o022)
    os.umask(umask)
    return umask


def discard_temporary(path: Path) -> None:
    """Remove a temporary file if it is there; never raise.

    Called on the way out of a failed write, where the write's own error is the one to report:
    on a read-only or full file system even removing a file that was never made fails
    (``EROFS``), and would replace that error with a second, confusing one.
    """
    try:
        path.unlink(missing_ok=True)
    except OSError:
        pass


def sibling_temp_file(path: Path, suffix: str) -> tuple[int, Path]:
    """A new temporary file next to ``path`` (open descriptor, path) with a normal file's mode.

    ``tempfile.mkstemp`` makes it private (0600), which would survive the rename into place
    and keep a run's results from the collaborators a umask of 022 lets read them.

    Raises
    ------
    OSError
        The folder does not exist or is not writable.
    """
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    try:
        os.fchmod(fd, _file_mode())
    except OSError:
        pass  # a file system without modes: keep what it gave
    return fd, Path(name)


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write to a temporary file in the same folder, fsync, then rename over ``path``.

    Raises
    ------
    InputError
        The folder does not exist or is not writable (the message names the path).
    """
    path = Path(path)
    try:
        fd, tmp = sibling_temp_file(path, ".tmp")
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
            discard_temporary(tmp)


def write_json_atomic(path: str | Path, document: Any) -> None:
    """Serialise ``document`` (no NaN allowed) and write it atomically."""
    write_text_atomic(path, json.dumps(document, indent=2, allow_nan=False) + "\n")
