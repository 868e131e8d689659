"""Helpers shared by the CLI's commands: error guard, consoles, folders."""

from __future__ import annotations

import sys
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any, NoReturn, TextIO

import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from underact.exceptions import InputError, UnderactError
from underact.warnings import UnderactWarning

EXIT_ERROR, EXIT_NOT_STABLE = 1, 3
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a Ctrl-C
HandArgument = Annotated[Path, typer.Argument(
    metavar="HAND.xml", help="MJCF (or URDF) hand file, or a built-in hand's name "
                             "(paper-gripper, two-finger, planar-gripper, sdm).")]
STATE: dict[str, bool] = {"debug": False}


def guard(run: Any) -> None:
    """Run a command body; an UnderactError becomes exit code 1 with a one-line message.

    Meanwhile underact's warnings print as one ``warning: Type: message`` line on stderr, like
    its errors (Python's default adds the file, line and source line that raised them). A
    Ctrl-C is one ``interrupted`` line and exit code :data:`EXIT_INTERRUPTED` (the sweep and
    the search say first what their store holds).
    """
    try:
        with warnings.catch_warnings(), on_interrupt(_interrupted):
            warnings.showwarning = _show_warning
            code = run()
    except UnderactError as err:
        if STATE["debug"]:
            raise
        print_error(err)
        raise typer.Exit(EXIT_ERROR) from None
    if code:
        raise typer.Exit(code)


@contextmanager
def on_interrupt(say: Callable[[], NoReturn]) -> Iterator[None]:
    """Call ``say`` (which exits) for a Ctrl-C in the block, however it arrives.

    As a KeyboardInterrupt, or as another exception caused by one (a Ctrl-C during a C
    extension's import arrives as ImportError; an error raised while handling it). A command's
    own typer exit passes through.
    """
    try:
        yield
    except KeyboardInterrupt:
        say()
    except (typer.Exit, typer.Abort, typer.TyperException):
        raise
    except Exception as err:
        if not _caused_by_interrupt(err):
            raise
        say()


def _interrupted() -> NoReturn:
    sys.stderr.write("interrupted\n")
    raise typer.Exit(EXIT_INTERRUPTED) from None


def _caused_by_interrupt(error: BaseException) -> bool:
    """Whether a KeyboardInterrupt is in ``error``'s chain of causes and contexts."""
    seen: set[int] = set()
    while error is not None and id(error) not in seen:
        if isinstance(error, KeyboardInterrupt):
            return True
        seen.add(id(error))
        error = error.__cause__ or error.__context__  # type: ignore[assignment]
    return False


_PYTHON_SHOW_WARNING = warnings.showwarning


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: TextIO | None = None, line: str | None = None) -> None:
    if not issubclass(category, UnderactWarning) or STATE["debug"]:
        _PYTHON_SHOW_WARNING(message, category, filename, lineno, file, line)
        return
    (file or sys.stderr).write(f"warning: {category.__name__}: {message}\n")


def make_folder(folder: Path) -> None:
    """Create ``folder`` (and parents); failure is an InputError naming it."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(f"{folder}: cannot create the output folder: {err.strerror}") from err


def console() -> Console:
    """Stdout console; 120 columns when not writing to a terminal (logs, pipes)."""
    return Console() if sys.stdout.isatty() else Console(width=120)


def eta_progress() -> Progress:
    """Progress bar with elapsed time and ETA on stderr (hidden when stderr is not a terminal)."""
    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), TimeRemainingColumn(), console=Console(stderr=True),
                    transient=True, disable=not sys.stderr.isatty())


def print_error(err: Exception) -> None:
    """One line on stderr: ``error: Type: message``."""
    sys.stderr.write(f"error: {type(err).__name__}: {err}\n")


