"""Global design QP time: 140, 2 000 and 10 000 grasps (synthetic pools), block-ipm vs PIQP.

Run ``.venv/bin/python bench/global_qp.py`` (about 4 min; ``--quick`` runs 140 grasps only,
``--sizes`` picks others, ``--repeats`` sets the runs per backend). The pools are built from a
real paper-gripper pool (two objects, fully actuated closing, plus transposes) whose grasp
blocks are cycled with a small deterministic jitter of the contact maps, so every grasp is
distinct. The problem is the stage-1 route optimisation (optimisation 2: r and d free,
r + d = 25 mm, route-validity rows at every posture).

Per size, in one process: the default backend (``auto``, which is block-ipm) and the previous
default (PIQP's sparse solver) are timed alternately, ``--repeats`` times each (solve time,
assembly included), and the medians and their ratio are printed beside the targets (< 0.2 s and
< 20 s) and the paper's "less than a minute". Up to ``--reference-max`` grasps (default 2 000),
a tight Clarabel solve (tolerances 1e-11) is the reference: objective difference (relative)
and parameter difference (relative to each parameter's bound range) of both backends.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import platform
import resource
import statistics
import time
from collections.abc import Iterator, Sequence

import numpy as np

from underact.analysis.pools import PoolSettings, generate_pool
from underact.design.global_qp import (
    DesignBounds,
    GlobalDesignResult,
    GraspBlocks,
    solve_global_design,
)
from underact.design.gripper_design import gripper_blocks, protocol_bounds
from underact.model.annotations import HandAnnotations
from underact.model.builtin_hands import load_hand
from underact.model.household import builtin_object
from underact.model.transpose import transpose_grasp

TARGETS = {140: 0.2, 10_000: 20.0}
BASELINE = "piqp"
PAPER = "(paper: < 60 s for 70 grasps)"


def base_blocks() -> list[GraspBlocks]:
    hand = load_hand("paper-gripper")
    pool = generate_pool(hand, [builtin_object("can"), builtin_object("box")],
                         settings=PoolSettings(spacing=0.03, epsilon_linf=False))
    symmetry = HandAnnotations.of(hand).symmetry
    assert symmetry is not None
    grasps = [*pool.grasps, *(transpose_grasp(g, hand, symmetry) for g in pool.grasps)]
    return gripper_blocks(hand, grasps)


def synthetic(blocks: Sequence[GraspBlocks], count: int, seed: int = 0) -> list[GraspBlocks]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        block = blocks[i % len(blocks)]
        jitter = 1.0 + 0.01 * rng.standard_normal(block.hand_map.shape)
        out.append(dataclasses.replace(block, id=f"s{i}", hand_map=block.hand_map * jitter))
    return out


@contextlib.contextmanager
def tight_clarabel() -> Iterator[None]:
    """Clarabel's settings with tolerances 1e-11 for the reference solve (bench only)."""
    import clarabel

    default = clarabel.DefaultSettings

    def tight() -> clarabel.DefaultSettings:
        settings = default()
        settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-11
        settings.tol_ktratio = 1e-9
        settings.max_iter = 400
        return settings

    clarabel.DefaultSettings = tight
    try:
        yield
    finally:
        clarabel.DefaultSettings = default


def timed(pool: Sequence[GraspBlocks], bounds: DesignBounds,
          backend: str) -> tuple[float, GlobalDesignResult]:
    start = time.perf_counter()
    result = solve_global_design(pool, bounds, backend=backend)
    return time.perf_counter() - start, result


def difference(result: GlobalDesignResult, reference: GlobalDesignResult,
               bounds: DesignBounds) -> str:
    objective = abs(result.objective - reference.objective) / max(reference.objective, 1e-300)
    span_p = np.where(bounds.p_max > bounds.p_min, bounds.p_max - bounds.p_min, 1.0)
    span_k = np.where(bounds.k_max > bounds.k_min, bounds.k_max - bounds.k_min, 1.0)
    design = max(float(np.max(np.abs(result.p - reference.p) / span_p)),
                 float(np.max(np.abs(result.k - reference.k) / span_k, initial=0.0)))
    return f"objective rel diff {objective:.1e}, max |Δparameter|/bound range {design:.1e}"


def run_size(blocks: Sequence[GraspBlocks], size: int, repeats: int,
             reference_max: int) -> None:
    pool = synthetic(blocks, size)
    postures = np.array([-np.diag(b.spring_matrix) for b in pool])
    bounds = protocol_bounds(stage=1, optimisation=2, postures=postures)
    times: dict[str, list[float]] = {"auto": [], BASELINE: []}
    results: dict[str, GlobalDesignResult] = {}
    for _ in range(repeats):
        for backend in times:  # alternate, so both see the same machine load
            seconds, results[backend] = timed(pool, bounds, backend)
            times[backend].append(seconds)
    median = {backend: statistics.median(values) for backend, values in times.items()}
    target = TARGETS.get(size)
    for backend, label in (("auto", "block-ipm"), (BASELINE, BASELINE)):
        runs = " ".join(f"{t:.2f}" for t in times[backend])
        verdict = "previous default"
        if backend == "auto":
            verdict = "default; " + (
                f"target < {target:g} s: {'PASS' if median[backend] < target else 'FAIL'}"
                if target else "no target")
        print(f"  {size:6d} grasps  {label:9s} {median[backend]:7.2f} s median (runs {runs})"
              f"  objective {results[backend].objective:.9e} [{results[backend].status}]"
              f"  {verdict}  {PAPER}")
    print(f"  {size:6d} grasps  block-ipm is {median[BASELINE] / median['auto']:.1f}x faster "
          f"than {BASELINE} (median over median)")
    if size > reference_max:
        return
    with tight_clarabel():
        seconds, reference = timed(pool, bounds, "clarabel")
    print(f"  {size:6d} grasps  reference clarabel (tol 1e-11) {seconds:.2f} s  objective "
          f"{reference.objective:.9e} [{reference.status}]")
    print(f"  {size:6d} grasps  block-ipm vs reference: "
          f"{difference(results['auto'], reference, bounds)}")
    print(f"  {size:6d} grasps  {BASELINE} vs clarabel (tight) reference: "
          f"{difference(results[BASELINE], reference, bounds)}")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="140 grasps only")
    parser.add_argument("--sizes", type=int, nargs="+", default=[140, 2000, 10_000])
    parser.add_argument("--repeats", type=int, default=3, help="runs per backend and size")
    parser.add_argument("--reference-max", type=int, default=2000,
                        help="largest pool solved by the tight Clarabel reference")
    args = parser.parse_args(argv)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}, "
          f"load average {os.getloadavg()[0]:.1f}")
    blocks = base_blocks()
    print(f"base pool: {len(blocks)} grasps (with transposes)")
    for size in [140] if args.quick else args.sizes:
        run_size(blocks, size, args.repeats, args.reference_max)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory of this process: {peak:.0f} MiB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
