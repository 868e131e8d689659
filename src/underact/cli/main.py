"""The ``underact`` command.

Exit codes: 0 the command ran; 1 an underact error (bad input, solver failure), printed without a
traceback unless ``--debug``; 2 a usage error; 3 with ``--fail-on-unstable`` when some grasp is
not ``stable``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console
from rich.markup import escape

from underact.cli.checks import check_grasps_fit, check_output_file, load_grasps_hand
from underact.cli.common import (
    EXIT_ERROR,
    EXIT_NOT_STABLE,
    STATE,
    HandArgument,
    console,
    guard,
    make_folder,
)

if TYPE_CHECKING:
    from underact.model.hand import Hand

app = typer.Typer(
    name="underact",
    help="Will the grasps of a compliant, underactuated tendon hand hold? Quasistatic "
         "analysis (stable | unbalanced | slip) after Ciocarlie & Allen.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _register_subcommands() -> None:
    from underact.cli.optimize_cmd import EPILOG, optimize
    from underact.cli.pool_cmd import objects_app, pool_app

    app.add_typer(pool_app, name="pool")
    app.add_typer(objects_app, name="objects")
    app.command("optimize", epilog=EPILOG)(optimize)
    from underact.cli.sweep_cmd import SEARCH_EPILOG, SWEEP_EPILOG, search, sweep

    app.command("sweep", epilog=SWEEP_EPILOG)(sweep)
    app.command("search", epilog=SEARCH_EPILOG)(search)
    from underact.cli.closing_cmd import EPILOG as CLOSING_EPILOG
    from underact.cli.closing_cmd import closing

    app.command("closing", epilog=CLOSING_EPILOG)(closing)
    from underact.cli.render_cmd import EPILOG as RENDER_EPILOG
    from underact.cli.render_cmd import render

    app.command("render", epilog=RENDER_EPILOG)(render)
    from underact.cli.report_cmd import EPILOG as REPORT_EPILOG
    from underact.cli.report_cmd import report

    app.command("report", epilog=REPORT_EPILOG)(report)
    from underact.cli.view_cmd import EPILOG as VIEW_EPILOG
    from underact.cli.view_cmd import view

    app.command("view", epilog=VIEW_EPILOG)(view)


_register_subcommands()


@app.callback()
def _root(debug: Annotated[bool, typer.Option(
        "--debug", help="Show tracebacks for underact errors.")] = False) -> None:
    STATE["debug"] = debug


TendonForce = Annotated[list[str] | None, typer.Option(
    "--tendon-force", "-t", metavar="NAME=N",
    help="Known actuator force [N] (repeatable). Unnamed actuators pull 0 N.")]
TotalOption = Annotated[float | None, typer.Option(
    "--total-tension", metavar="N",
    help="Free actuator forces that sum to N [N] (the paper's normalisation).")]
BoundsOption = Annotated[list[str] | None, typer.Option(
    "--tension-bounds", metavar="NAME=LO:HI",
    help="Free actuator force within [LO, HI] N (repeatable; LO or HI may be empty).")]
JsonOption = Annotated[bool, typer.Option(
    "--json", help="Print one JSON document (docs/analysis-json.md) instead of tables.")]


_ANALYZE_EPILOG = (
    "Actuation, choose one: --tendon-force hand=20 asks 'does 20 N hold every grasp?'; "
    "--total-tension 20 asks 'which forces summing to 20 N balance it best?'; "
    "--tension-bounds hand=5:30 the same within bounds. Verdicts: stable (balanced), "
    "unbalanced (legal forces, residual wrench), slip (certified: no legal forces can meet "
    "joint equilibrium). Exit codes: 0 ran, 1 error, 2 usage, 3 --fail-on-unstable tripped. "
    "JSON schema: docs/analysis-json.md; grasp file: docs/grasp-file.md."
)


@app.command(epilog=_ANALYZE_EPILOG)
def analyze(
    hand_file: HandArgument,
    grasps_file: Annotated[Path, typer.Argument(metavar="GRASPS.json",
                                                help="Grasp file (docs/grasp-file.md).")],
    tendon_force: TendonForce = None,
    total_tension: TotalOption = None,
    tension_bounds: BoundsOption = None,
    backend: Annotated[str, typer.Option(
        help="QP backend: auto (active-set if numba imports, else nnls) | active-set | nnls | "
             "piqp | clarabel.")] = "auto",
    friction_edges: Annotated[int, typer.Option(min=3, help="Edges per friction cone.")] = 8,
    as_json: JsonOption = False,
    out: Annotated[Path | None, typer.Option(
        help="Also write the JSON document to this file (atomically).")] = None,
    details: Annotated[bool, typer.Option(help="Per-contact force tables.")] = False,
    fail_on_unstable: Annotated[bool, typer.Option(
        help="Exit with code 3 if any grasp is not stable.")] = False,
) -> None:
    """Analyse every grasp of GRASPS.json with HAND.xml and print verdicts and forces.

    Example: underact analyze hand.xml grasps.json --tendon-force hand=20
    """
    def run() -> int:
        from underact.cli.options import parse_actuation

        actuation = parse_actuation(tendon_forces=tendon_force or [],
                                    total_tension=total_tension,
                                    tension_bounds=tension_bounds or [])
        if out is not None:
            check_output_file(out, hand_file, grasps_file)
        return _analyze_files(hand_file, grasps_file, actuation=actuation, backend=backend,
                              friction_edges=friction_edges, as_json=as_json, out=out,
                              details=details, fail_on_unstable=fail_on_unstable)

    guard(run)


@app.command()
def demo(
    out: Annotated[Path, typer.Option(help="Folder for the example hand and grasp files.")] =
    Path("runs/demo"),
    as_json: JsonOption = False,
) -> None:
    """Write the built-in planar gripper and its grasps to OUT, then analyse them."""
    def run() -> int:
        from underact.analysis.actuation import GivenTension
        from underact.atomic import write_text_atomic
        from underact.model.demo import DEMO_TENSION_N, demo_grasps, demo_hand_xml
        from underact.model.grasp_file import save_grasps

        make_folder(out)
        hand_path, grasps_path = out / "planar_gripper.xml", out / "grasps.json"
        _check_demo_files(hand_path, grasps_path, demo_hand_xml())
        write_text_atomic(hand_path, demo_hand_xml())
        save_grasps(grasps_path, demo_grasps(), hand_path=hand_path.name,
                    metadata={"source": "underact demo"})
        if not as_json:
            Console(stderr=True).print(
                f"wrote {hand_path} and {grasps_path}; analysing with "
                f"--tendon-force hand={DEMO_TENSION_N:g}")
        return _analyze_files(hand_path, grasps_path,
                              actuation=GivenTension({"hand": DEMO_TENSION_N}), backend="auto",
                              friction_edges=8, as_json=as_json, out=None, details=False,
                              fail_on_unstable=False)

    guard(run)


def _check_demo_files(hand_path: Path, grasps_path: Path, hand_xml: str) -> None:
    """Refuse to overwrite files of the demo's names that an earlier demo did not write."""
    from underact.exceptions import InputError

    def demos(path: Path) -> bool:
        try:
            if path == hand_path:
                return path.read_text(encoding="utf-8") == hand_xml
            document = json.loads(path.read_text(encoding="utf-8"))
            return bool(document.get("metadata", {}).get("source") == "underact demo")
        except (OSError, ValueError, AttributeError):
            return False

    for path in (hand_path, grasps_path):
        if path.exists() and not demos(path):
            raise InputError(f"{path}: exists and was not written by 'underact demo'; refusing "
                             "to overwrite it: choose another --out")


def _exported_mjcf(model: Hand, hand_file: Path, urdf: bool, mjcf: Path) -> str:
    """What ``hand --mjcf`` writes; a file already there is only rewritten if it is the same."""
    from underact.exceptions import InputError
    from underact.model.builtin_hands import builtin_hand_xml, builtin_name

    named = str(hand_file).replace("--", "- -")  # '--' may not appear in a comment
    builtin = builtin_name(model)
    source = ("built-in hand" if builtin else "URDF" if urdf else "MJCF") + f" {named}"
    text = (f"<!-- written by underact from the {source}; add <tendon>, <actuator> and joint "
            "stiffness/springref here -->\n"  # a built-in's own text (MuJoCo's writer rounds)
            + (builtin_hand_xml(builtin) if builtin else str(model.make_spec().to_xml())))
    if mjcf.is_file() and mjcf.read_text(encoding="utf-8", errors="replace") != text:
        raise InputError(f"--mjcf {mjcf}: the file exists (your edits, or another file) and "
                         "writing would replace it; choose another name or remove it first")
    return text


@app.command()
def hand(
    hand_file: HandArgument,
    mjcf: Annotated[Path | None, typer.Option(
        metavar="OUT.xml", help="Also write the MJCF MuJoCo compiles the hand to: for a URDF, "
                                "the file to add tendons, actuators and joint springs to "
                                "(URDF has none).")] = None,
) -> None:
    """Show what underact reads from a hand: joints, springs, limits, tendons, actuators.

    HAND.xml may also name a built-in hand (paper-gripper, two-finger, planar-gripper, sdm);
    with --mjcf its MJCF is written, to edit or to analyse grasps with.

    Example: underact hand gripper.urdf --mjcf gripper.xml
    """
    def run() -> int:
        from underact.atomic import write_text_atomic
        from underact.cli.render import render_hand
        from underact.model.builtin_hands import load_hand
        from underact.model.urdf import is_urdf

        if mjcf is not None:
            check_output_file(mjcf, hand_file, option="--mjcf")
        model = load_hand(hand_file)  # a file, or a built-in hand by name
        urdf = is_urdf(hand_file)
        text = _exported_mjcf(model, hand_file, urdf, mjcf) if mjcf is not None else ""
        render_hand(model, console())
        if urdf and not model.actuator_names:
            Console(stderr=True).print(
                f"note: {hand_file} has no tendons, actuators or joint springs (URDF cannot "
                "declare them): write its MJCF with --mjcf OUT.xml and add them there "
                "(docs/conventions.md, URDF hands)", highlight=False, markup=False,
                soft_wrap=True)
        elif not model.actuator_names:
            Console(stderr=True).print(f"note: {hand_file} has no tendon actuators: only its "
                                       "joint springs can press on an object", highlight=False,
                                       markup=False, soft_wrap=True)
        if mjcf is not None:
            write_text_atomic(mjcf, text)
            Console(stderr=True).print(f"wrote {mjcf}", highlight=False, markup=False)
        return 0

    guard(run)


@app.command()
def backends() -> None:
    """List the QP backends and whether they are installed."""
    from underact.solvers import BACKENDS, available_backends

    found = set(available_backends())
    console = Console()
    for name in BACKENDS:
        console.print(f"{name:10s} {'installed' if name in found else 'missing'}")


def _analyze_files(hand_file: Path, grasps_file: Path, *, actuation: Any, backend: str,
                   friction_edges: int, as_json: bool, out: Path | None, details: bool,
                   fail_on_unstable: bool) -> int:
    from underact.analysis.equilibrium import analyze_grasps
    from underact.analysis.result import Verdict
    from underact.atomic import write_json_atomic
    from underact.cli.render import progress_bar, render_results
    from underact.model.grasp_file import load_grasps

    grasp_set = load_grasps(grasps_file)
    hand_model = load_grasps_hand(hand_file, grasps_file, grasp_set.hand_sha256)
    check_grasps_fit(hand_model, grasp_set.grasps, grasps_file)
    _prepare_backend(backend)
    with progress_bar(len(grasp_set), "analysing grasps") as advance:
        results = analyze_grasps(hand_model, grasp_set.grasps, actuation=actuation,
                                 backend=backend, friction_edges=friction_edges,
                                 progress=lambda _: advance(), check_fit=False)
    document = [r.to_dict() for r in results]
    if out is not None:
        write_json_atomic(out, document)
    if as_json:
        sys.stdout.write(json.dumps(document, indent=2) + "\n")
    else:
        render_results(results, console(), details=details)
    failed = [r.grasp_id for r in results if r.verdict is Verdict.INDETERMINATE]
    if failed:
        Console(stderr=True).print(f"[red]error:[/] the solver gave no answer for "
                                   f"{escape(str(failed))}")
        return EXIT_ERROR
    if fail_on_unstable and any(r.verdict is not Verdict.STABLE for r in results):
        return EXIT_NOT_STABLE
    return 0


def _prepare_backend(backend: str) -> None:
    """Compile/load the active-set kernel under a visible status (slow only once per install)."""
    from underact.solvers import resolve_backend_name

    if resolve_backend_name(backend) != "active-set":
        return
    from underact.solvers.active_set_backend import warm_up

    with Console(stderr=True).status("loading the QP kernel (compiled once per install, "
                                     "about 15 s)"):
        warm_up()


def main() -> None:
    """Console-script entry point."""
    app()


if __name__ == "__main__":
    main()
