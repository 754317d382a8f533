"""The control step's compiled halves: what RateBasedMPC.step did as a dozen small kernel calls
and array expressions, as two calls (docs/mpc-step-kernels.md).

`plan_start` builds the QP's values of a step without preview and writes the saturated LQR
plan; `finish_step` takes a solution (the exact LQR plan, an active-set plan or OSQP's),
unscales it, applies the clipped first move and shifts the controller's memory (`remember`,
also the fallback's). Both call the kernels of `airpath.mpc.kernels` and `airpath.mpc.estimator`
in the order the step did, so the arithmetic (and every result) is the same.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from airpath import kernel_cache  # noqa: F401  (before the first njit: docs/numba-cache-key.md)
from airpath.mpc.estimator import kf_predict
from airpath.mpc.kernels import (
    exact_duals,
    fill_rhs,
    known_values,
    lqr_rollout,
    read_solution,
    shift_history,
    shift_state_bounds,
)


@njit(cache=True)
def plan_start(eta, r_k, u_bar, du_hist, df_hist, df0, na, L0, L1, L_f, w, phi, rows, pars,
               coefs, widx, n_eq, lin_sx, ie, q, l, u, x_min_s, x_max_s, sx, N, r_xlo, r_xhi,
               big, sx_lo, sx_hi, xi_w, i_e, xi0, e0, A_xi, B_xi, K, K0, P_xi, q_e, r, mu, su,
               su_lo, su_hi, ix, iu, iv, phi_sv, ff, off, z_ws):
    """A step's QP values (constant reference) and the saturated LQR plan.

    Writes the known values w, the equality rows of l = u and the slack's q (`fill_rhs`), the
    soft state-bound rows (`shift_state_bounds`), sx_lo, sx_hi (1, 2) the scaled bounds on
    x - r_k, xi0 (n_xi,) the augmented state (e -= r_k), e0 (2,) = x_0 - r_k and z_ws the
    rollout (`lqr_rollout`). r_k, u_bar (2,) physical. Returns lqr_rollout's (exact, cost).
    """
    known_values(eta, r_k, u_bar, du_hist, df_hist, df0, na, L0, L1, L_f, w)
    fill_rhs(phi, rows, pars, coefs, widx, w, n_eq, lin_sx, ie, q, l, u)
    shift_state_bounds(x_min_s, x_max_s, r_k, sx, N, r_xlo, r_xhi, l, u, big)
    for i in range(2):
        sx_lo[0, i] = x_min_s[i] - r_k[i] / sx[i]
        sx_hi[0, i] = x_max_s[i] - r_k[i] / sx[i]
        e0[i] = w[i] - r_k[i]
    for t in range(xi_w.shape[0]):
        xi0[t] = w[xi_w[t]]
    for i in range(2):
        xi0[i_e + i] -= r_k[i]
    return lqr_rollout(A_xi, B_xi, K, K0, P_xi, q_e, r, mu, xi0, e0, u_bar, N, sx, su, su_lo,
                       su_hi, sx_lo, sx_hi, ix, iu, iv, ie, phi[phi_sv:phi_sv + 2], ff, off,
                       z_ws)


@njit(cache=True)
def finish_step(duals, z_src, y_src, z_out, y_out, Px, P_indices, P_indptr, Ax, A_indices,
                A_indptr, q, ix, iu, iv, ie, r_dyn, r_def, N, su, sx, u_bar, su_lo, su_hi,
                sx_lo, sx_hi, tol, plan, eps, lo, hi, u_k, du_hist, df_hist, df0, kalman, eta,
                P_eta, theta, na, reg_q, reg_l, q_w):
    """Apply a solution z_src (n,), y_src (m,) (scaled, the QP's own).

    duals: z_src is the exact LQR plan, whose duals are written into y_src here (q's slack
    entries already at the cost scale). Copies the solution into z_out, y_out (what the next
    step's warm start reads), writes plan (N, 2) [%] and eps (2,) (`read_solution`), and when
    the solution is finite u_k (2,) = u_bar + du_0 clipped to [lo, hi] [%] and the memory one
    step on (`remember`). Returns read_solution's
    (finite, active input rows, active state rows).
    """
    if duals:
        exact_duals(Px, P_indices, P_indptr, Ax, A_indices, A_indptr, z_src, q, ix, iu, iv,
                    ie, r_dyn, r_def, y_src)
    z_out[:] = z_src
    y_out[:] = y_src
    ok, n_u, n_x = read_solution(z_out, N, iu, ie, su, sx, u_bar, su_lo, su_hi, sx_lo, sx_hi,
                                 tol, plan, eps)
    if not ok:
        return ok, n_u, n_x
    for c in range(2):
        v = u_bar[c] + plan[0, c]
        v = v if v >= lo[c] else lo[c]        # np.maximum, then np.minimum (v is finite)
        u_k[c] = v if v <= hi[c] else hi[c]
    remember(u_k, u_bar, du_hist, df_hist, df0, kalman, eta, P_eta, theta, na, reg_q, reg_l,
             q_w)
    return ok, n_u, n_x


@njit(cache=True)
def remember(u_k, u_bar, du_hist, df_hist, df0, kalman, eta, P_eta, theta, na, reg_q, reg_l,
             q_w):
    """The controller's memory one step on: the move registers shifted with u_k - u_bar (2,)
    [%] and the fuel change df0, and with kalman eta, P_eta predicted with the model theta."""
    dv = np.empty(2)
    for c in range(2):
        dv[c] = u_k[c] - u_bar[c]
    shift_history(du_hist, dv, df_hist, df0)
    if kalman:
        kf_predict(eta, P_eta, theta, na, reg_q, reg_l, du_hist, df_hist, q_w)
