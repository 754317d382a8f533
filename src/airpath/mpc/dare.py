"""Compiled solver for the study's terminal-cost DARE (structure-preserving doubling).

The DARE is posed on ([A 0; A I], [B; B], blkdiag(0, Q_e), R), i.e. 4 states and 2 inputs.
scipy.linalg.solve_discrete_are takes 0.2 to 0.5 ms for it here (QZ decomposition and Python
overhead); the doubling iteration below is a few 4x4 products per iteration, converges
quadratically (5 to 13 iterations for the weights tried) and takes about 8 us including the
call, so the terminal cost can follow rho every control step without a precomputed table. It
is checked against scipy on every grid node in tests/test_mpc.py.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from airpath import kernel_cache  # noqa: F401  (before the first njit: docs/numba-cache-key.md)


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
def _matmul(X, Y, out):
    """out = X @ Y with plain loops: BLAS calls cost more than the arithmetic at n = 4 (X' @ Y
    and X @ Y' as transposed views, the same sums in the same order)."""
    for i in range(X.shape[0]):
        for j in range(Y.shape[1]):
            s = 0.0
            for k in range(X.shape[1]):
                s += X[i, k] * Y[k, j]
            out[i, j] = s


@njit(cache=True)
def dare_sda(A, B, Q, R, tol=1e-11, max_iter=60):
    """Stabilising solution X of X = A'XA - A'XB (R + B'XB)^-1 B'XA + Q.

    A (n, n), B (n, m), Q (n, n) symmetric >= 0, R (m, m) > 0. Returns (X (n, n), iterations);
    iterations = -1 when the doubling did not converge (X then holds NaN).
    Structure-preserving doubling (Chu, Fan, Lin 2005): with G = B R^-1 B', H_0 = Q,
    H_{k+1} = H_k + A_k' H_k (I + G_k H_k)^-1 A_k converges quadratically to X.
    """
    n = A.shape[0]
    Ak = A.copy()
    Gk = B @ _solve(R, B.T.copy())
    Hk = 0.5 * (Q + Q.T)
    W = np.empty((n, n))
    rhs = np.empty((n, 2 * n))
    WA = np.empty((n, n))
    WG = np.empty((n, n))
    T1 = np.empty((n, n))
    T2 = np.empty((n, n))
    H_new = np.empty((n, n))
    for it in range(max_iter):
        _matmul(Gk, Hk, W)
        for i in range(n):
            W[i, i] += 1.0
            for j in range(n):
                rhs[i, j] = Ak[i, j]
                rhs[i, n + j] = Gk[i, j]
        S = _solve(W, rhs)
        for i in range(n):
            for j in range(n):
                WA[i, j] = S[i, j]
                WG[i, j] = S[i, n + j]
        # H_{k+1} = H_k + A_k' H_k W^-1 A_k
        _matmul(Hk, WA, T1)
        _matmul(Ak.T, T1, T2)
        diff = 0.0
        scale = 0.0
        for i in range(n):
            for j in range(n):
                H_new[i, j] = Hk[i, j] + 0.5 * (T2[i, j] + T2[j, i])
        for i in range(n):
            for j in range(n):
                diff = max(diff, abs(H_new[i, j] - Hk[i, j]))
                scale = max(scale, abs(H_new[i, j]))
                Hk[i, j] = H_new[i, j]
        # G_{k+1} = G_k + A_k W^-1 G_k A_k',  A_{k+1} = A_k W^-1 A_k
        _matmul(WG, Ak.T, T1)
        _matmul(Ak, T1, T2)
        for i in range(n):
            for j in range(n):
                Gk[i, j] += 0.5 * (T2[i, j] + T2[j, i])
        _matmul(Ak, WA, T1)
        for i in range(n):
            for j in range(n):
                Ak[i, j] = T1[i, j]
        if diff <= tol * max(scale, 1e-300):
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
