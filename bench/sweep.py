"""Design-sweep throughput: underactuated closing + analysis evaluations per second.

Runs the built-in SDM study (``underact.design.sweep_builtin``) on a subset — ``--designs`` grid
points × ``--approaches`` per object on the paper's five objects — through ``run_sweep`` into a
throw-away store, and prints evaluations/s against the paper's 20 000 evaluations per object in
15 minutes (≈ 22 /s) and the 1 → 2 worker scaling. Configurations (``--workers``):

* ``serial``: in the driver process, as ``underact sweep --workers 1`` runs;
* ``N``: N local worker processes (the 1 → 2 scaling compares these two, measured alike: task
  pickling, result streaming and the driver's store writes included).

With ``--repeat N`` the configurations run in N rounds, one run of each per round, so that a
slow spell of the shared machine hits all of them alike; the scaling is the median of the rounds'
own 1 → 2 ratios. Every configuration runs in a fresh Python process (nothing warm is inherited
from another) and first runs a warm-up sweep of one design on the first block of approaches of
each object (workers import underact, load the numba kernels, load the objects and build their
scenes); the timed sweep then runs the other designs on the same, warm workers, and computes the
other blocks' first touches (which all designs share) itself, as a real sweep does. Both times
are printed.

The 1 → 2 scaling is printed next to this machine's own ceiling, measured alike (one fresh
process, then two at once, throughput ratio) on two reference loads: a pure-Python loop that
stays in registers and L1, and a pointer chase over 16 MiB (beyond one core's L2, within the
shared L3). On a shared VM neither need reach ×2: compare the sweep's scaling with them. Each
round also runs the timed sweep's own tasks in two independent processes, one after another in
each (no executor, no driver, warmed up alike), against one such process alone: the scaling
this machine gives this very workload when nothing is shared. The 2-worker sweep's scaling over
that is the share the executor (task shipping, result streaming, the driver's writes and the
uneven tail) leaves of it.

``--interleaved PAIRS`` measures only the 1 → 2 scaling, from short sweeps of the same work run
in turn on a warm 1-worker and a warm 2-worker pool of one process (ABBA order), so that each
pair of adjacent sweeps meets the same spell of the machine: the median of the pairs' ratios.

    .venv/bin/python bench/sweep.py                  # 10 designs × 200 approaches × 5 objects
    .venv/bin/python bench/sweep.py --repeat 3       # 3 rounds of fresh runs; medians
    .venv/bin/python bench/sweep.py --quick          # 4 designs × 50 approaches
    .venv/bin/python bench/sweep.py --designs 20 --approaches 100 --workers serial 1 2
    .venv/bin/python bench/sweep.py --memory 1000000  # driver peak RSS for 10^6 (stub) rows
    .venv/bin/python bench/sweep.py --ceiling-only   # only the machine's 1 → 2 process ceiling
    .venv/bin/python bench/sweep.py --interleaved 30 --designs 4  # scaling from 30 ABBA pairs
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

WARM_GRID = "torque_ratio=1.0,stiffness_ratio=1.0"  # the warm-up's one design
PAPER_RATE = 20_000 / (15 * 60)  # evaluations per second in the paper (one object, 15 min)
CHASE_BYTES = 16 * 2**20  # working set of the memory-bound reference load
REFERENCES = {"compute": "pure-Python loop", "memory": "16 MiB pointer chase"}


def _reference(kind: str, designs: int, approaches: int) -> float:
    """Seconds one reference load takes in this process (after its set-up)."""
    if kind == "sweep":
        return _serial_tasks(designs, approaches)
    if kind == "compute":
        start = time.perf_counter()
        total = 0
        for i in range(30_000_000):
            total += i * i % 7
        return time.perf_counter() - start
    import numpy as np
    from numba import njit

    @njit(cache=False)
    def chase(successor: np.ndarray, steps: int) -> int:
        index = 0
        for _ in range(steps):
            index = successor[index]
        return index

    size = CHASE_BYTES // 8
    order = np.random.default_rng(0).permutation(size)
    successor = np.zeros(size, dtype=np.int64)
    successor[order] = np.roll(order, 1)  # one cycle through every slot, in random order
    chase(successor, 10)
    start = time.perf_counter()
    chase(successor, 15_000_000)
    return time.perf_counter() - start


def _studies(designs: int, approaches: int) -> tuple[Any, Any]:
    """The timed sweep's spec and the warm-up's (one design, the same pool)."""
    from underact.design.sweep_builtin import builtin_sweep

    return (builtin_sweep("sdm", grid=_grid(designs), approaches_per_object=approaches),
            builtin_sweep("sdm", grid=WARM_GRID, approaches_per_object=approaches))


def _serial_tasks(designs: int, approaches: int) -> float:
    """Seconds the timed sweep's tasks take run one after another here, warmed up alike."""
    from underact.design.sweep import evaluate_task, sweep_tasks
    from underact.design.sweep_run import spec_pool

    spec, warm_spec = _studies(designs, approaches)
    pool = spec_pool(spec)
    for task in sweep_tasks(warm_spec, pool):
        if task.approaches[0] == 0:
            evaluate_task(task)
    start = time.perf_counter()
    for task in sweep_tasks(spec, pool):
        evaluate_task(task)
    return time.perf_counter() - start


def _ceiling(kind: str, repeat: int, designs: int, approaches: int,
             ) -> tuple[float, list[float]]:
    """Median (and all) 1 → 2 process throughput ratios of a reference load, fresh processes."""
    command = [sys.executable, __file__, "--reference", kind, "--designs", str(designs),
               "--approaches", str(approaches)]

    def timed(count: int) -> list[float]:
        processes = [subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
                     for _ in range(count)]
        outputs = [p.communicate()[0] for p in processes]
        if any(p.returncode for p in processes):
            raise RuntimeError(f"reference load {kind!r} failed")
        return [float(out.strip().splitlines()[-1]) for out in outputs]

    ratios = sorted(2 * timed(1)[0] / max(timed(2)) for _ in range(max(1, repeat)))
    return ratios[len(ratios) // 2], ratios


def _grid(designs: int) -> str:
    """A product sub-grid of the paper's with about ``designs`` points."""
    torque = [0.2, 0.4, 0.6, 0.8, 1.0][:max(1, min(5, designs))]
    count = max(1, designs // len(torque))
    stiffness = [round(0.1 + 0.9 * i / max(count - 1, 1), 1) for i in range(count)]
    return (f"torque_ratio={';'.join(map(str, torque))},"
            f"stiffness_ratio={';'.join(map(str, sorted(set(stiffness))))}")


def _measure(workers: str, designs: int, approaches: int, folder: Path) -> dict[str, object]:
    from concurrent.futures import Executor, ProcessPoolExecutor

    from underact.design.executors import open_executor
    from underact.design.sweep import ApproachPool
    from underact.design.sweep_run import open_sweep_store, run_sweep, spec_pool

    spec, warm_spec = _studies(designs, approaches)
    pool = spec_pool(spec)
    # the warm-up runs the first block of each object only (the workers index the full pool)
    warm_pool = ApproachPool(pool.objects, tuple(a[:warm_spec.block] for a in pool.approaches))
    count = 1 if workers == "serial" else int(workers)
    start = time.perf_counter()
    executor: Executor
    with (open_executor(workers=1) if workers == "serial"
          else ProcessPoolExecutor(max_workers=count)) as executor:
        with open_sweep_store(warm_spec, folder / "warm.sqlite", resume=False) as store:
            warm = run_sweep(warm_spec, store, executor=executor, pool=warm_pool,
                             max_in_flight=4 * count)
        with open_sweep_store(spec, folder / "timed.sqlite", resume=False) as store:
            timed = run_sweep(spec, store, executor=executor, pool=pool,
                              max_in_flight=4 * count)
    total = time.perf_counter() - start
    return {"workers": workers, "evaluations": timed.computed, "seconds": timed.seconds,
            "rate": timed.rate, "warmup_seconds": warm.seconds,
            "total_rate": (timed.computed + warm.computed) / total}


def _interleaved(pairs: int, designs: int, approaches: int, folder: Path) -> dict[str, Any]:
    """1 → 2 worker scaling from short sweeps alternating between two warm executors.

    One process holds a 1-worker and a 2-worker process pool, warms both (an untimed sweep on
    each, so every worker has loaded every object), then runs the same sweep (fresh store each
    time) ``pairs`` times on each, in ABBA order: 1 2, 2 1, 1 2, … A slow spell of the machine
    that lasts longer than a pair hits both of its sweeps alike, and a drift within a pair
    cancels over two pairs. Returns every sweep's rate and each pair's 2/1 ratio.
    """
    from concurrent.futures import ProcessPoolExecutor

    from underact.design.sweep_run import open_sweep_store, run_sweep, spec_pool

    spec, _ = _studies(designs, approaches)
    pool = spec_pool(spec)
    runs = 0

    def rate(executor: ProcessPoolExecutor, count: int) -> float:
        nonlocal runs
        runs += 1
        with open_sweep_store(spec, folder / f"run{runs}.sqlite", resume=False) as store:
            return run_sweep(spec, store, executor=executor, pool=pool,
                             max_in_flight=4 * count).rate

    rates: dict[int, list[float]] = {1: [], 2: []}
    with ProcessPoolExecutor(max_workers=1) as one, ProcessPoolExecutor(max_workers=2) as two:
        executors = {1: one, 2: two}
        for count, executor in executors.items():
            rate(executor, count)  # warm-up
        for pair in range(pairs):
            for count in ((1, 2) if pair % 2 == 0 else (2, 1)):
                rates[count].append(rate(executors[count], count))
    ratios = [b / a for a, b in zip(rates[1], rates[2], strict=True)]
    return {"evaluations": len(spec.designs) * pool.size, "rates": rates, "ratios": ratios}


def _print_interleaved(result: dict[str, Any]) -> None:
    def quartiles(values: list[float]) -> tuple[float, float, float]:
        ordered = sorted(values)
        n = len(ordered)
        return ordered[n // 4], ordered[n // 2], ordered[(3 * n) // 4]

    for count in (1, 2):
        low, median, high = quartiles(result["rates"][count])
        print(f"{count} worker process(es): median {median:.0f} /s (quartiles {low:.0f}–"
              f"{high:.0f}) over {len(result['rates'][count])} sweeps of "
              f"{result['evaluations']} evaluations")
    low, median, high = quartiles(result["ratios"])
    print(f"scaling 1 → 2 worker processes, interleaved: ×{median:.2f} median of "
          f"{len(result['ratios'])} adjacent pairs (quartiles ×{low:.2f}–×{high:.2f}; "
          f"all: {', '.join(f'{r:.2f}' for r in result['ratios'])})")


def _fresh_process(workers: str, designs: int, approaches: int) -> dict[str, Any]:
    """One configuration measured in a new Python process (JSON on its last stdout line)."""
    command = [sys.executable, __file__, "--one", workers, "--designs", str(designs),
               "--approaches", str(approaches)]
    done = subprocess.run(command, check=True, capture_output=True, text=True)
    row: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return row


def _stub_rows(task: object) -> list[tuple[object, ...]]:
    """Rows shaped like evaluate_task's, without closing anything (driver memory only)."""
    from underact.design.sweep import SweepTask

    assert isinstance(task, SweepTask)
    offset = sum(len(a) for a in _POOL[0].approaches[:task.obj]) if _POOL else 0
    return [(design, offset + i, *values, "object", f"a{i}", "unbalanced", 0, 0, 1, 2,
             1.0, 1.0, 30.0, None)
            for design, values in zip(task.designs, task.values, strict=True)
            for i in task.approaches]


_POOL: list[Any] = []  # the memory run's ApproachPool (read by _stub_rows in this process)


def _memory(evaluations: int, folder: Path) -> None:
    """Peak RSS of the driver streaming ``evaluations`` stub rows into a store."""
    import resource

    from underact.design.executors import open_executor
    from underact.design.sweep_builtin import builtin_sweep
    from underact.design.sweep_run import open_sweep_store, run_sweep, score_sweep, spec_pool

    designs = max(1, evaluations // 2000)
    grid = f"torque_ratio=0.2:1.0:{0.8 / max(designs - 1, 1):.12g},stiffness_ratio=0.3"
    spec = builtin_sweep("sdm", grid=grid)
    pool = spec_pool(spec)
    _POOL[:] = [pool]
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    start = time.perf_counter()
    with open_executor(workers=1) as executor, \
            open_sweep_store(spec, folder / "memory.sqlite", resume=False) as store:
        run = run_sweep(spec, store, executor=executor, pool=pool, evaluate=_stub_rows,
                        first_touches=None)
        score_sweep(spec, store, pool)
        store.export_csv(folder / "memory.csv")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"driver memory: {run.computed} stub evaluations stored, scored and exported in "
          f"{time.perf_counter() - start:.0f} s; peak RSS {peak:.0f} MiB "
          f"({before:.0f} MiB before the sweep); target < 1 GiB for 10^6")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--designs", type=int, default=10)
    parser.add_argument("--approaches", type=int, default=200, help="per object")
    parser.add_argument("--workers", nargs="+", default=["serial", "1", "2"],
                        help="configurations: 'serial' (in the driver) or a number of worker "
                             "processes (default: serial 1 2)")
    parser.add_argument("--repeat", type=int, default=1,
                        help="fresh-process runs per configuration; the median is reported "
                             "(the machine is shared: use 3 or more for numbers you quote)")
    parser.add_argument("--one", help=argparse.SUPPRESS)  # run one configuration, print JSON
    parser.add_argument("--reference", choices=[*sorted(REFERENCES), "sweep"],
                        help=argparse.SUPPRESS)  # time one reference load, print seconds
    parser.add_argument("--ceiling-only", action="store_true",
                        help="only measure the machine's 1 → 2 process scaling ceiling")
    parser.add_argument("--no-ceiling", action="store_true",
                        help="skip the machine-ceiling measurement (about 10 s per repeat)")
    parser.add_argument("--interleaved", type=int, metavar="PAIRS",
                        help="only measure the 1 → 2 worker scaling from PAIRS pairs of short "
                             "sweeps (--designs × --approaches each) alternating between a warm "
                             "1-worker and a warm 2-worker pool, in one process")
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json", type=Path)
    parser.add_argument("--memory", type=int, metavar="N",
                        help="only measure the driver's peak RSS streaming N stub evaluations")
    args = parser.parse_args()
    if args.memory:
        with tempfile.TemporaryDirectory() as folder:
            _memory(args.memory, Path(folder))
        return
    if args.quick:
        args.designs, args.approaches = 4, 50
    if args.one:
        with tempfile.TemporaryDirectory() as folder:
            print(json.dumps(_measure(args.one, args.designs, args.approaches, Path(folder))))
        return
    if args.reference:
        print(_reference(args.reference, args.designs, args.approaches))
        return
    if args.interleaved:
        print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
              f"Python {platform.python_version()}; {args.interleaved} interleaved pairs of "
              f"{args.designs} designs × {args.approaches} approaches × 5 objects")
        with tempfile.TemporaryDirectory() as folder:
            result = _interleaved(args.interleaved, args.designs, args.approaches, Path(folder))
        _print_interleaved(result)
        if args.json:
            args.json.write_text(json.dumps({"interleaved": result}, indent=2) + "\n")
        return
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"Python {platform.python_version()}")
    print(f"SDM study subset: {args.designs} designs × {args.approaches} approaches × 5 objects")
    ceilings = {} if args.no_ceiling else _print_ceilings(args.repeat, args.designs,
                                                           args.approaches)
    if args.ceiling_only:
        return
    rounds = [_round(args) for _ in range(max(1, args.repeat))]
    results = {}
    for workers in args.workers:
        runs = sorted((r[workers] for r in rounds), key=lambda r: r["rate"])
        row = runs[len(runs) // 2]
        row["rates"] = [r["rate"] for r in runs]
        results[workers] = row
        label = "serial (in the driver)" if workers == "serial" else f"{workers} worker process(es)"
        print(f"{label}: {row['evaluations']} evaluations in "
              f"{row['seconds']:.1f} s = {row['rate']:.0f} /s "
              f"(×{row['rate'] / PAPER_RATE:.0f} the paper's {PAPER_RATE:.0f} /s); warm-up "
              f"{row['warmup_seconds']:.1f} s, {row['total_rate']:.0f} /s including it"
              + (f"; median of {len(row['rates'])}: "
                 f"{', '.join(f'{r:.0f}' for r in row['rates'])} /s" if args.repeat > 1 else ""))
    if "1" in results:
        for workers in results:
            if workers not in ("serial", "1"):
                ratios = sorted(r[workers]["rate"] / r["1"]["rate"] for r in rounds)
                results[workers]["scaling"] = ratios
                print(f"scaling 1 → {workers} worker processes: ×{ratios[len(ratios) // 2]:.2f}"
                      + (f" (median of the rounds' ratios: "
                         f"{', '.join(f'{x:.2f}' for x in ratios)})" if len(ratios) > 1 else ""))
        _print_independent(rounds, results)
    print("targets (issue 5): ≥ 2 000 evaluations/s on 2 cores (≥ 100× the paper), "
          "≥ 1.8× from one to two workers")
    if args.json:
        args.json.write_text(json.dumps({"sweep": results, "ceilings": ceilings}, indent=2)
                             + "\n")


def _round(args: argparse.Namespace) -> dict[str, Any]:
    """One run of every configuration, then (unless --no-ceiling) the same tasks run by two
    independent serial processes, so that all of them meet the same spell of the machine."""
    row: dict[str, Any] = {workers: _fresh_process(workers, args.designs, args.approaches)
                           for workers in args.workers}
    if not args.no_ceiling:
        row["independent"] = _ceiling("sweep", 1, args.designs, args.approaches)[0]
    return row


def _print_independent(rounds: list[dict[str, Any]], results: dict[str, Any]) -> None:
    """The 1 → 2 scaling of two independent serial copies, and the executor's share of it."""
    if "independent" not in rounds[0] or "2" not in results:
        return
    alone = sorted(r["independent"] for r in rounds)
    share = sorted(r["2"]["rate"] / r["1"]["rate"] / r["independent"] for r in rounds)
    results["independent"] = {"scaling": alone, "share": share}
    print(f"two independent serial processes running the same tasks (no executor, no driver): "
          f"×{alone[len(alone) // 2]:.2f}; the 2-worker sweep reaches "
          f"{100 * share[len(share) // 2]:.0f} % of that"
          + (f" (medians of the rounds: {', '.join(f'{x:.2f}' for x in alone)}; "
             f"{', '.join(f'{100 * x:.0f} %' for x in share)})" if len(rounds) > 1 else ""))


def _print_ceilings(repeat: int, designs: int, approaches: int) -> dict[str, list[float]]:
    """Measure and print the machine's 1 → 2 process ceiling for each reference load."""
    ceilings = {}
    for kind, label in REFERENCES.items():
        median, ratios = _ceiling(kind, repeat, designs, approaches)
        ceilings[kind] = ratios
        print(f"machine ceiling 1 → 2 processes, {label}: ×{median:.2f}"
              + (f" (median of {', '.join(f'{r:.2f}' for r in ratios)})" if repeat > 1 else ""))
    return ceilings


if __name__ == "__main__":
    main()
