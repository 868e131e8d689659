r"""Exact two-phase active-set kernel (numba) for ``min ½|Mx|² s.t. Ax = b, x ≥ 0``.

Used by :class:`underact.solvers.active_set_backend.ActiveSetBackend`; this module imports numba
and is only imported when that backend is made. There is no penalty weight, so the result carries
no ``w²·eps`` noise: x meets ``Ax = b`` to rounding and the multipliers are those of the exact
optimum. M has at most :data:`MAX_OBJECTIVE_ROWS` rows (the object wrench). Both phases update
orthogonal factorisations with Givens rotations, O(q·(q + n)) work per iteration.

**Phase 1** — Lawson–Hanson NNLS on ``min_{x≥0} |Ax − b|`` with an updated QR of A_P (P the
passive set). It stops at the first point with ``Ax = b`` (a vertex: A_P has full column rank).
If LH converges with a nonzero residual instead, ``y = b − Ax`` satisfies ``Aᵀy ≤ 0`` and
``bᵀy = |y|²`` (the NNLS KKT conditions): a Farkas candidate, which the caller must verify with
:func:`underact.solvers.base.check_farkas_certificate` before believing it.

**Phase 2** — primal active-set method (Nocedal & Wright, *Numerical Optimization*, Alg. 16.3) on
the bounds, in "free set" form: P ⊇ supp(x) is the set of free variables, its complement W the
working set of bounds ``x_j = 0``. The phase-1 support is first completed to a basis with
zero-valued columns, so that A_P always has full row rank q. Then

* the working set ``[A; E_W]`` is linearly independent and the multipliers ν, z are unique;
* a blocking variable can always be dropped without losing that rank (the step p has
  ``A_P p = 0`` and ``p_i < 0``, so ``e_i`` is independent of the working set);
* a variable enters only with ``z_j < 0``, which forces positive curvature along the new
  null-space direction (a zero-curvature direction would have slope ``0 = z_j``), so ``ZᵀHZ``
  stays positive definite and ``|P| − q ≤ rank M ≤ 6``.

The equality-constrained subproblem on P is solved by the null-space method with a full QR
``A_Pᵀ = Q R`` (Q: |P|×|P|) that is updated when a variable enters or leaves:
``x = Q₁R₁⁻ᵀb + Q₂u`` with ``u = argmin |M_P Q₁R₁⁻ᵀb + (M_P Q₂) u|`` (at most 6 unknowns) and
``ν = −R₁⁻¹Q₁ᵀ M_PᵀM_P x``. Pricing is Dantzig's rule on ``z = MᵀMx + Aᵀν`` with a relative
tolerance. An entering variable that blocks its own first step (a rounding artefact) is banned
until the next nonzero step, which stops add/drop cycling; if a banned variable still prices out
when no other does, the kernel reports :data:`NUMERICAL` rather than a false optimum.

Multiplier convention (that of :mod:`underact.solvers.base`): the Lagrangian is
``½|Mx|² + νᵀ(Ax − b) − zᵀx``, so at an optimum ``MᵀMx + Aᵀν = z ≥ 0`` and ``zᵀx = 0``.

Status codes returned by :func:`solve_kernel`:

== ==================== ========================================================================
0  :data:`OPTIMAL`        x, ν optimal; ``max|Ax − b| ≤ feas_tol`` rechecked at the end
1  :data:`INFEASIBLE`     phase 1 converged with residual above ``feas_tol``; y is a candidate
2  :data:`NEAR_FEASIBLE`  phase-1 residual at or below ``feas_tol`` but not zero: undecided
3  :data:`ITERATION_LIMIT` either phase ran out of iterations
4  :data:`NUMERICAL`      singular reduced Hessian or basis, a non-finite value, or a banned
                          variable that still prices out
5  :data:`RANK_DEFICIENT` A has no q independent columns (no basis to start phase 2)
== ==================== ========================================================================
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from underact.typed import FloatArray, IntArray

__all__ = [
    "INFEASIBLE",
    "ITERATION_LIMIT",
    "MAX_OBJECTIVE_ROWS",
    "NEAR_FEASIBLE",
    "NUMERICAL",
    "OPTIMAL",
    "RANK_DEFICIENT",
    "STATUS_NAMES",
    "solve_kernel",
]

OPTIMAL, INFEASIBLE, NEAR_FEASIBLE, ITERATION_LIMIT, NUMERICAL, RANK_DEFICIENT = range(6)
STATUS_NAMES = ("optimal", "infeasible", "near-feasible", "iteration-limit", "numerical",
                "rank-deficient")
MAX_OBJECTIVE_ROWS = 6  # rows of M the workspaces are sized for (an object wrench)

_PHASE1_FEASIBLE, _PHASE1_RESIDUAL = 0, 1  # phase-1 exits besides ITERATION_LIMIT / NUMERICAL


# ----------------------------------------------------------------------------- phase 1 (LH)


@njit(cache=True, error_model="numpy")
def _lh_add(qt: FloatArray, r: FloatArray, qtb: FloatArray, k: int, col: FloatArray,
            v: FloatArray, q: int) -> float:
    """Append column ``col`` to ``A_P = Q R`` (qt = Qᵀ, q×q; R q×k upper); returns |new pivot|."""
    for i in range(q):
        s = 0.0
        for h in range(q):
            s += qt[i, h] * col[h]
        v[i] = s
    for i in range(q - 1, k, -1):  # zero v[k+1:], bottom up, rotating rows (i-1, i)
        a = v[i - 1]
        bb = v[i]
        if bb == 0.0:
            continue
        rr = math.hypot(a, bb)
        c = a / rr
        s = bb / rr
        v[i - 1] = rr
        v[i] = 0.0
        for h in range(q):
            t1 = qt[i - 1, h]
            t2 = qt[i, h]
            qt[i - 1, h] = c * t1 + s * t2
            qt[i, h] = -s * t1 + c * t2
        t1 = qtb[i - 1]
        t2 = qtb[i]
        qtb[i - 1] = c * t1 + s * t2
        qtb[i] = -s * t1 + c * t2
    for i in range(k + 1):
        r[i, k] = v[i]
    for i in range(k + 1, q):
        r[i, k] = 0.0
    return float(abs(v[k]))


@njit(cache=True, error_model="numpy")
def _lh_delete(qt: FloatArray, r: FloatArray, qtb: FloatArray, k: int, pos: int, q: int) -> int:
    """Remove column ``pos`` of the k-column QR of A_P; returns k − 1."""
    for c in range(pos, k - 1):
        for row in range(c + 2):
            r[row, c] = r[row, c + 1]
    for c in range(pos, k - 1):
        a = r[c, c]
        bb = r[c + 1, c]
        if bb != 0.0:
            rr = math.hypot(a, bb)
            cs = a / rr
            sn = bb / rr
            r[c, c] = rr
            r[c + 1, c] = 0.0
            for col in range(c + 1, k - 1):
                t1 = r[c, col]
                t2 = r[c + 1, col]
                r[c, col] = cs * t1 + sn * t2
                r[c + 1, col] = -sn * t1 + cs * t2
            for h in range(q):
                t1 = qt[c, h]
                t2 = qt[c + 1, h]
                qt[c, h] = cs * t1 + sn * t2
                qt[c + 1, h] = -sn * t1 + cs * t2
            t1 = qtb[c]
            t2 = qtb[c + 1]
            qtb[c] = cs * t1 + sn * t2
            qtb[c + 1] = -sn * t1 + cs * t2
    for row in range(q):
        r[row, k - 1] = 0.0
    return k - 1


@njit(cache=True, error_model="numpy")
def _lh_solve(r: FloatArray, qtb: FloatArray, k: int, z: FloatArray) -> None:
    """Back-substitution ``R[:k, :k] z[:k] = (Qᵀb)[:k]``."""
    for i in range(k - 1, -1, -1):
        s = qtb[i]
        for h in range(i + 1, k):
            s -= r[i, h] * z[h]
        z[i] = s / r[i, i]


@njit(cache=True, error_model="numpy")
def _outside_range(qt: FloatArray, k: int, q: int, col: FloatArray) -> float:
    """|part of ``col`` outside range(A_P)|², from the last q − k rows of Qᵀ."""
    tail = 0.0
    for i in range(k, q):
        s = 0.0
        for h in range(q):
            s += qt[i, h] * col[h]
        tail += s * s
    return tail


@njit(cache=True, error_model="numpy")
def _lh_enter(a: FloatArray, w: FloatArray, perm: IntArray, flag: IntArray, qt: FloatArray,
              r: FloatArray, qtb: FloatArray, col: FloatArray, v: FloatArray, z: FloatArray,
              k: int, tolw: float) -> int:
    """Add the best admissible column (largest dual ``w_j > tolw``) to P; returns the new k.

    Columns dependent on A_P, or whose LH value comes out ≤ 0 by rounding, are flagged 2 and
    skipped; returns k unchanged when no column can enter.
    """
    q, n = a.shape
    while True:
        best = -1
        wbest = tolw
        for j in range(n):
            if flag[j] == 0 and w[j] > wbest:
                wbest = w[j]
                best = j
        if best < 0 or k >= q:
            return k
        cn = 0.0
        for i in range(q):
            col[i] = a[i, best]
            cn += col[i] * col[i]
        if _outside_range(qt, k, q, col) <= 1e-20 * cn:
            flag[best] = 2
            continue
        _lh_add(qt, r, qtb, k, col, v, q)
        perm[k] = best
        k += 1
        _lh_solve(r, qtb, k, z)
        if z[k - 1] <= 0.0:  # rounding: LH guarantees z_new > 0 in exact arithmetic
            k = _lh_delete(qt, r, qtb, k, k - 1, q)
            flag[best] = 2
            continue
        flag[best] = 1
        return k


@njit(cache=True, error_model="numpy")
def _lh_inner(x: FloatArray, perm: IntArray, flag: IntArray, qt: FloatArray, r: FloatArray,
              qtb: FloatArray, z: FloatArray, k: int, its: int, maxit: int,
              q: int) -> tuple[int, int, bool]:
    """LH inner loop: step towards the unconstrained LS point on P, dropping blockers.

    Returns (k, iterations, ok); ok is False on a step with no blocking variable (NaN).
    """
    while True:
        its += 1
        _lh_solve(r, qtb, k, z)
        ok = True
        for i in range(k):
            if z[i] <= 0.0:
                ok = False
                break
        if ok:
            for i in range(k):
                x[perm[i]] = z[i]
            return k, its, True
        alpha = 2.0
        imin = -1
        for i in range(k):
            if z[i] <= 0.0:
                xi = x[perm[i]]
                t = xi / (xi - z[i])
                if t < alpha:
                    alpha = t
                    imin = i
        if imin < 0:
            return k, its, False
        for i in range(k):
            j = perm[i]
            x[j] += alpha * (z[i] - x[j])
        x[perm[imin]] = 0.0  # the blocking variable leaves exactly (no 1e-18 leftovers)
        i = k - 1
        while i >= 0:
            j = perm[i]
            if x[j] <= 0.0:
                x[j] = 0.0
                flag[j] = 0
                k = _lh_delete(qt, r, qtb, k, i, q)
                for h in range(i, k):
                    perm[h] = perm[h + 1]
            i -= 1
        if k == 0 or its >= maxit:
            return k, its, True


@njit(cache=True, error_model="numpy")
def _phase1(a: FloatArray, b: FloatArray, x: FloatArray, perm: IntArray, flag: IntArray,
            qt: FloatArray, r: FloatArray, qtb: FloatArray, res: FloatArray, w: FloatArray,
            col: FloatArray, v: FloatArray, z: FloatArray, feas_abs: float,
            maxit: int) -> tuple[int, int, int]:
    """LH on ``min |Ax − b|, x ≥ 0``, stopping at the first point with ``max|Ax − b| ≤ feas_abs``.

    Returns (k, status, iterations); on exit ``perm[:k]`` is the passive set, ``res = b − Ax``,
    ``flag[j] = 1`` on P. Status: ``_PHASE1_FEASIBLE``, ``_PHASE1_RESIDUAL`` (LH optimal with a
    larger residual), ``ITERATION_LIMIT`` or ``NUMERICAL``.
    """
    q, n = a.shape
    for i in range(q):
        for h in range(q):
            qt[i, h] = 0.0
        qt[i, i] = 1.0
        qtb[i] = b[i]
        res[i] = b[i]
    for j in range(n):
        x[j] = 0.0
        flag[j] = 0
    k = 0
    its = 0
    anorm = 0.0
    for i in range(q):
        for j in range(n):
            anorm = max(anorm, abs(a[i, j]))
    while its < maxit:
        rmax = 0.0
        rnorm2 = 0.0
        for i in range(q):
            rmax = max(rmax, abs(res[i]))
            rnorm2 += res[i] * res[i]
        if rmax <= feas_abs:
            return k, _PHASE1_FEASIBLE, its
        for j in range(n):  # dual w = Aᵀ r
            w[j] = 0.0
        for i in range(q):
            ri = res[i]
            for j in range(n):
                w[j] += a[i, j] * ri
        k_before = k
        k = _lh_enter(a, w, perm, flag, qt, r, qtb, col, v, z, k,
                      1e-13 * anorm * math.sqrt(rnorm2))
        if k == k_before:
            return k, _PHASE1_RESIDUAL, its
        for j in range(n):
            if flag[j] == 2:
                flag[j] = 0
        k, its, ok = _lh_inner(x, perm, flag, qt, r, qtb, z, k, its, maxit, q)
        if not ok:
            return k, NUMERICAL, its
        for i in range(q):
            res[i] = b[i]
        for h in range(k):
            j = perm[h]
            xj = x[j]
            for i in range(q):
                res[i] -= a[i, j] * xj
    return k, ITERATION_LIMIT, its


@njit(cache=True, error_model="numpy")
def _complete_basis(a: FloatArray, perm: IntArray, flag: IntArray, qt: FloatArray,
                    r: FloatArray, qtb: FloatArray, col: FloatArray, v: FloatArray,
                    k: int) -> int:
    """Add zero-valued columns to P until A_P has rank q; returns k (< q when A is deficient).

    Greedy: each time the column with the largest relative part outside range(A_P).
    """
    q, n = a.shape
    while k < q:
        best = -1
        bestv = 1e-10
        for j in range(n):
            if flag[j] != 0:
                continue
            cn = 0.0
            for i in range(q):
                col[i] = a[i, j]
                cn += col[i] * col[i]
            if cn == 0.0:
                continue
            ratio = math.sqrt(_outside_range(qt, k, q, col) / cn)
            if ratio > bestv:
                bestv = ratio
                best = j
        if best < 0:
            return k
        for i in range(q):
            col[i] = a[i, best]
        _lh_add(qt, r, qtb, k, col, v, q)
        perm[k] = best
        flag[best] = 1
        k += 1
    return k


# ----------------------------------------------------------------------------- phase 2 (ASM)


@njit(cache=True, error_model="numpy")
def _row_insert(qt: FloatArray, r2: FloatArray, k: int, arow: FloatArray, q: int) -> int:
    """``A_Pᵀ = Q R`` (qt = Qᵀ, k×k; R k×q): append row ``arow``; returns k + 1."""
    for h in range(k + 1):
        qt[k, h] = 0.0
        qt[h, k] = 0.0
    qt[k, k] = 1.0
    for c in range(q):
        r2[k, c] = arow[c]
    for c in range(min(k, q)):
        bb = r2[k, c]
        if bb == 0.0:
            continue
        a = r2[c, c]
        rr = math.hypot(a, bb)
        cs = a / rr
        sn = bb / rr
        r2[c, c] = rr
        r2[k, c] = 0.0
        for h in range(c + 1, q):
            t1 = r2[c, h]
            t2 = r2[k, h]
            r2[c, h] = cs * t1 + sn * t2
            r2[k, h] = -sn * t1 + cs * t2
        for h in range(k + 1):
            t1 = qt[c, h]
            t2 = qt[k, h]
            qt[c, h] = cs * t1 + sn * t2
            qt[k, h] = -sn * t1 + cs * t2
    return k + 1


@njit(cache=True, error_model="numpy")
def _row_delete(qt: FloatArray, r2: FloatArray, k: int, pos: int, q: int) -> int:
    """Delete row ``pos`` of ``A_Pᵀ = Q R`` (Golub & Van Loan §12.5.3); returns k − 1."""
    for j in range(k - 2, -1, -1):  # rotate Q columns (j, j+1) so that Q[pos, j+1] = 0
        a = qt[j, pos]
        bb = qt[j + 1, pos]
        if bb == 0.0:
            continue
        rr = math.hypot(a, bb)
        cs = a / rr
        sn = bb / rr
        for h in range(k):
            t1 = qt[j, h]
            t2 = qt[j + 1, h]
            qt[j, h] = cs * t1 + sn * t2
            qt[j + 1, h] = -sn * t1 + cs * t2
        if j < q:
            for h in range(j, q):
                t1 = r2[j, h]
                t2 = r2[j + 1, h]
                r2[j, h] = cs * t1 + sn * t2
                r2[j + 1, h] = -sn * t1 + cs * t2
    # now Q[pos, :] = ±e_0 and Q[:, 0] = ±e_pos: drop row 0 of Qt / R and column pos of Qt
    for i in range(k - 1):
        for h in range(pos):
            qt[i, h] = qt[i + 1, h]
        for h in range(pos, k - 1):
            qt[i, h] = qt[i + 1, h + 1]
        for h in range(q):
            r2[i, h] = r2[i + 1, h]
    return k - 1


@njit(cache=True, error_model="numpy")
def _reduced_step(mt: FloatArray, perm: IntArray, k: int, q: int, qt: FloatArray,
                  xs: FloatArray, bmat: FloatArray, u: FloatArray, tmp6: FloatArray) -> bool:
    """Null-space correction: ``xs += Q₂u``, u minimising ``|M_P(xs + Q₂u)|``.

    Householder QR of the 6×(d+1) block ``[M_P Q₂ | M_P xs]`` (d = k − q ≤ 6); returns False
    when ``M_P Q₂`` is (numerically) rank deficient, i.e. ``ZᵀHZ`` is singular.
    """
    d = k - q
    if d > MAX_OBJECTIVE_ROWS:
        return False
    for i in range(6):
        for h in range(d + 1):
            bmat[i, h] = 0.0
    for rr in range(k):
        j = perm[rr]
        for h in range(d):
            t = qt[q + h, rr]
            for i in range(6):
                bmat[i, h] += mt[j, i] * t
        t = xs[rr]
        for i in range(6):
            bmat[i, d] += mt[j, i] * t
    bscale = 0.0
    for i in range(6):
        for h in range(d):
            bscale = max(bscale, abs(bmat[i, h]))
    for h in range(d):
        sig = 0.0
        for i in range(h, 6):
            sig += bmat[i, h] * bmat[i, h]
        sig = math.sqrt(sig)
        if not sig > 1e-13 * bscale:  # also rejects sig == 0 and NaN
            return False
        alpha = -sig if bmat[h, h] >= 0.0 else sig
        for i in range(6):
            tmp6[i] = 0.0
        for i in range(h, 6):
            tmp6[i] = bmat[i, h]
        tmp6[h] -= alpha
        vnorm2 = 0.0
        for i in range(h, 6):
            vnorm2 += tmp6[i] * tmp6[i]
        for cc in range(h, d + 1):
            s = 0.0
            for i in range(h, 6):
                s += tmp6[i] * bmat[i, cc]
            f = 2.0 * s / vnorm2
            for i in range(h, 6):
                bmat[i, cc] -= f * tmp6[i]
    for h in range(d - 1, -1, -1):  # R_B u = −(Qᵀc)[:d]
        s = -bmat[h, d]
        for cc in range(h + 1, d):
            s -= bmat[h, cc] * u[cc]
        u[h] = s / bmat[h, h]
    for h in range(d):
        ul = u[h]
        for rr in range(k):
            xs[rr] += qt[q + h, rr] * ul
    return True


@njit(cache=True, error_model="numpy")
def _eqp(mt: FloatArray, b: FloatArray, perm: IntArray, k: int, q: int, qt: FloatArray,
         r2: FloatArray, xs: FloatArray, nu: FloatArray, y: FloatArray, bmat: FloatArray,
         u: FloatArray, mx: FloatArray, gp: FloatArray, tmp6: FloatArray,
         rdiag: float) -> bool:
    """``min ½|M_P x|² s.t. A_P x = b`` (null-space method) into xs, ν and ``mx = M_P xs``.

    Returns False when R₁ (the basis) or ``ZᵀHZ`` is numerically singular.
    """
    for i in range(q):  # R1ᵀ y = b (R1 upper q×q)
        if not abs(r2[i, i]) > 1e-12 * rdiag:
            return False
        s = b[i]
        for h in range(i):
            s -= r2[h, i] * y[h]
        y[i] = s / r2[i, i]
    for rr in range(k):
        xs[rr] = 0.0
    for c in range(q):
        yc = y[c]
        for rr in range(k):
            xs[rr] += qt[c, rr] * yc
    if k > q and not _reduced_step(mt, perm, k, q, qt, xs, bmat, u, tmp6):
        return False
    # multipliers: ν = −R1⁻¹ Q1ᵀ g_P, g_P = M_Pᵀ M_P x
    for i in range(6):
        mx[i] = 0.0
    for rr in range(k):
        j = perm[rr]
        t = xs[rr]
        for i in range(6):
            mx[i] += mt[j, i] * t
    for rr in range(k):
        j = perm[rr]
        s = 0.0
        for i in range(6):
            s += mt[j, i] * mx[i]
        gp[rr] = s
    for c in range(q):
        s = 0.0
        for rr in range(k):
            s += qt[c, rr] * gp[rr]
        y[c] = s
    for i in range(q - 1, -1, -1):
        s = -y[i]
        for h in range(i + 1, q):
            s -= r2[i, h] * nu[h]
        nu[i] = s / r2[i, i]
    return True


@njit(cache=True, error_model="numpy")
def _householder_rows(qt: FloatArray, r2: FloatArray, k: int, q: int, tmp: FloatArray) -> None:
    """In place: R (k×q, k = q here) ← upper triangular, qt (k×k) ← Qᵀ with ``Qᵀ R_in = R``."""
    for i in range(k):
        for h in range(k):
            qt[i, h] = 0.0
        qt[i, i] = 1.0
    for c in range(min(k - 1, q)):
        sig = 0.0
        for i in range(c, k):
            sig += r2[i, c] * r2[i, c]
        sig = math.sqrt(sig)
        if sig == 0.0:
            continue
        alpha = -sig if r2[c, c] >= 0.0 else sig
        v0 = r2[c, c] - alpha
        vnorm2 = v0 * v0 + (sig * sig - r2[c, c] * r2[c, c])
        if vnorm2 <= 0.0:
            continue
        # v = [v0, r2[c+1:, c]]; H = I − 2vvᵀ/|v|²
        for h in range(c + 1, q):
            tmp[h] = v0 * r2[c, h]
        for i in range(c + 1, k):
            vi = r2[i, c]
            for h in range(c + 1, q):
                tmp[h] += vi * r2[i, h]
        f = 2.0 / vnorm2
        for h in range(c + 1, q):
            r2[c, h] -= f * v0 * tmp[h]
        for i in range(c + 1, k):
            vi = r2[i, c]
            for h in range(c + 1, q):
                r2[i, h] -= f * vi * tmp[h]
        for h in range(k):  # Qt ← H Qt (rows c..k-1)
            tmp[q + h] = v0 * qt[c, h]
        for i in range(c + 1, k):
            vi = r2[i, c]
            for h in range(k):
                tmp[q + h] += vi * qt[i, h]
        for h in range(k):
            qt[c, h] -= f * v0 * tmp[q + h]
        for i in range(c + 1, k):
            vi = r2[i, c]
            for h in range(k):
                qt[i, h] -= f * vi * tmp[q + h]
        r2[c, c] = alpha
        for i in range(c + 1, k):
            r2[i, c] = 0.0


@njit(cache=True, error_model="numpy")
def _price(mt: FloatArray, a: FloatArray, mx: FloatArray, nu: FloatArray, flag: IntArray,
           g: FloatArray, mabs: float, aabs: float, floor_g: float, rel_tol: float) -> int:
    """Dantzig pricing on ``z = MᵀMx + Aᵀν`` (into g): the most negative ``z_j`` on W.

    Returns j, −1 when none is below ``−rel_tol·scale``, or −2 when only banned variables are.
    """
    q, n = a.shape
    mxmax = 0.0
    for i in range(6):
        mxmax = max(mxmax, abs(mx[i]))
    for j in range(n):
        s = 0.0
        for i in range(6):
            s += mt[j, i] * mx[i]
        g[j] = s
    nu1 = 0.0
    for i in range(q):
        nui = nu[i]
        nu1 += abs(nui)
        for j in range(n):
            g[j] += a[i, j] * nui
    threshold = -rel_tol * max(6.0 * mabs * mxmax, aabs * nu1, floor_g)
    best = -1
    zbest = threshold
    banned_prices = False
    for j in range(n):
        if flag[j] == 0 and g[j] < zbest:
            zbest = g[j]
            best = j
        elif flag[j] == 2 and g[j] < threshold:
            banned_prices = True
    if best < 0 and banned_prices:
        return -2
    return best


@njit(cache=True, error_model="numpy")
def _phase2(mt: FloatArray, a: FloatArray, b: FloatArray, x: FloatArray, nu: FloatArray,
            perm: IntArray, flag: IntArray, qt: FloatArray, r: FloatArray, k: int,
            rel_tol: float, maxit: int, g: FloatArray, rdiag: float) -> tuple[int, int]:
    """Primal active-set iterations from a basis P (``perm[:k]``, k = q); returns (status, its)."""
    q, n = a.shape
    kmax = qt.shape[0]
    xs = np.zeros(kmax)
    gp = np.zeros(kmax)
    y = np.zeros(q)
    arow = np.zeros(q)
    bmat = np.zeros((6, 7))
    u = np.zeros(6)
    mx = np.zeros(6)
    tmp6 = np.zeros(6)
    mabs = 0.0
    for j in range(n):
        for i in range(6):
            mabs = max(mabs, abs(mt[j, i]))
    aabs = 0.0
    for i in range(q):
        for j in range(n):
            aabs = max(aabs, abs(a[i, j]))
    floor_g = mabs * math.sqrt(2e-9)  # gradient size at the objective floor 1e-9 (scaled F²)
    entering = -1
    its = 0
    while its < maxit:
        its += 1
        if not _eqp(mt, b, perm, k, q, qt, r, xs, nu, y, bmat, u, mx, gp, tmp6, rdiag):
            return NUMERICAL, its
        # ratio test: the first variable of P to reach 0 on the way to xs. Entries above
        # −tol·max|xs| are rounding and are clamped to 0 instead, since dropping such a variable
        # can lose the rank of A_P. At a vertex (k = q) nothing can move, so the tolerance is
        # that of the phase-1 point (met to 1e-12, moved by the exact basic solve).
        xs_tol = 0.0
        for rr in range(k):
            xs_tol = max(xs_tol, abs(xs[rr]))
        xs_tol *= 1e-9 if k == q else 1e-14
        pos = -1
        alpha = 2.0
        for rr in range(k):
            if xs[rr] < -xs_tol:
                xi = x[perm[rr]]
                t = xi / (xi - xs[rr])
                if t < alpha:
                    alpha = t
                    pos = rr
        if pos < 0:
            for rr in range(k):
                x[perm[rr]] = max(xs[rr], 0.0)
            fval = 0.0
            for i in range(6):
                fval += mx[i] * mx[i]
            if not fval == fval:  # NaN
                return NUMERICAL, its
            if 0.5 * fval <= 1e-30:
                return OPTIMAL, its
            best = _price(mt, a, mx, nu, flag, g, mabs, aabs, floor_g, rel_tol)
            if best == -1:
                return OPTIMAL, its
            if best == -2 or k >= kmax - 1:
                return NUMERICAL, its
            for i in range(q):
                arow[i] = a[i, best]
            k = _row_insert(qt, r, k, arow, q)
            perm[k - 1] = best
            flag[best] = 1
            x[best] = 0.0
            entering = best
            continue
        jb = perm[pos]
        if alpha <= 0.0:
            alpha = 0.0
            if jb == entering:
                flag[jb] = 2  # banned until the next nonzero step
        else:
            for j in range(n):
                if flag[j] == 2:
                    flag[j] = 0
        for rr in range(k):
            j = perm[rr]
            x[j] += alpha * (xs[rr] - x[j])
        x[jb] = 0.0
        if flag[jb] == 1:
            flag[jb] = 0
        k = _row_delete(qt, r, k, pos, q)
        for h in range(pos, k):
            perm[h] = perm[h + 1]
        entering = -1
    return ITERATION_LIMIT, its


@njit(cache=True, error_model="numpy")
def solve_kernel(m: FloatArray, a: FloatArray, b: FloatArray, feas_tol: float, rel_tol: float,
                 maxit: int, out: FloatArray) -> tuple[int, int, int, float]:
    """Solve ``min ½|Mx|² s.t. Ax = b, x ≥ 0`` exactly (see the module docstring).

    Parameters
    ----------
    m
        (p, n) float64, C-contiguous, M with p ≤ :data:`MAX_OBJECTIVE_ROWS` (not checked here:
        the caller must guarantee it).
    a
        (q, n) float64, C-contiguous, A.
    b
        (q,) float64, b.
    feas_tol
        Largest accepted ``max|Ax − b|`` (units of b): an optimal x is rechecked against it, and a
        phase-1 residual at or below it is reported as :data:`NEAR_FEASIBLE`, not infeasible.
    rel_tol
        Pricing tolerance, relative to the size of the terms of ``z = MᵀMx + Aᵀν``.
    maxit
        Iteration limit of phase 2 (phase 1 has ``10 n + 10``).
    out
        (n + 2q,) float64, overwritten: ``out[:n]`` is x (≥ 0, zero off the final free set),
        ``out[n:n+q]`` ν (module convention: ``MᵀMx + Aᵀν ≥ 0``), ``out[n+q:]`` the phase-1
        residual ``y = b − Ax`` (the Farkas candidate when the status is :data:`INFEASIBLE`).
        Only the entries the status promises are meaningful.

    Returns
    -------
    status
        One of the status codes of the module docstring.
    it_phase1, it_phase2
        Iterations of each phase.
    residual
        ``max|Ax − b|`` of the returned x, or of the phase-1 point when phase 2 did not run
        (NaN propagates).
    """
    q, n = a.shape
    p = m.shape[0]
    # Workspaces are allocated here: views of one caller-provided buffer were 40 % slower,
    # presumably because LLVM can no longer prove the views do not alias.
    kmax = q + MAX_OBJECTIVE_ROWS + 2
    mt = np.zeros((n, 6))
    qt = np.zeros((kmax, kmax))
    r = np.zeros((kmax, q))
    qtb = np.zeros(q)
    col = np.zeros(q)
    v = np.zeros(q)
    w = np.zeros(n)
    g = np.zeros(n)
    z = np.zeros(kmax)
    tmpq = np.zeros(q + kmax)
    perm = np.zeros(kmax, dtype=np.int64)
    flag = np.zeros(n, dtype=np.int64)
    x = out[0:n]
    nu = out[n:n + q]
    res = out[n + q:n + 2 * q]
    for i in range(p):
        for j in range(n):
            mt[j, i] = m[i, j]
    for i in range(q):
        nu[i] = 0.0
    bmax = 0.0
    for i in range(q):
        bmax = max(bmax, abs(b[i]))
    k, st1, it1 = _phase1(a, b, x, perm, flag, qt, r, qtb, res, w, col, v, z,
                          1e-12 * max(bmax, 1.0), 10 * n + 10)
    if st1 != _PHASE1_FEASIBLE:
        rmax = 0.0
        for i in range(q):
            if not abs(res[i]) <= rmax:
                rmax = abs(res[i])
        if st1 != _PHASE1_RESIDUAL:
            return st1, it1, 0, rmax
        if rmax <= feas_tol:
            return NEAR_FEASIBLE, it1, 0, rmax
        return INFEASIBLE, it1, 0, rmax
    k = _complete_basis(a, perm, flag, qt, r, qtb, col, v, k)
    if k < q:
        return RANK_DEFICIENT, it1, 0, 0.0
    for rr in range(k):  # phase 2 starts from a fresh Householder QR of A_Pᵀ (q×q)
        j = perm[rr]
        for i in range(q):
            r[rr, i] = a[i, j]
    _householder_rows(qt, r, k, q, tmpq)
    rdiag = 0.0
    for i in range(q):
        rdiag = max(rdiag, abs(r[i, i]))
    for i in range(q):
        if abs(r[i, i]) <= 1e-12 * rdiag:
            return RANK_DEFICIENT, it1, 0, 0.0
    status, it2 = _phase2(mt, a, b, x, nu, perm, flag, qt, r, k, rel_tol, maxit, g, rdiag)
    for j in range(n):
        if flag[j] != 1 or x[j] < 0.0:
            x[j] = 0.0
    rmax = 0.0
    for i in range(q):
        s = -b[i]
        for j in range(n):
            s += a[i, j] * x[j]
        if not abs(s) <= rmax:  # NaN-proof maximum
            rmax = abs(s)
    if status == OPTIMAL and not rmax <= feas_tol:
        status = NUMERICAL
    return status, it1, it2, rmax


@njit(cache=True, error_model="numpy")
def solve_kernel_many(m_packed: FloatArray, a_packed: FloatArray, b: FloatArray,
                      widths: IntArray, rows_m: int, feas_tol: FloatArray,
                      rel_tol: float, maxit: int,
                      x_out: FloatArray, nu_out: FloatArray, y_out: FloatArray,
                      status: IntArray, iterations: IntArray) -> None:
    """:func:`solve_kernel` for a batch of problems with equal row counts, in one call.

    Problem i has ``n_i = widths[i]`` columns; its M (``rows_m × n_i``) and A (``q × n_i``,
    q = ``b.shape[1]``) lie consecutively, row-major, in the packed buffers, and its
    right-hand side is ``b[i]``. Its x goes to ``x_out[i, :n_i]`` (the rest of
    the row is left as it was), ν to ``nu_out[i]`` and the phase-1 residual to ``y_out[i]``;
    ``status[i]`` and ``iterations[i]`` receive the kernel's status and phase-1 + phase-2
    iterations. ``feas_tol[i]`` is problem i's feasibility tolerance.
    """
    count, rows_a = b.shape
    out = np.zeros(x_out.shape[1] + 2 * rows_a)
    offset_m = 0
    offset_a = 0
    for i in range(count):
        n = widths[i]
        m = m_packed[offset_m:offset_m + rows_m * n].reshape((rows_m, n))
        a = a_packed[offset_a:offset_a + rows_a * n].reshape((rows_a, n))
        code, it1, it2, _ = solve_kernel(m, a, b[i], feas_tol[i], rel_tol, maxit,
                                         out[:n + 2 * rows_a])
        for j in range(n):
            x_out[i, j] = out[j]
        for h in range(rows_a):
            nu_out[i, h] = out[n + h]
            y_out[i, h] = out[n + rows_a + h]
        status[i] = code
        iterations[i] = it1 + it2
        offset_m += rows_m * n
        offset_a += rows_a * n
