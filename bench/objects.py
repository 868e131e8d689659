"""Convex decomposition of the built-in objects: cold (CoACD + cache write) against warm (cache).

Run ``.venv/bin/python bench/objects.py`` (every built-in, about 1-2 min on 2 cores) or
``--quick`` (glass, mug, banana). Each built-in's surface mesh is decomposed with
:func:`underact.model.decompose.convex_decomposition` into a fresh temporary cache folder
("cold": CoACD, re-hulling, atomic ``.npz`` write), then decomposed again from the same folder
("warm": read and validate the cached parts). Built-ins normally use their own explicit parts
and never run CoACD; this measures what a user mesh of the same shape costs. Convex meshes (can,
ball, box, book, apple) skip CoACD in both runs. The time to build each built-in and to return
its explicit parts is printed too. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import underact.model.decompose as decompose
from underact.model.household import builtin_names, builtin_object

QUICK = ("glass", "mug", "banana")
T = TypeVar("T")


def _timed(function: Callable[..., T], *args: Any, **kwargs: Any) -> tuple[T, float]:
    start = time.perf_counter()
    result = function(*args, **kwargs)
    return result, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help=f"only {', '.join(QUICK)}")
    parser.add_argument("--objects", nargs="+", choices=builtin_names(), metavar="NAME",
                        help="built-ins to run (default: all)")
    parser.add_argument("--warm-repeats", type=int, default=5,
                        help="warm loads per object; the median is reported (default 5)")
    args = parser.parse_args()
    names = args.objects or (QUICK if args.quick else builtin_names())
    print(f"coacd {decompose._coacd_version()}, parameters {dict(decompose.COACD_PARAMETERS)}, "
          f"threshold {decompose.DEFAULT_THRESHOLD}")
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}\n")
    header = (f"{'object':<20}{'faces':>7}{'build ms':>10}{'explicit':>9}{'coacd parts':>12}"
              f"{'cold s':>9}{'warm ms':>9}{'cold/warm':>11}")
    print(header)
    print("-" * len(header))
    totals = {"build": 0.0, "cold": 0.0, "warm": 0.0}
    with tempfile.TemporaryDirectory(prefix="underact-bench-") as folder:
        cache = Path(folder)
        for name in names:
            obj, build = _timed(builtin_object, name)
            explicit = obj.collision_parts(cache_dir=cache)
            parts, cold = _timed(decompose.convex_decomposition, obj.mesh, cache_dir=cache)
            warm = statistics.median(
                _timed(decompose.convex_decomposition, obj.mesh, cache_dir=cache)[1]
                for _ in range(args.warm_repeats))
            totals["build"] += build
            totals["cold"] += cold
            totals["warm"] += warm
            print(f"{name:<20}{len(obj.mesh.faces):>7}{1e3 * build:>10.1f}{len(explicit):>9}"
                  f"{len(parts):>12}{cold:>9.2f}{1e3 * warm:>9.2f}{cold / warm:>11.0f}")
        files = sorted(cache.glob("*.npz"))
        size = sum(f.stat().st_size for f in files)
    print("-" * len(header))
    print(f"{'total':<20}{'':>7}{1e3 * totals['build']:>10.1f}{'':>9}{'':>12}"
          f"{totals['cold']:>9.2f}{1e3 * totals['warm']:>9.2f}"
          f"{totals['cold'] / totals['warm']:>11.0f}")
    print(f"\n{len(files)} cache files, {size / 1024:.0f} KiB "
          f"(convex meshes skip CoACD and are not cached)")
    print(f"cold: decompose and cache the set in {totals['cold']:.2f} s; warm: load it from the "
          f"cache in {1e3 * totals['warm']:.1f} ms; ratio {totals['cold'] / totals['warm']:.0f}x")


if __name__ == "__main__":
    main()
