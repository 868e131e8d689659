"""Pool-generation rate: the paper's two-finger gripper on the 15-object household set.

Run ``.venv/bin/python bench/pools.py`` (about 1–3 min on 2 cores) or ``--quick`` (3 objects).
Prints approaches/s and grasps/s with 1 worker and with ``--workers`` processes (default 2) in
the same run, the parallel speed-up, and the per-object breakdown. The built-in objects carry
their own convex parts, so no CoACD runs here; ``bench/objects.py`` times the decomposition and
its cache.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor

from underact.analysis.pools import PoolResult, PoolSettings, generate_pool
from underact.model.builtin_hands import load_hand
from underact.model.household import POOL_OBJECTS, builtin_object

QUICK_OBJECTS = ("can", "mug", "banana")


def _run(hand_name: str, objects: Sequence[str], settings: PoolSettings,
         workers: int) -> PoolResult:
    hand = load_hand(hand_name)
    meshes = [builtin_object(name) for name in objects]
    if workers == 1:
        return generate_pool(hand, meshes, settings=settings)
    with ProcessPoolExecutor(max_workers=workers) as executor:
        return generate_pool(hand, meshes, settings=settings, executor=executor)


def _line(label: str, result: PoolResult, seconds: float) -> str:
    approaches = sum(s.approaches for s in result.stats.values())
    return (f"{label:>12s}: {approaches:5d} approaches, {len(result.grasps):4d} grasps in "
            f"{seconds:6.1f} s = {approaches / seconds:7.1f} approaches/s, "
            f"{len(result.grasps) / seconds:6.1f} grasps/s")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3 objects instead of 15")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--hand", default="paper-gripper", help="built-in hand or MJCF path")
    parser.add_argument("--spacing", type=float, default=0.03)
    parser.add_argument("--rolls", type=int, default=2)
    parser.add_argument("--no-linf", action="store_true", help="skip epsilon L-inf")
    args = parser.parse_args(argv)
    objects = QUICK_OBJECTS if args.quick else POOL_OBJECTS
    settings = PoolSettings(spacing=args.spacing, rolls=args.rolls,
                            epsilon_linf=not args.no_linf)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"Python {sys.version.split()[0]}")
    print(f"hand {args.hand}; objects ({len(objects)}): {', '.join(objects)}; "
          f"spacing {args.spacing} m, "
          f"{args.rolls} rolls, epsilon L-inf {'off' if args.no_linf else 'on'}")
    timings = {}
    for workers in sorted({1, args.workers}):
        start = time.perf_counter()
        result = _run(args.hand, objects, settings, workers)
        timings[workers] = (result, time.perf_counter() - start)
        print(_line(f"{workers} worker{'s' if workers > 1 else ''}", *timings[workers]))
    serial, serial_s = timings[1]
    if args.workers > 1:
        parallel, parallel_s = timings[args.workers]
        same = parallel.grasps == serial.grasps
        print(f"speed-up ×{serial_s / parallel_s:.2f} with {args.workers} workers; identical "
              f"pools: {same}")
    print("per object (serial run): kept / approaches")
    for name, stats in serial.stats.items():
        print(f"  {name:>20s}: {stats.kept:4d} / {stats.approaches:4d}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
