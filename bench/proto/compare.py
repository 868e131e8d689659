"""Spike comparison: the numba active-set kernel (bench/proto/kernel.py) vs ``make_backend('nnls')``.

Run ``.venv/bin/python bench/proto/compare.py [--reps 9] [--no-cache]`` from the repository root.
Cases are the bench's ``small`` (200 grasps) and ``large`` (100 grasps), TotalTension(20 N), the
QP of each grasp from ``underact.analysis.build_equilibrium_problem``. One core: BLAS/OpenMP
threads = 1 and the process pinned to one CPU.

Accuracy reference per grasp: the lower objective |Mx|² of the two solutions that pass a KKT
check — ``max|Ax − b| ≤ 1e-9``, ``x ≥ −1e-12``, ``z = MᵀMx + Aᵀν ≥ −1e-9·s`` on every variable
and ``|z_j| ≤ 1e-9·s`` where ``x_j > 1e-12·max x`` (complementarity), with
``s = max(max_j (|M|ᵀ|Mx|)_j, max_j (|A|ᵀ|ν|)_j, max|M|·sqrt(2e-9))`` (the last term is the
gradient size at the bench's objective floor 1e-9 F²). ν is the backend's own multiplier; if it
is missing or fails, ν is re-fitted by least squares on the support, and the check is repeated.
Relative error = (f − f_ref) / max(f_ref, 1e-9) in the scaled units of the QP (F = 1).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS",
           "NUMEXPR_NUM_THREADS", "RAYON_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import gc  # noqa: E402
import pathlib  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from cases import load_cases  # noqa: E402

OBJECTIVE_FLOOR = 1e-9


def kkt_check(qp, x, nu) -> bool:
    m, a, b = qp.objective_matrix, qp.equality_matrix, qp.equality_rhs
    if x is None or not np.all(np.isfinite(x)):
        return False
    if np.max(np.abs(a @ x - b), initial=0.0) > 1e-9 or x.min(initial=0.0) < -1e-12:
        return False
    mx = m @ x
    support = x > 1e-12 * max(float(x.max(initial=0.0)), 1e-300)

    def passes(mult) -> bool:
        if mult is None or not np.all(np.isfinite(mult)):
            return False
        z = m.T @ mx + a.T @ mult
        s = max(float(np.max(np.abs(m).T @ np.abs(mx))), float(np.max(np.abs(a).T @ np.abs(mult))),
                float(np.abs(m).max()) * np.sqrt(2 * OBJECTIVE_FLOOR))
        return bool(z.min() >= -1e-9 * s and np.all(np.abs(z[support]) <= 1e-9 * s))

    if passes(nu):
        return True
    g = m.T @ mx  # re-fit ν on the support: a_Sᵀ ν = −g_S
    refit = np.linalg.lstsq(a[:, support].T, -g[support], rcond=None)[0] if support.any() else None
    return passes(refit)


def objective(qp, x) -> float:
    return float(np.sum((qp.objective_matrix @ x) ** 2))


def _timed(call, items, reps):
    per = []
    for _ in range(reps):
        gc.collect()
        start = time.perf_counter()
        for item in items:
            call(item)
        per.append((time.perf_counter() - start) / len(items) * 1e6)
    return per


def compile_times() -> dict[str, float]:
    """Fresh compile and cache-load time of the kernel, each in a new interpreter."""
    code = ("import time,sys; t=time.perf_counter(); import numba; t1=time.perf_counter(); "
            f"sys.path.insert(0, {str(HERE)!r}); import kernel; t2=time.perf_counter(); "
            "w=kernel.warm_up(); print(t1-t, t2-t1, w)")
    out = {}
    with tempfile.TemporaryDirectory() as cache_dir:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
        for label in ("compile (empty cache)", "cache load"):
            res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                                 text=True, check=True)
            numba_import, module_import, warm = map(float, res.stdout.split())
            out[label] = warm
            out["import numba"] = numba_import
            out[f"import kernel ({label})"] = module_import
    return out


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--reps", type=int, default=9)
    parser.add_argument("--no-cache", action="store_true", help="rebuild the grasp cases")
    parser.add_argument("--no-compile-times", action="store_true")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {max(os.sched_getaffinity(0))})

    import kernel
    from underact.solvers import make_backend
    from underact.solvers.presolve import solve_with_presolve

    warm = kernel.warm_up()
    cases = load_cases(cache=not args.no_cache)
    nnls_backend = make_backend("nnls")
    ours = kernel.KernelBackend()
    print(f"kernel warm-up in this process: {warm * 1e3:.0f} ms")
    rows = []
    for name, qps in cases.items():
        ours.fallbacks = 0
        shapes = sorted({qp.equality_matrix.shape for qp in qps})
        raw = [kernel.run(qp.objective_matrix, qp.equality_matrix, qp.equality_rhs,
                          qp.feasibility_tol) for qp in qps]
        sol_n = [solve_with_presolve(nnls_backend, qp) for qp in qps]
        sol_k = [solve_with_presolve(ours, qp) for qp in qps]
        kernel_status = {}
        for r in raw:
            key = kernel.STATUS_NAMES[r[0]]
            kernel_status[key] = kernel_status.get(key, 0) + 1
        agree = sum(a.report.status is b.report.status for a, b in zip(sol_n, sol_k))
        nnls_borderline = sum(s.report.raw_status.startswith("borderline") for s in sol_n)
        feasible = [i for i in range(len(qps))
                    if "optimal" in (sol_n[i].report.status.value, sol_k[i].report.status.value)]
        err_k, err_n, neither, k_fail, n_fail = [], [], [], 0, 0
        for i in feasible:
            qp = qps[i]
            xs = {"k": sol_k[i], "n": sol_n[i]}
            ok = {key: s.report.status.value == "optimal" and kkt_check(qp, s.x, s.multipliers)
                  for key, s in xs.items()}
            k_fail += not ok["k"]
            n_fail += not ok["n"]
            passing = [objective(qp, s.x) for key, s in xs.items() if ok[key]]
            if not passing:
                neither.append(i)
                continue
            ref = min(passing)
            for key, errs in (("k", err_k), ("n", err_n)):
                if xs[key].report.status.value == "optimal":
                    errs.append((objective(qp, xs[key].x) - ref) / max(ref, OBJECTIVE_FLOOR))
        items = [qps[i] for i in feasible]
        kernel_raw = lambda qp: kernel.run(qp.objective_matrix, qp.equality_matrix,  # noqa: E731
                                           qp.equality_rhs, qp.feasibility_tol)
        timings = {"nnls": [], "kernel (raw call)": [], "kernel backend": []}
        all_t = {"nnls": [], "kernel backend": []}
        for _ in range(args.reps):  # interleaved, so that machine drift hits all alike
            timings["nnls"] += _timed(nnls_backend.solve, items, 1)
            timings["kernel (raw call)"] += _timed(kernel_raw, items, 1)
            timings["kernel backend"] += _timed(ours.solve, items, 1)
            all_t["nnls"] += _timed(nnls_backend.solve, qps, 1)
            all_t["kernel backend"] += _timed(ours.solve, qps, 1)
        its = np.array([(r[4], r[5]) for r in raw if r[0] == kernel.OPTIMAL])
        rows.append((name, len(qps), shapes, len(feasible), kernel_status, agree, nnls_borderline,
                     ours.fallbacks // (1 + 2 * args.reps), err_k, err_n, neither, k_fail, n_fail,
                     timings, all_t, its))

    print("\n=== kernel vs make_backend('nnls') (one core) ===")
    for (name, count, shapes, nfeas, kstat, agree, nborder, fallbacks, err_k, err_n, neither,
         k_fail, n_fail, timings, all_t, its) in rows:
        (q0, n0), (q1, n1) = shapes[0], shapes[-1]
        print(f"\n{name}: {count} grasps, A {q0}x{n0} .. {q1}x{n1}; feasible {nfeas}")
        print(f"  kernel status mix      {kstat}; fallbacks to nnls per pass {fallbacks}")
        print(f"  verdicts agree          {agree}/{count}; nnls borderline (PIQP) {nborder}")
        print(f"  KKT check failed        kernel {k_fail}/{nfeas}, nnls {n_fail}/{nfeas}; "
              f"neither passes: {len(neither)} {neither[:10]}")
        for label, errs in (("kernel", err_k), ("nnls", err_n)):
            e = np.array(errs)
            print(f"  rel objective error     {label:<7} max {e.max():.1e}  median "
                  f"{np.median(e):.1e}  (n={e.size}; >1e-12: {(e > 1e-12).sum()}, "
                  f">1e-9: {(e > 1e-9).sum()})")
        print(f"  kernel iterations       phase 1 median {np.median(its[:, 0]):.0f} max "
              f"{its[:, 0].max()}, phase 2 median {np.median(its[:, 1]):.0f} max "
              f"{its[:, 1].max()}")
        base_min, base_med = min(timings["nnls"]), statistics.median(timings["nnls"])
        print("  us per solve (feasible grasps; min / median over repetitions; speed-up vs nnls)")
        for label, t in timings.items():
            print(f"    {label:<20} {min(t):7.1f} / {statistics.median(t):7.1f}   "
                  f"x{base_min / min(t):4.1f} / x{base_med / statistics.median(t):4.1f}")
        bm = statistics.median(all_t["nnls"])
        km = statistics.median(all_t["kernel backend"])
        print(f"  us per solve (all grasps, infeasible incl.; median): nnls {bm:.1f}, kernel "
              f"backend {km:.1f}  (x{bm / km:.1f})")
    if not args.no_compile_times:
        print("\nnumba (each in a fresh interpreter, private NUMBA_CACHE_DIR):")
        for key, value in compile_times().items():
            print(f"  {key:<34} {value * 1e3:8.0f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
