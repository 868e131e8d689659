"""``underact pool …`` and ``underact objects …``: make, inspect and transpose grasp pools."""

from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

from underact.cli.common import console, guard
from underact.exceptions import InputError

pool_app = typer.Typer(help="Generate, inspect and transpose grasp pools (docs/pool-file.md).",
                       no_args_is_help=True)
objects_app = typer.Typer(help="The built-in household objects.", no_args_is_help=True)

_GENERATE_EPILOG = (
    "For every object, approaches on a grid over the six faces of its bounding box (SPACING "
    "apart, ROLLS roll angles k·180°/ROLLS each) move the open hand in until it touches, close "
    "every joint independently until its link or a distal link touches, and keep the grasp if "
    "its contacts have force closure (and epsilon L1 >= --min-epsilon). Objects: built-in names "
    "(underact objects list) or mesh files (STL, OBJ, PLY, OFF, GLB; --unit mm for millimetre "
    "files). Non-convex meshes are decomposed once with CoACD and cached (--cache-dir). Example: "
    "underact pool generate --hand two-finger --objects mug,glass --out pool.json"
)


@pool_app.command("generate", epilog=_GENERATE_EPILOG)
def generate(
    hand: Annotated[str, typer.Option(metavar="HAND", help="MJCF/URDF file or built-in hand "
                                      "(paper-gripper, sdm, two-finger, planar-gripper).")],
    objects: Annotated[str, typer.Option(metavar="A,B,…",
                                         help="Comma-separated built-in names or mesh files.")],
    out: Annotated[Path, typer.Option(help="Pool file to write (atomically).")],
    spacing: Annotated[float, typer.Option(min=1e-4, help="Grid spacing on each face, in m.")] =
    0.03,
    rolls: Annotated[int, typer.Option(min=1, help="Roll angles per grid point.")] = 2,
    min_epsilon: Annotated[float, typer.Option(min=0.0, help="Keep grasps with epsilon L1 >= "
                                               "this (0: force closure only).")] = 0.0,
    unit: Annotated[str, typer.Option(help="Unit of mesh files: m or mm.")] = "m",
    mu: Annotated[float | None, typer.Option(
        min=0.0, help="Friction coefficient of every object (default: each built-in's own, "
                      "0.5 for a mesh file).")] = None,
    linf: Annotated[bool, typer.Option("--linf/--no-linf", help="Also compute epsilon L-inf "
                                       "of kept grasps (most of the time; else null).")] = True,
    workers: Annotated[int, typer.Option(min=1, help="Worker processes.")] = 1,
    cache_dir: Annotated[Path | None, typer.Option(help="Convex-decomposition cache (default "
                                                   "$UNDERACT_CACHE_DIR or ~/.cache/underact)."
                                                   )] = None,
) -> None:
    """Generate a pool of force-closure grasps of HAND on the objects and write it to OUT."""
    def run() -> int:
        from underact.cli.pool_run import run_generate

        if unit not in ("m", "mm"):
            raise InputError(f"--unit must be 'm' or 'mm', got {unit!r}")
        return run_generate(hand=hand, object_names=[o for o in objects.split(",") if o],
                            out=out, spacing=spacing, rolls=rolls, min_epsilon=min_epsilon,
                            unit="mm" if unit == "mm" else "m", mu=mu, linf=linf,
                            workers=workers,
                            cache_dir=cache_dir,
                            command=_command_line())

    guard(run)


@pool_app.command("stats")
def stats(
    pool: Annotated[Path, typer.Argument(metavar="POOL.json", help="Pool or grasp file.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of tables.")] =
    False,
) -> None:
    """Grasps per object, contacts per grasp and the epsilon histogram of a pool."""
    def run() -> int:
        from underact.model.grasp_file import load_grasps

        summary = pool_summary(load_grasps(pool))
        if as_json:
            sys.stdout.write(json.dumps(summary, indent=2) + "\n")
        else:
            _render_summary(summary, console())
        return 0

    guard(run)


@pool_app.command("transpose")
def transpose(
    pool: Annotated[Path, typer.Argument(metavar="POOL.json", help="Pool to transpose.")],
    out: Annotated[Path, typer.Option(help="Pool file with the grasps and their transposes.")],
    symmetry_map: Annotated[Path | None, typer.Option(
        "--map", metavar="SYMMETRY.json",
        help="JSON: joints (a map of joint pairs) and rotation (quaternion w x y z); default: the "
             "symmetry the hand declares.")] = None,
    hand: Annotated[str | None, typer.Option(help="Hand (default: the pool's hand).")] = None,
) -> None:
    """Add the transpose of every grasp (the 180° wrist roll that swaps the fingers)."""
    def run() -> int:
        from underact.cli.pool_run import run_transpose

        return run_transpose(pool=pool, out=out, symmetry_map=symmetry_map, hand=hand)

    guard(run)


@objects_app.command("list")
def list_objects() -> None:
    """The built-in household objects with sizes in mm and friction defaults."""
    def run() -> int:
        from underact.model.household import builtin_names, builtin_object

        table = Table("name", "size x × y × z \\[mm]", "μ", "description")
        for name in builtin_names():
            obj = builtin_object(name)
            size = " × ".join(f"{v:.0f}" for v in obj.size_mm)
            table.add_row(name, size, f"{obj.mu:g}", obj.description)
        console().print(table)
        return 0

    guard(run)


def pool_summary(grasp_set: Any) -> dict[str, Any]:
    """Counts per object, contacts-per-grasp and ε histograms of a loaded pool."""
    per_object = Counter(dict.fromkeys(grasp_set.objects, 0))  # objects with no grasp show 0
    per_object.update(g.object.name for g in grasp_set.grasps)
    contacts = Counter(len(g.contacts) for g in grasp_set.grasps)
    epsilons = [r.quality.epsilon_l1 for r in grasp_set.records.values()
                if r.quality is not None]
    edges = [0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, float("inf")]
    histogram = [sum(lo <= e < hi for e in epsilons) for lo, hi in zip(edges, edges[1:],
                                                                        strict=False)]
    return {"grasps": len(grasp_set.grasps), "per_object": dict(sorted(per_object.items())),
            "contacts_per_grasp": dict(sorted(contacts.items())),
            "transposes": sum(r.transpose_of is not None for r in grasp_set.records.values()),
            "epsilon_l1_histogram": {"edges": edges[:-1], "counts": histogram},
            "epsilon_l1_median": float(sorted(epsilons)[len(epsilons) // 2]) if epsilons
            else None, "with_quality": len(epsilons)}


def _render_summary(summary: dict[str, Any], out: Console) -> None:
    out.print(f"{summary['grasps']} grasps ({summary['transposes']} transposes)")
    table = Table("object", "grasps")
    for name, count in summary["per_object"].items():
        table.add_row(name, str(count))
    out.print(table)
    table = Table("contacts", "grasps")
    for count, grasps in summary["contacts_per_grasp"].items():
        table.add_row(str(count), str(grasps))
    out.print(table)
    hist = summary["epsilon_l1_histogram"]
    if summary["with_quality"] < summary["grasps"]:
        out.print(f"ε_L1 recorded for {summary['with_quality']} of {summary['grasps']} grasps "
                  "(the rest have no quality in the file)", highlight=False, markup=False)
    if not summary["with_quality"]:
        return
    width = max(hist["counts"], default=0) or 1
    lines = []
    for lo, hi, count in zip(hist["edges"], [*hist["edges"][1:], None], hist["counts"],
                             strict=True):
        label = f"[{lo:g}, {hi:g})" if hi is not None else f"≥ {lo:g}"
        lines.append(f"  ε_L1 {label:>12s} {count:6d} {'█' * round(30 * count / width)}")
    out.print("\n".join(lines) or "  no ε recorded", highlight=False, markup=False)


def _command_line() -> str:
    return " ".join(["underact", *sys.argv[1:]]) if sys.argv else "underact"
