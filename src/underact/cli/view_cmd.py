"""``underact view``: browse grasps in the browser (viser), one at a time.

Two sources: a hand with a grasp or pool file, or the folder of a sweep run (its rows of one
design on one object, re-run from the recorded inputs). Register with
``app.command("view", epilog=EPILOG)(view)``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console

from underact.cli.checks import check_grasps_fit, load_grasps_hand
from underact.cli.common import guard
from underact.cli.render_cmd import BoundsOption, TendonForce, TotalOption
from underact.exceptions import InputError

if TYPE_CHECKING:
    from underact.analysis.result import EquilibriumResult
    from underact.design.sweep import SweepSpec
    from underact.model.collision import CollisionPart
    from underact.model.grasp import Grasp
    from underact.report.viewer import PoolViewer

__all__ = ["EPILOG", "view"]

EPILOG = (
    "Opens a 3-D viewer at http://127.0.0.1:PORT (this machine only; --host 0.0.0.0 shares it "
    "on the network) and serves until Ctrl-C. The panel browses the grasps one by one, filters "
    "them by verdict, toggles forces, friction cones and the object, and traces the hand's "
    "underactuated closing from the grasp's palm pose, with a slider to scrub it. Without an "
    "actuation option the grasps are shown as geometry; with --tendon-force, --total-tension "
    "or --tension-bounds every grasp is analysed first and coloured by its verdict. With "
    "--design DESIGN.toml the panel has a slider per design parameter and closes the hand again "
    "with the values you set, to see how a design changes its shape and its closing. Given the "
    "folder of a sweep or search run instead, it re-runs one design's rows on one object "
    "(--sweep-design, default the sweep's optimum or the search's best; --object, default the "
    "first) and shows their final grasps coloured by verdict, with the run's design parameters "
    "as sliders; each object chosen in the panel is re-run once and kept. Needs the 'view' extra: "
    "pip install 'underact\\[view]'. Examples: underact view hand.xml pool.json "
    "--tendon-force hand=20;  underact view runs/sdm --object mug"
)


def view(
    target: Annotated[Path, typer.Argument(
        metavar="HAND.xml|RUN", help="MJCF (or URDF) hand file, a built-in hand's name, or the "
                                           "folder of a sweep or search run.")],
    grasps_file: Annotated[Path | None, typer.Argument(
        metavar="[GRASPS.json]", help="Grasp or pool file (docs/grasp-file.md), with a HAND.xml.",
        show_default=False)] = None,
    tendon_force: TendonForce = None,
    total_tension: TotalOption = None,
    tension_bounds: BoundsOption = None,
    host: Annotated[str, typer.Option(
        help="Address to listen on; 127.0.0.1 keeps the viewer on this machine.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(
        min=1, max=65535, help="Port (the next free one when taken).")] = 8080,
    backend: Annotated[str, typer.Option(
        help="QP backend when analysing: auto | active-set | nnls | piqp | clarabel.")] = "auto",
    design: Annotated[Path | None, typer.Option(
        metavar="DESIGN.toml",
        help="Design space of the hand, as for sweep and optimize: one slider per parameter, "
             "for closing the hand with other moment arms or stiffnesses.")] = None,
    sweep_design: Annotated[int | None, typer.Option(
        "--sweep-design", min=0, help="RUN: the design index (results.csv) whose rows to show; "
                                      "default the optimum (a search: its best).")] = None,
    sweep_object: Annotated[str | None, typer.Option(
        "--object", help="RUN: the object whose approaches to show; default the first.")] = None,
    serve_seconds: Annotated[float | None, typer.Option(
        "--serve-seconds", min=0.0,
        help="Stop after this many seconds instead of at Ctrl-C (scripts, tests).")] = None,
) -> None:
    """Browse the grasps of GRASPS.json on HAND.xml, or of a sweep or search run, in 3-D.

    Example: underact view hand.xml pool.json --tendon-force hand=20
    """
    def run() -> int:
        if target.is_dir():
            given = [name for name, value in (
                ("GRASPS.json", grasps_file), ("--tendon-force", tendon_force),
                ("--total-tension", total_tension), ("--tension-bounds", tension_bounds),
                ("--design", design)) if value is not None and value != []]
            if given:
                raise InputError(f"{target}: a sweep run brings its own grasps, forces and "
                                 f"design space; leave out {', '.join(given)}")
            viewer = _sweep_viewer(target, sweep_design, sweep_object, host=host, port=port)
        else:
            from underact.model.builtin_hands import BUILTIN_HANDS

            if not target.exists() and str(target) not in BUILTIN_HANDS:
                raise InputError(f"{target}: no such hand file, built-in hand or run folder")
            if grasps_file is None:
                raise InputError(f"{target}: give the GRASPS.json to view with this hand (or "
                                 "the folder of a sweep run instead of a hand)")
            if sweep_design is not None or sweep_object is not None:
                raise InputError("--sweep-design and --object are for sweep run folders")
            viewer = _file_viewer(target, grasps_file, tendon_force, total_tension,
                                  tension_bounds, backend, design, host=host, port=port)
        _serve(viewer, serve_seconds)
        return 0

    guard(run)


def _file_viewer(hand_file: Path, grasps_file: Path, tendon_force: list[str] | None,
                 total_tension: float | None, tension_bounds: list[str] | None, backend: str,
                 design: Path | None, *, host: str, port: int) -> PoolViewer:
    from underact.analysis.equilibrium import analyze_grasps
    from underact.cli.options import parse_actuation
    from underact.cli.render import progress_bar
    from underact.cli.render_cmd import object_parts_of
    from underact.design.design_file import load_design
    from underact.model.grasp_file import load_grasps
    from underact.report.viewer import PoolViewer

    grasp_set = load_grasps(grasps_file)
    hand = load_grasps_hand(hand_file, grasps_file, grasp_set.hand_sha256)
    check_grasps_fit(hand, grasp_set.grasps, grasps_file)
    results = None
    if tendon_force or total_tension is not None or tension_bounds:
        actuation = parse_actuation(tendon_forces=tendon_force or [],
                                    total_tension=total_tension,
                                    tension_bounds=tension_bounds or [])
        with progress_bar(len(grasp_set.grasps), "analysing") as advance:
            results = analyze_grasps(hand, grasp_set.grasps, actuation=actuation,
                                     backend=backend, on_failure="record",
                                     progress=lambda _: advance(), check_fit=False)
    parts: dict[str, tuple[CollisionPart, ...] | None] = {}

    def object_parts(grasp: Grasp) -> tuple[CollisionPart, ...] | None:
        if grasp.object.name not in parts:  # one object, many grasps: read it once
            parts[grasp.object.name] = object_parts_of(grasp_set, grasp)
        return parts[grasp.object.name]

    return PoolViewer(hand, grasp_set.grasps, results=results, object_parts=object_parts,
                      host=host, port=port,
                      design=load_design(design) if design is not None else None)


def _sweep_viewer(run_folder: Path, design: int | None, obj: str | None, *, host: str,
                  port: int) -> PoolViewer:
    """The final grasps of one design's rows on one object, re-run, with the run's sliders.

    With several objects the panel gets an ``object`` choice that re-runs another one.
    """
    from underact.design.sweep import grid_space
    from underact.design.sweep_replay import object_names, run_design, spec_from_run
    from underact.report.viewer import PoolViewer

    spec = spec_from_run(run_folder)
    design, values = run_design(run_folder, spec, design)
    names = object_names(spec)
    obj = obj if obj is not None else names[0]
    shown = _ShownDesign(spec, design, values)
    rows = shown.rows(obj, progress=True)
    space = grid_space(spec)
    viewer = PoolViewer(spec.hand, rows.grasps, results=rows.results,
                        object_parts=lambda _: rows.parts, host=host, port=port, design=space)
    by_name = dict(zip((a.name for a in spec.grid), values, strict=True))
    viewer.set_design([by_name[p.name] for p in space.parameters])
    Console(stderr=True, highlight=False).print(f"{run_folder}: design {design}, "
                                                f"{rows.summary}", markup=False)
    if len(names) > 1:
        gui = viewer.server.gui
        choice = gui.add_dropdown("object", names, initial_value=obj)
        status = gui.add_markdown(rows.summary)
        choice.on_update(lambda _: _switch_object(viewer, shown, str(choice.value), status))
    return viewer


@dataclass(frozen=True, slots=True)
class _ShownDesign:
    """The design a sweep viewer shows, and the objects' rows re-run so far (kept)."""

    spec: SweepSpec
    design: int
    values: tuple[float, ...]
    cache: dict[str, _SweepRows] = field(default_factory=dict)

    def rows(self, obj: str, *, progress: bool) -> _SweepRows:
        """``obj``'s rows of the design, re-run on the first call and kept."""
        if obj not in self.cache:
            self.cache[obj] = _SweepRows.of(self.spec, self.design, self.values, obj,
                                            progress=progress)
        return self.cache[obj]


@dataclass(frozen=True, slots=True)
class _SweepRows:
    """The rows of one design on one object that touch at the end, re-run."""

    grasps: list[Grasp]
    results: list[EquilibriumResult | None]
    parts: tuple[CollisionPart, ...]
    summary: str

    @classmethod
    def of(cls, spec: SweepSpec, design: int, values: tuple[float, ...], obj: str, *,
           progress: bool) -> _SweepRows:
        from underact.cli.render import progress_bar
        from underact.design.sweep_replay import object_grasps, replay

        indices = object_grasps(spec, obj)
        replays = []
        with progress_bar(len(indices) if progress else 0, f"re-running {obj}") as advance:
            for grasp in indices:
                replays.append(replay(spec, design, grasp, values=values))
                advance()
        shown = [(r.grasp, r.closing.final) for r in replays
                 if r.grasp is not None and r.closing is not None]
        if not shown:
            raise InputError(f"no approach of design {design} touches {obj!r} at the end: "
                             "nothing to show")
        return cls([grasp for grasp, _ in shown], [final for _, final in shown],
                   tuple(replays[0].obj.collision_parts()),
                   f"{obj}: {len(shown)} of {len(replays)} approaches touch at the end")


def _switch_object(viewer: PoolViewer, shown: _ShownDesign, obj: str, status: Any) -> None:
    """Browse ``obj``'s rows (the panel's object choice), re-run the first time it is chosen."""
    status.content = f"re-running {obj}…"
    try:
        rows = shown.rows(obj, progress=False)
    except InputError as err:
        status.content = str(err)
        return
    viewer.set_grasps(rows.grasps, results=rows.results, object_parts=lambda _: rows.parts)
    status.content = rows.summary


def _serve(viewer: PoolViewer, serve_seconds: float | None) -> None:
    stderr = Console(stderr=True, highlight=False)
    stops = "Ctrl-C stops" if serve_seconds is None else f"stops after {serve_seconds:g} s"
    stderr.print(f"viewer: {viewer.url}  ({len(viewer.grasps)} grasps; {stops})", markup=False)
    try:
        if serve_seconds is None:
            while True:
                time.sleep(3600)
        time.sleep(serve_seconds)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()
