"""``underact sweep`` and ``underact search``: the numerical design search (paper §4.1)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from underact.cli.common import guard

SWEEP_EPILOG = (
    "TARGET 'sdm': the paper's study: the SDM hand's torque ratio (distal/proximal moment arm, "
    "0.2-1.0 step 0.2) x stiffness ratio (distal/proximal stiffness, 0.1-1.0 step 0.1) over "
    "400 approaches on each of glass, flask, toy plane, mug and telephone receiver. "
    "TARGET HAND.xml: needs --design DESIGN.toml (the parameters --grid names) and --objects. "
    "Each evaluation moves the hand in along an approach at its zero-force posture until it "
    "touches, closes it underactuated as the tendon force rises (touching links stop, distal "
    "links keep flexing) and analyses equilibrium at every new contact and at full force; a "
    "grasp counts when it is stable throughout. Rows go to OUT/results.sqlite as they finish: "
    "after a crash or Ctrl-C, --resume continues and recomputes nothing that is stored. "
    "Writes summary.json, scores.csv, results.csv (and results.parquet with --parquet) and, for "
    "a grid of two parameters, fig3.png (stable-grasp maps per object, normalised by each "
    "object's best design, and their average). Examples: underact sweep sdm --out runs/sdm "
    "--workers 2;  underact sweep hand.xml --design design.toml --objects glass,mug "
    "--grid 'torque_ratio=0.2:1.0:0.2' --out runs/x;  "
    "underact sweep sdm --scheduler tcp://HOST:8786 (a running 'dask scheduler' with "
    "'dask worker tcp://HOST:8786' processes; see docs/sweep.md)"
)

SEARCH_EPILOG = (
    "Searches the continuous box of the design parameters (their min/max in the design space) "
    "for the design with the largest stable fraction, averaged over objects (each object's "
    "stable approaches / its approaches), with the same closing and analysis as 'sweep': a "
    "design's rows equal the rows a sweep computes at the same values. Methods: anneal "
    "(simulated annealing, seeded), nelder-mead, gradient (central finite differences, 5 % of "
    "each range, projected, backtracking). Every batch of designs runs on the executor "
    "(--workers / --scheduler). Rows go to OUT/results.sqlite as they finish (design = the "
    "evaluation's number in the history): the search is deterministic, so after a crash or "
    "Ctrl-C, --resume replays it, reads back what is stored and computes only the rest. Writes "
    "search.json (history, best design, stable counts per design and object), history.csv, "
    "history.png, results.csv and approaches.json. "
    "Example: underact search sdm --method nelder-mead --evaluations 30 --approaches 40"
)

TargetArgument = Annotated[str, typer.Argument(
    metavar="TARGET", help="'sdm' (the paper's study), or HAND.xml: a hand file or another "
                           "built-in hand's name (two-finger, planar-gripper, paper-gripper).")]
DesignOption = Annotated[Path | None, typer.Option(help="DESIGN.toml naming the parameters "
                                                   "(HAND.xml targets).")]
ObjectsOption = Annotated[str | None, typer.Option(
    help="Comma-separated built-in names or mesh files (default for 'sdm': the paper's five).")]
ApproachesOption = Annotated[str, typer.Option(
    help="Approaches per object (a number), or an approaches.json naming the objects, the count "
         "per object and the rolls (docs/sweep.md; every run writes the one it used).")]
ForceOption = Annotated[float | None, typer.Option(
    help="Closing force of the actuator, in N (default: the force that closes the open hand "
         "fully).")]
WorkersOption = Annotated[int, typer.Option(min=1, help="Local worker processes (1: this "
                                            "process), or Dask LocalCluster workers.")]
SchedulerOption = Annotated[str | None, typer.Option(
    help="Address of a running Dask scheduler, e.g. tcp://127.0.0.1:8786.")]
LocalClusterOption = Annotated[bool, typer.Option(
    "--local-cluster", help="Run on an in-process Dask LocalCluster of --workers workers.")]
UnitOption = Annotated[str, typer.Option(
    help="Length unit of the mesh files in --objects: m or mm (built-ins are in metres; an "
         "approaches.json gives each object's own).")]
MuOption = Annotated[float | None, typer.Option(
    help="Friction coefficient of the --objects (default: each built-in's own, 0.5 for a mesh "
         "file).")]


def sweep(
    target: TargetArgument,
    out: Annotated[Path | None, typer.Option(
        help="Run folder: new, empty, or a sweep's to --resume (default: runs/sdm for 'sdm', "
             "runs/HAND for HAND.xml).")] = None,
    design: DesignOption = None,
    grid: Annotated[str | None, typer.Option(
        help="Grid: NAME=START:STOP:STEP (inclusive) or NAME=V1;V2, comma-separated "
             "(default for 'sdm': the paper's).")] = None,
    objects: ObjectsOption = None,
    unit: UnitOption = "m",
    mu: MuOption = None,
    approaches: ApproachesOption = "400",
    force: ForceOption = None,
    workers: WorkersOption = 1,
    scheduler: SchedulerOption = None,
    local_cluster: LocalClusterOption = False,
    resume: Annotated[bool, typer.Option("--resume", help="Continue the sweep stored in OUT "
                                         "(its inputs must match).")] = False,
    parquet: Annotated[bool, typer.Option("--parquet", help="Also export results.parquet "
                                          "(needs pyarrow).")] = False,
    designs_per_task: Annotated[int, typer.Option(
        min=1, help="Most designs per task on each block of 50 approaches; fewer gives more, "
                    "smaller tasks for many workers. With several workers the last tasks get "
                    "fewer by themselves, so the workers finish together. The results do not "
                    "depend on it.")] = 10,
) -> None:
    """Grid search over design parameters, closing and analysing every approach (§4.1)."""
    def run() -> int:
        from underact.cli.sweep_run import SweepOptions, build_spec, run_sweep_command

        spec = build_spec(target, design=design, grid=grid, objects=objects,
                          approaches=approaches, force=force, unit=unit, mu=mu)
        return run_sweep_command(spec, SweepOptions(
            out=out or _default_out(target), workers=workers, scheduler=scheduler,
            local_cluster=local_cluster, resume=resume, parquet=parquet,
            designs_per_task=designs_per_task))

    guard(run)


def search(
    target: TargetArgument,
    out: Annotated[Path | None, typer.Option(
        help="Run folder: new, empty, or a search's to --resume (default: runs/search for "
             "'sdm', runs/HAND-search for HAND.xml).")] = None,
    method: Annotated[str, typer.Option(help="anneal | nelder-mead | gradient.")] =
    "nelder-mead",
    evaluations: Annotated[int, typer.Option(
        min=1, help="Designs to evaluate at most (the budget; at least d + 1 for nelder-mead "
                    "and 2d + 1 for gradient, d = the number of design parameters).")] = 40,
    seed: Annotated[int, typer.Option(
        min=0, help="Seed of annealing's proposals (nelder-mead and gradient draw no random "
                    "numbers and ignore it).")] = 0,
    design: DesignOption = None,
    objects: ObjectsOption = None,
    unit: UnitOption = "m",
    mu: MuOption = None,
    approaches: ApproachesOption = "400",
    force: ForceOption = None,
    workers: WorkersOption = 1,
    scheduler: SchedulerOption = None,
    local_cluster: LocalClusterOption = False,
    batch_size: Annotated[int | None, typer.Option(
        min=1, help="anneal: proposals per round, evaluated together (in parallel on the "
                    "workers); the best of them is the Metropolis candidate. Default 1.")] = None,
    resume: Annotated[bool, typer.Option("--resume", help="Continue the search stored in OUT "
                                         "(inputs, method, seed, --evaluations and "
                                         "--batch-size must match).")] = False,
) -> None:
    """Continuous search over design parameters (annealing, Nelder–Mead, gradient)."""
    def run() -> int:
        from underact.cli.sweep_run import SweepOptions, build_spec, run_search_command

        spec = build_spec(target, design=design, grid=None, objects=objects,
                          approaches=approaches, force=force, whole_space=True, unit=unit,
                          mu=mu)
        return run_search_command(spec, SweepOptions(
            out=out or _default_out(target, search=True), workers=workers,
            scheduler=scheduler, local_cluster=local_cluster, resume=resume, parquet=False),
            method=method, evaluations=evaluations, seed=seed,
            batch_size=batch_size)

    guard(run)


def _default_out(target: str, *, search: bool = False) -> Path:
    """runs/sdm (runs/search) for the built-in study, runs/HAND (runs/HAND-search) for a file."""
    if target == "sdm":
        return Path("runs") / ("search" if search else "sdm")
    return Path("runs") / (Path(target).stem + ("-search" if search else ""))
