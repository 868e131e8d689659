"""A run's outputs written aside, then put in place together: a failed run leaves the last one.

A command whose outputs are computed in one go (``optimize``) writes them into a hidden staging
folder inside OUT. Only when every file is written are they moved over the earlier run's files
(one rename each, the run's marker last), and the earlier run's outputs this run did not write
(a ``pool.json`` when ``--pool`` is given now) are removed. A full disk, an error or a Ctrl-C
part-way leaves OUT as the earlier run left it; one writer lock keeps two runs apart.
"""

from __future__ import annotations

import fnmatch
import os
import shutil
import tempfile
from collections.abc import Collection, Iterator
from contextlib import contextmanager
from pathlib import Path

from underact.design.store import writer_lock
from underact.exceptions import InputError

__all__ = ["STAGING_PREFIX", "staged_outputs"]

STAGING_PREFIX = ".underact-staging-"  # hidden folders inside OUT; a killed run's are cleared


@contextmanager
def staged_outputs(out: Path, *, marker: str, outputs: Collection[str],
                   inputs: Collection[Path | None] = ()) -> Iterator[Path]:
    """A staging folder to write the run's files into; on success they replace OUT's.

    Parameters
    ----------
    out
        The run folder (it exists: :func:`~underact.cli.checks.make_run_folder`).
    marker
        The file that tells a finished run (moved last, so that it is the earlier run's until
        every other file is this run's).
    outputs
        Names (``fnmatch`` patterns) of every file this kind of run writes: an earlier run's
        file matching one that this run did not write is removed. Other files are left alone.
    inputs
        The run's input files: never removed (a pool read from OUT itself).

    Raises
    ------
    InputError
        Another run writes OUT now, or the files cannot be moved into place.
    """
    with writer_lock(out / marker, what="run folder"):
        for stale in out.glob(f"{STAGING_PREFIX}*"):  # a killed run's, never moved into place
            shutil.rmtree(stale, ignore_errors=True)
        try:
            stage = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=out))
        except OSError as err:
            raise InputError(f"{out}: cannot write the run's files here: "
                             f"{err.strerror or err}") from err
        try:
            yield stage
            _put_in_place(stage, out, marker, outputs,
                          [Path(p).resolve() for p in inputs if p is not None])
        finally:
            shutil.rmtree(stage, ignore_errors=True)


def _put_in_place(stage: Path, out: Path, marker: str, outputs: Collection[str],
                  inputs: Collection[Path]) -> None:
    written = {p.name for p in stage.iterdir() if p.is_file()}
    try:
        for old in out.iterdir():
            if (old.is_file() and old.name not in written and old.resolve() not in inputs
                    and any(fnmatch.fnmatchcase(old.name, pattern) for pattern in outputs)):
                old.unlink()
        for name in sorted(written, key=lambda n: n == marker):  # the marker last
            os.replace(stage / name, out / name)
    except OSError as err:
        raise InputError(f"{out}: cannot put the run's files in place: "
                         f"{err.strerror or err}") from err
