"""Build (and cache) the bench's small / large per-grasp QPs for the kernel spike."""
from __future__ import annotations

import importlib.util
import os
import pathlib
import pickle
import sys
import tempfile

HERE = pathlib.Path(__file__).resolve().parent
BENCH = HERE.parent / "analysis.py"


def _bench():
    spec = importlib.util.spec_from_file_location("_bench_analysis", BENCH)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)  # sets the BLAS thread variables to 1 as a side effect
    return module


def load_cases(num_small: int = 200, num_large: int = 100, seed: int = 20261213,
               cache: bool = True):
    """{'small': [NonnegativeQP...], 'large': [...]}, built exactly as bench/analysis.py does."""
    path = pathlib.Path(tempfile.gettempdir()) / f"underact_proto_cases_{num_small}_{num_large}_{seed}.pkl"
    if cache and path.exists():
        with open(path, "rb") as handle:
            return pickle.load(handle)
    bench = _bench()
    from underact.analysis.actuation import TotalTension
    from underact.analysis.problem import build_equilibrium_problem

    out = {}
    for name, spec, count in (("small", bench.small_spec, num_small),
                              ("large", bench.large_spec, num_large)):
        case = bench.build_case(spec(), num_grasps=count, seed=seed)
        out[name] = [build_equilibrium_problem(case.hand, g, actuation=TotalTension(20.0),
                                               friction_edges=bench.FRICTION_EDGES).qp
                     for g in case.grasps]
    if cache:
        with open(path, "wb") as handle:
            pickle.dump(out, handle)
    return out
