"""Human-readable rendering of analysis results (rich tables)."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager

import numpy as np
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from underact.analysis.result import EquilibriumResult, Verdict
from underact.model.hand import Hand

__all__ = ["progress_bar", "render_hand", "render_results"]

_STYLE = {Verdict.STABLE: "bold green", Verdict.UNBALANCED: "bold yellow",
          Verdict.SLIP: "bold red", Verdict.INDETERMINATE: "bold magenta"}


def _fmt(value: float, digits: int = 4) -> str:
    return "—" if not np.isfinite(value) else f"{value:.{digits}g}"


def render_results(results: Sequence[EquilibriumResult], console: Console, *,
                   details: bool) -> None:
    """Print a summary table, then (with ``details``) one contact table per grasp."""
    table = Table(title="Grasp equilibrium (paper eq 7–8)", title_justify="left")
    for column, justify in (("grasp", "left"), ("verdict", "left"), ("|w| [N]", "right"),
                            ("|w|/F", "right"), ("actuator forces [N]", "left"),
                            ("min f_n [N]", "right"), ("solver", "left")):
        table.add_column(column, justify=justify, no_wrap=column == "grasp")  # type: ignore[arg-type]
    for r in results:
        tensions = escape(", ".join(f"{n}={_fmt(t, 3)}" for n, t in
                                    zip(r.actuator_names, r.actuator_forces, strict=True)))
        relative = r.residual_norm / r.actuation_scale
        table.add_row(escape(r.grasp_id), f"[{_STYLE[r.verdict]}]{r.verdict.value}[/]",
                      _fmt(r.residual_norm, 3), _fmt(relative, 2), tensions,
                      _fmt(float(np.min(r.normal_forces)), 3),
                      f"{r.solver.backend}:{r.solver.status.value} "
                      f"{r.solver.solve_time_s * 1e3:.2f} ms")
    console.print(table)
    counts = {v: sum(r.verdict is v for r in results) for v in Verdict}
    console.print("  ".join(f"[{_STYLE[v]}]{v.value}[/] {n}" for v, n in counts.items() if n))
    if details:
        for r in results:
            console.print(_contact_table(r))


def _contact_table(result: EquilibriumResult) -> Table:
    table = Table(title=f"{escape(result.grasp_id)}: contacts ({result.verdict.value})",
                  title_justify="left")
    for column in ("#", "body", "f_n [N]", "|f_t| [N]", "f (world) [N]"):
        table.add_column(column)
    for i, (body, fn, ft, f) in enumerate(zip(result.contact_bodies, result.normal_forces,
                                              result.tangential_forces, result.contact_forces,
                                              strict=True)):
        table.add_row(str(i), escape(body), _fmt(fn), _fmt(float(np.linalg.norm(ft))),
                      escape("[" + ", ".join(_fmt(v, 3) for v in f) + "]"))
    if result.verdict is Verdict.SLIP:
        table.caption = (f"no legal contact forces: certified gap ≥ "
                         f"{result.infeasibility_margin:.3g} (relative joint-torque units)")
    return table


def render_hand(hand: Hand, console: Console) -> None:
    """Joints (type, range, stiffness, rest), tendons and actuators of a hand."""
    table = Table(title=escape(f"{hand.source}: base body {hand.base_body!r}"),
                  title_justify="left")
    for column in ("joint", "type", "range", "stiffness", "rest"):
        table.add_column(column)
    unit = {"hinge": ("rad", "N·m/rad"), "slide": ("m", "N/m")}
    for name, kind, (lo, hi), k, rest in zip(hand.joint_names, hand.joint_types,
                                             hand.joint_ranges, hand.joint_stiffness,
                                             hand.spring_reference, strict=True):
        length, spring = unit[kind]
        table.add_row(escape(name), kind, escape(f"[{lo:.4g}, {hi:.4g}] {length}"),
                      f"{k:.4g} {spring}", f"{rest:.4g} {length}")
    console.print(table)
    _render_tendons(hand, console)
    ratio = hand.actuation.tendon_ratio
    actuators = Table(title="actuators → tendon tensions (δ = R a)", title_justify="left")
    actuators.add_column("actuator")
    actuators.add_column("tendons (ratio)")
    for k, name in enumerate(hand.actuator_names):
        pulled = ", ".join(f"{t} ({ratio[i, k]:.4g})" for i, t in enumerate(hand.tendon_names)
                           if ratio[i, k] > 0)
        actuators.add_row(escape(name), escape(pulled))
    console.print(actuators)


def _render_tendons(hand: Hand, console: Console) -> None:
    """Each tendon's moment arms at the rest posture, r = −∂L/∂θ (> 0 flexes the joint)."""
    if not hand.tendon_names:
        return
    from underact.model.pose import Pose

    kinematics = hand.compute_kinematics(hand.spring_reference.copy(), base_pose=Pose.identity(),
                                         contact_bodies=[], contact_points=np.zeros((0, 3)),
                                         limit_tolerance=0.0)
    arms = -kinematics.tendon_jacobian
    tendons = Table(title="tendons: moment arms at rest, r = −∂L/∂θ [m | 1]",
                    title_justify="left")
    tendons.add_column("tendon")
    tendons.add_column("joint: moment arm")
    for i, name in enumerate(hand.tendon_names):
        cells = ", ".join(f"{joint} {arms[i, j]:.4g}" for j, joint in enumerate(hand.joint_names)
                          if abs(arms[i, j]) > 1e-12)
        tendons.add_row(escape(name), escape(cells or "(no joint)"))
    console.print(tendons)


@contextmanager
def progress_bar(total: int, description: str) -> Iterator[Callable[[], None]]:
    """A rich progress bar on stderr (hidden when stderr is not a terminal)."""
    progress = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                        TimeRemainingColumn(), console=Console(stderr=True), transient=True,
                        disable=not sys.stderr.isatty() or total < 50)
    with progress:
        task = progress.add_task(description, total=total)
        yield lambda: progress.advance(task)
