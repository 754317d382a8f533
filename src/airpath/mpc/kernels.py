"""Compiled hot-path kernels: LPV interpolation, parameter vectors, QP values and vectors.

All arrays are float64 C-contiguous; shapes are in each docstring. The Python controller calls
`refresh_values` only when the model or the weights change and `fill_vectors` every step.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from airpath.mpc.dare import error_dare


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
def model_params(A, B):
    """phi (8,) = [A row-major, B row-major] for A (2, 2), B (2, 2)."""
    phi = np.empty(8)
    for i in range(2):
        for j in range(2):
            phi[2 * i + j] = A[i, j]
            phi[4 + 2 * i + j] = B[i, j]
    return phi


@njit(cache=True)
def _terminal_block(P, M):
    """M (4, 4) = T' P T with T = [[-I, I], [0, I]], the terminal cost on [x_{N-1}; x_N]."""
    # [dx_N; e_N] = T [x_{N-1}; x_N] - [0; r]
    T = np.zeros((4, 4))
    T[0, 0] = -1.0
    T[1, 1] = -1.0
    T[0, 2] = 1.0
    T[1, 3] = 1.0
    T[2, 2] = 1.0
    T[3, 3] = 1.0
    for a in range(4):
        for b in range(4):
            s = 0.0
            for c in range(4):
                for d in range(4):
                    s += T[c, a] * P[c, d] * T[d, b]
            M[a, b] = s


@njit(cache=True)
def cost_params(q_e, r, mu, P):
    """psi (22,) = [q_e (2), r (2), mu (2), T' P T row-major (16)] for P (4, 4)."""
    psi = np.empty(22)
    psi[0] = q_e[0]
    psi[1] = q_e[1]
    psi[2] = r[0]
    psi[3] = r[1]
    psi[4] = mu[0]
    psi[5] = mu[1]
    M = np.empty((4, 4))
    _terminal_block(P, M)
    for a in range(4):
        for b in range(4):
            psi[6 + 4 * a + b] = M[a, b]
    return psi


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
def refresh_values(table, speed_grid, fuel_grid, speed, fuel, q_e, r, mu,
                   a_const, a_pos, a_par, a_coef, p_const, p_pos, p_par, p_coef,
                   flat, P_inf, Ax, Px):
    """Model at rho, terminal cost and all matrix values, written in place.

    table (n_speed, n_fuel, 8) [A row-major, B (first two input columns) row-major]; flat (8,)
    receives the interpolated [A, B], P_inf (4, 4) the DARE solution, Ax/Px the QP values.
    Returns the DARE iteration count (-1: did not converge; nothing is written then).
    """
    new = np.empty(8)
    interp_model(table, speed_grid, fuel_grid, speed, fuel, new)
    A = new[:4].copy().reshape(2, 2)
    B = new[4:].copy().reshape(2, 2)
    P, it = error_dare(A, B, q_e, r)
    if it < 0:
        return it
    flat[:] = new
    for a in range(4):
        for b in range(4):
            P_inf[a, b] = P[a, b]
    psi = cost_params(q_e, r, mu, P)
    affine_into(a_const, a_pos, a_par, a_coef, flat, Ax)
    affine_into(p_const, p_pos, p_par, p_coef, psi, Px)
    return it


@njit(cache=True)
def fill_vectors(flat, P_inf, q_e, r, lin, sx, su, cost, N, x_k, x_prev, r_k, u_bar,
                 q, l, u):
    """q (n,), and the dynamics rows 0..3 of l = u (m,), for this step; everything else kept.

    Model flat (8,), P_inf (4, 4), weights q_e, r (2,), lin [1/unit of eps], scales sx, su (2,),
    cost scale; x_k, x_prev, r_k [bar, -] and u_bar [%] (2,) in physical units.
    """
    A00, A01, A10, A11 = flat[0], flat[1], flat[2], flat[3]
    B00, B01, B10, B11 = flat[4], flat[5], flat[6], flat[7]
    dx0 = x_k[0] - x_prev[0]
    dx1 = x_k[1] - x_prev[1]
    # j = 0: x_1 - B u_0 = x_k + A (x_k - x_{k-1}) - B u_bar
    b0 = x_k[0] + A00 * dx0 + A01 * dx1 - B00 * u_bar[0] - B01 * u_bar[1]
    b1 = x_k[1] + A10 * dx0 + A11 * dx1 - B10 * u_bar[0] - B11 * u_bar[1]
    # j = 1: x_2 - (I + A) x_1 - B (u_1 - u_0) = -A x_k
    b2 = -(A00 * x_k[0] + A01 * x_k[1])
    b3 = -(A10 * x_k[0] + A11 * x_k[1])
    l[0] = b0 / sx[0]
    l[1] = b1 / sx[1]
    l[2] = b2 / sx[0]
    l[3] = b3 / sx[1]
    for i in range(4):
        u[i] = l[i]
    # q = 2 s D c with J = z' W z + 2 c' z
    q[:] = 0.0
    g0 = -2.0 * cost * q_e[0] * r_k[0] * sx[0]
    g1 = -2.0 * cost * q_e[1] * r_k[1] * sx[1]
    for j in range(N - 1):
        q[2 * j] = g0
        q[2 * j + 1] = g1
    # terminal: c_xi = -T' P_inf [0; r]
    w0 = P_inf[0, 2] * r_k[0] + P_inf[0, 3] * r_k[1]
    w1 = P_inf[1, 2] * r_k[0] + P_inf[1, 3] * r_k[1]
    w2 = P_inf[2, 2] * r_k[0] + P_inf[2, 3] * r_k[1]
    w3 = P_inf[3, 2] * r_k[0] + P_inf[3, 3] * r_k[1]
    # T' w = [-w0, -w1, w0 + w2, w1 + w3]
    k = 2 * (N - 2)
    q[k] += 2.0 * cost * w0 * sx[0]
    q[k + 1] += 2.0 * cost * w1 * sx[1]
    q[k + 2] += -2.0 * cost * (w0 + w2) * sx[0]
    q[k + 3] += -2.0 * cost * (w1 + w3) * sx[1]
    iu = 2 * N
    q[iu] = -2.0 * cost * r[0] * u_bar[0] * su[0]
    q[iu + 1] = -2.0 * cost * r[1] * u_bar[1] * su[1]
    ie = 4 * N
    q[ie] = cost * lin * sx[0]
    q[ie + 1] = cost * lin * sx[1]


@njit(cache=True)
def read_solution(z, N, su, sx, u_bar, u_lo, u_hi, x_lo, x_hi, tol, plan, eps):
    """Unscale a QP solution z (4N + 2,).

    Writes plan (N, 2) = du_j [%] (du_0 relative to u_bar (2,)) and eps (2,) [bar, -] >= 0.
    u_lo, u_hi, x_lo, x_hi (2,) are the scaled bounds and tol the activity tolerance (scaled).
    Returns (finite, active input rows, active state rows) over the horizon.
    """
    iu = 2 * N
    ie = 4 * N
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
            if w + e[c] <= x_lo[c] + tol or w - e[c] >= x_hi[c] - tol:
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

