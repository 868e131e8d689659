"""``underact render``: a static 3-D picture (PNG) of one grasp, with its forces when actuated.

Register with ``app.command("render", epilog=EPILOG)(render)``.
"""

from __future__ import annotations

import difflib
import re
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console
from rich.markup import escape

from underact.cli.checks import check_grasps_fit, check_output_file, load_grasps_hand
from underact.cli.common import EXIT_ERROR, HandArgument, guard
from underact.exceptions import InputError

if TYPE_CHECKING:
    from underact.analysis.actuation import ActuationMode
    from underact.model.collision import CollisionPart
    from underact.model.grasp import Grasp
    from underact.model.grasp_file import GraspSet
    from underact.model.pose import Pose

__all__ = ["EPILOG", "find_grasp", "object_parts_of", "render"]

EPILOG = (
    "Without an actuation option the picture shows geometry only: the hand at the grasp "
    "posture, the object (when the grasp file's object is a built-in name or an existing mesh "
    "file; else its centre of mass), contact points, normals (hand into object) and friction "
    "cones. With --tendon-force or --total-tension (or --tension-bounds) the grasp is analysed "
    "first and the contact forces, the residual object force and the verdict colour are drawn. "
    "Example: underact render hand.xml grasps.json --grasp g17 --out g17.png --tendon-force "
    "hand=20"
)

TendonForce = Annotated[list[str] | None, typer.Option(
    "--tendon-force", "-t", metavar="NAME=N",
    help="Known actuator force [N] (repeatable); analyse and draw the forces.")]
TotalOption = Annotated[float | None, typer.Option(
    "--total-tension", metavar="N",
    help="Free actuator forces that sum to N [N]; analyse and draw the forces.")]
BoundsOption = Annotated[list[str] | None, typer.Option(
    "--tension-bounds", metavar="NAME=LO:HI",
    help="Free actuator force within [LO, HI] N (repeatable); analyse and draw the forces.")]


def render(
    hand_file: HandArgument,
    grasps_file: Annotated[Path, typer.Argument(metavar="GRASPS.json",
                                                help="Grasp or pool file (docs/grasp-file.md).")],
    grasp: Annotated[str, typer.Option("--grasp", metavar="ID", help="Id of the grasp to draw.")],
    out: Annotated[Path | None, typer.Option(
        help="PNG to write (atomically); default ID.png in the current folder.")] = None,
    tendon_force: TendonForce = None,
    total_tension: TotalOption = None,
    tension_bounds: BoundsOption = None,
    backend: Annotated[str, typer.Option(
        help="QP backend when analysing: auto | active-set | nnls | piqp | clarabel.")] = "auto",
    friction_edges: Annotated[int, typer.Option(min=3, help="Edges per friction cone.")] = 8,
    width: Annotated[int, typer.Option(min=100, max=10000, help="Picture width \\[px].")] = 960,
    height: Annotated[int, typer.Option(min=100, max=10000, help="Picture height \\[px].")] = 720,
) -> None:
    """Draw one grasp of GRASPS.json with HAND.xml as a PNG (3-D, matplotlib, headless).

    Example: underact render hand.xml grasps.json --grasp g17 --out g17.png
    """
    def run() -> int:
        from underact.cli.options import parse_actuation

        actuation = None
        if tendon_force or total_tension is not None or tension_bounds:
            actuation = parse_actuation(tendon_forces=tendon_force or [],
                                        total_tension=total_tension,
                                        tension_bounds=tension_bounds or [])
        picture = out or Path(re.sub(r"[^\w.-]", "_", grasp) + ".png")  # stays in this folder
        check_output_file(picture, hand_file, grasps_file, suffix=".png")
        return _render_file(hand_file, grasps_file, grasp_id=grasp,
                            out=picture, actuation=actuation,
                            backend=backend, friction_edges=friction_edges,
                            size=(width, height))

    guard(run)


def _render_file(hand_file: Path, grasps_file: Path, *, grasp_id: str, out: Path,
                 actuation: ActuationMode | None, backend: str, friction_edges: int,
                 size: tuple[int, int]) -> int:
    from underact.analysis.equilibrium import analyze_grasp
    from underact.analysis.result import Verdict
    from underact.model.grasp_file import load_grasps
    from underact.report.render import render_grasp

    grasp_set = load_grasps(grasps_file)
    chosen = find_grasp(grasp_set, grasp_id, source=grasps_file)
    hand = load_grasps_hand(hand_file, grasps_file, grasp_set.hand_sha256)
    check_grasps_fit(hand, grasp_set.grasps, grasps_file, only=chosen.id)
    result = None
    if actuation is not None:
        _prepare_backend(backend)
        result = analyze_grasp(hand, chosen, actuation=actuation, backend=backend,
                               friction_edges=friction_edges, on_failure="record",
                               check_fit=False)  # check_grasps_fit warned
    render_grasp(hand, chosen, out, result=result, size=size,
                 object_parts=object_parts_of(grasp_set, chosen))
    stderr = Console(stderr=True, highlight=False)
    verdict = "geometry only" if result is None else result.verdict.value
    stderr.print(f"wrote {out} ({size[0]} × {size[1]} px, grasp {chosen.id}: {verdict})",
                 markup=False)
    if result is not None and result.verdict is Verdict.INDETERMINATE:
        stderr.print(f"[red]error:[/] the solver gave no answer for {escape(repr(chosen.id))}")
        return EXIT_ERROR
    return 0


def find_grasp(grasp_set: GraspSet, grasp_id: str, *, source: Path | str) -> Grasp:
    """The grasp with id ``grasp_id``.

    Raises
    ------
    InputError
        No such grasp (the message shows a few valid ids and the closest match).
    """
    for candidate in grasp_set.grasps:
        if candidate.id == grasp_id:
            return candidate
    ids = [g.id for g in grasp_set.grasps]
    shown = ", ".join(repr(i) for i in ids[:5]) + (f", … ({len(ids) - 5} more)"
                                                   if len(ids) > 5 else "")
    close = difflib.get_close_matches(grasp_id, ids, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    raise InputError(f"{source}: no grasp with id {grasp_id!r}; its {len(ids)} grasps are "
                     f"{shown or '(none)'}{hint}")


def object_parts_of(grasp_set: GraspSet, grasp: Grasp) -> tuple[CollisionPart, ...] | None:
    """The object's parts in the world, or None when the object cannot be found.

    The object is the pool's ``objects`` entry of the grasp's object name (its source, unit and
    pose), else the name itself when it is a built-in object or an existing mesh file. A mesh
    file is drawn as its surface (no convex decomposition).

    Raises
    ------
    GeometryError
        The mesh file cannot be read or is degenerate.
    """
    from underact.model.household import builtin_names
    from underact.model.pose import Pose

    reference = grasp_set.objects.get(grasp.object.name)
    source, unit, pose = grasp.object.name, "m", Pose.identity()
    if reference is not None:
        source, unit, pose = reference.source, reference.unit, reference.pose
    source = source.removeprefix("builtin:")
    if source in builtin_names():
        unit = "m"
    elif not Path(source).is_file():
        return None
    return _posed_parts(_load_parts(source, unit), pose)


def _load_parts(source: str, unit: str) -> tuple[CollisionPart, ...]:
    from underact.model.collision import CollisionPart
    from underact.model.objects import get_object

    obj = get_object(source, unit="mm" if unit == "mm" else "m")
    if obj.explicit_parts is not None:
        return tuple(obj.explicit_parts)
    return (CollisionPart(kind="mesh", vertices=obj.mesh.vertices, faces=obj.mesh.faces),)


def _posed_parts(parts: tuple[CollisionPart, ...], pose: Pose) -> tuple[CollisionPart, ...]:
    """The parts moved from the object frame to the world by ``pose``."""
    import dataclasses

    from underact.model.pose import quaternion_multiply

    if pose == type(pose).identity():
        return parts
    rotation = pose.rotation
    moved = []
    for part in parts:
        if part.kind == "mesh" and part.vertices is not None:
            moved.append(dataclasses.replace(part, vertices=part.vertices @ rotation.T
                                             + pose.position))
        else:
            moved.append(dataclasses.replace(
                part, position=rotation @ part.position + pose.position,
                quaternion=quaternion_multiply(pose.quaternion, part.quaternion)))
    return tuple(moved)


def _prepare_backend(backend: str) -> None:
    """Compile/load the active-set kernel under a visible status (slow only once per install)."""
    from underact.solvers import resolve_backend_name

    if resolve_backend_name(backend) != "active-set":
        return
    from underact.solvers.active_set_backend import warm_up

    with Console(stderr=True).status("loading the QP kernel (compiled once per install)"):
        warm_up()
