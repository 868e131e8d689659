"""Re-run single evaluations of a finished sweep from its run folder (report pictures, debugging).

A sweep's ``summary.json`` (a search's ``search.json``: its designs are then the ones it
evaluated, :func:`run_design`) records every input (:meth:`SweepSpec.inputs`): the hand's source and
fingerprint, the design space, the objects with their sha256, approaches, closing settings and
force. :func:`spec_from_run` rebuilds the spec from it, looking for the hand and mesh files where
they were named (relative names: from the current folder, the run folder, then its parent) and
accepting them only when their fingerprints match; the rebuilt spec's inputs must then equal the
recorded ones (file locations aside). :func:`replay` re-runs one (design, grasp) row of it and
returns the closing with the final grasp, so what is shown is what was computed; with
``trajectory=True`` the closing also keeps every step, and :func:`closing_document` turns it into
plain JSON next to the stored row, which :func:`row_differences` checks the re-run against.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from underact.analysis.approach import Approach
from underact.analysis.closing import TendonClosing, TendonClosingSettings, analyze_prepared
from underact.analysis.closing import trace_closing as run_closing
from underact.design.design_file import DesignParameter, DesignSpace
from underact.design.sweep import (
    RESULT_FIELDS,
    GridAxis,
    ObjectSpec,
    SweepSpec,
    _cache,
    _first_touch,
    _mechanism,
    _scene,
    missed_outcome,
    row_grasp_id,
    row_grasps,
    row_outcome,
)
from underact.exceptions import InputError, format_choices
from underact.model.grasp import Grasp
from underact.model.hand import Hand
from underact.model.objects import MeshObject

__all__ = ["Replay", "closing_document", "is_search_run", "object_grasps", "object_names",
           "replay", "row_differences", "row_values", "run_design", "spec_from_run"]


@dataclass(frozen=True, slots=True, kw_only=True)
class Replay:
    """One re-run evaluation.

    Attributes
    ----------
    hand
        The design (the base hand with the design's parameters).
    obj
        The object.
    approach
        The row's approach (its id names it in results.csv).
    design_values
        The design's parameter values (grid-axis order, parameter units).
    closing
        The closing and its analyses; None when the approach touched nothing.
    grasp
        The final grasp (posture, palm pose, contacts at full force); None without contacts.
    """

    hand: Hand
    obj: MeshObject
    approach: Approach
    design_values: tuple[float, ...]
    closing: TendonClosing | None
    grasp: Grasp | None


def is_search_run(run: str | Path) -> bool:
    """Whether ``run`` is the folder of an ``underact search`` (its search.json, no summary)."""
    run = Path(run)
    return not (run / "summary.json").exists() and (run / "search.json").exists()


def spec_from_run(run: str | Path) -> SweepSpec:
    """The spec of the sweep (or search) in ``run`` (module docstring).

    A search run's spec is the one its evaluations ran with; its designs are the rows' values
    (:func:`row_values`), not the spec's grid.

    Raises
    ------
    InputError
        No summary, a hand or mesh file not found or changed since the sweep, or inputs that
        the rebuilt spec does not reproduce.
    """
    run = Path(run)
    path = run / ("search.json" if is_search_run(run) else "summary.json")
    if not path.exists() and (run / "results.sqlite").exists():
        raise InputError(f"{run}: the run has not finished (results.sqlite but no summary.json "
                         "or search.json); run its command again with --resume to finish it")
    try:
        inputs: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))["inputs"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise InputError(f"{path}: not a sweep summary or search record ({err})") from err
    hand = _find_hand(run, inputs["hand"])
    space = DesignSpace(parameters=tuple(
        DesignParameter(name=p["name"], kind=p["kind"], entries=tuple(map(tuple, p["entries"])),
                        low=float(p["min"]), high=float(p["max"]), scale=float(p["scale"]))
        for p in inputs["design_space"]["parameters"]), equalities=(), tendon_force=1.0,
        source=str(inputs["design_space"]["source"]))
    spec = SweepSpec(
        hand=hand, space=space,
        grid=tuple(GridAxis(name, tuple(float(v) for v in values))
                   for name, values in inputs["grid"].items()),
        objects=tuple(_find_object(run, o) for o in inputs["objects"]),
        approaches_per_object=int(inputs["approaches_per_object"]), rolls=int(inputs["rolls"]),
        closing=TendonClosingSettings(**inputs["closing"]), force=float(inputs["force"]),
        block=int(inputs["block"]))
    if _located(spec.inputs()) != _located(inputs):
        raise InputError(f"{path}: the rebuilt sweep does not reproduce the recorded inputs "
                         "(a newer underact, or edited files?)")
    return spec


def row_values(spec: SweepSpec, row: Mapping[str, Any]) -> tuple[float, ...]:
    """A stored row's (by name) design parameter values, in grid-axis order."""
    return tuple(float(row[a.name]) for a in spec.grid)


def run_design(run: str | Path, spec: SweepSpec,
               design: int | None) -> tuple[int, tuple[float, ...]]:
    """(index, parameter values) of design ``design`` of the run in ``run``; None: its best.

    A sweep's designs are its grid points and its best the Fig-3 optimum (summary.json); a
    search's are the designs it evaluated, in order, and its best the first with the largest
    score (search.json).

    Raises
    ------
    InputError
        An index the run does not have, or a record that is not a run's.
    """
    run = Path(run)
    search = is_search_run(run)
    path = run / ("search.json" if search else "summary.json")
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
        if search:
            evaluated = [tuple(float(v) for v in d["values"]) for d in document["designs"]]
            scores = [float(d["score"]) for d in document["designs"]]
            best = scores.index(max(scores)) if scores else 0
        else:
            evaluated = [tuple(float(v) for v in d) for d in spec.designs]
            best = int(document["scores"]["optimum"]["index"])
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise InputError(f"{path}: not a sweep summary or search record ({err})") from err
    index = best if design is None else design
    if not 0 <= index < len(evaluated):
        raise InputError(f"design {index} is not in this run ({len(evaluated)} designs)")
    return index, evaluated[index]


def replay(spec: SweepSpec, design: int, grasp: int, *, trajectory: bool = False,
           values: tuple[float, ...] | None = None) -> Replay:
    """Re-run row (design, grasp) of ``spec`` (indices as in results.csv).

    ``trajectory``: keep ``(s, θ)`` of every closing step (:attr:`ClosingTrace.trajectory`); the
    closing and its analyses are the same either way (tested). ``values``: the design's
    parameter values (a search run's, :func:`row_values`); default: grid point ``design``.

    Raises
    ------
    InputError
        An index outside the sweep.
    """
    cache = _cache(spec)
    offsets = cache.pool.offsets
    in_grid = values is not None or 0 <= design < len(spec.designs)
    if not (in_grid and 0 <= grasp < int(offsets[-1])):
        raise InputError(f"design {design}, grasp {grasp} is not in this sweep "
                         f"({len(spec.designs)} designs × {int(offsets[-1])} grasps)")
    if values is None:
        values = tuple(float(v) for v in spec.designs[design])
    obj_index = max(i for i in range(len(cache.objects)) if offsets[i] <= grasp)
    index = grasp - int(offsets[obj_index])
    obj = cache.objects[obj_index]
    scene, reach = _scene(cache, spec, obj_index)
    mechanism = _mechanism(cache, spec, values)
    approach = cache.pool.approaches[obj_index][index]
    touch = _first_touch(cache, scene, reach, mechanism.rest, obj, (obj_index, index), approach,
                         spec.closing.touch_distance)
    if touch is None:
        return Replay(hand=mechanism.hand, obj=obj, approach=approach, design_values=values,
                      closing=None, grasp=None)
    settings = dataclasses.replace(spec.closing, record_trajectory=True) if trajectory \
        else spec.closing
    trace = run_closing(scene, touch, mechanism, force=spec.closing_force(), settings=settings)
    grasps = row_grasps(trace, mechanism, obj, row_grasp_id(obj, approach, design))
    closing = analyze_prepared(mechanism.hand, [trace], [grasps], settings=spec.closing)[0]
    final = grasps[0][-1] if trace.final.contacts else None
    return Replay(hand=mechanism.hand, obj=obj, approach=approach, design_values=values,
                  closing=closing, grasp=final)


def object_names(spec: SweepSpec) -> tuple[str, ...]:
    """The sweep's objects by name, in pool order."""
    return tuple(o.name for o in _cache(spec).objects)


def object_grasps(spec: SweepSpec, obj: str) -> range:
    """The grasp indices (results.csv) of object ``obj`` (by name) in the sweep.

    Raises
    ------
    InputError
        An object the sweep does not have.
    """
    cache = _cache(spec)
    names = list(object_names(spec))
    if obj not in names:
        raise InputError(f"object {obj!r} is not in this sweep; {format_choices(names)}")
    index = names.index(obj)
    return range(int(cache.pool.offsets[index]), int(cache.pool.offsets[index + 1]))


def row_differences(spec: SweepSpec, again: Replay, row: Mapping[str, Any]) -> list[str]:
    """The outcome columns of a stored row (by name) that the re-run does not reproduce.

    Compares the values the sweep would store for the re-run (:func:`row_outcome`) with
    ``row``: reals within 1e-9 relative (NaN is stored as NULL: None), the rest exactly; the
    ``error`` text is not compared.
    """
    force = spec.closing_force()
    values = missed_outcome(force) if again.closing is None else row_outcome(again.closing,
                                                                             force)
    wrong = []
    for (name, kind), value in zip(RESULT_FIELDS[2:], values, strict=True):
        stored = row[name]
        if name == "error":
            continue
        if kind == "real" and value is not None and math.isnan(float(value)):
            value = None
        same = stored == value if kind != "real" or stored is None or value is None else \
            math.isclose(float(stored), float(value), rel_tol=1e-9, abs_tol=1e-12)
        if not same:
            wrong.append(f"{name}: stored {stored!r}, re-run {value!r}")
    return wrong


def closing_document(spec: SweepSpec, design: int, grasp: int, again: Replay,
                     stored: Mapping[str, Any] | None) -> dict[str, Any]:
    """Plain-JSON form of a re-run row: its design, the closing step by step, its analyses.

    ``trajectory.s`` is the force fraction of each step and ``trajectory.joint_values`` the
    posture [rad | m] in ``joint_names`` order (world frame base pose ``base_pose``:
    position [m], quaternion w, x, y, z); ``events`` are the contact events with the verdict of
    their analysis (None for a grazing touch without contacts); ``final.residual_norm`` [N] is
    None for a slip (no residual); ``stored_row`` is the row as the sweep stored it.
    """
    closing = again.closing
    document: dict[str, Any] = {
        "design": design, "design_values": dict(zip(
            (a.name for a in spec.grid), again.design_values, strict=True)),
        "grasp": grasp, "object": again.obj.name, "approach": again.approach.id,
        "joint_names": list(again.hand.joint_names),
        "stored_row": dict(stored) if stored is not None else None}
    if closing is None:
        return {**document, "verdict": "missed", "trajectory": None, "events": [], "final": None}
    trace = closing.trace
    verdicts = iter(r.verdict.value for r in closing.event_results)
    trajectory = None if trace.trajectory is None else {
        "s": trace.trajectory[0].tolist(), "joint_values": trace.trajectory[1].tolist()}
    return {**document,
            "verdict": closing.final.verdict.value if closing.final is not None else "open",
            "stable_throughout": closing.stable_throughout, "slipped": closing.slipped,
            "max_unbalanced": closing.max_unbalanced,
            "base_pose": {"position": trace.base_pose.position.tolist(),
                          "quaternion": trace.base_pose.quaternion.tolist()},
            "trajectory": trajectory,
            "events": [{"s": e.ramp, "touched": list(e.touched), "contacts": len(e.contacts),
                        "joint_values": e.joint_values.tolist(),
                        "verdict": next(verdicts) if e.contacts else None}
                       for e in trace.events],
            "final": {"s": trace.final.ramp, "contacts": len(trace.final.contacts),
                      "joint_values": trace.final.joint_values.tolist(),
                      "residual_norm": _real_or_none(closing.final.residual_norm)
                      if closing.final is not None else None}}


def _real_or_none(value: float) -> float | None:
    """JSON has no NaN: a residual a slip does not have is None."""
    return None if math.isnan(value) else float(value)


def _candidates(run: Path, source: str) -> list[Path]:
    path = Path(source)
    if path.is_absolute():
        return [path]
    return [path, run / path, run.parent / path]


def _find_hand(run: Path, recorded: dict[str, Any]) -> Hand:
    source, fingerprint = str(recorded["source"]), str(recorded["fingerprint"])
    if source.startswith("builtin:"):
        from underact.model.builtin_hands import load_hand

        hand = load_hand(source.removeprefix("builtin:"))
        if hand.fingerprint == fingerprint:
            return hand
        raise InputError(f"built-in hand {source!r} changed since the sweep")
    changed = []
    for path in _candidates(run, source):
        if path.is_file():
            hand = Hand.from_file(path)
            if hand.fingerprint == fingerprint:
                return hand
            changed.append(str(path))
    raise InputError(_not_found("hand", source, run, changed))


def _find_object(run: Path, recorded: dict[str, Any]) -> ObjectSpec:
    source = str(recorded["source"])
    mu = None if recorded.get("mu") is None else float(recorded["mu"])
    tries = [source] + [str(p) for p in _candidates(run, source)[1:] if p.is_file()]
    changed = []
    for where in tries:
        spec = ObjectSpec(source=where, sha256=str(recorded["sha256"]),
                          unit=recorded.get("unit", "m"), mu=mu)
        try:
            spec.load()
        except InputError:
            if Path(where).is_file():
                changed.append(where)
            continue
        return spec
    raise InputError(_not_found("object", source, run, changed))


def _not_found(what: str, source: str, run: Path, changed: list[str]) -> str:
    """Why a run's hand or object file cannot be used: changed since the run, or not found."""
    if changed:
        return (f"{what} {source!r} of the run has changed since the run: "
                f"{', '.join(changed)} has other contents than the run recorded")
    where = (source if Path(source).is_absolute()
             else f"{source} in the current folder, in {run} and in {run.parent}")
    return f"{what} {source!r} of the run not found (looked for {where})"


def _located(inputs: dict[str, Any]) -> str:
    """The inputs as canonical JSON with file locations left out (fingerprints stay)."""
    from underact.design.store import canonical_json

    plain = json.loads(json.dumps(inputs))
    plain["hand"].pop("source", None)
    for obj in plain["objects"]:
        obj.pop("source", None)
    return canonical_json(plain)
