"""Compiled hot-path kernels: LPV interpolation, DARE gain, QP values, right-hand sides,
the LQR warm start and the solution read-out.

All arrays are float64 C-contiguous; shapes are in each docstring. The Python controller calls
`refresh_values` when the model or the weights change and the others every step.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from airpath import kernel_cache  # noqa: F401  (before the first njit: docs/numba-cache-key.md)
from airpath.mpc.dare import _solve, dare_sda


@njit(cache=True)
def interp_model(table, speed_grid, fuel_grid, speed, fuel, out):
    """Bilinear interpolation, clamped at the grid edge, as airpath.lpv.LPVModel.

    table (n_speed, n_fuel, k); writes out (k,) and returns nothing.
    """
    ns = speed_grid.shape[0]
    nf = fuel_grid.shape[0]
    s = min(max(speed, speed_grid[0]), speed_grid[ns - 1])
    f = min(max(fuel, fuel_grid[0]), fuel_grid[nf - 1])
    i = 0
    while i < ns - 2 and speed_grid[i + 1] <= s:
        i += 1
    j = 0
    while j < nf - 2 and fuel_grid[j + 1] <= f:
        j += 1
    ts = (s - speed_grid[i]) / (speed_grid[i + 1] - speed_grid[i])
    tf = (f - fuel_grid[j]) / (fuel_grid[j + 1] - fuel_grid[j])
    w00 = (1.0 - ts) * (1.0 - tf)
    w10 = ts * (1.0 - tf)
    w01 = (1.0 - ts) * tf
    w11 = ts * tf
    for k in range(out.shape[0]):
        out[k] = (w00 * table[i, j, k] + w10 * table[i + 1, j, k] + w01 * table[i, j + 1, k]
                  + w11 * table[i + 1, j + 1, k])


@njit(cache=True)
def affine_into(const, pos, par, coef, param, out):
    """out = const; out[pos] += coef * param[par] (the QP's value maps)."""
    for i in range(const.shape[0]):
        out[i] = const[i]
    for t in range(pos.shape[0]):
        out[pos[t]] += coef[t] * param[par[t]]


@njit(cache=True)
def affine_values(const, pos, par, coef, param):
    out = np.empty(const.shape[0])
    affine_into(const, pos, par, coef, param, out)
    return out




@njit(cache=True)
def refresh_values(table, speed_grid, fuel_grid, speed, fuel, q_e, r, mu, prestab,
                   xa_const, xa_pos, xa_par, xa_coef, xb_const, xb_pos, xb_par, xb_coef, i_e,
                   a_const, a_pos, a_par, a_coef, p_const, p_pos, p_par, p_coef,
                   phi, psi, A_xi, B_xi, P_xi, K, K0, W0, Ax, Px):
    """Model at rho, its DARE, the gains and all matrix values, written in place.

    table (n_speed, n_fuel, n_theta); phi (n_theta + 2 n_xi + 2) receives [theta, K0, s_v],
    psi (8 + n_xi^2) [S W0 S, mu, q_d, P_d]; A_xi (n_xi, n_xi), B_xi (n_xi, 2), P_xi
    (n_xi, n_xi), K (2, n_xi): the augmented model, DARE solution and gain (du = -K xi).
    prestab: the QP's moves are du = -K0 xi + v with K0 = K, W0 = R + B' P B and no other
    cost (P_d = 0, q_d = 0); otherwise K0 = 0, W0 = R and the study's stage and terminal
    weights (q_d = q_e, P_d = P). Ax/Px the QP values (cost scale 1). Returns the DARE
    iteration count (-1: did not converge; nothing written).
    """
    n_theta = table.shape[2]
    n = A_xi.shape[0]
    theta = np.empty(n_theta)
    interp_model(table, speed_grid, fuel_grid, speed, fuel, theta)
    Af = np.empty(n * n)
    Bf = np.empty(n * 2)
    affine_into(xa_const, xa_pos, xa_par, xa_coef, theta, Af)
    affine_into(xb_const, xb_pos, xb_par, xb_coef, theta, Bf)
    A = Af.reshape(n, n)
    B = Bf.reshape(n, 2)
    Q = np.zeros((n, n))
    Q[i_e, i_e] = q_e[0]
    Q[i_e + 1, i_e + 1] = q_e[1]
    R = np.zeros((2, 2))
    R[0, 0] = r[0]
    R[1, 1] = r[1]
    P, it = dare_sda(A, B, Q, R)
    if it < 0:
        return it
    PB = P @ B
    Wn = R + B.T @ PB
    Kn = _solve(Wn, PB.T @ A)
    if not (np.isfinite(Kn).all() and Wn[0, 0] > 0 and Wn[1, 1] > 0):
        return -1
    A_xi[:, :] = A
    B_xi[:, :] = B
    P_xi[:, :] = P
    K[:, :] = Kn
    W0 = Wn if prestab else R
    for k in range(n_theta):
        phi[k] = theta[k]
    for c in range(2):
        for s in range(n):
            K0[c, s] = Kn[c, s] if prestab else 0.0
            phi[n_theta + n * c + s] = K0[c, s]
    s0 = 1.0 / np.sqrt(W0[0, 0])
    s1 = 1.0 / np.sqrt(W0[1, 1])
    phi[n_theta + 2 * n] = s0
    phi[n_theta + 2 * n + 1] = s1
    psi[0] = 1.0
    psi[1] = W0[0, 1] * s0 * s1
    psi[2] = W0[1, 0] * s0 * s1
    psi[3] = 1.0
    psi[4] = mu[0]
    psi[5] = mu[1]
    psi[6] = 0.0 if prestab else q_e[0]
    psi[7] = 0.0 if prestab else q_e[1]
    for a in range(n):
        for b in range(n):
            psi[8 + n * a + b] = 0.0 if prestab else P[a, b]
    affine_into(a_const, a_pos, a_par, a_coef, phi, Ax)
    affine_into(p_const, p_pos, p_par, p_coef, psi, Px)
    return it


@njit(cache=True)
def fill_rhs(phi, rows, pars, coefs, widx, w, n_eq, lin_sx, ie, q, l, u):
    """Equality rows 0..n_eq-1 of l = u from the known values w; q: only the slack's term."""
    for i in range(n_eq):
        l[i] = 0.0
    for t in range(rows.shape[0]):
        p = pars[t]
        f = phi[p] if p >= 0 else 1.0
        l[rows[t]] += coefs[t] * f * w[widx[t]]
    for i in range(n_eq):
        u[i] = l[i]
    q[ie] = lin_sx[0]
    q[ie + 1] = lin_sx[1]


@njit(cache=True)
def shift_state_bounds(x_lo, x_hi, r, sx, N, r_xlo, r_xhi, l, u, big):
    """Soft-bound rows for the tracking-error states: x_min - r <= (x - r) + eps, etc.

    x_lo, x_hi (2,) scaled bounds (+-inf allowed); r (2,) physical; big: OSQP's infinity.
    """
    for j in range(N):
        for i in range(2):
            lo = x_lo[i] - r[i] / sx[i]
            hi = x_hi[i] - r[i] / sx[i]
            l[r_xlo + 2 * j + i] = max(lo, -big)
            u[r_xhi + 2 * j + i] = min(hi, big)


@njit(cache=True)
def reference_stages(r_k, preview, n_pre, r_st, off, w, i_dr):
    """The reference of each stage from a preview, and its increments into w, in place.

    r_k (2,); preview (m, 2): row t the target of step k + t (row 0 is r_k; m = 0: none);
    n_pre: the stages the QP previews. Writes r_st (N + 1, 2) = r_k, the preview's rows 1..n_pre
    (its last row held when it is shorter), held after n_pre; off = r_st - r_k; and
    w[i_dr + 2 (t - 1) + i] = r_t - r_{t-1} for t = 1..n_pre. Returns (finite, varying).
    """
    m = preview.shape[0]
    finite = True
    varying = False
    for j in range(r_st.shape[0]):
        row = min(j, n_pre, m - 1)
        for i in range(2):
            v = r_k[i] if row <= 0 else preview[row, i]
            if not np.isfinite(v):
                finite = False
            r_st[j, i] = v
            off[j, i] = v - r_k[i]
            if off[j, i] != 0.0:
                varying = True
    for t in range(1, n_pre + 1):
        for i in range(2):
            w[i_dr + 2 * (t - 1) + i] = r_st[t, i] - r_st[t - 1, i]
    return finite, varying


@njit(cache=True)
def stage_state_bounds(x_lo, x_hi, r_st, sx, N, r_xlo, r_xhi, l, u, big, z_lo, z_hi):
    """Soft-bound rows for a previewed reference: x_min - r_j <= (x_j - r_j) + eps, etc.

    As shift_state_bounds with r_st (N + 1, 2) the stages' references; also writes the scaled
    bounds on x_j - r_j of stages 1..N into z_lo, z_hi (N, 2).
    """
    for j in range(N):
        for i in range(2):
            lo = x_lo[i] - r_st[j + 1, i] / sx[i]
            hi = x_hi[i] - r_st[j + 1, i] / sx[i]
            z_lo[j, i] = lo
            z_hi[j, i] = hi
            l[r_xlo + 2 * j + i] = max(lo, -big)
            u[r_xhi + 2 * j + i] = min(hi, big)


@njit(cache=True)
def preview_moves(A_xi, B_xi, K, P, q_e, r, off, N, s, t, ff):
    """The unconstrained optimum's feed-forward for a previewed reference: ff (N, 2).

    With the DARE's P as terminal cost, the cost-to-go of the previewed problem is
    xi' P xi - 2 s_j' xi + c_j (xi's e relative to r_0) and its minimiser
    du_j = -K xi_j + W^-1 B' s_{j+1}, W = R + B' P B, with s_N = P h_N and
    s_j = Q h_j + (A - B K)' s_{j+1}; h_j (n_xi,) holds the offsets off[j] = r_j - r_0 (N + 1, 2)
    in xi's e entries, Q = diag(q_e) on them. s, t (n_xi,) scratch.
    """
    n = A_xi.shape[0]
    ie = n - 2
    w00 = r[0]
    w01 = 0.0
    w11 = r[1]
    for a in range(n):
        pb0 = 0.0
        pb1 = 0.0
        for b in range(n):
            pb0 += P[a, b] * B_xi[b, 0]
            pb1 += P[a, b] * B_xi[b, 1]
        w00 += B_xi[a, 0] * pb0
        w01 += B_xi[a, 0] * pb1
        w11 += B_xi[a, 1] * pb1
    det = w00 * w11 - w01 * w01
    for a in range(n):
        s[a] = P[a, ie] * off[N, 0] + P[a, ie + 1] * off[N, 1]
    for j in range(N - 1, -1, -1):
        b0 = 0.0
        b1 = 0.0
        for a in range(n):
            b0 += B_xi[a, 0] * s[a]
            b1 += B_xi[a, 1] * s[a]
        ff[j, 0] = (w11 * b0 - w01 * b1) / det
        ff[j, 1] = (w00 * b1 - w01 * b0) / det
        if j == 0:
            break
        for a in range(n):
            acc = -K[0, a] * b0 - K[1, a] * b1
            for c in range(n):
                acc += A_xi[c, a] * s[c]
            t[a] = acc
        t[ie] += q_e[0] * off[j, 0]
        t[ie + 1] += q_e[1] * off[j, 1]
        for a in range(n):
            s[a] = t[a]


@njit(cache=True)
def lqr_rollout(A_xi, B_xi, K, K0, P, q_e, r, mu, xi0, e0, u_bar, N, sx, su, u_lo, u_hi,
                x_lo, x_hi, ix, iu, iv, ie, sv, ff, off, z):
    """The saturated LQR plan (du_j = -K xi_j, clipped to the input bounds) as a scaled z.

    xi0 (n_xi,), e0 = x_0 - r and u_bar (2,) physical; u_lo, u_hi (2,) scaled input bounds,
    x_lo, x_hi (S, 2) scaled bounds on x_{j+1} - r_{j+1} (row min(j, S - 1): S = 1 for a
    constant reference); sv (2,) the scales of v = du + K0 xi. A previewed reference: ff (N, 2)
    the preview's moves (`preview_moves`, du_j = -K xi_j + ff_j) and off (N + 1, 2) the offsets
    r_j - r_0 of the stages' references (xi's e stays x - r_0); ff of 0 rows: none. Writes z (a
    feasible point, eps the largest state-bound violation) and returns (exact, cost): exact
    when nothing was clipped and no state bound is violated, i.e. z is the QP's solution; cost
    the study's cost of the plan (weights q_e, r, terminal P, slack mu), an upper bound of the
    optimum.
    """
    pv = ff.shape[0] > 0
    s_last = x_lo.shape[0] - 1
    n = A_xi.shape[0]
    xi = xi0.copy()
    nxt = np.empty(n)
    x_0 = e0[0]
    x_1 = e0[1]
    u_0 = u_bar[0]
    u_1 = u_bar[1]
    lo0 = u_lo[0] * su[0]
    hi0 = u_hi[0] * su[0]
    lo1 = u_lo[1] * su[1]
    hi1 = u_hi[1] * su[1]
    exact = True
    cost = 0.0
    v0 = 0.0
    v1 = 0.0
    ev0 = 0.0
    ev1 = 0.0
    for j in range(N):
        k0 = 0.0
        k1 = 0.0
        for s in range(n):
            k0 += K[0, s] * xi[s]
            k1 += K[1, s] * xi[s]
        d0 = -k0
        d1 = -k1
        if pv:
            d0 += ff[j, 0]
            d1 += ff[j, 1]
        if u_0 + d0 < lo0 or u_0 + d0 > hi0:
            d0 = min(max(u_0 + d0, lo0), hi0) - u_0
            exact = False
        if u_1 + d1 < lo1 or u_1 + d1 > hi1:
            d1 = min(max(u_1 + d1, lo1), hi1) - u_1
            exact = False
        v0 = d0
        v1 = d1
        for s in range(n):
            v0 += K0[0, s] * xi[s]
            v1 += K0[1, s] * xi[s]
        ie_ = n - 2
        if pv:   # xi's e is x - r_0; the stage's error x - r_j
            v0 -= K0[0, ie_] * off[j, 0] + K0[0, ie_ + 1] * off[j, 1]
            v1 -= K0[1, ie_] * off[j, 0] + K0[1, ie_ + 1] * off[j, 1]
            cost += (q_e[0] * (xi[ie_] - off[j, 0]) ** 2 + q_e[1] * (xi[ie_ + 1] - off[j, 1]) ** 2
                     + r[0] * d0 * d0 + r[1] * d1 * d1)
        else:
            cost += (q_e[0] * xi[ie_] ** 2 + q_e[1] * xi[ie_ + 1] ** 2 + r[0] * d0 * d0
                     + r[1] * d1 * d1)
        for a in range(n):
            acc = B_xi[a, 0] * d0 + B_xi[a, 1] * d1
            for s in range(n):
                acc += A_xi[a, s] * xi[s]
            nxt[a] = acc
        for a in range(n):
            xi[a] = nxt[a]
        u_0 += d0
        u_1 += d1
        x_0 += xi[0]
        x_1 += xi[1]
        if pv:
            zx0 = (x_0 - off[j + 1, 0]) / sx[0]
            zx1 = (x_1 - off[j + 1, 1]) / sx[1]
        else:
            zx0 = x_0 / sx[0]
            zx1 = x_1 / sx[1]
        z[iu + 2 * j] = u_0 / su[0]
        z[iu + 2 * j + 1] = u_1 / su[1]
        z[ix + 2 * j] = zx0
        z[ix + 2 * j + 1] = zx1
        z[iv + 2 * j] = v0 / sv[0]
        z[iv + 2 * j + 1] = v1 / sv[1]
        jj = min(j, s_last)
        ev0 = max(ev0, x_lo[jj, 0] - zx0, zx0 - x_hi[jj, 0])
        ev1 = max(ev1, x_lo[jj, 1] - zx1, zx1 - x_hi[jj, 1])
    if ev0 > 0.0 or ev1 > 0.0:
        exact = False
    z[ie] = ev0
    z[ie + 1] = ev1
    cost += mu[0] * (ev0 * sx[0]) ** 2 + mu[1] * (ev1 * sx[1]) ** 2
    if pv:   # the terminal cost on x_N - r_N
        xi[n - 2] -= off[N, 0]
        xi[n - 1] -= off[N, 1]
    for a in range(n):
        for b in range(n):
            cost += xi[a] * P[a, b] * xi[b]
    return exact, cost


@njit(cache=True)
def column_rest(c, own_row, g, Ax, A_indices, A_indptr, r_u, y):
    """(g[c] minus column c's entries in the rows below r_u other than own_row times their
    duals y, column c's value in own_row): one stationarity row of the QP's KKT system."""
    acc = g[c]
    own = 0.0
    for t in range(A_indptr[c], A_indptr[c + 1]):
        rr = A_indices[t]
        if rr == own_row:
            own = Ax[t]
        elif rr < r_u:
            acc -= Ax[t] * y[rr]
    return acc, own


@njit(cache=True)
def equality_duals(Px, P_indices, P_indptr, Ax, A_indices, A_indptr, z, q, ix, iu, iv, r_dyn,
                   r_u, y):
    """The duals of the equality rows (model and move definitions, rows below r_u) that make z
    stationary in the columns of x - r and v, by substitution: A_eq restricted to those columns
    is triangular (each v only in its own definition row, each x_{j+1} with a unit coefficient
    in its own model row and otherwise in later rows), so the definition rows come first, then
    the model rows from the last stage back. Every other entry of y (m,) is set to 0. Px upper
    triangle (CSC). Returns g = -(P z + q) (n,)."""
    n = z.shape[0]
    g = -q.copy()
    for c in range(n):              # g = -(P z + q) with P symmetric from its upper triangle
        for t in range(P_indptr[c], P_indptr[c + 1]):
            rr = P_indices[t]
            g[rr] -= Px[t] * z[c]
            if rr != c:
                g[c] -= Px[t] * z[rr]
    for k in range(y.shape[0]):
        y[k] = 0.0
    for c in range(iv, iv + (iv - iu)):   # v_j: only its definition row
        t = A_indptr[c]
        y[A_indices[t]] = g[c] / Ax[t]
    for c in range(iu - 1, ix - 1, -1):   # x_{j+1}, last stage first
        acc, dv = column_rest(c, r_dyn + (c - ix), g, Ax, A_indices, A_indptr, r_u, y)
        y[r_dyn + (c - ix)] = acc / dv
    return g


@njit(cache=True)
def slack_duals(Ax, A_indices, A_indptr, g, ie, y):
    """The duals of eps >= 0 (its own last row; the soft-bound rows inactive)."""
    for c in range(ie, g.shape[0]):
        last = A_indptr[c + 1] - 1
        y[A_indices[last]] = g[c] / Ax[last]


@njit(cache=True)
def exact_duals(Px, P_indices, P_indptr, Ax, A_indices, A_indptr, z, q, ix, iu, iv, ie, r_dyn,
                r_def, y):
    """Duals y (m,) that make z the KKT point, for a z at the unconstrained optimum.

    With no inequality active, P z + q + A_eq' y_eq = 0: `equality_duals`; every other dual
    is 0 but the slack's.
    """
    g = equality_duals(Px, P_indices, P_indptr, Ax, A_indices, A_indptr, z, q, ix, iu, iv,
                       r_dyn, r_def + (ie - iv), y)
    slack_duals(Ax, A_indices, A_indptr, g, ie, y)


@njit(cache=True)
def read_solution(z, N, iu, ie, su, sx, u_bar, u_lo, u_hi, x_lo, x_hi, tol, plan, eps):
    """Unscale a QP solution z.

    Writes plan (N, 2) = du_j [%] (du_0 relative to u_bar (2,)) and eps (2,) [bar, -] >= 0.
    u_lo, u_hi (2,) are the scaled input bounds, x_lo, x_hi (S, 2) the scaled state bounds of
    stage j + 1 at row min(j, S - 1), and tol the activity tolerance (scaled). Returns (finite,
    active input rows, active state rows) over the horizon.
    """
    s_last = x_lo.shape[0] - 1
    finite = True
    e0 = max(z[ie], 0.0)
    e1 = max(z[ie + 1], 0.0)
    eps[0] = e0 * sx[0]
    eps[1] = e1 * sx[1]
    e = (e0, e1)
    n_u = 0
    n_x = 0
    prev0 = u_bar[0]
    prev1 = u_bar[1]
    for j in range(N):
        for c in range(2):
            v = z[iu + 2 * j + c]
            if not np.isfinite(v):
                finite = False
            if v <= u_lo[c] + tol or v >= u_hi[c] - tol:
                n_u += 1
            w = z[2 * j + c]
            if not np.isfinite(w):
                finite = False
            jj = min(j, s_last)
            if w + e[c] <= x_lo[jj, c] + tol or w - e[c] >= x_hi[jj, c] - tol:
                n_x += 1
        a = z[iu + 2 * j] * su[0]
        b = z[iu + 2 * j + 1] * su[1]
        plan[j, 0] = a - prev0
        plan[j, 1] = b - prev1
        prev0 = a
        prev1 = b
    if not (np.isfinite(e0) and np.isfinite(e1)):
        finite = False
    return finite, n_u, n_x


@njit(cache=True)
def known_values(eta, r, u_bar, du_hist, df_hist, df0, na, L0, L1, L_f, w):
    """The known values w (layout.RateLayout) of this step, in place: x_0 = x_hat, r, u_bar,
    dx_hat (2 na), the move registers du_{q, -1..-L_q} (du_hist[q, 0..L_q-1]) and the fuel
    changes df_0 (measured now), df_{-1..-L_f} (df_hist[0..L_f-1])."""
    w[0] = eta[0]
    w[1] = eta[1]
    w[2] = r[0]
    w[3] = r[1]
    w[4] = u_bar[0]
    w[5] = u_bar[1]
    for i in range(2 * na):
        w[6 + i] = eta[2 + i]
    o = 6 + 2 * na
    for t in range(L0):
        w[o + t] = du_hist[0, t]
    o += L0
    for t in range(L1):
        w[o + t] = du_hist[1, t]
    o += L1
    if L_f >= 0:
        w[o] = df0
        for t in range(L_f):
            w[o + 1 + t] = df_hist[t]


@njit(cache=True)
def shift_history(du_hist, dv, df_hist, df0):
    """Registers one step on: du_hist[:, 0] = dv (2,) the move just applied, df_hist[0] = df0."""
    for q in range(2):
        for t in range(du_hist.shape[1] - 1, 0, -1):
            du_hist[q, t] = du_hist[q, t - 1]
        du_hist[q, 0] = dv[q]
    for t in range(df_hist.shape[0] - 1, 0, -1):
        df_hist[t] = df_hist[t - 1]
    df_hist[0] = df0
