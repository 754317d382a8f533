"""The exact step on a guessed set of active input bounds (docs/mpc-active-set-step.md).

Where the saturated LQR rollout clips an input, the QP's solution usually holds those inputs
at their bounds over a few stages and is the LQR of the rest. For a guessed active set (which
inputs sit at which bound at which stage) the equality-constrained problem is solved exactly by
a Riccati recursion on the state s = [xi; u_{j-1}] (n_xi + 2) run back from the last stage
with a bound: after it the cost-to-go is the terminal DARE's, xi' P xi. The plan is then
checked against the QP itself (its scaled P, A, q, bounds): the inputs left free within their
bounds, no soft state bound crossed, and the duals of the active bounds, found by
substitution (`kernels.equality_duals`), of the right sign. A primal-dual active-set update
(free inputs past a bound are added, bounds with a wrong-signed dual dropped) repeats this a
few times; a plan that passes is the QP's unique optimum (a convex QP's KKT point), one that
does not leaves the step to OSQP.

Shapes: n = n_xi; fixed (N, 2) int8, 0 free, -1 at the lower bound, +1 at the upper; bounds
physical [%] unless named scaled.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from airpath import kernel_cache  # noqa: F401  (before the first njit: docs/numba-cache-key.md)
from airpath.mpc.kernels import column_rest, equality_duals, slack_duals

# A bound's dual counts as of the wrong sign beyond this (scaled cost, of order 1).
DUAL_TOL = 1e-9
# A free input is past its bound beyond this fraction of its range.
PRIMAL_TOL = 1e-9
# Stationarity of the free inputs, relative to the largest gradient entry, and the equality
# rows' residual (scaled rows, of order 1): a plan off by more is numerically unsound and the
# step goes to OSQP.
STATIONARITY_TOL = 1e-6
EQUALITY_TOL = 1e-7


@njit(cache=True)
def _nonzeros(A, B):
    """The nonzeros of A (n, n) as (rows, cols, values) and, per column of B (n, 2), its
    nonzero rows and values (padded; counts nb): the augmented model's shift registers make
    both sparse (13 x 13 with 40 entries, B with 2)."""
    n = A.shape[0]
    cnt = 0
    for a in range(n):
        for b in range(n):
            if A[a, b] != 0.0:
                cnt += 1
    ar = np.empty(cnt, np.int64)
    ac = np.empty(cnt, np.int64)
    av = np.empty(cnt)
    t = 0
    for a in range(n):
        for b in range(n):
            if A[a, b] != 0.0:
                ar[t] = a
                ac[t] = b
                av[t] = A[a, b]
                t += 1
    br = np.zeros((2, n), np.int64)
    bv = np.zeros((2, n))
    nb = np.zeros(2, np.int64)
    for c in range(2):
        for a in range(n):
            if B[a, c] != 0.0:
                br[c, nb[c]] = a
                bv[c, nb[c]] = B[a, c]
                nb[c] += 1
    return ar, ac, av, br, bv, nb


@njit(cache=True)
def _sparse_t_times(rows, cols, vals, count, M, out):
    """out = S' M for the sparse S of the first ``count`` (rows, cols, vals) entries."""
    out[:, :] = 0.0
    for e in range(count):
        c = cols[e]
        v = vals[e]
        rr = rows[e]
        for b in range(M.shape[1]):
            out[c, b] += v * M[rr, b]


@njit(cache=True)
def riccati_plan(A, B, K, P, q_e, r, xi0, u_bar, N, lo, hi, fixed, j_from, Vs, vs, Ld, ld, d):
    """The optimal moves d (N, 2) [%] with the inputs of ``fixed`` held at their bounds lo, hi
    (2,); A (n, n), B (n, 2) the augmented model, K (2, n) and P (n, n) the DARE's gain and
    terminal cost, q_e (2,) the error weights, r (2,) the move weights, xi0 (n,), u_bar (2,).

    The cost-to-go of stage j is s' Vs[j] s + 2 vs[j]' s on s = [xi; u_{j-1}] and its policy
    d_j = Ld[j] s + ld[j] (Vs (N + 1, n + 2, n + 2), vs (N + 1, n + 2), Ld (N, 2, n + 2),
    ld (N, 2)); stages after ``j_from`` are taken as they are (an earlier call's, with the same
    fixed inputs there), stages j_from..0 recomputed (j_from >= N - 1: all). Returns the last
    stage with a fixed input (-1: none; after it the policy is the LQR's)."""
    n = A.shape[0]
    ns = n + 2
    jl = -1
    for j in range(N):
        if fixed[j, 0] != 0 or fixed[j, 1] != 0:
            jl = j
    j0 = min(j_from, jl)
    if j0 >= 0:
        ar, ac, av, br, bv, nb = _nonzeros(A, B)
        na = ar.shape[0]
        cr = np.empty(na + 2 * n + 2, np.int64)   # the stage's Ac = [[A, .], [0, .]]
        cc = np.empty(na + 2 * n + 2, np.int64)
        cv = np.empty(na + 2 * n + 2)
        cr[:na] = ar
        cc[:na] = ac
        cv[:na] = av
        if j0 + 1 > jl:   # the terminal DARE cost from here on
            Vs[j0 + 1, :, :] = 0.0
            Vs[j0 + 1, :n, :n] = P
            vs[j0 + 1, :] = 0.0
        PAc = np.zeros((ns, ns))
        fc = np.zeros(ns)
        PM = np.zeros((ns, 2))
        G1t = np.zeros((ns, 2))
        free = np.zeros(2, np.int64)
        Pf = np.zeros(ns)
        w = np.zeros(ns)
        for j in range(j0, -1, -1):
            Pk = Vs[j + 1]
            pk = vs[j + 1]
            # the stage's policy d = D s + delta + T w over the free inputs w
            t = na
            fc[:] = 0.0
            k = 0
            for c in range(2):
                for a in range(ns):
                    Ld[j, c, a] = 0.0
                if fixed[j, c] != 0:
                    b = lo[c] if fixed[j, c] < 0 else hi[c]
                    Ld[j, c, n + c] = -1.0
                    ld[j, c] = b
                    for e in range(nb[c]):   # column n + c of Ac: -B[:, c]
                        cr[t] = br[c, e]
                        cc[t] = n + c
                        cv[t] = -bv[c, e]
                        t += 1
                        fc[br[c, e]] += bv[c, e] * b
                    fc[n + c] += b
                else:
                    cr[t] = n + c
                    cc[t] = n + c
                    cv[t] = 1.0
                    t += 1
                    free[k] = c
                    k += 1
            # PAc = Pk Ac = (Ac' Pk)' (Pk symmetric) and the new Vs[j] = Ac' Pk Ac
            _sparse_t_times(cr, cc, cv, t, Pk, PAc.T)
            V = Vs[j]
            _sparse_t_times(cr, cc, cv, t, PAc, V)
            # Mc = Bb[:, free]: PM = Pk Mc, H = R_f + Mc' Pk Mc, G1 = Mc' Pk Ac = PM' Ac
            for m in range(k):
                c = free[m]
                for a in range(ns):
                    acc = Pk[a, n + c]
                    for e in range(nb[c]):
                        acc += Pk[a, br[c, e]] * bv[c, e]
                    PM[a, m] = acc
            H00 = H01 = H11 = 0.0
            if k > 0:
                c0 = free[0]
                H00 = r[c0] + PM[n + c0, 0]
                for e in range(nb[c0]):
                    H00 += bv[c0, e] * PM[br[c0, e], 0]
                if k == 2:
                    c1 = free[1]
                    H11 = r[c1] + PM[n + c1, 1]
                    H01 = PM[n + c0, 1]
                    for e in range(nb[c1]):
                        H11 += bv[c1, e] * PM[br[c1, e], 1]
                    for e in range(nb[c0]):
                        H01 += bv[c0, e] * PM[br[c0, e], 1]
            # the free inputs' gains: w = -H^-1 (G1 s + g1), g1 = PM' fc + Mc' pk
            if k > 0:   # G1' = Ac' PM
                _sparse_t_times(cr, cc, cv, t, PM[:, :k], G1t[:, :k])
            for m in range(k):
                c = free[m]
                g1 = pk[n + c]
                for e in range(nb[c]):
                    g1 += bv[c, e] * pk[br[c, e]]
                for a in range(ns):
                    g1 += PM[a, m] * fc[a]
                for a in range(ns):
                    Ld[j, c, a] = G1t[a, m]   # G1 row m for now
                ld[j, c] = g1
            if k == 1:
                c0 = free[0]
                inv = 1.0 / H00
                for a in range(ns):
                    Ld[j, c0, a] *= -inv
                ld[j, c0] *= -inv
            elif k == 2:
                det = H00 * H11 - H01 * H01
                i00 = H11 / det
                i01 = -H01 / det
                i11 = H00 / det
                for a in range(ns):
                    g0 = Ld[j, 0, a]
                    g1_ = Ld[j, 1, a]
                    Ld[j, 0, a] = -(i00 * g0 + i01 * g1_)
                    Ld[j, 1, a] = -(i01 * g0 + i11 * g1_)
                l0 = ld[j, 0]
                l1 = ld[j, 1]
                ld[j, 0] = -(i00 * l0 + i01 * l1)
                ld[j, 1] = -(i01 * l0 + i11 * l1)
            # Vs[j] = Q + R_fixed + Ac' Pk Ac + G1' Lw (the free inputs' part, -G1' H^-1 G1)
            for m in range(k):
                c = free[m]
                for a in range(ns):
                    wa = G1t[a, m]
                    for b2 in range(ns):
                        V[a, b2] += wa * Ld[j, c, b2]
            for c in range(2):
                if fixed[j, c] != 0:
                    V[n + c, n + c] += r[c]
            V[n - 2, n - 2] += q_e[0]
            V[n - 1, n - 1] += q_e[1]
            for a in range(ns):   # symmetric to rounding: make it exactly so
                for b2 in range(a):
                    m2 = 0.5 * (V[a, b2] + V[b2, a])
                    V[a, b2] = m2
                    V[b2, a] = m2
            # vs[j] = Ld' R ld + Acl' (Pk fcl + pk), Acl = Ac + Mc Lw, fcl = fc + Mc lw
            for a in range(ns):
                w[a] = fc[a]
            for m in range(k):
                c = free[m]
                w[n + c] += ld[j, c]
                for e in range(nb[c]):
                    w[br[c, e]] += bv[c, e] * ld[j, c]
            for a in range(ns):
                acc = pk[a]
                for b2 in range(ns):
                    acc += Pk[a, b2] * w[b2]
                Pf[a] = acc
            vj = vs[j]
            for a in range(ns):
                vj[a] = 0.0
            for e in range(t):   # Ac' Pf
                vj[cc[e]] += cv[e] * Pf[cr[e]]
            for m in range(k):   # Lw' Mc' Pf
                c = free[m]
                mp = Pf[n + c]
                for e in range(nb[c]):
                    mp += bv[c, e] * Pf[br[c, e]]
                for a in range(ns):
                    vj[a] += Ld[j, c, a] * mp
            for c in range(2):
                for a in range(ns):
                    vj[a] += r[c] * Ld[j, c, a] * ld[j, c]
    s = np.empty(ns)
    s[:n] = xi0
    s[n] = u_bar[0]
    s[n + 1] = u_bar[1]
    nxt = np.empty(n)
    for j in range(N):
        for c in range(2):
            acc = 0.0
            if j <= jl:
                acc = ld[j, c]
                for a in range(ns):
                    acc += Ld[j, c, a] * s[a]
            else:
                for a in range(n):
                    acc -= K[c, a] * s[a]
            d[j, c] = acc
        for a in range(n):
            acc = B[a, 0] * d[j, 0] + B[a, 1] * d[j, 1]
            for b2 in range(n):
                acc += A[a, b2] * s[b2]
            nxt[a] = acc
        s[:n] = nxt
        if fixed[j, 0] != 0:   # exactly at the bound, not u + (b - u)
            s[n] = lo[0] if fixed[j, 0] < 0 else hi[0]
        else:
            s[n] += d[j, 0]
        if fixed[j, 1] != 0:
            s[n + 1] = lo[1] if fixed[j, 1] < 0 else hi[1]
        else:
            s[n + 1] += d[j, 1]
    return jl


@njit(cache=True)
def plan_to_z(A, B, K0, xi0, e0, u_bar, d, fixed, N, sx, su, sv, u_lo, u_hi, x_lo, x_hi,
              ix, iu, iv, ie, add, z):
    """The scaled z of the moves d (N, 2) (as `kernels.lqr_rollout` writes it; eps 0), e0 =
    x_0 - r (2,); u_lo, u_hi (2,) scaled input bounds, x_lo, x_hi (2,) scaled bounds on
    x_j - r. Writes add (N, 2): -1 / +1 where a free input is below / above its bound, else 0.
    Returns (inputs past a bound, state bound crossed)."""
    n = A.shape[0]
    xi = xi0.copy()
    nxt = np.empty(n)
    x0 = e0[0]
    x1 = e0[1]
    u = np.empty(2)
    u[0] = u_bar[0]
    u[1] = u_bar[1]
    n_add = 0
    crossed = False
    for j in range(N):
        for c in range(2):
            if fixed[j, c] != 0:
                u[c] = (u_lo[c] if fixed[j, c] < 0 else u_hi[c]) * su[c]
            else:
                u[c] += d[j, c]
            zu = u[c] / su[c]
            add[j, c] = 0
            if fixed[j, c] == 0:
                if zu < u_lo[c] - PRIMAL_TOL:
                    add[j, c] = -1
                    n_add += 1
                elif zu > u_hi[c] + PRIMAL_TOL:
                    add[j, c] = 1
                    n_add += 1
            z[iu + 2 * j + c] = zu
        v0 = d[j, 0]
        v1 = d[j, 1]
        for s in range(n):
            v0 += K0[0, s] * xi[s]
            v1 += K0[1, s] * xi[s]
        z[iv + 2 * j] = v0 / sv[0]
        z[iv + 2 * j + 1] = v1 / sv[1]
        for a in range(n):
            acc = B[a, 0] * d[j, 0] + B[a, 1] * d[j, 1]
            for s in range(n):
                acc += A[a, s] * xi[s]
            nxt[a] = acc
        for a in range(n):
            xi[a] = nxt[a]
        x0 += xi[0]
        x1 += xi[1]
        zx0 = x0 / sx[0]
        zx1 = x1 / sx[1]
        z[ix + 2 * j] = zx0
        z[ix + 2 * j + 1] = zx1
        if zx0 < x_lo[0] or zx0 > x_hi[0] or zx1 < x_lo[1] or zx1 > x_hi[1]:
            crossed = True
    z[ie] = 0.0
    z[ie + 1] = 0.0
    return n_add, crossed


@njit(cache=True)
def active_duals(Px, P_indices, P_indptr, Ax, A_indices, A_indptr, z, q, b_eq, ix, iu, iv, ie,
                 r_dyn, r_u, fixed, drop, y):
    """The duals y (m,) of z on the active set ``fixed`` (OSQP's signs: < 0 at a lower bound,
    > 0 at an upper), by substitution (`kernels.equality_duals`; the soft state bounds
    inactive). b_eq: the right-hand sides of the equality rows 0..r_u-1. Writes drop (N, 2) =
    1 where an active bound's dual has the wrong sign. Returns (bounds to drop, sound): sound
    False when z misses an equality row by EQUALITY_TOL or a free input's gradient is not zero
    to STATIONARITY_TOL (z is not the equality-constrained optimum)."""
    n = z.shape[0]
    res = -b_eq[:r_u].copy()
    for c in range(n):
        for t in range(A_indptr[c], A_indptr[c + 1]):
            rr = A_indices[t]
            if rr < r_u:
                res[rr] += Ax[t] * z[c]
    for i in range(r_u):
        if abs(res[i]) > EQUALITY_TOL:
            return 0, False
    g = equality_duals(Px, P_indices, P_indptr, Ax, A_indices, A_indptr, z, q, ix, iu, iv,
                       r_dyn, r_u, y)
    g_max = 1.0
    for c in range(n):
        g_max = max(g_max, abs(g[c]))
    n_drop = 0
    stationary = True
    for c in range(iu, iv):
        j = (c - iu) // 2
        comp = (c - iu) % 2
        box = r_u + (c - iu)
        acc, a_box = column_rest(c, box, g, Ax, A_indices, A_indptr, r_u, y)
        drop[j, comp] = 0
        f = fixed[j, comp]
        if f == 0:
            if abs(acc) > STATIONARITY_TOL * g_max:
                stationary = False
        else:
            yb = acc / a_box
            y[box] = yb
            if (f < 0 and yb > DUAL_TOL) or (f > 0 and yb < -DUAL_TOL):
                drop[j, comp] = 1
                n_drop += 1
    slack_duals(Ax, A_indices, A_indptr, g, ie, y)
    return n_drop, stationary


@njit(cache=True)
def active_set_solve(A, B, K, K0, P, q_e, r, xi0, e0, u_bar, N, sx, su, sv, u_lo, u_hi, x_lo,
                     x_hi, Px, P_indices, P_indptr, Ax, A_indices, A_indptr, q, b_eq, ix, iu, iv,
                     ie, r_dyn, r_u, max_iter, fixed, cache_valid, cached, Vs, vs, Ld, ld,
                     z, y):
    """The QP's optimum by primal-dual active-set iterations from the active set ``fixed``
    (N, 2) (updated in place), at most max_iter solves. Writes z (n,) and y (m,) (scaled, the
    QP's own) and returns the iterations taken, or -1 when no set passed (z, y then invalid).

    Vs, vs, Ld, ld (`riccati_plan`'s stages) persist between calls with the active set they
    were computed for in ``cached`` (N, 2): with cache_valid (the same A, B, K, P, q_e, r and
    input bounds as the last call) only the stages at and below the last one where ``fixed``
    differs from ``cached`` are recomputed: a bound held to the end of the horizon over
    several steps costs one Riccati recursion, not one per step."""
    lo = np.empty(2)
    hi = np.empty(2)
    for c in range(2):
        lo[c] = u_lo[c] * su[c]
        hi[c] = u_hi[c] * su[c]
    d = np.empty((N, 2))
    add = np.zeros((N, 2), np.int8)
    drop = np.zeros((N, 2), np.int8)
    for it in range(1, max_iter + 1):
        j_from = -1
        if not cache_valid:
            j_from = N - 1
        else:
            for j in range(N):
                if fixed[j, 0] != cached[j, 0] or fixed[j, 1] != cached[j, 1]:
                    j_from = j
        riccati_plan(A, B, K, P, q_e, r, xi0, u_bar, N, lo, hi, fixed, j_from, Vs, vs, Ld, ld,
                     d)
        cached[:, :] = fixed
        cache_valid = True
        n_add, crossed = plan_to_z(A, B, K0, xi0, e0, u_bar, d, fixed, N, sx, su, sv, u_lo,
                                   u_hi, x_lo, x_hi, ix, iu, iv, ie, add, z)
        if crossed:
            return -1
        n_drop, stationary = active_duals(Px, P_indices, P_indptr, Ax, A_indices, A_indptr, z,
                                          q, b_eq, ix, iu, iv, ie, r_dyn, r_u, fixed, drop,
                                          y)
        if not stationary:
            return -1
        if n_add == 0 and n_drop == 0:
            return it
        for j in range(N):
            for c in range(2):
                if drop[j, c] != 0:
                    fixed[j, c] = 0
                elif add[j, c] != 0:
                    fixed[j, c] = add[j, c]
    return -1


@njit(cache=True)
def clip_pattern(A, B, K, xi0, u_bar, N, u_lo, u_hi, su, fixed):
    """The active set of the saturated LQR rollout (as `kernels.lqr_rollout` clips): fixed
    (N, 2) = -1 / +1 where the LQR's move would take an input below / above its bound (u_lo,
    u_hi (2,) scaled). Returns the number of clipped entries."""
    n = A.shape[0]
    xi = xi0.copy()
    nxt = np.empty(n)
    u = np.empty(2)
    u[0] = u_bar[0]
    u[1] = u_bar[1]
    d = np.empty(2)
    count = 0
    for j in range(N):
        for c in range(2):
            acc = 0.0
            for s in range(n):
                acc -= K[c, s] * xi[s]
            lo = u_lo[c] * su[c]
            hi = u_hi[c] * su[c]
            fixed[j, c] = 0
            if u[c] + acc < lo:
                fixed[j, c] = -1
                acc = lo - u[c]
                count += 1
            elif u[c] + acc > hi:
                fixed[j, c] = 1
                acc = hi - u[c]
                count += 1
            d[c] = acc
            u[c] += acc
        for a in range(n):
            acc = B[a, 0] * d[0] + B[a, 1] * d[1]
            for s in range(n):
                acc += A[a, s] * xi[s]
            nxt[a] = acc
        for a in range(n):
            xi[a] = nxt[a]
    return count


@njit(cache=True)
def active_pattern(y_box, fixed):
    """The active input bounds of a solved step from the duals of its input-box rows y_box
    (2 N,) (OSQP's signs): fixed (N, 2) = -1 / +1 at the lower / upper bound. Returns whether
    any is active."""
    any_active = False
    for j in range(fixed.shape[0]):
        for c in range(2):
            v = y_box[2 * j + c]
            f = 0
            if v < -DUAL_TOL:
                f = -1
            elif v > DUAL_TOL:
                f = 1
            fixed[j, c] = f
            if f != 0:
                any_active = True
    return any_active
