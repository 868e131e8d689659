"""Bodies of the ``pool`` commands (imported lazily so ``--help`` stays fast)."""

from __future__ import annotations

import json
import os
from concurrent.futures import Executor
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from rich.console import Console

from underact.cli.checks import check_grasps_fit, check_output_file
from underact.cli.common import eta_progress, make_folder
from underact.exceptions import InputError, ModelError
from underact.model.hand import Hand

if TYPE_CHECKING:
    from underact.model.annotations import Symmetry
    from underact.model.objects import Unit


def run_generate(*, hand: str, object_names: list[str], out: Path, spacing: float, rolls: int,
                 min_epsilon: float, unit: Unit, linf: bool, workers: int,
                 mu: float | None = None,
                 cache_dir: Path | None,
                 command: str) -> int:
    """Generate and save a pool; print a per-object summary on stderr."""
    from underact import __version__
    from underact.analysis.pools import PoolSettings, generate_pool
    from underact.model.grasp_file import save_grasps
    from underact.model.objects import get_object

    if not object_names:
        raise InputError("--objects lists no object")
    make_folder(out.resolve().parent)  # before the work, not after it
    check_output_file(out, *(Path(n) for n in object_names), Path(hand))
    _builtin_beside(hand, out)  # refused now if it would overwrite another file, not after
    hand_model = _load_hand(hand)
    from underact.model.household import builtin_names

    objects = [get_object(name, unit="m" if name in builtin_names() else unit, mu=mu)
               for name in object_names]
    settings = PoolSettings(spacing=spacing, rolls=rolls, min_epsilon=min_epsilon,
                            epsilon_linf=linf)
    with _executor(workers) as executor, eta_progress() as progress:
        task = progress.add_task("approaches", total=None)
        result = generate_pool(
            hand_model, objects, settings=settings, executor=executor, cache_dir=cache_dir,
            progress=lambda done, total: progress.update(task, completed=done, total=total))
    hand_path, hand_sha = _hand_reference(hand, out)
    save_grasps(out, result.grasps, hand_path=hand_path, hand_sha256=hand_sha,
                objects=result.objects, records=result.records,
                provenance={"command": command, "underact_version": __version__,
                            "seed": None, "parameters": settings.to_dict()})
    err = Console(stderr=True)
    for name, stat in result.stats.items():
        err.print(f"{name:>20s}: {stat.kept:4d} kept of {stat.approaches} approaches "
                  f"({stat.missed} missed, {stat.rejected} without force closure)",
                  highlight=False, markup=False)
    rate = sum(s.approaches for s in result.stats.values()) / max(result.seconds, 1e-9)
    err.print(f"wrote {len(result.grasps)} grasps to {out} in {result.seconds:.1f} s "
              f"({rate:.0f} approaches/s)", highlight=False, markup=False)
    return 0


def run_transpose(*, pool: Path, out: Path, symmetry_map: Path | None,
                  hand: str | None) -> int:
    """Write POOL's grasps followed by their transposes to OUT."""
    from underact.model.annotations import HandAnnotations
    from underact.model.grasp_file import load_grasps, save_grasps
    from underact.model.pool import GraspRecord
    from underact.model.transpose import body_map, transpose_grasp

    check_output_file(out, pool, symmetry_map)
    grasp_set = load_grasps(pool)
    if hand is not None:
        hand_model = _load_hand(hand)
    elif grasp_set.hand_path is not None:
        hand_model = Hand.from_file(grasp_set.hand_path)
    else:
        raise InputError(f"{pool}: names no hand; pass --hand")
    symmetry = (_read_symmetry(symmetry_map, hand_model) if symmetry_map is not None
                else HandAnnotations.of(hand_model).symmetry)
    if symmetry is None:
        raise ModelError(f"{hand_model.source} declares no symmetry; pass --map SYMMETRY.json")
    check_grasps_fit(hand_model, grasp_set.grasps, pool)
    _check_is_symmetry(symmetry_map or Path(hand_model.source), hand_model, symmetry)
    bodies = body_map(hand_model, symmetry)
    mirrored = {r.transpose_of for r in grasp_set.records.values() if r.transpose_of}
    originals = [g for g in grasp_set.grasps if g.id not in mirrored and (
        g.id not in grasp_set.records or grasp_set.records[g.id].transpose_of is None)]
    transposed = [transpose_grasp(g, hand_model, symmetry, bodies=bodies) for g in originals]
    records = dict(grasp_set.records)
    taken = {g.id for g in grasp_set.grasps}
    for original, image in zip(originals, transposed, strict=True):
        if image.id in taken:
            raise InputError(f"{pool}: cannot name the transpose of {original.id!r} "
                             f"{image.id!r}: that id exists already")
        source = grasp_set.records.get(original.id, GraspRecord())
        records[image.id] = GraspRecord(quality=source.quality, approach=source.approach,
                                        transpose_of=original.id)
    hand_path = (os.path.relpath(grasp_set.hand_path, out.resolve().parent)
                 if grasp_set.hand_path is not None else None)
    save_grasps(out, [*grasp_set.grasps, *transposed], hand_path=hand_path,
                hand_sha256=grasp_set.hand_sha256, metadata=grasp_set.metadata,
                objects=grasp_set.objects, records=records,
                provenance={**grasp_set.provenance, "transposed": True})
    skipped = f"; {len(mirrored)} already had one" if mirrored else ""
    Console(stderr=True).print(f"wrote {len(grasp_set.grasps) + len(transposed)} grasps "
                               f"({len(transposed)} new transposes{skipped}) to {out}",
                               highlight=False, markup=False)
    return 0


_SYMMETRY_TOLERANCE = 1e-6  # [m]: geometry a symmetry maps may miss its image by


def _check_is_symmetry(source: Path, hand: Hand, symmetry: Symmetry) -> None:
    """Refuse a map under which the hand does not cover itself (its transposes would be wrong).

    Checked at three postures spread over the joint ranges (:func:`symmetry_error`).
    """
    from underact.model.transpose import symmetry_error

    ranges = np.clip(hand.joint_ranges, -np.pi, np.pi)
    for fraction in (0.25, 0.5, 0.8):
        posture = ranges[:, 0] + fraction * (ranges[:, 1] - ranges[:, 0])
        miss = symmetry_error(hand, symmetry, posture)
        if not miss <= _SYMMETRY_TOLERANCE:
            raise InputError(f"{source}: is not a symmetry of {hand.source}: under it the hand "
                             f"does not cover itself (a part misses its image by "
                             f"{1e3 * miss:.1f} mm), so its transposes would not be grasps of "
                             "this hand; check the joint pairs and the rotation")


def _load_hand(hand: str) -> Hand:
    from underact.model.builtin_hands import load_hand

    return load_hand(hand)


def _hand_reference(hand: str, out: Path) -> tuple[str | None, str | None]:
    """(path relative to OUT's folder, sha256) of a hand file; a built-in is written beside OUT."""
    from underact.atomic import write_text_atomic
    from underact.model.builtin_hands import BUILTIN_HANDS, builtin_hand_xml
    from underact.model.grasp_file import sha256_file

    path = _builtin_beside(hand, out) or Path(hand)
    if hand in BUILTIN_HANDS and not path.is_file():
        write_text_atomic(path, builtin_hand_xml(hand))
    return os.path.relpath(path.resolve(), out.resolve().parent), sha256_file(path)


def _builtin_beside(hand: str, out: Path) -> Path | None:
    """Where a built-in hand's MJCF goes (beside OUT); None for a hand file.

    Raises
    ------
    InputError
        Another file is there (a user's edited copy): it is never overwritten.
    """
    from underact.model.builtin_hands import BUILTIN_HANDS, builtin_hand_xml

    if hand not in BUILTIN_HANDS:
        return None
    path = out.resolve().parent / f"{hand}.xml"
    if path.exists() and (not path.is_file()
                          or path.read_bytes() != builtin_hand_xml(hand).encode("utf-8")):
        raise InputError(f"{path}: exists and is not the built-in {hand!r} hand, which the pool "
                         "writes there (and names as its hand); move that file, or write the "
                         "pool into another folder")
    return path


def _read_symmetry(path: Path, hand: Hand) -> Symmetry:
    from underact.model.annotations import make_symmetry

    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as err:
        raise InputError(f"{path}: symmetry file not found") from err
    except (OSError, json.JSONDecodeError) as err:
        raise InputError(f"{path}: cannot read the symmetry file: {err}") from err
    if (not isinstance(raw, dict) or set(raw) - {"joints", "rotation"}
            or not isinstance(raw.get("joints"), dict)
            or not isinstance(raw.get("rotation"), list)):
        raise InputError(f'{path}: expected {{"joints": {{"A": "B", …}}, "rotation": '
                         f"[w, x, y, z]}}, got {str(raw)[:200]}")
    rotation = raw["rotation"]
    if (len(rotation) != 4 or not all(isinstance(v, int | float) for v in rotation)
            or abs(float(np.linalg.norm(rotation)) - 1.0) > 1e-6):
        raise InputError(f"{path}: rotation: a unit quaternion [w, x, y, z] (norm 1 within "
                         f"1e-6), got {rotation}")
    try:
        return make_symmetry(raw["joints"], raw["rotation"], hand)
    except ModelError as err:
        raise InputError(f"{path}: {err}") from err


def _executor(workers: int) -> AbstractContextManager[Executor | None]:
    """Local worker processes (stopped at once on a Ctrl-C), or None: in this process."""
    from underact.design.executors import local_processes

    return local_processes(workers) if workers > 1 else nullcontext()
