"""The study's rate-based prediction model (Section III, problem "modified MPC") in dense form.

Augmented state x_ext = [dx, e, x_prev, u_prev] (8,) with input du (2,):

    x_ext_{j+1} = A_ext x_ext_j + B_ext du_j,
    A_ext = [[A, 0, 0, 0], [A, I, 0, 0], [I, 0, I, 0], [0, 0, 0, I]],  B_ext = [B; B; 0; I]

stage cost x_ext' Q_ext x_ext + du' R_ext du with Q_ext = blkdiag(0, Q_e, 0, 0), R_ext = R, and
terminal cost x_ext_N' P_N x_ext_N with P_N = blkdiag(P_inf, 0, 0), P_inf the DARE solution for
([A 0; A I], [B; B], blkdiag(0, Q_e), R). A (2, 2), B (2, 2) in the LPV model's units (bar, -,
%); for Model C the fuel column of B is dropped before calling these functions.

These dense functions are the reference the sparse QP in `qp.py` is tested against; the
controller's hot path uses the compiled DARE solver in `dare.py`.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

NX = 2
NU = 2


def augmented_model(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A_ext (8, 8), B_ext (8, 2) of the study's augmented rate-based model."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    nx, nu = B.shape
    eye_x, eye_u = np.eye(nx), np.eye(nu)
    zx, zxu, zux = np.zeros((nx, nx)), np.zeros((nx, nu)), np.zeros((nu, nx))
    A_ext = np.block([
        [A, zx, zx, zxu],
        [A, eye_x, zx, zxu],
        [eye_x, zx, eye_x, zxu],
        [zux, zux, zux, eye_u],
    ])
    B_ext = np.vstack([B, B, np.zeros((nx, nu)), eye_u])
    return A_ext, B_ext


def extended_weights(Q_e: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Q_ext (8, 8) = blkdiag(0, Q_e, 0, 0) and R_ext (2, 2) = R."""
    Q_e = np.asarray(Q_e, dtype=float)
    nx = Q_e.shape[0]
    nu = np.asarray(R).shape[0]
    Q_ext = np.zeros((3 * nx + nu, 3 * nx + nu))
    Q_ext[nx:2 * nx, nx:2 * nx] = Q_e
    return Q_ext, np.asarray(R, dtype=float).copy()


def error_model(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The [dx, e] block the study's DARE is posed on: ([A 0; A I] (4, 4), [B; B] (4, 2))."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    nx = A.shape[0]
    A_t = np.block([[A, np.zeros((nx, nx))], [A, np.eye(nx)]])
    return A_t, np.vstack([B, B])


def terminal_cost_reference(A, B, Q_e, R) -> np.ndarray:
    """P_inf (4, 4) on [dx, e] from scipy.linalg.solve_discrete_are (the reference solver)."""
    A_t, B_t = error_model(A, B)
    nx = np.asarray(A).shape[0]
    Q_t = np.zeros((2 * nx, 2 * nx))
    Q_t[nx:, nx:] = Q_e
    P = scipy.linalg.solve_discrete_are(A_t, B_t, Q_t, np.asarray(R, dtype=float))
    return 0.5 * (P + P.T)


def lqr_gain(A, B, Q_e, R, P=None) -> np.ndarray:
    """K (2, 4) with du = -K [dx; e], the infinite-horizon policy of the DARE."""
    A_t, B_t = error_model(A, B)
    if P is None:
        P = terminal_cost_reference(A, B, Q_e, R)
    return np.linalg.solve(R + B_t.T @ P @ B_t, B_t.T @ P @ A_t)


def terminal_weight_ext(P_inf: np.ndarray, nu: int = NU) -> np.ndarray:
    """P_N (8, 8) = blkdiag(P_inf, 0, 0) on the augmented state."""
    n4 = P_inf.shape[0]
    P_N = np.zeros((n4 + n4 // 2 + nu, n4 + n4 // 2 + nu))
    P_N[:n4, :n4] = P_inf
    return P_N


def initial_ext_state(x_k, x_prev, r_k, u_bar_prev) -> np.ndarray:
    """x_ext_0 = [x_k - x_{k-1}, x_k - r_k, x_{k-1}, u_bar_{k-1}] (8,)."""
    x_k = np.asarray(x_k, dtype=float)
    x_prev = np.asarray(x_prev, dtype=float)
    return np.concatenate([x_k - x_prev, x_k - np.asarray(r_k, float), x_prev,
                           np.asarray(u_bar_prev, float)])


def condensed(A_ext, B_ext, N: int) -> tuple[np.ndarray, np.ndarray]:
    """Stacked prediction X = Phi x0 + Gamma dU over j = 0..N.

    Phi ((N+1) n, n), Gamma ((N+1) n, N m) with X = [x_0; ...; x_N], dU = [du_0; ...; du_{N-1}].
    """
    n, m = B_ext.shape
    Phi = np.zeros(((N + 1) * n, n))
    Gamma = np.zeros(((N + 1) * n, N * m))
    Ak = np.eye(n)
    powers = [Ak]
    for _ in range(N):
        Ak = A_ext @ Ak
        powers.append(Ak)
    for j in range(N + 1):
        Phi[j * n:(j + 1) * n] = powers[j]
        for i in range(j):
            Gamma[j * n:(j + 1) * n, i * m:(i + 1) * m] = powers[j - 1 - i] @ B_ext
    return Phi, Gamma


def condensed_cost(A, B, Q_e, R, N: int, P_inf=None):
    """H (2N, 2N), F (2N, 8), Y (8, 8), Phi, Gamma of J(dU) = dU' H dU + 2 x0' F' dU + x0' Y x0.

    J is the study's cost without slack: sum_{j<N} x_ext_j' Q_ext x_ext_j + du_j' R du_j +
    x_ext_N' P_N x_ext_N.
    """
    A_ext, B_ext = augmented_model(A, B)
    Q_ext, R_ext = extended_weights(Q_e, R)
    if P_inf is None:
        P_inf = terminal_cost_reference(A, B, Q_e, R)
    P_N = terminal_weight_ext(P_inf, B.shape[1])
    Phi, Gamma = condensed(A_ext, B_ext, N)
    n = A_ext.shape[0]
    Qbar = scipy.linalg.block_diag(*([Q_ext] * N + [P_N]))
    Rbar = np.kron(np.eye(N), R_ext)
    H = Gamma.T @ Qbar @ Gamma + Rbar
    F = Gamma.T @ Qbar @ Phi
    Y = Phi.T @ Qbar @ Phi
    assert Y.shape == (n, n)
    return H, F, Y, Phi, Gamma


def unconstrained_moves(A, B, Q_e, R, N: int, x0_ext, P_inf=None) -> np.ndarray:
    """The analytic minimiser dU* (N, 2) of the unconstrained finite-horizon problem."""
    H, F, _, _, _ = condensed_cost(A, B, Q_e, R, N, P_inf)
    dU = -np.linalg.solve(H, F @ np.asarray(x0_ext, float))
    return dU.reshape(N, -1)


def ext_cost(A, B, Q_e, R, N: int, x0_ext, dU, P_inf=None) -> float:
    """The study's cost J for moves dU (N, 2) from x0_ext (8,), via the augmented model."""
    H, F, Y, _, _ = condensed_cost(A, B, Q_e, R, N, P_inf)
    d = np.asarray(dU, float).ravel()
    x0 = np.asarray(x0_ext, float)
    return float(d @ H @ d + 2 * x0 @ F.T @ d + x0 @ Y @ x0)
