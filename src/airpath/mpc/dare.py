"""Compiled solver for the study's terminal-cost DARE (structure-preserving doubling).

The DARE is posed on ([A 0; A I], [B; B], blkdiag(0, Q_e), R), i.e. 4 states and 2 inputs.
scipy.linalg.solve_discrete_are takes ~0.2 ms for it (QZ decomposition plus Python overhead);
the doubling iteration below is a few 4x4 products per step, converges quadratically, and runs
in microseconds, so the terminal cost can follow rho every control step. It is checked against
scipy in tests/test_mpc.py.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _solve(M, X):
    """M^-1 X for a small dense M by Gaussian elimination with partial pivoting."""
    n = M.shape[0]
    a = M.copy()
    b = X.copy()
    for k in range(n):
        p = k
        best = abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > best:
                best = abs(a[i, k])
                p = i
        if p != k:
            for j in range(n):
                t = a[k, j]
                a[k, j] = a[p, j]
                a[p, j] = t
            for j in range(b.shape[1]):
                t = b[k, j]
                b[k, j] = b[p, j]
                b[p, j] = t
        piv = a[k, k]
        for i in range(k + 1, n):
            f = a[i, k] / piv
            if f != 0.0:
                for j in range(k, n):
                    a[i, j] -= f * a[k, j]
                for j in range(b.shape[1]):
                    b[i, j] -= f * b[k, j]
    for k in range(n - 1, -1, -1):
        for j in range(b.shape[1]):
            s = b[k, j]
            for i in range(k + 1, n):
                s -= a[k, i] * b[i, j]
            b[k, j] = s / a[k, k]
    return b


@njit(cache=True)
def dare_sda(A, B, Q, R, tol=1e-11, max_iter=60):
    """Stabilising solution X of X = A'XA - A'XB (R + B'XB)^-1 B'XA + Q.

    A (n, n), B (n, m), Q (n, n) symmetric >= 0, R (m, m) > 0. Returns (X (n, n), iterations);
    iterations = -1 when the doubling did not converge (X then holds NaN).
    """
    n = A.shape[0]
    eye = np.eye(n)
    Ak = A.copy()
    Gk = B @ _solve(R, B.T.copy())
    Gk = 0.5 * (Gk + Gk.T)
    Hk = 0.5 * (Q + Q.T)
    for it in range(max_iter):
        W = eye + Gk @ Hk
        # W^-1 [A_k, G_k] in one elimination.
        rhs = np.empty((n, 2 * n))
        rhs[:, :n] = Ak
        rhs[:, n:] = Gk
        S = _solve(W, rhs)
        WA = S[:, :n]
        WG = S[:, n:]
        H_new = Hk + Ak.T @ Hk @ WA
        G_new = Gk + Ak @ WG @ Ak.T
        Ak = Ak @ WA
        H_new = 0.5 * (H_new + H_new.T)
        G_new = 0.5 * (G_new + G_new.T)
        diff = np.max(np.abs(H_new - Hk))
        scale = max(np.max(np.abs(H_new)), 1e-300)
        Hk = H_new
        Gk = G_new
        if diff <= tol * scale:
            return Hk, it + 1
        if not np.isfinite(diff):
            break
    return np.full((n, n), np.nan), -1


@njit(cache=True)
def error_dare(A, B, q_e, r):
    """P_inf (4, 4) for ([A 0; A I], [B; B], blkdiag(0, diag(q_e)), diag(r)); A, B (2, 2).

    Returns (P_inf, iterations) as dare_sda.
    """
    At = np.zeros((4, 4))
    Bt = np.zeros((4, 2))
    for i in range(2):
        for j in range(2):
            At[i, j] = A[i, j]
            At[2 + i, j] = A[i, j]
            Bt[i, j] = B[i, j]
            Bt[2 + i, j] = B[i, j]
        At[2 + i, 2 + i] = 1.0
    Qt = np.zeros((4, 4))
    Qt[2, 2] = q_e[0]
    Qt[3, 3] = q_e[1]
    Rm = np.zeros((2, 2))
    Rm[0, 0] = r[0]
    Rm[1, 1] = r[1]
    return dare_sda(At, Bt, Qt, Rm)
