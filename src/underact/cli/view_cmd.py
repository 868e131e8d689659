"""``underact view``: browse a grasp file in the browser (viser), one grasp at a time.

Register with ``app.command("view", epilog=EPILOG)(view)``.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console

from underact.cli.common import HandArgument, guard
from underact.cli.render_cmd import BoundsOption, TendonForce, TotalOption

if TYPE_CHECKING:
    from underact.model.collision import CollisionPart
    from underact.model.grasp import Grasp

__all__ = ["EPILOG", "view"]

EPILOG = (
    "Opens a 3-D viewer at http://127.0.0.1:PORT (this machine only; --host 0.0.0.0 shares it "
    "on the network) and serves until Ctrl-C. The panel browses the grasps one by one, filters "
    "them by verdict, toggles forces, friction cones and the object, and traces the hand's "
    "underactuated closing from the grasp's palm pose, with a slider to scrub it. Without an "
    "actuation option the grasps are shown as geometry; with --tendon-force, --total-tension "
    "or --tension-bounds every grasp is analysed first and coloured by its verdict. With "
    "--design DESIGN.toml the panel has a slider per design parameter and closes the hand again "
    "with the values you set, to see how a design changes its shape and its closing. Needs the "
    "'view' extra: pip install 'underact\\[view]'. "
    "Example: underact view hand.xml pool.json --tendon-force hand=20"
)


def view(
    hand_file: HandArgument,
    grasps_file: Annotated[Path, typer.Argument(metavar="GRASPS.json",
                                                help="Grasp or pool file (docs/grasp-file.md).")],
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
    serve_seconds: Annotated[float | None, typer.Option(
        "--serve-seconds", min=0.0,
        help="Stop after this many seconds instead of at Ctrl-C (scripts, tests).")] = None,
) -> None:
    """Browse the grasps of GRASPS.json on HAND.xml in a 3-D browser viewer.

    Example: underact view hand.xml pool.json --tendon-force hand=20
    """
    def run() -> int:
        from underact.analysis.equilibrium import analyze_grasps
        from underact.cli.options import parse_actuation
        from underact.cli.render import progress_bar
        from underact.cli.render_cmd import object_parts_of
        from underact.design.design_file import load_design
        from underact.model.grasp_file import load_grasps
        from underact.model.hand import Hand
        from underact.report.viewer import PoolViewer

        grasp_set = load_grasps(grasps_file)
        hand = Hand.from_file(hand_file)
        results = None
        if tendon_force or total_tension is not None or tension_bounds:
            actuation = parse_actuation(tendon_forces=tendon_force or [],
                                        total_tension=total_tension,
                                        tension_bounds=tension_bounds or [])
            with progress_bar(len(grasp_set.grasps), "analysing") as advance:
                results = analyze_grasps(hand, grasp_set.grasps, actuation=actuation,
                                         backend=backend, on_failure="record",
                                         progress=lambda _: advance())
        parts: dict[str, tuple[CollisionPart, ...] | None] = {}

        def object_parts(grasp: Grasp) -> tuple[CollisionPart, ...] | None:
            if grasp.object.name not in parts:  # one object, many grasps: read it once
                parts[grasp.object.name] = object_parts_of(grasp_set, grasp)
            return parts[grasp.object.name]

        viewer = PoolViewer(hand, grasp_set.grasps, results=results, object_parts=object_parts,
                            host=host, port=port,
                            design=load_design(design) if design is not None else None)
        stderr = Console(stderr=True, highlight=False)
        stderr.print(f"viewer: {viewer.url}  ({len(grasp_set.grasps)} grasps; Ctrl-C stops)",
                     markup=False)
        try:
            if serve_seconds is None:
                while True:
                    time.sleep(3600)
            time.sleep(serve_seconds)
        except KeyboardInterrupt:
            pass
        finally:
            viewer.close()
        return 0

    guard(run)
