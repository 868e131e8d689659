"""``underact report``: a self-contained HTML report of a run folder."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from underact.cli.common import guard

EPILOG = (
    "RUN_DIR is a folder written by 'underact optimize gripper', 'underact optimize HAND.xml', "
    "'underact sweep' or 'underact search' (detected from its files). Writes OUT/index.html "
    "with the run's inputs and file hashes, its headline table (Table 1, the optimised design, "
    "the sweep's optimum and best designs, or the search's best), its figures (copied to "
    "OUT/images), per-object breakdowns and the best and worst grasps. The folder opens from "
    "disk: no server, no network. OUT is replaced only if it is an earlier report. Example: "
    "underact report runs/sdm --out runs/sdm-report"
)


def report(
    run: Annotated[Path, typer.Argument(metavar="RUN_DIR",
                                        help="Run folder of underact optimize, sweep or search.")],
    out: Annotated[Path, typer.Option(help="Report folder (created; an earlier report or an "
                                      "empty folder there is replaced, any other folder is "
                                      "refused).")] =
    Path("report"),
) -> None:
    """Write an HTML report (OUT/index.html) of a run folder, viewable offline."""
    def body() -> int:
        from underact.cli.common import console
        from underact.report.html import build_report

        result = build_report(run, out)
        count = len(result.images)
        for problem in result.problems:
            typer.echo(f"warning: {problem}", err=True)
        console().print(f"wrote {result.index} ({result.kind} run, {count} "
                        f"image{'' if count == 1 else 's'})", highlight=False, markup=False)
        return 0

    guard(body)
