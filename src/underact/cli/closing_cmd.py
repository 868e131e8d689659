"""``underact closing``: re-run one evaluation of a sweep run and write its closing, step by step.

Register with ``app.command("closing", epilog=EPILOG)(closing)``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape

from underact.cli.checks import check_output_file
from underact.cli.common import console, guard

__all__ = ["EPILOG", "closing"]

EPILOG = (
    "RUN is the folder of an 'underact sweep' or 'underact search' (its summary.json or "
    "search.json, and results.sqlite); DESIGN and GRASP are the indices of results.csv (for a "
    "search, DESIGN is the evaluation's number in its history). The evaluation is re-run from "
    "the inputs the run recorded (hand and mesh files are found by name and accepted only with "
    "the recorded fingerprints) and checked against the stored row: a re-run that does not "
    "reproduce it is an error. --out writes the closing as JSON: the force fraction s and the "
    "posture of every step, the contact events with their verdicts and the final analysis. "
    "--png draws one panel per contact event and the final posture. Example: underact closing "
    "runs/sdm --design 15 --grasp 978 --out closing.json --png closing.png"
)


def closing(
    run_folder: Annotated[Path, typer.Argument(metavar="RUN",
                                               help="Folder of a sweep or search run.")],
    design: Annotated[int, typer.Option(min=0, help="Design index (results.csv).")],
    grasp: Annotated[int, typer.Option(min=0, help="Grasp index (results.csv).")],
    out: Annotated[Path | None, typer.Option(
        metavar="FILE.json", help="Write the closing trajectory and its analyses.")] = None,
    png: Annotated[Path | None, typer.Option(
        metavar="FILE.png", help="Draw the closing, one panel per contact event.")] = None,
) -> None:
    """Re-run one evaluation of a sweep and show its closing, event by event."""
    def run() -> int:
        from underact.atomic import write_json_atomic
        from underact.design.store import SweepStore
        from underact.design.sweep_replay import (
            closing_document,
            is_search_run,
            replay,
            row_differences,
            row_values,
            spec_from_run,
        )
        from underact.exceptions import InputError

        if out is not None:  # before the re-run: a bad path wastes no work
            check_output_file(out, run_folder / "results.sqlite", option="--out")
        if png is not None:
            check_output_file(png, run_folder / "results.sqlite", option="--png", suffix=".png")
        spec = spec_from_run(run_folder)
        with SweepStore.open_read_only(run_folder / "results.sqlite") as store:
            stored = store.row(design, grasp)
        values = None
        if is_search_run(run_folder):  # a search's designs are its rows' values
            if stored is None:
                raise InputError(f"{run_folder}: the search stored no row for design {design}, "
                                 f"grasp {grasp}")
            values = row_values(spec, stored)
        again = replay(spec, design, grasp, trajectory=True, values=values)
        if stored is not None and (wrong := row_differences(spec, again, stored)):
            raise InputError(f"{run_folder}: the re-run of design {design}, grasp {grasp} does "
                             f"not reproduce the stored row ({'; '.join(wrong)})")
        document = {"run": str(run_folder), **closing_document(spec, design, grasp, again,
                                                                stored)}
        _print_closing(document)
        if out is not None:
            write_json_atomic(out, document)
        if png is not None and again.closing is not None:
            from underact.report.render import plot_closing_snapshots

            plot_closing_snapshots(again.hand, again.obj.collision_parts(), again.closing.trace,
                                   png, title=f"{again.obj.name}, design {design}, grasp {grasp}")
        elif png is not None:
            Console(stderr=True).print(f"{png} not drawn: the approach touched nothing, so there "
                                       "is no closing to draw", highlight=False, markup=False)
        drawn = png if again.closing is not None else None
        written = [str(p) for p in (out, drawn) if p is not None]
        if written:
            Console(stderr=True).print(f"wrote {', '.join(written)}", highlight=False,
                                       markup=False)
        return 0

    guard(run)


def _print_closing(document: dict[str, object]) -> None:
    out = console()
    values = document["design_values"]
    assert isinstance(values, dict)
    design = ", ".join(f"{k} = {v:g}" for k, v in values.items())
    stored = "not stored yet" if document["stored_row"] is None else "reproduces the stored row"
    out.print(escape(f"{document['object']}, approach {document['approach']}, design "
                     f"{document['design']} ({design}), grasp {document['grasp']}: "
                     f"{document['verdict']} ({stored})"), highlight=False, soft_wrap=True)
    events = document["events"]
    assert isinstance(events, list)
    for i, event in enumerate(events, start=1):
        touched = ", ".join(event["touched"]) or "—"
        out.print(escape(f"  event {i}: s = {event['s']:.3f}, {touched} touched, "
                         f"{event['contacts']} contacts: {event['verdict'] or 'not analysed'}"),
                  highlight=False, soft_wrap=True)
    final = document["final"]
    if isinstance(final, dict):
        out.print(escape(f"  final: s = {final['s']:.3f}, {final['contacts']} contacts"),
                  highlight=False, soft_wrap=True)
