"""Pictures of a report's best and worst grasps (:func:`underact.report.html.grasp_image_paths`).

Pictures are :func:`~underact.report.render.render_grasp` PNGs of :data:`PICTURE_SIZE` px.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from underact.exceptions import InputError

if TYPE_CHECKING:
    from underact.design.sweep_replay import Replay
    from underact.model.hand import Hand
    from underact.report.html import GalleryGrasp

__all__ = ["PICTURE_SIZE", "pool_pictures", "sweep_pictures"]

PICTURE_SIZE = (640, 480)
_SWEEP_KEY = re.compile(r"^(closing of )?design (\d+), grasp (\d+)$")


def sweep_pictures(run: Path, grasps: Sequence[GalleryGrasp], scratch: Path) -> dict[str, Path]:
    """Re-run each gallery row of a sweep or search and draw its final grasp with forces.

    A ``closing of design D, grasp G`` key gets that row's closing snapshots instead
    (:func:`~underact.report.render.plot_closing_snapshots`). Each row is re-run once.

    Raises
    ------
    InputError
        The sweep's hand or objects cannot be found, or changed since the sweep.
    """
    from underact.design.sweep_replay import is_search_run, replay, run_design, spec_from_run

    spec = spec_from_run(run)
    search = is_search_run(run)  # a search's designs are the ones it evaluated
    pictures: dict[str, Path] = {}
    replays: dict[tuple[int, int], Replay] = {}
    for number, entry in enumerate(grasps):
        match = _SWEEP_KEY.match(entry.key)
        if match is None:
            continue
        row = int(match.group(2)), int(match.group(3))
        if row not in replays:
            values = run_design(run, spec, row[0])[1] if search else None
            replays[row] = replay(spec, *row, values=values)
        again = replays[row]
        path = scratch / f"sweep_{number:03d}.png"
        if _draw_replay(again, path, closing=match.group(1) is not None,
                        title=f"{entry.object}, approach {entry.approach}"):
            pictures[entry.key] = path
    return pictures


def _draw_replay(again: Replay, path: Path, *, closing: bool, title: str) -> bool:
    """Draw a re-run row's closing snapshots, or its final grasp; False: nothing to draw."""
    from underact.report.render import plot_closing_snapshots, render_grasp

    if again.closing is None:
        return False  # the approach touched nothing
    if closing:
        plot_closing_snapshots(again.hand, again.obj.collision_parts(), again.closing.trace,
                               path, title=title)
        return True
    if again.grasp is None or again.closing.final is None:
        return False  # nothing touches at the end
    render_grasp(again.hand, again.grasp, path, result=again.closing.final, size=PICTURE_SIZE,
                 object_parts=again.obj.collision_parts())
    return True


def _pool_hand(pool_file: Path, hand_path: Path | None, sha256: str | None) -> Hand:
    """The pool's hand file, else the built-in hand it was written from (same sha256)."""
    import hashlib

    from underact.model.builtin_hands import BUILTIN_HANDS, builtin_hand_xml, load_hand
    from underact.model.hand import Hand

    if hand_path is not None and Path(hand_path).is_file():
        return Hand.from_file(hand_path)
    for name in BUILTIN_HANDS:  # a Hand's fingerprint is the sha256 of its MJCF text
        if hashlib.sha256(builtin_hand_xml(name).encode()).hexdigest() == sha256:
            return load_hand(name)
    raise InputError(f"{pool_file}: its hand file {hand_path} is not there")


def pool_pictures(run: Path, grasps: Sequence[GalleryGrasp], scratch: Path) -> dict[str, Path]:
    """Draw the gallery's pool grasps (geometry only) when the run holds its ``pool.json``.

    Raises
    ------
    InputError
        The pool's hand file cannot be found.
    """
    from underact.cli.render_cmd import object_parts_of
    from underact.model.grasp_file import load_grasps
    from underact.report.render import render_grasp

    pool_file = run / "pool.json"
    if not pool_file.is_file():
        return {}
    grasp_set = load_grasps(pool_file)
    hand = _pool_hand(pool_file, grasp_set.hand_path, grasp_set.hand_sha256)
    by_id = {g.id: g for g in grasp_set.grasps}
    pictures: dict[str, Path] = {}
    for number, entry in enumerate(grasps):
        grasp = by_id.get(entry.key)
        if grasp is None:
            continue
        path = scratch / f"pool_{number:03d}.png"
        render_grasp(hand, grasp, path, size=PICTURE_SIZE,
                     object_parts=object_parts_of(grasp_set, grasp))
        pictures[entry.key] = path
    return pictures
