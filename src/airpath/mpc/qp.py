"""Sparse QP of the study's "modified MPC" with a fixed pattern and affine value maps.

Decision vector (scaled, see `Scaling`): z = [x_1 .. x_N (2N), u_0 .. u_{N-1} (2N), eps (2)].
The augmented state [dx, e, x_prev, u_prev] of the study is not a decision variable: with
dx_j = x_j - x_{j-1}, e_j = x_j - r and u_j = u_{j-1} + du_j the study's prediction model is

    x_{j+1} - x_j = A (x_j - x_{j-1}) + B (u_j - u_{j-1}),  x_0 = x_k, x_{-1} = x_{k-1},
                                                              u_{-1} = u_bar_{k-1},

the same problem with 4N + 2 variables instead of 10N + 2 and box rows for the hard input
bounds. Cost (the study's, written on z):

    J = sum_{j=1}^{N-1} e_j' Q_e e_j + [dx_N; e_N]' P_inf [dx_N; e_N]
        + sum_{j=0}^{N-1} du_j' R du_j + eps' diag(mu) eps + lin * sum(eps)  (+ const).

(The j = 0 stage term e_0' Q_e e_0 is a constant.) Rows: 2N dynamics equalities, 2N input
boxes, 2N lower and 2N upper soft state bounds x_j + eps >= x_min, x_j - eps <= x_max, and
eps >= 0.

Every value of P and A is affine in a short parameter vector (the model's A, B entries for the
constraint matrix; the weights and the terminal block T' P_inf T for the cost), so the values
are refreshed by `kernels.refresh_values` without touching the pattern.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

NX = 2
NU = 2
# Parameter vector of the constraint matrix: A row-major (4), B row-major (4).
N_PHI = 8
# Parameter vector of the cost matrix: q_e (2), r (2), mu (2), M (4x4 row-major, 16) where M is
# T' P_inf T on [x_{N-1}; x_N].
N_PSI = 22
_PSI_Q, _PSI_R, _PSI_MU, _PSI_M = 0, 2, 4, 6
# Fallback state scales [bar, -] when a state bound is infinite.
_X_SCALE_FALLBACK = (1.0, 0.1)


@dataclass(frozen=True)
class Scaling:
    """Physical = scale * scaled, per state (sx) and per input (su); cost multiplied by c."""

    sx: np.ndarray
    su: np.ndarray
    cost: float


def default_scaling(x_min, x_max, u_min, u_max, q_e, r) -> Scaling:
    """States and inputs scaled to their bound ranges, cost so the largest stage weight is 1."""
    sx = np.array([
        (hi - lo) if math.isfinite(hi - lo) else fb
        for lo, hi, fb in zip(x_min, x_max, _X_SCALE_FALLBACK, strict=True)
    ])
    su = np.asarray(u_max, float) - np.asarray(u_min, float)
    stage = np.concatenate([np.asarray(q_e, float) * sx**2, 2.0 * np.asarray(r, float) * su**2])
    return Scaling(sx=sx, su=su, cost=1.0 / max(float(np.max(stage)), 1e-12))


class _Affine:
    """A sparse matrix under construction whose entries are affine in a parameter vector."""

    def __init__(self, n_rows: int, n_cols: int):
        self.shape = (n_rows, n_cols)
        self.entries: dict[tuple[int, int], list] = {}

    def add(self, row: int, col: int, const: float = 0.0, par: int = -1, coef: float = 0.0):
        e = self.entries.setdefault((row, col), [0.0, []])
        e[0] += const
        if par >= 0:
            e[1].append((par, coef))

    def compile(self, row_scale: np.ndarray, col_scale: np.ndarray, extra: float = 1.0):
        """CSC pattern and the map data = const + sum coef * param[par] at each position."""
        keys = sorted(self.entries, key=lambda rc: (rc[1], rc[0]))
        rows = np.array([k[0] for k in keys], dtype=np.int64)
        cols = np.array([k[1] for k in keys], dtype=np.int64)
        s = row_scale[rows] * col_scale[cols] * extra
        const = np.array([self.entries[k][0] for k in keys]) * s
        pos, par, coef = [], [], []
        for i, k in enumerate(keys):
            for p, c in self.entries[k][1]:
                pos.append(i)
                par.append(p)
                coef.append(c * s[i])
        indptr = np.zeros(self.shape[1] + 1, dtype=np.int64)
        np.add.at(indptr, cols + 1, 1)
        indptr = np.cumsum(indptr)
        return (rows, indptr, const, np.array(pos, np.int64), np.array(par, np.int64),
                np.array(coef, float))


class SparseQPStructure:
    """Pattern, affine value maps and index layout of the sparse QP for horizon N.

    Attributes (scaled problem): n, m; P_indices/P_indptr and A_indices/A_indptr (CSC, P upper
    triangular); P_map/A_map = (const, pos, par, coef) with values = const + coef * param[par]
    accumulated at pos; l_base/u_base (m,) constant bounds (dynamics rows filled per step).
    """

    def __init__(self, N: int, x_min, x_max, u_min, u_max, scaling: Scaling):
        self.N = N
        self.scaling = scaling
        sx, su = scaling.sx, scaling.su
        self.ix = 0                     # x_1 at ix, x_j at ix + 2 (j - 1)
        self.iu = NX * N                # u_j at iu + 2 j
        self.ie = NX * N + NU * N       # eps
        self.n = self.ie + NX
        self.r_dyn = 0
        self.r_u = NX * N
        self.r_xlo = self.r_u + NU * N
        self.r_xhi = self.r_xlo + NX * N
        self.r_eps = self.r_xhi + NX * N
        self.m = self.r_eps + NX
        n, m = self.n, self.m

        col_scale = np.concatenate([np.tile(sx, N), np.tile(su, N), sx])
        row_scale = np.concatenate([np.tile(1 / sx, N), np.tile(1 / su, N), np.tile(1 / sx, N),
                                    np.tile(1 / sx, N), 1 / sx])
        self.col_scale = col_scale
        self.row_scale = row_scale

        # -- constraint matrix --------------------------------------------------------------
        Am = _Affine(m, n)
        for j in range(N):
            for i in range(NX):
                row = self.r_dyn + NX * j + i
                Am.add(row, self.x_col(j + 1, i), const=1.0)
                for c in range(NX):
                    if j >= 1:   # -(I + A) x_j
                        Am.add(row, self.x_col(j, c), const=-1.0 if c == i else 0.0,
                               par=2 * i + c, coef=-1.0)
                    if j >= 2:   # + A x_{j-1}
                        Am.add(row, self.x_col(j - 1, c), par=2 * i + c, coef=1.0)
                for c in range(NU):
                    Am.add(row, self.u_col(j, c), par=4 + 2 * i + c, coef=-1.0)
                    if j >= 1:
                        Am.add(row, self.u_col(j - 1, c), par=4 + 2 * i + c, coef=1.0)
        for j in range(N):
            for c in range(NU):
                Am.add(self.r_u + NU * j + c, self.u_col(j, c), const=1.0)
        for j in range(N):
            for i in range(NX):
                Am.add(self.r_xlo + NX * j + i, self.x_col(j + 1, i), const=1.0)
                Am.add(self.r_xlo + NX * j + i, self.ie + i, const=1.0)
                Am.add(self.r_xhi + NX * j + i, self.x_col(j + 1, i), const=1.0)
                Am.add(self.r_xhi + NX * j + i, self.ie + i, const=-1.0)
        for i in range(NX):
            Am.add(self.r_eps + i, self.ie + i, const=1.0)
        (self.A_indices, self.A_indptr, *a_map) = Am.compile(row_scale, col_scale)
        self.A_map = tuple(a_map)

        # -- cost matrix (upper triangle), OSQP form 1/2 z' P z: P = 2 W for J = z' W z -------
        Pm = _Affine(n, n)
        for j in range(1, N):
            for i in range(NX):
                Pm.add(self.x_col(j, i), self.x_col(j, i), par=_PSI_Q + i, coef=2.0)
        xi = [self.x_col(N - 1, 0), self.x_col(N - 1, 1), self.x_col(N, 0), self.x_col(N, 1)]
        for a in range(4):
            for b in range(a, 4):
                Pm.add(xi[a], xi[b], par=_PSI_M + 4 * a + b, coef=2.0)
        for j in range(N):
            for c in range(NU):
                col = self.u_col(j, c)
                Pm.add(col, col, par=_PSI_R + c, coef=2.0 if j == N - 1 else 4.0)
                if j + 1 < N:
                    Pm.add(col, self.u_col(j + 1, c), par=_PSI_R + c, coef=-2.0)
        for i in range(NX):
            Pm.add(self.ie + i, self.ie + i, par=_PSI_MU + i, coef=2.0)
        (self.P_indices, self.P_indptr, *p_map) = Pm.compile(col_scale, col_scale,
                                                             extra=scaling.cost)
        self.P_map = tuple(p_map)

        # -- constant bounds ------------------------------------------------------------------
        inf = math.inf
        l_base = np.zeros(m)
        u_base = np.zeros(m)
        l_base[self.r_u:self.r_xlo] = np.tile(np.asarray(u_min) / su, N)
        u_base[self.r_u:self.r_xlo] = np.tile(np.asarray(u_max) / su, N)
        l_base[self.r_xlo:self.r_xhi] = np.tile(np.asarray(x_min) / sx, N)
        u_base[self.r_xlo:self.r_xhi] = inf
        l_base[self.r_xhi:self.r_eps] = -inf
        u_base[self.r_xhi:self.r_eps] = np.tile(np.asarray(x_max) / sx, N)
        l_base[self.r_eps:] = 0.0
        u_base[self.r_eps:] = inf
        self.l_base = l_base
        self.u_base = u_base

        # Indices that move the previous solution one stage ahead (last stage repeated).
        self.shift_z = np.concatenate([
            _shift_block(self.ix, NX, N), _shift_block(self.iu, NU, N), self.ie + np.arange(NX)])
        self.shift_y = np.concatenate([
            _shift_block(self.r_dyn, NX, N), _shift_block(self.r_u, NU, N),
            _shift_block(self.r_xlo, NX, N), _shift_block(self.r_xhi, NX, N),
            self.r_eps + np.arange(NX)])

    def x_col(self, j: int, i: int) -> int:
        """Column of state i at stage j (1..N)."""
        return self.ix + NX * (j - 1) + i

    def u_col(self, j: int, c: int) -> int:
        """Column of input c at stage j (0..N-1)."""
        return self.iu + NU * j + c

    # -- reference (non-hot-path) helpers ---------------------------------------------------
    def matrices(self, A, B, q_e, r, mu, P_inf):
        """(P, A) as scipy CSC for given model and weights, via the same maps as the hot path."""
        from airpath.mpc.kernels import affine_values, cost_params, model_params

        phi = model_params(np.asarray(A, float), np.asarray(B, float))
        psi = cost_params(np.asarray(q_e, float), np.asarray(r, float), np.asarray(mu, float),
                          np.asarray(P_inf, float))
        Ax = affine_values(*self.A_map, phi)
        Px = affine_values(*self.P_map, psi)
        P = sp.csc_matrix((Px, self.P_indices, self.P_indptr), shape=(self.n, self.n))
        Amat = sp.csc_matrix((Ax, self.A_indices, self.A_indptr), shape=(self.m, self.n))
        return P, Amat


def _shift_block(start: int, width: int, N: int) -> np.ndarray:
    stages = np.minimum(np.arange(N) + 1, N - 1)
    return (start + width * stages[:, None] + np.arange(width)[None, :]).ravel()
