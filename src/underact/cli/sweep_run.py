"""Bodies of ``underact sweep`` and ``underact search`` (imported lazily)."""

from __future__ import annotations

import csv
import io
import json
import sqlite3
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from underact.atomic import write_json_atomic, write_text_atomic
from underact.cli.checks import make_run_folder
from underact.cli.common import EXIT_INTERRUPTED, console, eta_progress, on_interrupt
from underact.design.store import lock_file
from underact.design.sweep import (
    DESIGNS_PER_TASK,
    GridAxis,
    ObjectSpec,
    SweepSpec,
    parse_grid,
)
from underact.design.sweep_run import SweepScores
from underact.exceptions import InputError
from underact.model.objects import Unit, get_object

__all__ = ["SweepOptions", "build_spec", "run_search_command", "run_sweep_command"]


@dataclass(frozen=True, slots=True, kw_only=True)
class SweepOptions:
    """Where and how a sweep runs."""

    out: Path
    workers: int
    scheduler: str | None
    local_cluster: bool
    resume: bool
    parquet: bool
    designs_per_task: int = DESIGNS_PER_TASK

    def __post_init__(self) -> None:
        if self.scheduler is not None and self.workers != 1:
            raise InputError("--workers starts local processes; with --scheduler the "
                             "cluster's workers run the tasks ('dask worker ADDRESS' starts "
                             "them): leave --workers out")


def _approaches(value: str, objects: str | None) -> tuple[tuple[ObjectSpec, ...] | None, int, int]:
    """(objects from a file or None, per object, rolls) of ``--approaches``."""
    from underact.design.approach_file import load_approach_file

    text = value.strip()
    try:
        number = float(text)
    except ValueError:
        number = None
    if number is not None:
        if not (number.is_integer() and number >= 1):
            raise InputError(f"--approaches: give a whole number ≥ 1 of approaches per object, "
                             f"or an approaches.json; got {value!r}")
        return None, int(number), 2
    if not text:
        raise InputError("--approaches: give a number of approaches per object or an "
                         "approaches.json; got an empty value")
    if objects:
        raise InputError("--objects and an --approaches file both name objects; give one")
    loaded = load_approach_file(text)
    return loaded.objects, loaded.per_object, loaded.rolls


def build_spec(target: str, *, design: Path | None, grid: str | None, objects: str | None,
               approaches: str, force: float | None, whole_space: bool = False,
               unit: str = "m", mu: float | None = None) -> SweepSpec:
    """The sweep spec of a command line (``sdm`` or HAND.xml with --design).

    ``unit`` and ``mu`` apply to the mesh files of ``--objects`` (``mu`` also to its built-ins).
    """
    from underact.design.design_file import load_design
    from underact.design.sweep_builtin import SDM_GRID, builtin_sweep, sdm_design_space
    from underact.model.builtin_hands import load_hand
    from underact.model.household import PAPER_OBJECTS

    names = _object_names(objects)
    listed, per_object, rolls = _approaches(approaches, objects)
    if listed is not None and (unit != "m" or mu is not None):
        raise InputError("--unit and --mu apply to --objects; an --approaches file gives each "
                         "object's 'unit' and 'mu' itself")
    given = _given_objects(names, unit, mu) if names else None
    if target == "sdm":
        if design is not None:
            raise InputError("--design is for HAND.xml targets; 'sdm' has its own design space")
        text = SDM_GRID if grid is None else grid  # an empty --grid is refused, not defaulted
        if whole_space:
            text = _whole_space_grid(sdm_design_space())
        spec = builtin_sweep("sdm", grid=text, approaches_per_object=per_object,
                             objects=PAPER_OBJECTS, force=force)
        return replace(spec, objects=listed or given or spec.objects, rolls=rolls)
    if design is None:
        raise InputError(f"{target}: a HAND.xml sweep needs --design DESIGN.toml")
    if not names and listed is None:
        raise InputError(f"{target}: a HAND.xml sweep needs --objects (built-in names or mesh "
                         "files, comma-separated) or an --approaches file")
    space = load_design(design)
    if grid is None and not whole_space:
        raise InputError("--grid is required for a HAND.xml sweep, e.g. "
                         f"'{space.parameters[0].name}=START:STOP:STEP'")
    axes: tuple[GridAxis, ...] = parse_grid(
        _whole_space_grid(space) if whole_space else str(grid), space)
    specs = listed or given or ()
    return SweepSpec(hand=load_hand(target), space=space, grid=axes, objects=specs,
                     approaches_per_object=per_object, rolls=rolls, force=force)


def _object_names(objects: str | None) -> tuple[str, ...] | None:
    """The names of ``--objects`` (None: not given); an empty list or name is refused."""
    if objects is None:
        return None
    names = tuple(n.strip() for n in objects.split(","))
    if not any(names):
        raise InputError("--objects is empty; give built-in names or mesh files, "
                         "comma-separated (or leave it out for the default objects)")
    if not all(names):
        raise InputError(f"--objects {objects!r} has an empty name (two commas, or one at an "
                         "end)")
    return names


def _given_objects(names: tuple[str, ...], unit: str, mu: float | None,
                   ) -> tuple[ObjectSpec, ...]:
    """The objects of ``--objects`` (``--unit`` for its mesh files, ``--mu`` for all)."""
    from underact.model.household import builtin_names

    if unit not in ("m", "mm"):
        raise InputError(f"--unit must be 'm' or 'mm', got {unit!r}")
    if mu is not None and not (np.isfinite(mu) and mu >= 0):
        raise InputError(f"--mu must be a finite number ≥ 0, got {mu!r}")
    mesh_unit: Unit = "mm" if unit == "mm" else "m"
    if unit == "mm" and all(name in builtin_names() for name in names):
        raise InputError("--unit mm applies to mesh files; the built-in objects "
                         f"{list(names)} are defined in metres")
    return tuple(ObjectSpec.of(get_object(name, unit="m" if name in builtin_names() else mesh_unit,
                                          mu=mu), name) for name in names)


@contextmanager
def _note_on_interrupt(store_path: Path) -> Iterator[None]:
    """On Ctrl-C: say what is stored and how to go on, then exit with :data:`EXIT_INTERRUPTED`.

    It wraps a whole command (computing and writing the outputs), outside the executor and the
    store, so that both are closed when it speaks.
    """
    with on_interrupt(lambda: _say_what_is_stored(store_path)):
        yield


def _say_what_is_stored(store_path: Path) -> NoReturn:
    """The interrupted command's last words (:func:`_note_on_interrupt`)."""
    from underact.design.store import SweepStore

    try:
        with SweepStore.open_read_only(store_path) as store:
            stored = f"{store.count()} evaluations are"
    except (InputError, sqlite3.Error):
        stored = "nothing is"
    Console(stderr=True).print(f"interrupted: {stored} stored in {store_path}; the same "
                               "command with --resume continues from there",
                               highlight=False, markup=False, soft_wrap=True)
    raise typer.Exit(EXIT_INTERRUPTED) from None


def _whole_space_grid(space: Any) -> str:
    return ",".join(f"{p.name}={p.low!r};{p.high!r}" for p in space.parameters)


def _wrote(out: Path, names: list[str]) -> None:
    """The closing line: the files the command wrote, as they are on disk now."""
    written = [n for n in names if (out / n).is_file()]
    Console(stderr=True).print(f"wrote {out}/{', '.join(written)}", highlight=False,
                               markup=False, soft_wrap=True)


def run_sweep_command(spec: SweepSpec, options: SweepOptions) -> int:
    """Run (or resume) the sweep into OUT and write its summary, tables and figure."""
    with _note_on_interrupt(options.out / "results.sqlite"):
        return _sweep_command(spec, options)


def _sweep_command(spec: SweepSpec, options: SweepOptions) -> int:
    from underact.design.executors import describe_executor, open_executor
    from underact.design.sweep import check_designs
    from underact.design.sweep_run import open_sweep_store, run_sweep, score_sweep, spec_pool

    out = options.out
    pool = spec_pool(spec)
    check_designs(spec)
    make_run_folder(out, marker="results.sqlite", what="sweep",
                    ignored={lock_file(out / "results.sqlite").name})
    err = Console(stderr=True)
    store_path = out / "results.sqlite"
    with open_executor(workers=options.workers, scheduler=options.scheduler,
                       local_cluster=options.local_cluster) as executor, \
            open_sweep_store(spec, store_path, resume=options.resume) as store, \
            eta_progress() as bar:
        where = describe_executor(executor)
        total = len(spec.designs) * pool.size
        err.print(f"sweep: {len(spec.designs)} designs × {pool.size} approaches = {total} "
                  f"evaluations on {where}", highlight=False, markup=False)
        job = bar.add_task("closing + analysis", total=total)
        run = run_sweep(spec, store, executor=executor, pool=pool,
                        progress=lambda done, _: bar.update(job, completed=done),
                        designs_per_task=options.designs_per_task)
        scores = score_sweep(spec, store, pool)
        rows = store.export_csv(out / "results.csv")
        if options.parquet:
            store.export_parquet(out / "results.parquet")
    _write_summary(out, spec, scores, run, where, rows)
    from underact.design.approach_file import approach_file_document

    write_json_atomic(out / "approaches.json", approach_file_document(
        spec.objects, spec.approaches_per_object, spec.rolls, folder=out))
    _print_scores(scores, run)
    _wrote(out, ["results.sqlite", "results.csv", *(["results.parquet"] if options.parquet
                                                    else []),
                 "scores.csv", "summary.json", *(["fig3.png"] if _has_figure(spec) else []),
                 "approaches.json"])
    return 0


def _has_figure(spec: SweepSpec) -> bool:
    """fig3.png is drawn for a grid of two parameters with more than one value each."""
    return len(spec.grid) == 2 and all(len(a.values) > 1 for a in spec.grid)


def _write_summary(out: Path, spec: SweepSpec, scores: SweepScores, run: Any, where: str,
                   rows: int) -> None:
    from underact.report.figures import plot_design_contours

    inputs = spec.inputs()
    this_run = {"evaluations": run.evaluations, "computed_now": run.computed,
                "seconds_now": round(run.seconds, 3),
                "evaluations_per_s": round(run.rate, 2) if run.computed else None,
                "executor": where, "rows": rows}
    runs = [*_earlier_runs(out / "summary.json", inputs), this_run]
    summary = {"inputs": inputs, "scores": scores.to_dict(), "run": this_run, "runs": runs,
               "computed_seconds": round(sum(r["seconds_now"] for r in runs), 3)}
    write_json_atomic(out / "summary.json", summary)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow([*scores.names, *(f"stable_{o}" for o in scores.objects), "average"])
    for i, point in enumerate(scores.designs):
        writer.writerow([*point.tolist(), *scores.stable[i].tolist(),
                         f"{scores.average[i]:.6g}"])
    write_text_atomic(out / "scores.csv", buffer.getvalue())
    (out / "fig3.png").unlink(missing_ok=True)  # a resumed run's old figure, if any
    if _has_figure(spec):
        x, y = spec.grid
        shape = (len(x.values), len(y.values))
        maps = {name: scores.normalised[:, k].reshape(shape).T
                for k, name in enumerate(scores.objects)}
        maps["average"] = scores.average.reshape(shape).T
        best = scores.designs[scores.optimum]
        plot_design_contours(x.name, np.array(x.values), y.name, np.array(y.values), maps,
                             out / "fig3.png", optimum=(float(best[0]), float(best[1])),
                             title="Stable grasps per design (normalised per object)")


def _earlier_runs(path: Path, inputs: dict[str, Any]) -> list[dict[str, Any]]:
    """The calls that computed this sweep before (a resumed run's summary.json keeps them).

    A call killed before it wrote its summary is not among them.
    """
    try:
        earlier = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    if not isinstance(earlier, dict) or earlier.get("inputs") != json.loads(json.dumps(inputs)):
        return []
    runs = earlier.get("runs", [earlier["run"]] if isinstance(earlier.get("run"), dict) else [])
    return [r for r in runs if isinstance(r, dict) and isinstance(r.get("seconds_now"),
                                                                  int | float)]


def _print_scores(scores: SweepScores, run: Any) -> None:
    table = Table(title="Best designs (average of per-object normalised stable counts)")
    for name in (*scores.names, *scores.objects, "average"):
        table.add_column(escape(name), justify="right")
    for i in np.argsort(-scores.average, kind="stable")[:5]:
        table.add_row(*(f"{v:g}" for v in scores.designs[i]),
                      *(str(v) for v in scores.stable[i]), f"{scores.average[i]:.3f}")
    out = console()
    out.print(table)
    best = ", ".join(f"{k} = {v:g}" for k, v in scores.best.items())
    rate = f" ({run.rate:.0f} evaluations/s)" if run.computed else ""
    out.print(f"optimum: {best}; {run.computed} evaluations computed in "
              f"{run.seconds:.1f} s{rate}", highlight=False, markup=False)
    if scores.errors.sum():
        out.print(f"[yellow]{int(scores.errors.sum())} evaluations could not be analysed "
                  "(verdict 'error' in results.csv)[/yellow]")


def _print_best_designs(run: Any, names: tuple[str, ...]) -> None:
    """The search's five best evaluated designs with their stable approaches per object."""
    table = Table(title="Best evaluated designs (mean stable fraction over objects)")
    for name in ("evaluation", *names, *run.objects, "score"):
        table.add_column(escape(name), justify="right")
    for score in sorted(run.scores, key=lambda s: (-s.score, s.index))[:5]:
        table.add_row(str(score.index), *(f"{v:.4g}" for v in score.values),
                      *(str(v) for v in score.stable), f"{score.score:.3f}")
    console().print(table)


def _write_history(out: Path, names: tuple[str, ...], designs: np.ndarray,
                   values: np.ndarray) -> None:
    """history.csv (every evaluated design, its objective, the best so far) and history.png."""
    from underact.report.figures import plot_search_history

    best = np.fmax.accumulate(np.where(np.isfinite(values), values, -np.inf))
    lines = [",".join(("evaluation", *names, "objective", "best_so_far"))]
    lines += [",".join((str(i), *(repr(float(v)) for v in design), repr(float(value)),
                        repr(float(top))))
              for i, (design, value, top) in enumerate(zip(designs, values, best, strict=True))]
    write_text_atomic(out / "history.csv", "\n".join(lines) + "\n")
    plot_search_history(values, out / "history.png")


def run_search_command(spec: SweepSpec, options: SweepOptions, *, method: str,
                       evaluations: int, seed: int, batch_size: int | None = None) -> int:
    """Continuous search (underact.design.search_run) into OUT, resumable like a sweep."""
    with _note_on_interrupt(options.out / "results.sqlite"):
        return _search_command(spec, options, method=method, evaluations=evaluations,
                               seed=seed, batch_size=batch_size)


def _search_command(spec: SweepSpec, options: SweepOptions, *, method: str, evaluations: int,
                    seed: int, batch_size: int | None) -> int:
    from underact.design.executors import describe_executor, open_executor
    from underact.design.search import check_search
    from underact.design.search_run import open_search_store, run_search
    from underact.design.sweep import check_designs
    from underact.design.sweep_run import spec_pool

    settings = {} if batch_size is None else {"batch_size": batch_size}
    if settings and method != "anneal":
        raise InputError(f"--batch-size is an option of --method anneal, not {method!r}")
    check_search(method, len(spec.grid), max_evaluations=evaluations, seed=seed,
                 options=settings)
    out = options.out
    pool = spec_pool(spec)
    check_designs(spec)
    make_run_folder(out, marker="results.sqlite", what="search",
                    ignored={lock_file(out / "results.sqlite").name})
    err = Console(stderr=True)
    with open_executor(workers=options.workers, scheduler=options.scheduler,
                       local_cluster=options.local_cluster) as executor, \
            open_search_store(spec, out / "results.sqlite", method=method, seed=seed,
                              max_evaluations=evaluations, resume=options.resume,
                              options=settings) as store, \
            eta_progress() as bar:
        err.print(f"search: {method}, at most {evaluations} designs × {pool.size} approaches "
                  f"on {describe_executor(executor)}", highlight=False, markup=False)
        job = bar.add_task("closing + analysis (budget)", total=evaluations * pool.size)
        run = run_search(spec, store, pool, executor=executor,
                         method=method, seed=seed,  # type: ignore[arg-type]
                         max_evaluations=evaluations, options=settings,
                         progress=lambda count: bar.advance(job, count),
                         on_batch=lambda scores: bar.console.print(
                             f"  {len(scores)} designs evaluated, best so far "
                             f"{max(s.score for s in scores):.3f}",
                             highlight=False, markup=False))
        rows = store.export_csv(out / "results.csv")
    write_json_atomic(out / "search.json", {"inputs": spec.inputs(), **run.to_dict(),
                                            "rows": rows})
    result = run.result
    _write_history(out, result.space.names, result.history_designs, result.history_values)
    from underact.design.approach_file import approach_file_document

    write_json_atomic(out / "approaches.json", approach_file_document(
        spec.objects, spec.approaches_per_object, spec.rolls, folder=out))
    _print_best_designs(run, result.space.names)
    console().print(result.summary(), highlight=False, markup=False)
    stored = result.evaluations * pool.size - run.computed
    rate = f" ({run.computed / run.seconds:.0f} evaluations/s)" if run.computed else ""
    console().print(f"{run.computed} evaluations computed in {run.seconds:.1f} s{rate}"
                    + (f", {stored} read back from the store" if stored else ""),
                    highlight=False, markup=False)
    if run.errors:
        err.print(f"[yellow]{run.errors} evaluations could not be analysed (verdict 'error' in "
                  "results.csv; counted as not stable)[/yellow]")
    _wrote(out, ["search.json", "results.sqlite", "results.csv", "history.csv", "history.png",
                 "approaches.json"])
    return 0
