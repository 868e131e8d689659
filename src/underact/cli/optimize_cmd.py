"""``underact optimize``: the global design QP (the paper's gripper study)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from underact.cli.common import guard

optimize_app = typer.Typer(help="Global design optimisation over a grasp pool (paper §4.3).",
                           no_args_is_help=True)

_GRIPPER_EPILOG = (
    "Builds the default pool (15 built-in objects, fully actuated closing, force closure, plus "
    "transposes) with the paper's gripper unless --pool is given, then runs the paper's "
    "protocol: stage 1 routes with springs off, stage 2 springs (1-2 N·mm/rad) with routes "
    "fixed; optimisation 1 with r = 5 mm, d = 20 mm; optimisation 2 with 3 <= r <= 10, "
    "15 <= d <= 22, r + d = 25 mm; |l_i| <= 5 mm; both fingers share parameters. Writes "
    "table1.md/.csv, unbalanced.csv and fig6.png (per-grasp unbalanced joint torque, ad-hoc vs "
    "optimised), the optimised hands as MJCF, pool.json and solver.log to OUT. "
    "Example: underact optimize gripper --out runs/gripper"
)


@optimize_app.command("gripper", epilog=_GRIPPER_EPILOG)
def gripper(
    out: Annotated[Path, typer.Option(help="Run folder (created).")] = Path("runs/gripper"),
    pool: Annotated[Path | None, typer.Option(help="Use this pool (made with the paper "
                                              "gripper) instead of generating one.")] = None,
    spacing: Annotated[float, typer.Option(min=1e-3, help="Approach grid spacing of the "
                                           "generated pool [m].")] = 0.03,
    workers: Annotated[int, typer.Option(min=1, help="Processes for pool generation.")] = 1,
) -> None:
    """The paper's gripper study: Table 1 and Fig 6, from a clean checkout."""
    def run() -> int:
        from underact.cli.optimize_run import run_gripper

        return run_gripper(out=out, pool=pool, spacing=spacing, workers=workers)

    guard(run)
