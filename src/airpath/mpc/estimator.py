"""State estimate for the rate-based MPC: a Kalman filter on the rate-based model.

The study feeds the QP dx_0 = x_k - x_{k-1} from the measurements; with sensor noise that
difference is mostly noise (5 mbar of MAP noise is a 7 mbar dx per sample, larger than the
model's own dx). The filter's state is eta = [x_k (2), dx_k, ..., dx_{k-na+1} (2 na)] with the
model frozen at rho_k,

    dx_{k+1} = sum_a A_a dx_{k+1-a} + sum_r b_r (applied moves, measured fuel changes) + w_k,
    x_{k+1} = x_k + dx_{k+1},     y_k = x_k + v_k,

w ~ N(0, diag(process_std^2)) on the rate, v ~ N(0, diag(measurement_std^2)). The state x is
an integrator of the rate, so at any equilibrium of the loop the innovation is zero and
x_hat = y: tracking stays offset-free under plant-model mismatch (tests/test_mpc.py).
``difference`` is the study's estimate (x_hat = y_k, dx_hat = y_k - y_{k-1}), kept for the
comparison. docs/mpc-state-estimate.md has the choice of the noise levels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from airpath import kernel_cache  # noqa: F401  (before the first njit: docs/numba-cache-key.md)
from airpath.errors import InputError, nested_section

ESTIMATORS = ("kalman", "difference")


@dataclass(frozen=True)
class EstimatorConfig:
    """kind: "kalman" or "difference"; measurement_std [bar, -] and process_std [bar, -]
    per sample (2,) the filter's noise levels (kalman only)."""

    kind: str = "kalman"
    measurement_std: tuple[float, float] = (0.005, 0.005)
    process_std: tuple[float, float] = (0.002, 0.002)

    def __post_init__(self):
        src = "config mpc.estimator"
        if self.kind not in ESTIMATORS:
            raise InputError(src, "kind", f"one of {ESTIMATORS}", self.kind)
        for name in ("measurement_std", "process_std"):
            v = getattr(self, name)
            try:
                vals = tuple(float(x) for x in v)
            except (TypeError, ValueError):
                raise InputError(src, name, "a list of 2 numbers > 0", v) from None
            if len(vals) != 2 or not all(math.isfinite(x) and x > 0 for x in vals):
                raise InputError(src, name, "a list of 2 numbers > 0", v)
            object.__setattr__(self, name, vals)

    @classmethod
    def from_config(cls, d, source: str = "config mpc.estimator") -> EstimatorConfig:
        return nested_section(cls, d, source, "config mpc", "estimator")


@njit(cache=True)
def transition(theta, na, F):
    """F (2 + 2 na, 2 + 2 na) of eta (input terms excluded), in place."""
    n = 2 + 2 * na
    for i in range(n):
        for j in range(n):
            F[i, j] = 0.0
    for i in range(2):
        F[i, i] = 1.0
        for a in range(na):
            for c in range(2):
                v = theta[4 * a + 2 * i + c]
                F[i, 2 + 2 * a + c] = v
                F[2 + i, 2 + 2 * a + c] = v
    for a in range(1, na):
        for i in range(2):
            F[2 + 2 * a + i, 2 * a + i] = 1.0


@njit(cache=True)
def input_term(theta, na, reg_q, reg_l, du_hist, df_hist, g):
    """g (2,) = sum_r b_r du_{q, k-l} (or df_{k-l}); du_hist (2, L+1), df_hist (L_f+1,)."""
    p = reg_q.shape[0]
    for i in range(2):
        s = 0.0
        for r in range(p):
            b = theta[4 * na + p * i + r]
            q = reg_q[r]
            lag = reg_l[r]
            s += b * (du_hist[q, lag] if q < 2 else df_hist[lag])
        g[i] = s


@njit(cache=True)
def kf_predict(eta, P, theta, na, reg_q, reg_l, du_hist, df_hist, q_w):
    """Time update of eta (n,) and P (n, n) in place, the model at rho_k; q_w (2,) variances."""
    n = 2 + 2 * na
    F = np.empty((n, n))
    transition(theta, na, F)
    g = np.empty(2)
    input_term(theta, na, reg_q, reg_l, du_hist, df_hist, g)
    new = F @ eta
    for i in range(2):
        new[i] += g[i]
        new[2 + i] += g[i]
    for i in range(n):
        eta[i] = new[i]
    FP = F @ P
    Pn = FP @ F.T
    for i in range(2):   # w enters dx_{k+1} and so x_{k+1}: G = [I; I; 0]
        for a in (i, 2 + i):
            for b in (i, 2 + i):
                Pn[a, b] += q_w[i]
    for i in range(n):
        for j in range(n):
            P[i, j] = 0.5 * (Pn[i, j] + Pn[j, i])


@njit(cache=True)
def kf_correct(eta, P, y, r_v):
    """Measurement update with y (2,) = x + v, r_v (2,) variances; eta, P in place."""
    n = eta.shape[0]
    s00 = P[0, 0] + r_v[0]
    s01 = P[0, 1]
    s11 = P[1, 1] + r_v[1]
    det = s00 * s11 - s01 * s01
    i00 = s11 / det
    i01 = -s01 / det
    i11 = s00 / det
    Kg = np.empty((n, 2))
    for a in range(n):
        Kg[a, 0] = P[a, 0] * i00 + P[a, 1] * i01
        Kg[a, 1] = P[a, 0] * i01 + P[a, 1] * i11
    e0 = y[0] - eta[0]
    e1 = y[1] - eta[1]
    for a in range(n):
        eta[a] += Kg[a, 0] * e0 + Kg[a, 1] * e1
    Pn = np.empty((n, n))
    for a in range(n):
        for b in range(n):
            Pn[a, b] = P[a, b] - Kg[a, 0] * P[0, b] - Kg[a, 1] * P[1, b]
    for a in range(n):
        for b in range(n):
            P[a, b] = 0.5 * (Pn[a, b] + Pn[b, a])


def steady_state_gain(theta, na: int, cfg: EstimatorConfig) -> np.ndarray:
    """The filter's stationary gain L (2 + 2 na, 2) at a frozen model (x_hat += L (y - x_hat))."""
    import scipy.linalg

    n = 2 + 2 * na
    F = np.empty((n, n))
    transition(np.asarray(theta, float), na, F)
    H = np.zeros((2, n))
    H[0, 0] = H[1, 1] = 1.0
    G = np.zeros((n, 2))
    G[0, 0] = G[1, 1] = G[2, 0] = G[3, 1] = 1.0
    Qw = G @ np.diag(np.square(cfg.process_std)) @ G.T
    Rv = np.diag(np.square(cfg.measurement_std))
    P = scipy.linalg.solve_discrete_are(F.T, H.T, Qw, Rv)   # a priori covariance
    return P @ H.T @ np.linalg.inv(H @ P @ H.T + Rv)
