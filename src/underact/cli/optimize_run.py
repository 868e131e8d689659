"""Body of ``underact optimize gripper`` (imported lazily)."""

from __future__ import annotations

import csv
import io
import json
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from underact.atomic import write_json_atomic, write_text_atomic
from underact.cli.checks import check_grasps_fit, make_run_folder, warn_if_grasps_for_other_hand
from underact.cli.common import console
from underact.cli.staging import staged_outputs
from underact.design.design_file import DesignSpace
from underact.design.executors import local_processes
from underact.design.global_qp import DesignBounds, GlobalDesignResult
from underact.design.gripper_study import GripperStudy, StudyRow
from underact.design.store import lock_file
from underact.exceptions import InputError
from underact.model.grasp import Grasp
from underact.model.hand import Hand

_COLUMNS = ("l0", "l1", "l2", "k0", "k1", "k2", "r", "d")


def run_gripper(*, out: Path, pool: Path | None, spacing: float, workers: int) -> int:
    """Pool → study → files in OUT (module docstring of the command), all or none of them."""
    make_run_folder(out, marker="table1.md", what="run of the paper's gripper study",
                    ignored={lock_file(out / "table1.md").name})
    since = time.time()
    with staged_outputs(out, marker="table1.md", outputs=GRIPPER_OUTPUTS,
                        inputs=(pool,)) as stage:
        study = _gripper_study(pool, stage, spacing, workers)
    _print_table(study)
    _wrote(out, since)
    return 0


GRIPPER_OUTPUTS = ("table1.md", "table1.csv", "summary.json", "unbalanced.csv", "fig6.png",
                   "gripper_*.xml", "solver.log", "pool.json", "paper-gripper.xml")
"""Every file a gripper-study run writes (an earlier run's that this one does not are removed)."""


def _gripper_study(pool: Path | None, stage: Path, spacing: float,
                   workers: int) -> GripperStudy:
    """The study, its files written into ``stage`` (:func:`staged_outputs`)."""
    from underact.design.gripper_design import gripper_blocks
    from underact.design.gripper_study import run_gripper_study
    from underact.model.builtin_hands import load_hand

    err = Console(stderr=True)
    hand = load_hand("paper-gripper")
    grasps, recorded = _pool_grasps(pool, stage, spacing, workers, err)
    _check_pool_hand(pool, hand, grasps, recorded)
    log_lines: list[str] = []

    def log(label: str, result: GlobalDesignResult) -> None:
        log_lines.append(json.dumps({"solve": label, "status": result.status,
                                     "objective_N2m2": result.objective,
                                     "seconds": round(result.solve_time_s, 3),
                                     "grasps": len(result.grasp_ids)}))
        err.print(f"{label}: {result.status} in {result.solve_time_s:.1f} s", highlight=False,
                  markup=False)

    postures = np.array([hand.joint_vector(g.joint_values) for g in grasps])
    study = run_gripper_study(gripper_blocks(hand, grasps), postures, log=log)
    _write_outputs(stage, study)
    write_text_atomic(stage / "solver.log", "\n".join(log_lines) + "\n")
    return study


def _fixed_bounds(space: DesignSpace, values: Sequence[float]) -> DesignBounds:
    """Bounds that fix every parameter at ``values`` (file order): the QP then only evaluates."""
    by_name = {p.name: float(v) for p, v in zip(space.parameters, values, strict=True)}
    arms = np.array([by_name[p.name] for p in space.of_kind("moment_arm")])
    springs = np.array([by_name[p.name] for p in space.of_kind("stiffness")])
    return DesignBounds(p_min=arms, p_max=arms.copy(), k_min=springs, k_max=springs.copy())


def _wrote(out: Path, since: float) -> None:
    """The closing line: the files of OUT this run wrote (modified since ``since``)."""
    names = sorted(p.name for p in out.iterdir()
                   if p.is_file() and not p.name.startswith(".") and p.stat().st_mtime >= since - 1)
    Console(stderr=True).print(f"wrote {out}/: {', '.join(names)}", highlight=False,
                               markup=False, soft_wrap=True)


def _holds_run(marker: Path) -> bool:
    if marker.suffix != ".json":
        return marker.is_file()
    try:  # a user's own design.json is not ours
        return "parameters_SI" in json.loads(marker.read_text(encoding="utf-8"))
    except (OSError, ValueError, TypeError):
        return False


def _check_pool_hand(pool: Path | None, hand: Hand, grasps: Sequence[Grasp],
                     recorded: str | None) -> None:
    """The pool's grasps must pose exactly the hand's joints.

    ``recorded``: the sha256 of the hand the pool names, checked against a built-in ``hand``
    (a warning where they differ).
    """
    if pool is None:
        return
    check_grasps_fit(hand, grasps, pool)
    warn_if_grasps_for_other_hand(recorded, hand, None, pool)  # a built-in only


def _pool_grasps(pool: Path | None, out: Path, spacing: float, workers: int,
                 err: Console) -> tuple[list[Grasp], str | None]:
    """The grasps of POOL (and the sha256 of the hand it records), or a generated pool."""
    from underact.analysis.pools import PoolSettings, generate_pool
    from underact.model.annotations import HandAnnotations
    from underact.model.builtin_hands import load_hand
    from underact.model.grasp_file import load_grasps, save_grasps
    from underact.model.household import POOL_OBJECTS, builtin_object
    from underact.model.pool import GraspRecord
    from underact.model.transpose import transpose_grasp

    if pool is not None:
        grasp_set = load_grasps(pool)
        if not grasp_set.grasps:
            raise InputError(f"{pool}: the pool has no grasps")
        return list(grasp_set.grasps), grasp_set.hand_sha256
    hand = load_hand("paper-gripper")
    start = time.perf_counter()
    settings = PoolSettings(spacing=spacing, epsilon_linf=False)
    objects = [builtin_object(name) for name in POOL_OBJECTS]
    with err.status(f"generating the default pool ({len(objects)} objects)"):
        if workers > 1:
            with local_processes(workers) as executor:
                result = generate_pool(hand, objects, settings=settings, executor=executor)
        else:
            result = generate_pool(hand, objects, settings=settings)
    symmetry = HandAnnotations.of(hand).symmetry
    assert symmetry is not None  # the built-in gripper declares it
    images = [transpose_grasp(g, hand, symmetry) for g in result.grasps]
    records = dict(result.records)
    records |= {t.id: GraspRecord(quality=result.records[g.id].quality, transpose_of=g.id)
                for g, t in zip(result.grasps, images, strict=True)}
    grasps = [*result.grasps, *images]
    from underact.model.builtin_hands import builtin_hand_xml
    from underact.model.grasp_file import sha256_file

    hand_file = out / "paper-gripper.xml"  # the pool names its hand, as 'pool generate' does
    write_text_atomic(hand_file, builtin_hand_xml("paper-gripper"))
    save_grasps(out / "pool.json", grasps, hand_path=hand_file.name,
                hand_sha256=sha256_file(hand_file), objects=result.objects, records=records,
                provenance={"command": "underact optimize gripper",
                            "parameters": settings.to_dict(), "seed": None})
    err.print(f"pool: {len(result.grasps)} force-closure grasps + {len(images)} transposes "
              f"in {time.perf_counter() - start:.1f} s", highlight=False, markup=False)
    return grasps, None


def _write_outputs(out: Path, study: GripperStudy) -> None:
    from underact.model.gripper import gripper_xml
    from underact.report.figures import plot_unbalanced_torques

    rows = study.rows
    table = io.StringIO()
    writer = csv.writer(table, lineterminator="\n")
    writer.writerow(["design", *_COLUMNS, "median_unbalanced_N_mm"])
    for row in rows:
        entry = row.table_entry()
        writer.writerow([row.name, *(f"{entry[c]:.4f}" for c in _COLUMNS),
                         f"{1e3 * _median(row.limit_torque):.4f}"])
    write_text_atomic(out / "table1.csv", table.getvalue())
    write_text_atomic(out / "table1.md", _markdown(rows))
    torques = io.StringIO()
    writer = csv.writer(torques, lineterminator="\n")
    writer.writerow(["grasp", *(f"{row.name} [N·mm]" for row in rows)])
    for index, grasp_id in enumerate(study.grasp_ids):
        writer.writerow([grasp_id, *(f"{row.limit_torque[index] * 1e3:.6g}" for row in rows)])
    write_text_atomic(out / "unbalanced.csv", torques.getvalue())
    plot_unbalanced_torques({row.name: row.limit_torque * 1e3 for row in rows},
                            out / "fig6.png")
    for row in rows:
        name = row.name.replace(" ", "").replace("optimisation", "opt")
        write_text_atomic(out / f"gripper_{name}.xml", gripper_xml(row.design))
    summary = {row.name: {**row.table_entry(),
                          "median_unbalanced_N_mm": float(1e3 * _median(row.limit_torque))}
               for row in rows}
    write_json_atomic(out / "summary.json", summary)


def _median(values: np.ndarray) -> float:
    return float(np.median(np.asarray(values)))


def _markdown(rows: Sequence[StudyRow]) -> str:
    lines = ["| design | l0 [mm] | l1 [mm] | l2 [mm] | k0 [N·mm/rad] | k1 | k2 | r [mm] | "
             "d [mm] | median unbalanced [N·mm] |", "|---" * 10 + "|"]
    for row in rows:
        entry = row.table_entry()
        values = " | ".join(f"{entry[c]:.2f}" for c in _COLUMNS)
        lines.append(f"| {row.name} | {values} | {1e3 * _median(row.limit_torque):.2f} |")
    return "\n".join(lines) + "\n"


def _print_table(study: GripperStudy) -> None:
    table = Table("design", *_COLUMNS, "median unbalanced [N·mm]",
                  title="Table 1 (one finger; mm and N·mm/rad)")
    for row in study.rows:
        entry = row.table_entry()
        table.add_row(row.name, *(f"{entry[c]:.2f}" for c in _COLUMNS),
                      f"{1e3 * _median(row.limit_torque):.2f}")
    console().print(table)


def run_hand(*, hand_file: Path, pool: Path | None, design: Path | None, out: Path) -> int:
    """Global QP of any fixed-tendon hand over a pool, with a design file."""
    from underact.design.design_file import load_design
    from underact.model.builtin_hands import load_hand
    from underact.model.grasp_file import load_grasps

    if pool is None or design is None:
        raise InputError(f"optimize {hand_file}: needs --pool POOL.json and --design "
                         "DESIGN.toml ('gripper' is the only built-in study)")
    hand = load_hand(hand_file)  # a file, or a built-in hand by name
    space = load_design(design)
    grasp_set = load_grasps(pool)
    grasps = list(grasp_set.grasps)
    if not grasps:
        raise InputError(f"{pool}: the pool has no grasps")
    warn_if_grasps_for_other_hand(grasp_set.hand_sha256, hand, hand_file, pool)
    check_grasps_fit(hand, grasps, pool)
    make_run_folder(out, marker="design.json", what=f"optimisation of {hand_file}",
                    is_run=_holds_run, ignored={lock_file(out / "design.json").name})
    since = time.time()
    with staged_outputs(out, marker="design.json", outputs=HAND_OUTPUTS,
                        inputs=(pool, design, hand_file)) as stage:
        _optimise_hand(hand_file, hand, grasps, space, stage)
    _wrote(out, since)
    return 0


HAND_OUTPUTS = ("design.json", "unbalanced.csv", "fig6.png", "*_optimised.xml")
"""Every file an ``optimize HAND.xml`` run writes."""


def _optimise_hand(hand_file: Path, hand: Hand, grasps: Sequence[Grasp], space: DesignSpace,
                   stage: Path) -> None:
    """The global QP and its files, written into ``stage`` (:func:`staged_outputs`)."""
    from underact.design.global_qp import solve_global_design
    from underact.design.linear_design import (
        design_blocks,
        design_bounds,
        design_values,
        export_design,
    )
    from underact.report.figures import plot_unbalanced_torques

    blocks = design_blocks(hand, grasps, space)
    result = solve_global_design(blocks, design_bounds(space), tendon_force=space.tendon_force)
    given = design_values(hand, space)  # the MJCF's own design (clipped to the bounds)
    baseline = solve_global_design(blocks, _fixed_bounds(space, given),
                                   tendon_force=space.tendon_force)
    arms, springs = space.of_kind("moment_arm"), space.of_kind("stiffness")
    values = {p.name: float(v) for p, v in zip(arms, result.p, strict=True)}
    values |= {p.name: float(v) for p, v in zip(springs, result.k, strict=True)}
    write_json_atomic(stage / "design.json", {
        "parameters_SI": values, "objective_N2m2": result.objective, "status": result.status,
        "solve_time_s": result.solve_time_s, "grasps": len(grasps),
        "median_unbalanced_N_mm": 1e3 * _median(result.unbalanced_torque),
        "input_design": {"parameters_SI": {p.name: v for p, v in zip(space.parameters, given,
                                                                      strict=True)},
                         "objective_N2m2": baseline.objective,
                         "median_unbalanced_N_mm": 1e3 * _median(baseline.unbalanced_torque)}})
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["grasp", "input design [N·mm]", "optimised [N·mm]"])
    for grasp_id, before, after in zip(result.grasp_ids, baseline.unbalanced_torque,
                                       result.unbalanced_torque, strict=True):
        writer.writerow([grasp_id, f"{1e3 * before:.6g}", f"{1e3 * after:.6g}"])
    write_text_atomic(stage / "unbalanced.csv", buffer.getvalue())
    plot_unbalanced_torques({"input design": 1e3 * baseline.unbalanced_torque,
                             "optimised": 1e3 * result.unbalanced_torque}, stage / "fig6.png")
    from underact.model.builtin_hands import builtin_hand_xml, builtin_name

    builtin = builtin_name(hand)
    write_text_atomic(stage / f"{hand_file.stem}_optimised.xml", export_design(
        hand_file, space, result.p, result.k,
        text=None if builtin is None else builtin_hand_xml(builtin)))
    table = Table("parameter", "kind", "value (SI)", "bounds")
    for parameter in space.parameters:
        table.add_row(parameter.name, parameter.kind, f"{values[parameter.name]:.6g}",
                      f"[{parameter.low:g}, {parameter.high:g}]")
    console().print(table)
    Console(stderr=True).print(f"{result.status} in {result.solve_time_s:.2f} s",
                               highlight=False, markup=False)
