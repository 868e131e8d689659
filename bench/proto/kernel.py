r"""Spike: an exact primal active-set kernel (numba) for ``min ½|Mx|² s.t. Ax = b, x ≥ 0``.

No penalty weight anywhere, so no ``w²·eps`` noise. Two phases, both with incremental
orthogonal factorisations (Givens), O(q·(q + n)) work per iteration:

Phase 1 — Lawson–Hanson NNLS on ``min_{x≥0} |Ax − b|`` with an updated QR of A_P. It stops at the
first point with ``Ax = b`` (a vertex: A_P has full column rank). If LH converges with a nonzero
residual instead, ``y = b − Ax`` satisfies ``Aᵀy ≤ 0``, ``bᵀy = |y|²``: a Farkas candidate that the
Python side verifies with :func:`underact.solvers.base.check_farkas_certificate` (or falls back).

Phase 2 — primal active-set method (Nocedal & Wright, Alg. 16.3) on the bound constraints, in the
"free set" form: P ⊇ supp(x) is the set of free variables, W = complement the working set of
bounds ``x_j = 0``. The invariant is that A_P has full row rank q (the phase-1 support is completed
to a basis with zero-valued columns), so that

* the working set ``[A; E_W]`` is linearly independent and the multipliers ν, z are *unique*;
* a blocking variable can always be dropped without losing that rank (the step p has
  ``A_P p = 0`` and ``p_i < 0``, so ``e_i`` is independent of the working set);
* a variable enters only with ``z_j < 0``, which forces positive curvature along the new null-space
  direction (a zero-curvature direction would have slope 0 = z_j), so ``ZᵀHZ`` stays positive
  definite and ``|P| − q ≤ rank M = 6``.

The equality-constrained subproblem on P is solved by the null-space method with a full QR of
``A_Pᵀ = Q R`` (Q: |P|×|P|) that is updated when a row (variable) is inserted or deleted:
``x = Q₁R₁⁻ᵀb + Q₂u`` with ``u = argmin |M_P(Q₁R₁⁻ᵀb) + (M_P Q₂)u|`` (at most 6 unknowns) and
``ν = −R₁⁻¹Q₁ᵀ M_PᵀM_P x``. Pricing is Dantzig's rule on ``z = MᵀMx + Aᵀν`` with a relative
tolerance; an entering variable whose subproblem value comes out ≤ 0 (rounding) is banned until
the next nonzero step, which is what stops the add/drop ping-pong the earlier attempts had.

Status codes returned by :func:`solve_kernel`: 0 optimal, 1 infeasible (Farkas candidate in y),
2 near-feasible (phase-1 residual below the feasibility tolerance but not zero: leave it to the
existing backend), 3 iteration limit, 4 numerical trouble (singular reduced Hessian / basis),
5 A rank-deficient (no basis).
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

OPTIMAL, INFEASIBLE, NEAR_FEASIBLE, ITERATION_LIMIT, NUMERICAL, RANK_DEFICIENT = range(6)
STATUS_NAMES = ("optimal", "infeasible", "near-feasible", "iteration-limit", "numerical",
                "rank-deficient")

# ----------------------------------------------------------------------------- phase 1 (LH)


@njit(cache=True, fastmath=False)
def _lh_add(qt, r, qtb, k, col, v, q):
    """Append column ``col`` to A_P = Q R (Qt = Qᵀ, q×q; R q×k upper); returns |new pivot|."""
    for i in range(q):
        s = 0.0
        for l in range(q):
            s += qt[i, l] * col[l]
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
        for l in range(q):
            t1 = qt[i - 1, l]
            t2 = qt[i, l]
            qt[i - 1, l] = c * t1 + s * t2
            qt[i, l] = -s * t1 + c * t2
        t1 = qtb[i - 1]
        t2 = qtb[i]
        qtb[i - 1] = c * t1 + s * t2
        qtb[i] = -s * t1 + c * t2
    for i in range(k + 1):
        r[i, k] = v[i]
    for i in range(k + 1, q):
        r[i, k] = 0.0
    return abs(v[k])


@njit(cache=True)
def _lh_delete(qt, r, qtb, k, pos, q):
    """Remove column ``pos`` of the k-column QR; returns k − 1."""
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
            for l in range(q):
                t1 = qt[c, l]
                t2 = qt[c + 1, l]
                qt[c, l] = cs * t1 + sn * t2
                qt[c + 1, l] = -sn * t1 + cs * t2
            t1 = qtb[c]
            t2 = qtb[c + 1]
            qtb[c] = cs * t1 + sn * t2
            qtb[c + 1] = -sn * t1 + cs * t2
    for row in range(q):
        r[row, k - 1] = 0.0
    return k - 1


@njit(cache=True)
def _lh_solve(r, qtb, k, z):
    for i in range(k - 1, -1, -1):
        s = qtb[i]
        for l in range(i + 1, k):
            s -= r[i, l] * z[l]
        z[i] = s / r[i, i]


@njit(cache=True)
def _phase1(a, b, x, perm, flag, qt, r, qtb, res, w, col, v, z, feas_abs, maxit):
    """LH on min |Ax − b|, x ≥ 0, stopping at the first exactly feasible point.

    Returns (k, status, iterations); on exit perm[:k] is the passive set, res = b − Ax.
    status: 0 feasible, 1 LH-optimal with nonzero residual, 3 iteration limit.
    """
    q, n = a.shape
    for i in range(q):
        for l in range(q):
            qt[i, l] = 0.0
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
            return k, 0, its
        # dual w = Aᵀ r
        for j in range(n):
            w[j] = 0.0
        for i in range(q):
            ri = res[i]
            for j in range(n):
                w[j] += a[i, j] * ri
        tolw = 1e-13 * anorm * math.sqrt(rnorm2)
        added = False
        while True:
            best = -1
            wbest = tolw
            for j in range(n):
                if flag[j] == 0 and w[j] > wbest:
                    wbest = w[j]
                    best = j
            if best < 0 or k >= q:
                break
            cn = 0.0
            for i in range(q):
                col[i] = a[i, best]
                cn += col[i] * col[i]
            # independence test on a copy-free basis: residual of col outside range(A_P)
            tail = 0.0
            for i in range(k, q):
                s = 0.0
                for l in range(q):
                    s += qt[i, l] * col[l]
                tail += s * s
            if tail <= 1e-20 * cn:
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
            added = True
            break
        if not added:
            return k, 1, its
        for j in range(n):
            if flag[j] == 2:
                flag[j] = 0
        # inner loop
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
                break
            alpha = 2.0
            imin = -1
            for i in range(k):
                if z[i] <= 0.0:
                    xi = x[perm[i]]
                    t = xi / (xi - z[i])
                    if t < alpha:
                        alpha = t
                        imin = i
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
                    for l in range(i, k):
                        perm[l] = perm[l + 1]
                i -= 1
            if k == 0 or its >= maxit:
                break
        for i in range(q):
            res[i] = b[i]
        for l in range(k):
            j = perm[l]
            xj = x[j]
            for i in range(q):
                res[i] -= a[i, j] * xj
    return k, 3, its


# ----------------------------------------------------------------------------- phase 2 (ASM)


@njit(cache=True)
def _row_insert(qt, r2, k, arow, q):
    """A_Pᵀ = Q R (Qt = Qᵀ, k×k; R k×q): append row ``arow``; returns k + 1."""
    for l in range(k + 1):
        qt[k, l] = 0.0
        qt[l, k] = 0.0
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
        for l in range(c + 1, q):
            t1 = r2[c, l]
            t2 = r2[k, l]
            r2[c, l] = cs * t1 + sn * t2
            r2[k, l] = -sn * t1 + cs * t2
        for l in range(k + 1):
            t1 = qt[c, l]
            t2 = qt[k, l]
            qt[c, l] = cs * t1 + sn * t2
            qt[k, l] = -sn * t1 + cs * t2
    return k + 1


@njit(cache=True)
def _row_delete(qt, r2, k, pos, q):
    """Delete row ``pos`` of A_Pᵀ = Q R (Golub & Van Loan §12.5.3); returns k − 1."""
    for j in range(k - 2, -1, -1):  # rotate Q columns (j, j+1) so that Q[pos, j+1] = 0
        a = qt[j, pos]
        bb = qt[j + 1, pos]
        if bb == 0.0:
            continue
        rr = math.hypot(a, bb)
        cs = a / rr
        sn = bb / rr
        for l in range(k):
            t1 = qt[j, l]
            t2 = qt[j + 1, l]
            qt[j, l] = cs * t1 + sn * t2
            qt[j + 1, l] = -sn * t1 + cs * t2
        if j < q:
            for l in range(j, q):
                t1 = r2[j, l]
                t2 = r2[j + 1, l]
                r2[j, l] = cs * t1 + sn * t2
                r2[j + 1, l] = -sn * t1 + cs * t2
    # now Q[pos, :] = ±e_0 and Q[:, 0] = ±e_pos: drop row 0 of Qt / R and column pos of Qt
    for i in range(k - 1):
        for l in range(pos):
            qt[i, l] = qt[i + 1, l]
        for l in range(pos, k - 1):
            qt[i, l] = qt[i + 1, l + 1]
        for l in range(q):
            r2[i, l] = r2[i + 1, l]
    return k - 1


@njit(cache=True)
def _eqp(mt, b, perm, k, q, qt, r2, xs, nu, y, bmat, u, mx, gp, tmp6):
    """min ½|M_P x|² s.t. A_P x = b (null-space method); returns False if ZᵀHZ is singular."""
    # R1ᵀ y = b (R1 upper q×q)
    for i in range(q):
        s = b[i]
        for l in range(i):
            s -= r2[l, i] * y[l]
        y[i] = s / r2[i, i]
    for rr in range(k):
        xs[rr] = 0.0
    for c in range(q):
        yc = y[c]
        for rr in range(k):
            xs[rr] += qt[c, rr] * yc
    d = k - q
    if d > 0:
        if d > 6:
            return False
        # bmat[:, 0:d] = M_P Q2, bmat[:, d] = M_P x_p; Householder QR of the 6×(d+1) block
        for i in range(6):
            for l in range(d + 1):
                bmat[i, l] = 0.0
        for rr in range(k):
            j = perm[rr]
            for l in range(d):
                t = qt[q + l, rr]
                for i in range(6):
                    bmat[i, l] += mt[j, i] * t
            t = xs[rr]
            for i in range(6):
                bmat[i, d] += mt[j, i] * t
        bscale = 0.0
        for i in range(6):
            for l in range(d):
                bscale = max(bscale, abs(bmat[i, l]))
        for l in range(d):
            sig = 0.0
            for i in range(l, 6):
                sig += bmat[i, l] * bmat[i, l]
            sig = math.sqrt(sig)
            if sig <= 1e-13 * bscale or sig == 0.0:
                return False
            alpha = -sig if bmat[l, l] >= 0.0 else sig
            for i in range(6):
                tmp6[i] = 0.0
            for i in range(l, 6):
                tmp6[i] = bmat[i, l]
            tmp6[l] -= alpha
            vnorm2 = 0.0
            for i in range(l, 6):
                vnorm2 += tmp6[i] * tmp6[i]
            for cc in range(l, d + 1):
                s = 0.0
                for i in range(l, 6):
                    s += tmp6[i] * bmat[i, cc]
                f = 2.0 * s / vnorm2
                for i in range(l, 6):
                    bmat[i, cc] -= f * tmp6[i]
        # R_B u = -(Qᵀc)[:d]
        for l in range(d - 1, -1, -1):
            s = -bmat[l, d]
            for cc in range(l + 1, d):
                s -= bmat[l, cc] * u[cc]
            u[l] = s / bmat[l, l]
        for l in range(d):
            ul = u[l]
            for rr in range(k):
                xs[rr] += qt[q + l, rr] * ul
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
        for l in range(i + 1, q):
            s -= r2[i, l] * nu[l]
        nu[i] = s / r2[i, i]
    return True


@njit(cache=True)
def _householder_rows(qt, r2, k, q, tmp):
    """In place: R (k×q, k = q here) ← upper triangular, Qt (k×k) ← Qᵀ with Qᵀ·R_in = R."""
    for i in range(k):
        for l in range(k):
            qt[i, l] = 0.0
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
        for l in range(c + 1, q):
            tmp[l] = v0 * r2[c, l]
        for i in range(c + 1, k):
            vi = r2[i, c]
            for l in range(c + 1, q):
                tmp[l] += vi * r2[i, l]
        f = 2.0 / vnorm2
        for l in range(c + 1, q):
            r2[c, l] -= f * v0 * tmp[l]
        for i in range(c + 1, k):
            vi = r2[i, c]
            for l in range(c + 1, q):
                r2[i, l] -= f * vi * tmp[l]
        # Qt ← H Qt (rows c..k-1)
        for l in range(k):
            tmp[q + l] = v0 * qt[c, l]
        for i in range(c + 1, k):
            vi = r2[i, c]
            for l in range(k):
                tmp[q + l] += vi * qt[i, l]
        for l in range(k):
            qt[c, l] -= f * v0 * tmp[q + l]
        for i in range(c + 1, k):
            vi = r2[i, c]
            for l in range(k):
                qt[i, l] -= f * vi * tmp[q + l]
        r2[c, c] = alpha
        for i in range(c + 1, k):
            r2[i, c] = 0.0


@njit(cache=True)
def solve_kernel(m, a, b, feas_tol, rel_tol, maxit, out):
    """Solve ``min ½|Mx|² s.t. Ax = b, x ≥ 0`` (M is 6×n).

    ``out`` (n + 2q) receives x, ν and y = b − Ax of phase 1 (a Farkas candidate when the status
    is 1). (Workspaces are allocated here: views of one caller-provided buffer were 40 % slower,
    presumably because LLVM can no longer prove the views do not alias.)
    Returns (status, it_phase1, it_phase2, max|Ax − b|).
    """
    q, n = a.shape
    p6 = m.shape[0]
    kmax = q + 8
    mt = np.zeros((n, 6))
    qt = np.zeros((kmax, kmax))
    r = np.zeros((kmax, q))
    qtb = np.zeros(q)
    col = np.zeros(q)
    v = np.zeros(q)
    y = np.zeros(q)
    arow = np.zeros(q)
    w = np.zeros(n)
    g = np.zeros(n)
    z = np.zeros(kmax)
    xs = np.zeros(kmax)
    gp = np.zeros(kmax)
    bmat = np.zeros((6, 7))
    u = np.zeros(6)
    mx = np.zeros(6)
    tmp6 = np.zeros(6)
    tmpq = np.zeros(q + kmax)
    perm = np.zeros(kmax, dtype=np.int64)
    flag = np.zeros(n, dtype=np.int64)
    x = out[0:n]
    nu = out[n:n + q]
    res = out[n + q:n + 2 * q]
    for j in range(n):
        for i in range(6):
            mt[j, i] = 0.0
    for i in range(p6):
        for j in range(n):
            mt[j, i] = m[i, j]
    for i in range(q):
        nu[i] = 0.0
    bmax = 0.0
    for i in range(q):
        bmax = max(bmax, abs(b[i]))
    feas_abs = 1e-12 * max(bmax, 1.0)
    k, st1, it1 = _phase1(a, b, x, perm, flag, qt, r, qtb, res, w, col, v, z, feas_abs,
                          10 * n + 10)
    if st1 != 0:
        rmax = 0.0
        for i in range(q):
            rmax = max(rmax, abs(res[i]))
        if st1 == 3:
            return ITERATION_LIMIT, it1, 0, rmax
        if rmax <= feas_tol:
            return NEAR_FEASIBLE, it1, 0, rmax
        return INFEASIBLE, it1, 0, rmax
    # complete the support to a basis (columns with the largest part outside range(A_P))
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
            tail = 0.0
            for i in range(k, q):
                s = 0.0
                for l in range(q):
                    s += qt[i, l] * col[l]
                tail += s * s
            ratio = math.sqrt(tail / cn)
            if ratio > bestv:
                bestv = ratio
                best = j
        if best < 0:
            return RANK_DEFICIENT, it1, 0, 0.0
        for i in range(q):
            col[i] = a[i, best]
        _lh_add(qt, r, qtb, k, col, v, q)
        perm[k] = best
        flag[best] = 1
        k += 1
    # phase 2: Householder QR of A_Pᵀ (q×q)
    for rr in range(k):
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
    mabs = 0.0
    for j in range(n):
        for i in range(p6):
            mabs = max(mabs, abs(mt[j, i]))
    aabs = 0.0
    for i in range(q):
        for j in range(n):
            aabs = max(aabs, abs(a[i, j]))
    floor_g = mabs * math.sqrt(2e-9)  # gradient size at the objective floor 1e-9 (scaled F²)
    entering = -1
    it2 = 0
    status = ITERATION_LIMIT
    while it2 < maxit:
        it2 += 1
        if not _eqp(mt, b, perm, k, q, qt, r, xs, nu, y, bmat, u, mx, gp, tmp6):
            status = NUMERICAL
            break
        blocked = False
        for rr in range(k):
            if xs[rr] < 0.0:
                blocked = True
                break
        if not blocked:
            for rr in range(k):
                x[perm[rr]] = xs[rr]
            fval = 0.0
            mxmax = 0.0
            for i in range(6):
                fval += mx[i] * mx[i]
                mxmax = max(mxmax, abs(mx[i]))
            if 0.5 * fval <= 1e-30:
                status = OPTIMAL
                break
            # reduced costs z = MᵀMx + Aᵀν on the working set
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
            scale = max(6.0 * mabs * mxmax, aabs * nu1, floor_g)
            best = -1
            zbest = -rel_tol * scale
            for j in range(n):
                if flag[j] == 0 and g[j] < zbest:
                    zbest = g[j]
                    best = j
            if best < 0:
                status = OPTIMAL
                break
            if k >= kmax - 1:
                status = NUMERICAL
                break
            for i in range(q):
                arow[i] = a[i, best]
            k = _row_insert(qt, r, k, arow, q)
            perm[k - 1] = best
            flag[best] = 1
            x[best] = 0.0
            entering = best
        else:
            alpha = 2.0
            pos = -1
            for rr in range(k):
                if xs[rr] < 0.0:
                    xi = x[perm[rr]]
                    t = xi / (xi - xs[rr])
                    if t < alpha:
                        alpha = t
                        pos = rr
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
            for l in range(pos, k):
                perm[l] = perm[l + 1]
            entering = -1
    for j in range(n):
        if flag[j] != 1:
            x[j] = 0.0
        elif x[j] < 0.0:
            x[j] = 0.0
    rmax = 0.0
    for i in range(q):
        s = -b[i]
        for j in range(n):
            s += a[i, j] * x[j]
        rmax = max(rmax, abs(s))
    if status == OPTIMAL and rmax > feas_tol:
        status = NUMERICAL
    return status, it1, it2, rmax


# ----------------------------------------------------------------------------- backend wrapper


def warm_up() -> float:
    """Compile (or load from the numba cache) the kernel; returns the seconds it took."""
    start = time.perf_counter()
    m = np.array([[1.0, 0.0, 1.0]] + [[0.0, 0.0, 0.0]] * 5)
    a = np.array([[1.0, 1.0, 1.0]])
    run(m, a, np.array([1.0]), 1e-7)
    return time.perf_counter() - start


def run(m, a, b, feas_tol, rel_tol=1e-12, maxit=400):
    """Call the kernel with cached workspaces; returns (status, x, nu, y, it1, it2, rmax)."""
    q, n = a.shape
    out = np.empty(n + 2 * q)
    status, it1, it2, rmax = solve_kernel(m, a, b, feas_tol, rel_tol, maxit, out)
    return status, out[:n], out[n:n + q], out[n + q:], it1, it2, rmax


class KernelBackend:
    """The kernel behind the QPBackend protocol; anything it cannot settle goes to ``nnls``."""

    name = "asm-kernel"

    def __init__(self, *, rel_tol: float = 1e-12, max_iterations: int = 400) -> None:
        from underact.solvers import make_backend

        self.rel_tol = rel_tol
        self.max_iterations = max_iterations
        self.fallback = make_backend("nnls")
        self.fallbacks = 0

    def solve(self, problem):  # -> QPSolution
        from underact.solvers.base import (
            SolverStatus,
            build_solution,
            check_farkas_certificate,
            normalise_certificate,
        )

        start = time.perf_counter()
        status, x, nu, y, it1, it2, _ = run(
            problem.objective_matrix, problem.equality_matrix, problem.equality_rhs,
            problem.feasibility_tol, self.rel_tol, self.max_iterations)
        if status == OPTIMAL:
            return build_solution(problem, backend=self.name, status=SolverStatus.OPTIMAL,
                                  raw_status="active set", iterations=it1 + it2,
                                  started_at=start, x=x, multipliers=nu)
        if status == INFEASIBLE and check_farkas_certificate(problem, y):
            return build_solution(problem, backend=self.name, status=SolverStatus.INFEASIBLE,
                                  raw_status="phase-1 farkas", iterations=it1,
                                  started_at=start,
                                  certificate=normalise_certificate(problem, y))
        self.fallbacks += 1
        return self.fallback.solve(problem)
