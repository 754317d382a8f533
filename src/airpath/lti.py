"""Free-run, one-step and h-step simulation of the per-point deviation models.

General form (see ``airpath.structure``): dx_{k+1} = sum_{a=1..na} A_a dx_{k+1-a} + B U_k
with A_lags (na, nx, nx), B (nx, p) and U (n, p) the (lagged) input regressors; the study's
first-order model is na = 1 with U = du. The free run is a tiny LTI recursion, so it is a numba
kernel (compiled once, cached on disk): measured for 5000 samples, 0.04 ms (0.3 ms with the
parameter sensitivities) against ~10 ms for a NumPy loop and ~18 ms for scipy.signal.dlsim,
and the refinement calls it tens of times per point.
"""

from __future__ import annotations

import numba
import numpy as np

from airpath import kernel_cache  # noqa: F401  (before the first njit: docs/numba-cache-key.md)


@numba.njit(cache=True, inline="always")
def _next_row(A, B, dx, U, k, i):  # pragma: no cover - compiled
    """Row i of dx[k + 1] from the na rows up to dx[k] and the regressors U[k]."""
    acc = 0.0
    for a in range(A.shape[0]):
        for j in range(A.shape[1]):
            acc += A[a, i, j] * dx[k - a, j]
    for j in range(B.shape[1]):
        acc += B[i, j] * U[k, j]
    return acc


@numba.njit(cache=True)
def _free_run_kernel(A, B, dx_init, U):  # pragma: no cover - compiled
    nx, n, h = A.shape[1], U.shape[0], dx_init.shape[0]
    dx = np.empty((n, nx))
    dx[:h, :] = dx_init
    for k in range(h - 1, n - 1):
        for i in range(nx):
            dx[k + 1, i] = _next_row(A, B, dx, U, k, i)
    return dx


@numba.njit(cache=True)
def _free_run_sens_kernel(A, B, dx_init, U):  # pragma: no cover - compiled
    """Free run plus its sensitivities S[k, i, r] = d dx[k, i] / d theta_r.

    theta = [A_1 row-major, ..., A_na row-major, B row-major]. Differentiating the recursion
    gives S_{k+1} = sum_a A_a S_{k-a} + E_r, where E_r puts dx_{k-a}[j] (for A_a[i, j]) or
    U_k[j] (for B[i, j]) in row i; S = 0 on the measured initial rows.
    """
    na, nx = A.shape[0], A.shape[1]
    n, p = U.shape[0], B.shape[1]
    h = dx_init.shape[0]
    npar = na * nx * nx + nx * p
    dx = np.empty((n, nx))
    S = np.zeros((n, nx, npar))
    dx[:h, :] = dx_init
    for k in range(h - 1, n - 1):
        for i in range(nx):
            dx[k + 1, i] = _next_row(A, B, dx, U, k, i)
            for r in range(npar):
                s = 0.0
                for a in range(na):
                    for j in range(nx):
                        s += A[a, i, j] * S[k - a, j, r]
                S[k + 1, i, r] = s
            for a in range(na):
                for j in range(nx):
                    S[k + 1, i, a * nx * nx + i * nx + j] += dx[k - a, j]
            for j in range(p):
                S[k + 1, i, na * nx * nx + i * p + j] += U[k, j]
    return dx, S


def _as_lags(A) -> np.ndarray:
    A = np.ascontiguousarray(A, dtype=float)
    return A[None] if A.ndim == 2 else A


def _as2d(a, name: str) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=float)
    if a.ndim != 2:
        raise ValueError(f"{name} must be 2-D, got shape {a.shape}")
    return a


def _init(dx0, nx: int) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(dx0, dtype=float).reshape(-1, nx))


def free_run(A, B, dx0, du) -> np.ndarray:
    """Free-run deviations from measured initial rows. Returns (n, nx).

    A (nx, nx) or A_lags (na, nx, nx); B (nx, p); dx0 (nx,) or (h, nx) the first h rows
    (h >= na, measured); du (n, p) the input regressors (du itself for the first-order model);
    dx[k+1] = sum_a A_a dx[k-a] + B du[k] from k = h - 1. Same units as the data.
    """
    A, B, du = _as_lags(A), _as2d(B, "B"), _as2d(du, "du")
    return _free_run_kernel(A, B, _init(dx0, A.shape[1]), du)


def free_run_sensitivity(A, B, dx0, du) -> tuple[np.ndarray, np.ndarray]:
    """Free run (n, nx) and its parameter sensitivities (n, nx, na nx^2 + nx p).

    Parameter order: A_1 row-major, ..., A_na row-major, then B row-major (for na = 1 the
    order of airpath.lpv.coefficient_columns).
    """
    A, B, du = _as_lags(A), _as2d(B, "B"), _as2d(du, "du")
    return _free_run_sens_kernel(A, B, _init(dx0, A.shape[1]), du)


def one_step(A, B, dx, du) -> np.ndarray:
    """One-step-ahead prediction from measured states: row k+1 is sum_a A_a dx[k-a] + B du[k].

    Returns (n, nx) aligned with dx; the first na rows are the measurements (nothing to
    predict there).
    """
    A = _as_lags(A)
    dx = np.asarray(dx, dtype=float)
    du = np.asarray(du, dtype=float)
    na = A.shape[0]
    pred = dx.copy()
    acc = du[na - 1:-1] @ np.asarray(B, float).T
    for a in range(na):
        acc += dx[na - 1 - a: dx.shape[0] - 1 - a] @ A[a].T
    pred[na:] = acc
    return pred


# Starts predicted side by side: each start's recursion is a chain of dependent additions, so
# one start at a time waits on every addition; LANES of them interleave (the same operations
# in the same order per start: the same bits, 7-17x faster on the identification's shapes).
LANES = 16


@numba.njit(cache=True)
def _rate_predict_kernel(A, B, which, x, dU, starts, horizon):  # pragma: no cover - compiled
    na, nx, p = A.shape[1], A.shape[2], B.shape[2]
    n = starts.shape[0]
    out = np.empty((n, nx))
    dUT = np.ascontiguousarray(dU.T)      # (p, samples): consecutive starts' samples adjacent
    hist = np.empty((na + 1, nx, LANES))  # x_j, x_{j-1}, ... of each lane
    diff = np.empty((na, nx, LANES))
    acc = np.empty((nx, LANES))
    A_l = np.empty((na, nx, nx, LANES))   # each lane's model
    B_l = np.empty((nx, p, LANES))
    t = np.empty(LANES, np.int64)
    for s0 in range(0, n, LANES):
        m = min(LANES, n - s0)
        for q in range(m):
            t[q] = starts[s0 + q]
            mdl = which[s0 + q]
            for a in range(na + 1):
                for i in range(nx):
                    hist[a, i, q] = x[t[q] - a, i]
            for i in range(nx):
                for c in range(p):
                    B_l[i, c, q] = B[mdl, i, c]
                for a in range(na):
                    for jj in range(nx):
                        A_l[a, i, jj, q] = A[mdl, a, i, jj]
        for _ in range(horizon):
            for a in range(na):
                for jj in range(nx):
                    for q in range(m):
                        diff[a, jj, q] = hist[a, jj, q] - hist[a + 1, jj, q]
            for i in range(nx):
                for q in range(m):
                    acc[i, q] = hist[0, i, q]
                for c in range(p):
                    for q in range(m):
                        acc[i, q] += B_l[i, c, q] * dUT[c, t[q]]
                for a in range(na):
                    for jj in range(nx):
                        for q in range(m):
                            acc[i, q] += A_l[a, i, jj, q] * diff[a, jj, q]
            for a in range(na, 0, -1):
                for i in range(nx):
                    for q in range(m):
                        hist[a, i, q] = hist[a - 1, i, q]
            for i in range(nx):
                for q in range(m):
                    hist[0, i, q] = acc[i, q]
            for q in range(m):
                t[q] += 1
        for q in range(m):
            for i in range(nx):
                out[s0 + q, i] = hist[0, i, q]
    return out


def rate_predict(A, B, x, U, starts: np.ndarray, horizon: int) -> np.ndarray:
    """h-step-ahead predictions of the rate-based model, as the MPC predicts.

    From each start k (measured x_k, ..., x_{k-na}; actual future regressors U):
        x_{j+1} = x_j + sum_a A_a (x_{j+1-a} - x_{j-a}) + B (U_j - U_{j-1}).
    A (na, nx, nx) or per start (s, na, nx, nx); B (nx, p) or (s, nx, p) (the model frozen at
    the start, as the MPC freezes rho_k); x (n, nx) in physical units; U (n, p) the input
    regressors in physical units (the offsets cancel in the differences); starts (s,) with
    starts >= na and starts + horizon < n. Returns x_hat (s, nx) at k + horizon. A numba
    kernel: 3000 starts x 50 steps in about 1 ms (LANES starts at a time; a NumPy loop over the
    steps took 40 ms).
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    starts = np.ascontiguousarray(starts, dtype=np.int64)
    fixed = A.ndim == 3  # one model for every start
    if fixed != (B.ndim == 2):
        raise ValueError("A and B must both be per start or both fixed")
    which = np.zeros(starts.size, np.int64) if fixed else np.arange(starts.size)
    A = np.ascontiguousarray(A[None] if fixed else A)
    B = np.ascontiguousarray(B[None] if fixed else B)
    dU = np.diff(np.asarray(U, dtype=float), axis=0, prepend=np.nan)  # dU[t] = U_t - U_{t-1}
    return _rate_predict_kernel(A, B, which, np.ascontiguousarray(x, dtype=float),
                                np.ascontiguousarray(dU), starts, int(horizon))
