"""Free-run and one-step simulation of the deviation model dx_{k+1} = A dx_k + B du_k.

dx = x - x_ss (n, nx), du = u - u_ss (n, m). The free run is a tiny LTI recursion, so it is a
numba kernel (compiled once, cached on disk): measured for 5000 samples, 0.04 ms (0.3 ms with
the parameter sensitivities) against ~10 ms for a NumPy loop and ~18 ms for scipy.signal.dlsim,
and the refinement calls it tens of times per point.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def _free_run_kernel(A, B, dx0, du):  # pragma: no cover - compiled
    n = du.shape[0]
    nx = A.shape[0]
    m = B.shape[1]
    dx = np.empty((n, nx))
    dx[0, :] = dx0
    for k in range(n - 1):
        for i in range(nx):
            acc = 0.0
            for j in range(nx):
                acc += A[i, j] * dx[k, j]
            for j in range(m):
                acc += B[i, j] * du[k, j]
            dx[k + 1, i] = acc
    return dx


@numba.njit(cache=True)
def _free_run_sens_kernel(A, B, dx0, du):  # pragma: no cover - compiled
    """Free run plus its sensitivities S[k, i, p] = d dx[k, i] / d theta_p.

    theta = [A row-major (nx*nx), B row-major (nx*m)]. Differentiating the recursion gives
    S_{k+1} = A S_k + E_p(dx_k, du_k), where E_p puts dx_k[j] (for A_ij) or du_k[j] (for B_ij)
    in row i; S_0 = 0 because dx_0 is measured, not estimated.
    """
    n = du.shape[0]
    nx = A.shape[0]
    m = B.shape[1]
    npar = nx * nx + nx * m
    dx = np.empty((n, nx))
    S = np.zeros((n, nx, npar))
    dx[0, :] = dx0
    for k in range(n - 1):
        for i in range(nx):
            acc = 0.0
            for j in range(nx):
                acc += A[i, j] * dx[k, j]
            for j in range(m):
                acc += B[i, j] * du[k, j]
            dx[k + 1, i] = acc
            for p in range(npar):
                s = 0.0
                for j in range(nx):
                    s += A[i, j] * S[k, j, p]
                S[k + 1, i, p] = s
            for j in range(nx):
                S[k + 1, i, i * nx + j] += dx[k, j]
            for j in range(m):
                S[k + 1, i, nx * nx + i * m + j] += du[k, j]
    return dx, S


def _as2d(a, name: str) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=float)
    if a.ndim != 2:
        raise ValueError(f"{name} must be 2-D, got shape {a.shape}")
    return a


def free_run(A, B, dx0, du) -> np.ndarray:
    """Free-run deviations: dx[0] = dx0, dx[k+1] = A dx[k] + B du[k]. Returns (n, nx).

    A (nx, nx), B (nx, m), dx0 (nx,), du (n, m); same units as the data (bar, -, %, mm^3).
    """
    A, B, du = _as2d(A, "A"), _as2d(B, "B"), _as2d(du, "du")
    return _free_run_kernel(A, B, np.ascontiguousarray(dx0, dtype=float), du)


def free_run_sensitivity(A, B, dx0, du) -> tuple[np.ndarray, np.ndarray]:
    """Free run (n, nx) and its parameter sensitivities (n, nx, nx*nx + nx*m).

    Parameter order: A row-major, then B row-major (the order of
    airpath.lpv.coefficient_columns).
    """
    A, B, du = _as2d(A, "A"), _as2d(B, "B"), _as2d(du, "du")
    return _free_run_sens_kernel(A, B, np.ascontiguousarray(dx0, dtype=float), du)


def one_step(A, B, dx, du) -> np.ndarray:
    """One-step-ahead prediction from measured states: row k+1 is A dx[k] + B du[k].

    Returns (n, nx) with row 0 = dx[0] (nothing to predict there), so it aligns with dx.
    """
    dx = np.asarray(dx, dtype=float)
    du = np.asarray(du, dtype=float)
    pred = np.empty_like(dx)
    pred[0] = dx[0]
    pred[1:] = dx[:-1] @ np.asarray(A, float).T + du[:-1] @ np.asarray(B, float).T
    return pred
