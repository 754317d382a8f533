"""Sparse QP of the study's "modified MPC" for any model structure (`layout.RateLayout`).

The study's problem: minimise

    J = sum_{j<N} (xi_j' Q_xi xi_j + du_j' R du_j) + xi_N' P xi_N + eps' diag(mu) eps
        + lin sum(eps)

over the moves du_j subject to the rate-based model, hard input bounds u_min <= u_j <= u_max
and soft state bounds x_min - eps <= x_j <= x_max + eps, eps >= 0, with P the DARE solution
for (A_xi, B_xi, Q_xi, R) and K its gain. The moves are written du_j = -K0 xi_j + v_j: with
K0 = 0 (default) v is the move and the cost the study's, term by term; with K0 = K
(``prestabilise``) the cost is exactly xi_0' P xi_0 + sum_j v_j' W v_j, W = R + B' P B
(completing the square with the DARE), block-diagonal in v. Same minimiser either way.

Decision vector (scaled): z = [x_1 - r..x_N - r (2N, by sx), u_0..u_{N-1} (2N, by su),
v_0..v_{N-1} (2N, by s_v = 1/sqrt(diag W0)), eps (2, by sx)]. Rows: 2N model rows (scaled
300 times tighter than the states' ranges, docs/mpc-qp-conditioning.md), 2N rows
v_j = du_j + K0 xi_j, 2N input boxes, 2N lower and 2N upper soft state bounds, 2 for eps >= 0.
Every matrix value is affine in a short parameter vector (phi = [theta, K0, s_v] for the
constraints, psi = [S W0 S, mu, q_d, P_d] for the cost) and every equality right-hand side is
bilinear in phi and the known values w (`layout.RateLayout`), so a step updates values only.
The states enter as tracking errors x_j - r: the rows' values stay of the size of the moves,
which keeps OSQP's relative tolerance (eps_rel times the largest row value) tight; the soft
bounds move with r instead (x_min - r <= x_j - r + eps).

Reference preview (layout.n_preview = P > 0, docs/mpc-preview.md): the states are x_j - r_j
with r_j the previewed target of stage j (held after stage P); the rates then read
x_j - x_{j-1} = (x_j - r_j) - (x_{j-1} - r_{j-1}) + dr_j, and the known increments dr_j (in w)
move to the model rows' right-hand sides. The matrices and the cost are those of P = 0; the
soft bounds move per stage (x_min - r_j <= x_j - r_j + eps). P <= N - na keeps xi_N free of
increments (the reference is held over the last na stages, as the DARE's terminal cost
assumes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp

from airpath.mpc.layout import NU, NX, RateLayout

# Model rows are scaled by this over the state's range: OSQP's absolute tolerance (1e-3 on
# the scaled rows) then allows 1e-3 sx / 300 (12 ubar of p_im) per prediction step instead of
# 3.5 mbar, which a stiff cost otherwise spends on bending the prediction (a "solved" plan
# with a wrong first move and a steady offset). 100 to 1000 all solve the sweep of
# benchmarks/mpc_step.py; docs/mpc-qp-conditioning.md has the measurements.
DYNAMICS_ROW_SCALE = 300.0
# Fallback state scales [bar, -] when a state bound is infinite.
_X_SCALE_FALLBACK = (1.0, 0.1)


@dataclass(frozen=True)
class Scaling:
    """Physical = scale * scaled, per state (sx) and per input (su)."""

    sx: np.ndarray
    su: np.ndarray


def default_scaling(x_min, x_max, u_min, u_max) -> Scaling:
    """States and inputs scaled to their bound ranges."""
    sx = np.array([
        (hi - lo) if math.isfinite(hi - lo) else fb
        for lo, hi, fb in zip(x_min, x_max, _X_SCALE_FALLBACK, strict=True)
    ])
    su = np.asarray(u_max, float) - np.asarray(u_min, float)
    return Scaling(sx=sx, su=su)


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

    def compile(self, row_scale: np.ndarray, col_scale: np.ndarray):
        """CSC pattern and the map data = const + sum coef * param[par] at each position."""
        keys = sorted(self.entries, key=lambda rc: (rc[1], rc[0]))
        rows = np.array([k[0] for k in keys], dtype=np.int64)
        cols = np.array([k[1] for k in keys], dtype=np.int64)
        s = row_scale[rows] * col_scale[cols]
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
    """Pattern, affine value maps and index layout of the QP for a layout and horizon N.

    Attributes (scaled problem): n, m; P_indices/P_indptr and A_indices/A_indptr (CSC, P upper
    triangular); P_map/A_map = (const, pos, par, coef) with values = const + coef * param[par]
    accumulated at pos; rhs_map = (row, par, coef, widx): equality row values
    sum coef * (phi[par] or 1 when par < 0) * w[widx]; l_base/u_base (m,) constant bounds.
    Parameter offsets: phi_K (K row-major, 2 x n_xi), phi_sv (2); psi_W (4), psi_mu (2).
    """

    def __init__(self, layout: RateLayout, N: int, x_min, x_max, u_min, u_max,
                 scaling: Scaling, prestabilise: bool = False):
        if N <= max(max(layout.L), layout.L_f) + layout.na:
            raise ValueError(f"horizon {N} too short for the structure {layout.structure.spec}")
        if layout.n_preview > N - layout.na:
            # xi_N's rates must not carry a reference increment: the terminal cost is the
            # DARE's, for a reference held after the horizon
            raise ValueError(f"{layout.n_preview} previewed stages exceed N - na = "
                             f"{N - layout.na}")
        self.layout = lay = layout
        self.N = N
        self.scaling = scaling
        sx, su = scaling.sx, scaling.su
        nxi = lay.n_xi
        self.phi_K = lay.n_theta
        self.phi_sv = self.phi_K + NU * nxi
        self.n_phi = self.phi_sv + NU
        # psi (physical units): S W0 S (4, S = diag(s_v)), mu (2), the stage weight on x - r
        # (2), and the terminal weight P_d (n_xi^2) of xi_N beyond the pre-stabilised cost.
        self.psi_W, self.psi_mu, self.psi_q, self.psi_P = 0, 4, 6, 8
        self.n_psi = 8 + nxi * nxi
        self.ix = 0
        self.iu = NX * N
        self.iv = self.iu + NU * N
        self.ie = self.iv + NU * N
        self.n = self.ie + NX
        self.r_dyn = 0
        self.r_def = NX * N
        self.r_u = self.r_def + NU * N
        self.r_xlo = self.r_u + NU * N
        self.r_xhi = self.r_xlo + NX * N
        self.r_eps = self.r_xhi + NX * N
        self.m = self.r_eps + NX
        self.n_eq = self.r_u
        n, m = self.n, self.m

        col_scale = np.concatenate([np.tile(sx, N), np.tile(su, N), np.ones(NU * N), sx])
        row_scale = np.concatenate([np.tile(DYNAMICS_ROW_SCALE / sx, N), np.tile(1 / su, N),
                                    np.tile(1 / su, N),
                                    np.tile(1 / sx, N), np.tile(1 / sx, N), 1 / sx])
        self.col_scale = col_scale
        self.row_scale = row_scale

        Am = _Affine(m, n)
        rhs: list[tuple[int, int, float, int]] = []

        def put(row, expr, par=-1, coef=1.0):
            for kind, idx, c in expr:
                if kind == "z":
                    if par < 0:
                        Am.add(row, idx, const=coef * c)
                    else:
                        Am.add(row, idx, par=par, coef=coef * c)
                else:   # known: moves to the right-hand side
                    rhs.append((row, par, -coef * c * row_scale[row], idx))

        for j in range(N):
            for i in range(NX):
                row = self.r_dyn + NX * j + i
                put(row, self._dx(j + 1, i))
                for a in range(1, lay.na + 1):
                    for c in range(NX):
                        put(row, self._dx(j + 1 - a, c), lay.theta_a(a - 1, i, c), -1.0)
                for r, (q, lag) in enumerate(lay.regressors):
                    ex = self._du(q, j - lag) if q < NU else self._df(j - lag)
                    put(row, ex, lay.theta_b(i, r), -1.0)
            for c in range(NU):
                row = self.r_def + NU * j + c
                Am.add(row, self.v_col(j, c), par=self.phi_sv + c, coef=1.0)
                put(row, self._du(c, j), -1, -1.0)
                if prestabilise:   # K0 = 0 otherwise: no pattern entries for it
                    for s, ex in enumerate(self._xi(j)):
                        put(row, ex, self.phi_K + nxi * c + s, -1.0)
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
        self.rhs_map = (np.array([t[0] for t in rhs], np.int64),
                        np.array([t[1] for t in rhs], np.int64),
                        np.array([t[2] for t in rhs], float),
                        np.array([t[3] for t in rhs], np.int64))

        # Cost (upper triangle), OSQP form 1/2 z' P z: P = 2 W for J = z' W z.
        Pm = _Affine(n, n)
        for j in range(N):
            c0, c1 = self.v_col(j, 0), self.v_col(j, 1)
            Pm.add(c0, c0, par=self.psi_W + 0, coef=2.0)
            Pm.add(c0, c1, par=self.psi_W + 1, coef=2.0)
            Pm.add(c1, c1, par=self.psi_W + 3, coef=2.0)
        for i in range(NX):
            Pm.add(self.ie + i, self.ie + i, par=self.psi_mu + i, coef=2.0)
        for j in range(1, N):
            for i in range(NX):
                Pm.add(self.x_col(j, i), self.x_col(j, i), par=self.psi_q + i, coef=2.0)
        # xi_N = T z (every entry of xi_N is a combination of decision variables for N long
        # enough); the terminal term z' T' P_d T z, entry by entry in P_d.
        xi_N = self._xi(N)
        for s1, ex1 in enumerate(xi_N):
            for s2, ex2 in enumerate(xi_N):
                for k1, c1, a1 in ex1:
                    for k2, c2, a2 in ex2:
                        assert k1 == "z" and k2 == "z"
                        lo, hi = (c1, c2) if c1 <= c2 else (c2, c1)
                        f = 2.0 if c1 == c2 else 1.0   # both (c1, c2) and (c2, c1) land here
                        Pm.add(lo, hi, par=self.psi_P + nxi * s1 + s2, coef=f * a1 * a2)
        # v is scaled by the parameter s_v (inside psi_W); every other column by its scale.
        (self.P_indices, self.P_indptr, *p_map) = Pm.compile(col_scale, col_scale)
        self.P_map = tuple(p_map)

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
        self.x_min_scaled = np.asarray(x_min, float) / sx   # shifted by -r / sx each step
        self.x_max_scaled = np.asarray(x_max, float) / sx

        # Indices that move the previous solution one stage ahead (last stage repeated).
        self.shift_z = np.concatenate([
            _shift_block(self.ix, NX, N), _shift_block(self.iu, NU, N),
            _shift_block(self.iv, NU, N), self.ie + np.arange(NX)])
        self.shift_y = np.concatenate([
            _shift_block(self.r_dyn, NX, N), _shift_block(self.r_def, NU, N),
            _shift_block(self.r_u, NU, N), _shift_block(self.r_xlo, NX, N),
            _shift_block(self.r_xhi, NX, N), self.r_eps + np.arange(NX)])

    # -- columns and linear expressions ----------------------------------------------------
    def x_col(self, j: int, i: int) -> int:
        """Column of state i at stage j (1..N)."""
        return self.ix + NX * (j - 1) + i

    def u_col(self, j: int, c: int) -> int:
        """Column of input c at stage j (0..N-1)."""
        return self.iu + NU * j + c

    def v_col(self, j: int, c: int) -> int:
        return self.iv + NU * j + c

    def _x(self, t, i):
        """x_t - r_t (r_t = r with no preview)."""
        if t >= 1:
            return [("z", self.x_col(t, i), 1.0)]
        return [("w", self.layout.w_x0(i), 1.0), ("w", self.layout.w_r(i), -1.0)]

    def _dx(self, t, i):
        """x_t - x_{t-1}: with a previewed reference, (x_t - r_t) - (x_{t-1} - r_{t-1}) + dr_t."""
        if t >= 1:
            dr = [("w", self.layout.w_dr(t, i), 1.0)] if t <= self.layout.n_preview else []
            return self._x(t, i) + [(k, idx, -c) for k, idx, c in self._x(t - 1, i)] + dr
        return [("w", self.layout.w_dx(t, i), 1.0)]

    def _du(self, c, t):
        if t >= 1:
            return [("z", self.u_col(t, c), 1.0), ("z", self.u_col(t - 1, c), -1.0)]
        if t == 0:
            return [("z", self.u_col(0, c), 1.0), ("w", self.layout.w_ubar(c), -1.0)]
        return [("w", self.layout.w_du(c, t), 1.0)]

    def _df(self, t):
        return [("w", self.layout.w_df(t), 1.0)] if t <= 0 else []

    def _xi(self, j):
        """Linear expressions of xi_j's entries in z and w."""
        lay = self.layout
        out = []
        for a in range(lay.na):
            for i in range(NX):
                out.append(self._dx(j - a, i))
        for q in range(NU):
            for t in range(1, lay.L[q] + 1):
                out.append(self._du(q, j - t))
        for t in range(lay.L_f + 1):
            out.append(self._df(j - t))
        for i in range(NX):
            out.append(self._x(j, i))
        return out

    # -- reference (non-hot-path) helpers ---------------------------------------------------
    def matrices(self, phi, psi):
        """(P, A) as scipy CSC for parameter vectors phi, psi, via the hot path's maps."""
        from airpath.mpc.kernels import affine_values

        Ax = affine_values(*self.A_map, np.asarray(phi, float))
        Px = affine_values(*self.P_map, np.asarray(psi, float))
        P = sp.csc_matrix((Px, self.P_indices, self.P_indptr), shape=(self.n, self.n))
        Amat = sp.csc_matrix((Ax, self.A_indices, self.A_indptr), shape=(self.m, self.n))
        return P, Amat


def _shift_block(start: int, width: int, N: int) -> np.ndarray:
    stages = np.minimum(np.arange(N) + 1, N - 1)
    return (start + width * stages[:, None] + np.arange(width)[None, :]).ravel()


@lru_cache(maxsize=32)
def _structure(layout: RateLayout, N: int, x_min: tuple, x_max: tuple, u_min: tuple,
               u_max: tuple, prestabilise: bool) -> SparseQPStructure:
    return SparseQPStructure(layout, N, x_min, x_max, u_min, u_max,
                             default_scaling(x_min, x_max, u_min, u_max), prestabilise)


def qp_structure(layout: RateLayout, N: int, x_min, x_max, u_min, u_max,
                 prestabilise: bool = False) -> SparseQPStructure:
    """The SparseQPStructure of a layout, horizon and bounds (default scaling), built once per
    distinct set and shared: a calibration builds hundreds of controllers of one structure
    (18 ms each to build). Shared read-only: the controllers copy what they write."""
    return _structure(layout, int(N), *(tuple(float(v) for v in b)
                                        for b in (x_min, x_max, u_min, u_max)),
                      bool(prestabilise))
