"""Refinement of A and B by minimising the free-run (simulation / output) error.

Like the study's MATLAB Parameter Estimation tool: start from the ARX estimate and minimise

    J(theta) = sum_k sum_i ((dx_free_i[k] - dx_i[k]) / scale_i)^2,   k = 1..n-1,

over theta = [A row-major, B row-major], with dx_free the free run from the measured dx[0].
scipy.optimize.least_squares, method 'lm' (MINPACK), with the exact Jacobian from the
sensitivity recursion (``simulate.free_run_sensitivity``): one extra pass over the data, no
finite differences. Why 'lm' and not 'trf': 'trf' takes an SVD of the (2n, p) Jacobian in
multi-threaded BLAS every iteration, which measured 10-20x slower (0.2-0.5 s per point) when
the other core was busy; MINPACK's own QR does not touch BLAS threads (~7-15 ms either way).
An unstable trial A makes the free run blow up; its residuals are clipped to a large finite
value so MINPACK rejects the step and raises the damping instead of failing on inf/NaN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from airpath.lti import free_run, free_run_sensitivity

# Weighted residuals are O(1) (states scaled by their std); 1e8 only ever marks a diverged run.
_R_CLIP = 1e8


@dataclass(frozen=True)
class RefineResult:
    """A (nx, nx) or (na, nx, nx), B (nx, p) after refinement; cost = J/2 at start and end
    (scipy's cost, penalty included)."""

    A: np.ndarray
    B: np.ndarray
    cost_initial: float
    cost_final: float
    nfev: int
    success: bool
    message: str


def state_scales(dx: np.ndarray) -> np.ndarray:
    """Per-state weights for the free-run objective: std (ddof=0) of each measured deviation.

    Why: p_im [bar] and x_egr [-] differ by an order of magnitude; unweighted, the fit would
    ignore x_egr. A state that never moves gets scale 1 (its regressor check fails anyway).
    """
    s = np.std(dx, axis=0)
    return np.where(s > 0, s, 1.0)


def refine_free_run(
    A0, B0, dx, du, scale=None, max_nfev: int = 100, tol: float = 1e-10, n_init: int = 1,
    prior=None,
) -> RefineResult:
    """Minimise the weighted free-run error over the data dx (n, nx), du (n, p).

    A0 (nx, nx) or A_lags (na, nx, nx), B0 (nx, p) the starting point (the ARX estimate); du
    the input regressors of the structure (du itself for the first-order model); n_init
    measured initial rows (the structure's ``history``); scale (nx,) per-state weights
    (default ``state_scales(dx)``); prior (theta_prior, weight) adds residuals weight *
    (theta - theta_prior) (the identification's ridge, same parameter order as theta).
    Returns the best point found (scipy only accepts steps that lower the cost; the start is
    returned if it is not beaten, so cost_final <= cost_initial). A keeps the shape of A0.
    """
    A0 = np.asarray(A0, dtype=float)
    lags = A0 if A0.ndim == 3 else A0[None]
    B0 = np.asarray(B0, dtype=float)
    dx = np.ascontiguousarray(dx, dtype=float)
    du = np.ascontiguousarray(du, dtype=float)
    na, nx, m = lags.shape[0], B0.shape[0], B0.shape[1]
    w = 1.0 / (state_scales(dx) if scale is None else np.asarray(scale, dtype=float))
    target = dx[n_init:]
    dx0 = dx[:n_init]
    n_a = na * nx * nx

    def unpack(theta):
        return theta[:n_a].reshape(na, nx, nx), theta[n_a:].reshape(nx, m)

    def fun(theta):
        A, B = unpack(theta)
        r = ((free_run(A, B, dx0, du)[n_init:] - target) * w).ravel()
        if not np.all(np.isfinite(r)):
            r = np.nan_to_num(r, nan=_R_CLIP, posinf=_R_CLIP, neginf=-_R_CLIP)
        r = np.clip(r, -_R_CLIP, _R_CLIP)
        return r if prior is None else np.concatenate([r, prior[1] * (theta - prior[0])])

    def jac(theta):
        A, B = unpack(theta)
        _, S = free_run_sensitivity(A, B, dx0, du)
        J = (S[n_init:] * w[None, :, None]).reshape(-1, S.shape[2])
        return J if prior is None else np.vstack([J, np.diag(prior[1] * np.ones(J.shape[1]))])

    theta0 = np.concatenate([lags.ravel(), B0.ravel()])
    r0 = fun(theta0)
    cost0 = 0.5 * float(r0 @ r0)
    sol = least_squares(
        fun,
        theta0,
        jac=jac,
        method="lm",
        x_scale="jac",
        ftol=tol,
        xtol=tol,
        gtol=tol,
        max_nfev=max_nfev,
    )
    theta = sol.x if np.isfinite(sol.cost) and sol.cost <= cost0 else theta0
    A, B = unpack(np.array(theta, copy=True))
    A = A if A0.ndim == 3 else A[0]
    return RefineResult(
        A=A,
        B=B,
        cost_initial=cost0,
        cost_final=min(float(sol.cost), cost0),
        nfev=int(sol.nfev),
        success=bool(sol.success),
        message=str(sol.message),
    )
