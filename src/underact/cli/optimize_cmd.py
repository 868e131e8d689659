"""``underact optimize``: the global design QP (the paper's gripper study, or any hand)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from underact.cli.common import guard

EPILOG = (
    "TARGET 'gripper': builds the default pool (15 built-in objects, fully actuated closing, "
    "force closure, plus transposes) with the paper's gripper unless --pool is given, then runs "
    "the paper's protocol: stage 1 routes with springs off, stage 2 springs (1-2 N·mm/rad) with "
    "routes fixed; optimisation 1 with r = 5 mm, d = 20 mm; optimisation 2 with 3 <= r <= 10, "
    "15 <= d <= 22, r + d = 25 mm; |l_i| <= 5 mm; both fingers share parameters. Writes "
    "table1.md/.csv, unbalanced.csv and fig6.png (per-grasp unbalanced joint torque, ad-hoc vs "
    "optimised), the optimised hands as MJCF, pool.json and solver.log to OUT. "
    "TARGET HAND.xml: needs --pool and --design DESIGN.toml (fixed-tendon moment arms and joint "
    "stiffnesses with bounds and equalities, see underact.design.design_file); writes "
    "design.json, unbalanced.csv and fig6.png (the MJCF's own design, clipped to the bounds "
    "and evaluated as it is, without the file's equalities, against the optimised one) and the "
    "optimised MJCF. "
    "Examples: underact optimize gripper --out runs/gripper;  underact optimize hand.xml "
    "--pool pool.json --design design.toml --out runs/x"
)


def optimize(
    target: Annotated[str, typer.Argument(
        metavar="TARGET", help="'gripper' (the paper's study), or HAND.xml: a hand file or a "
                               "built-in hand's name (e.g. two-finger).")],
    out: Annotated[Path | None, typer.Option(
        help="Run folder: new, empty, or an earlier optimize run of the same target (default: "
             "runs/gripper for 'gripper', runs/HAND-optimize for HAND.xml).")] = None,
    pool: Annotated[Path | None, typer.Option(help="Pool to optimise over (for 'gripper': "
                                              "made with the paper gripper; default: "
                                              "generated).")] = None,
    design: Annotated[Path | None, typer.Option(help="DESIGN.toml (HAND.xml targets).")] =
    None,
    spacing: Annotated[float | None, typer.Option(
        min=1e-3, help="'gripper' without --pool: approach grid spacing of the generated pool, "
                       "in m (default 0.03).")] = None,
    workers: Annotated[int | None, typer.Option(
        min=1, help="'gripper' without --pool: processes for pool generation (default 1).")
    ] = None,
) -> None:
    """Optimise linearly entering design parameters over a whole grasp pool (paper §4.3)."""
    def run() -> int:
        from underact.cli.optimize_run import run_gripper, run_hand
        from underact.exceptions import InputError

        generating = target == "gripper" and pool is None
        unused = [name for name, value in (("--spacing", spacing), ("--workers", workers))
                  if value is not None and not generating]
        if target == "gripper" and design is not None:
            unused.append("--design")
        if unused:
            raise InputError(f"optimize {target}: {', '.join(unused)} would be ignored ("
                             "--design is for HAND.xml targets; --spacing and --workers for "
                             "'gripper' without --pool); leave them out")
        if target == "gripper":
            return run_gripper(out=out or Path("runs/gripper"), pool=pool,
                               spacing=0.03 if spacing is None else spacing,
                               workers=workers or 1)
        return run_hand(hand_file=Path(target), pool=pool, design=design,
                        out=out or Path("runs") / f"{Path(target).stem}-optimize")

    guard(run)

