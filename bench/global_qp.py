"""Global design QP time: 140 grasps and 10 000 grasps (synthetic pools), PIQP vs Clarabel.

Run ``.venv/bin/python bench/global_qp.py`` (about 1–2 min; ``--quick`` skips 10 000). The pools
are built from a real paper-gripper pool (two objects, fully actuated closing, plus transposes)
whose grasp blocks are cycled with a small deterministic jitter of the contact maps, so every
grasp is distinct. Prints the solve time (assembly included) of the stage-1 route optimisation
(optimisation 2: r and d free, r + d = 25 mm, route-validity rows), the targets (< 0.2 s and
< 20 s) and the paper's "less than a minute" beside them.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import time
from collections.abc import Sequence

import numpy as np

from underact.analysis.pools import PoolSettings, generate_pool
from underact.design.global_qp import GraspBlocks, solve_global_design
from underact.design.gripper_design import gripper_blocks, protocol_bounds
from underact.model.annotations import HandAnnotations
from underact.model.builtin_hands import load_hand
from underact.model.household import builtin_object
from underact.model.transpose import transpose_grasp

TARGETS = {140: 0.2, 10_000: 20.0}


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


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="140 grasps only")
    args = parser.parse_args(argv)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs")
    blocks = base_blocks()
    print(f"base pool: {len(blocks)} grasps (with transposes)")
    sizes = [140] if args.quick else [140, 10_000]
    for size in sizes:
        pool = synthetic(blocks, size)
        postures = np.array([-np.diag(b.spring_matrix) for b in pool])
        bounds = protocol_bounds(stage=1, optimisation=2, postures=postures)
        results = {}
        for backend in ("piqp", "clarabel"):
            if backend == "clarabel" and size > 2000:
                continue  # minutes; the comparison at 140 suffices
            start = time.perf_counter()
            results[backend] = solve_global_design(pool, bounds, backend=backend)
            seconds = time.perf_counter() - start
            verdict = ("PASS" if seconds < TARGETS[size] else "FAIL") if backend == "piqp" \
                else "reference, not the default"
            print(f"  {size:6d} grasps  {backend:8s} {seconds:7.2f} s  objective "
                  f"{results[backend].objective:.6e} [{results[backend].status}]  target < "
                  f"{TARGETS[size]:g} s: {verdict}"
                  f"  (paper: < 60 s for 70 grasps)")
        if len(results) == 2:
            a, b = results["piqp"].objective, results["clarabel"].objective
            print(f"  piqp vs clarabel objective rel diff {abs(a - b) / max(abs(b), 1e-12):.1e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
