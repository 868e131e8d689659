"""Checks the file commands run before any work: outputs, and grasps against their hand."""

from __future__ import annotations

from collections.abc import Callable, Collection
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.markup import escape

from underact.cli.common import make_folder
from underact.cli.staging import STAGING_PREFIX
from underact.exceptions import InputError

__all__ = ["check_grasps_fit", "check_output_file", "load_grasps_hand", "make_run_folder",
           "warn_if_grasps_for_other_hand", "warn_if_other_hand"]


def check_output_file(out: Path, *inputs: Path | None, option: str = "--out",
                      suffix: str | None = None) -> None:
    """Refuse, before any work, an output file that cannot or must not be written.

    That is: one of the command's ``inputs`` (it would be overwritten), a folder, a file in a
    folder that is missing or is a file, or (``suffix``, e.g. ``".png"``) another kind of file.
    """
    if suffix is not None and out.suffix.lower() != suffix:
        raise InputError(f"{option} {out}: the file written is {suffix[1:].upper()}; give a name "
                         f"ending in {suffix}")
    for given in inputs:
        if given is not None and given.exists() and out.exists() and out.samefile(given):
            raise InputError(f"{option} {out} is the input {given}: writing it would destroy "
                             "the input; choose another file")
    if out.is_dir():
        raise InputError(f"{option} {out}: is a folder; give a file name")
    parent = out.parent
    if parent.exists() and not parent.is_dir():
        raise InputError(f"{option} {out}: {parent} is a file, not a folder")
    if not parent.exists():
        raise InputError(f"{option} {out}: the folder {parent} does not exist")


def make_run_folder(out: Path, *, marker: str, what: str,
                    is_run: Callable[[Path], bool] = Path.is_file,
                    ignored: Collection[str] = ()) -> None:
    """Create a run folder OUT; refuse a file, or a folder of other files than an earlier run.

    An earlier run of ``what`` is recognised by ``is_run(OUT / marker)``; the names in
    ``ignored`` (e.g. a lock file) and a killed run's staging folders
    (:mod:`underact.cli.staging`) do not count as other files.
    """
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: --out must be a folder; this is a file")
    if (out.is_dir() and not is_run(out / marker)
            and any(p.name not in ignored and not p.name.startswith(STAGING_PREFIX)
                    for p in out.iterdir())):
        raise InputError(f"{out}: this folder holds other files than an earlier {what} (no "
                         f"{marker} of one), which the run's outputs would overwrite; choose "
                         "a new or empty --out")
    make_folder(out)


def warn_if_other_hand(recorded: str | None, hand_file: Path, grasps_file: Path, *,
                       actual: str | None = None) -> None:
    """A warning line when a grasp file records another hand than ``hand_file``.

    ``actual``: the hand's sha256, where it is not ``hand_file``'s bytes (a built-in hand).
    """
    from underact.model.grasp_file import sha256_file

    actual = actual or sha256_file(hand_file)
    if recorded is not None and recorded != actual:
        Console(stderr=True).print(
            f"[yellow]warning:[/] {escape(str(grasps_file))} records hand sha256 "
            f"{recorded[:12]}…, but {escape(str(hand_file))} has {actual[:12]}…: "
            "the grasps were made for another version of the hand", highlight=False,
            soft_wrap=True)


def warn_if_grasps_for_other_hand(recorded: str | None, hand: Any, hand_file: Path | None,
                                  grasps_file: Path) -> None:
    """:func:`warn_if_other_hand` for a loaded hand, a file's or a built-in's.

    A file (``hand_file``) is compared by the sha256 of its bytes; a built-in hand
    (:func:`~underact.model.builtin_hands.builtin_name`; ``hand_file`` unused) by that of its
    MJCF text, which is what ``underact hand NAME --mjcf`` writes and a pool made with
    ``--hand NAME`` records.
    """
    import hashlib

    from underact.model.builtin_hands import builtin_hand_xml, builtin_name

    name = builtin_name(hand)
    if name is not None:
        text = builtin_hand_xml(name).encode("utf-8")
        warn_if_other_hand(recorded, Path(f"the built-in {name!r}"), grasps_file,
                           actual=hashlib.sha256(text).hexdigest())
    elif hand_file is not None:
        warn_if_other_hand(recorded, hand_file, grasps_file)


def load_grasps_hand(hand_file: Path, grasps_file: Path, recorded: str | None) -> Any:
    """The hand that HAND names (a file, or a built-in hand's name) for the grasps of a file.

    Warns (:func:`warn_if_grasps_for_other_hand`) when the file records another hand
    (``recorded``, its sha256).

    Raises
    ------
    ModelError
        Neither a loadable hand file nor a built-in hand's name.
    """
    from underact.model.builtin_hands import load_hand

    hand = load_hand(hand_file)
    warn_if_grasps_for_other_hand(recorded, hand, hand_file, grasps_file)
    return hand


def check_grasps_fit(hand: Any, grasps: Any, source: Path, *, only: str | None = None) -> None:
    """Every grasp of ``source`` poses exactly ``hand``'s joints and touches its bodies.

    ``only``: check the grasp of that id alone (its index in the file is still the one named).

    Raises
    ------
    InputError
        Naming the file, the grasp (index and id) and the field.
    """
    from underact.exceptions import format_choices

    joints, bodies = set(hand.joint_names), set(hand.body_names)
    for index, grasp in enumerate(grasps):
        if only is not None and grasp.id != only:
            continue
        where = f"{source}: grasps[{index}] ({grasp.id!r})"
        given = set(grasp.joint_values)
        if given != joints:
            raise InputError(f"{where}: joints: {sorted(given - joints) or 'none'} unknown to "
                             f"{hand.source}, {sorted(joints - given) or 'none'} of its joints "
                             "missing; was it made for another hand?")
        for number, contact in enumerate(grasp.contacts):
            if contact.body not in bodies:
                raise InputError(f"{where}: contacts[{number}].body {contact.body!r} is not a "
                                 f"body of {hand.source}; bodies: "
                                 f"{format_choices(hand.body_names)}")
    _warn_fit(hand, grasps, source, only)


def _warn_fit(hand: Any, grasps: Any, source: Path, only: str | None) -> None:
    """One warning line for joint values outside their ranges and contacts off their links."""
    from underact.model.fit import describe_problems, grasp_fit_problems

    indices = [i for i, g in enumerate(grasps) if only is None or g.id == only]
    chosen = [grasps[i] for i in indices]
    found = grasp_fit_problems(hand, chosen)
    if found:
        Console(stderr=True).print(
            f"[yellow]warning:[/] {escape(str(source))}: "
            f"{escape(describe_problems(chosen, found, indices))}", highlight=False,
            soft_wrap=True)
