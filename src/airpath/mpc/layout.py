"""The rate-based augmented state of the study's MPC for any model structure.

For a structure (airpath.structure) with na state lags and per input a delay and taps, the
model frozen at rho_k in rate form is

    dx_{j+1} = sum_{a=1..na} A_a dx_{j+1-a} + sum_{(q, l)} b_{q,l} du_{q, j-l}
               + sum_l b_{f,l} df_{j-l}                    (Model C, fuel as measured input)

with dx_j = x_j - x_{j-1}, du_j = u_j - u_{j-1} (EGR, VGT) and df_j the fuel change (measured
at j = 0, held afterwards: df_j = 0 for j >= 1). Its augmented state, the study's
x_ext = [dx, e] with the memory the delays need, is

    xi_j = [dx_j, ..., dx_{j-na+1} (2 na), du_{egr, j-1..j-L_egr}, du_{vgt, j-1..j-L_vgt},
            df_j, ..., df_{j-L_f} (L_f + 1, Model C with the fuel term), e_j = x_j - r (2)]

with input du_j (2): xi_{j+1} = A_xi xi_j + B_xi du_j. For the study's first-order structure
xi = [dx, e] and (A_xi, B_xi) = ([A 0; A I], [B; B]). A_xi and B_xi are affine in the model's
coefficient vector theta = [A_lags row-major (4 na), B_used row-major (2 p)], so the compiled
controller assembles them with the same affine maps as the QP's values.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from airpath.errors import InputError
from airpath.structure import ModelStructure

NX = 2
NU = 2


@dataclass(frozen=True)
class RateLayout:
    """Index layout of xi, theta and the known-value vector w for one structure.

    regressors: (input q, lag l) of the B columns used (q = 2 is fuel); b_cols: their column
    in the LPV table's B. L: largest lag of each controlled input (registers of past moves);
    L_f: largest fuel lag (-1: fuel not used). Known values w = [x_0 (2), r (2), u_bar (2),
    dx_0..dx_{1-na} (2 na), du_egr_{-1..-L_egr}, du_vgt_{-1..-L_vgt}, df_0..df_{-L_f}], and
    with reference preview (n_preview > 0) the previewed reference's increments
    dr_1..dr_{n_preview} (dr_t = r_t - r_{t-1}, 2 each).
    """

    structure: ModelStructure
    use_fuel: bool
    regressors: tuple[tuple[int, int], ...]
    b_cols: tuple[int, ...]
    n_preview: int = 0

    @classmethod
    def build(cls, structure: ModelStructure, use_fuel: bool = False,
              n_preview: int = 0) -> RateLayout:
        if structure.n_inputs not in (2, 3):
            raise InputError("MPC model", "structure", "2 or 3 inputs", structure.spec)
        if use_fuel and structure.n_inputs != 3:
            raise InputError("MPC model", "fuel_disturbance", "a model with a fuel input",
                             structure.spec)
        regs, cols = [], []
        for c, (q, lag) in enumerate(structure.input_lags):
            if q < 2 or use_fuel:
                regs.append((q, lag))
                cols.append(c)
        if n_preview < 0:
            raise InputError("MPC model", "n_preview", "a number of stages >= 0", n_preview)
        return cls(structure, bool(use_fuel), tuple(regs), tuple(cols), int(n_preview))

    # -- sizes ----------------------------------------------------------------------------
    @cached_property
    def na(self) -> int:
        return self.structure.na

    @cached_property
    def p(self) -> int:
        return len(self.regressors)

    @cached_property
    def L(self) -> tuple[int, int]:
        return tuple(max([lag for q, lag in self.regressors if q == c], default=0)
                     for c in range(NU))

    @cached_property
    def L_f(self) -> int:
        return max([lag for q, lag in self.regressors if q == 2], default=-1)

    @cached_property
    def n_theta(self) -> int:
        return 4 * self.na + NX * self.p

    @cached_property
    def i_du(self) -> tuple[int, int]:
        """First register (du_{q, j-1}) of each controlled input in xi."""
        return (NX * self.na, NX * self.na + self.L[0])

    @cached_property
    def i_df(self) -> int:
        return NX * self.na + sum(self.L)

    @cached_property
    def i_e(self) -> int:
        return self.i_df + self.L_f + 1

    @cached_property
    def n_xi(self) -> int:
        return self.i_e + NX

    @cached_property
    def n_w(self) -> int:
        return self.i_dr + NX * self.n_preview

    @cached_property
    def i_dr(self) -> int:
        """First entry of the previewed reference's increments in w (the end of w without)."""
        return 6 + NX * self.na + sum(self.L) + self.L_f + 1

    # -- theta ----------------------------------------------------------------------------
    def theta_a(self, a: int, i: int, c: int) -> int:
        """theta index of A_{a+1}[i, c] (a = 0..na-1)."""
        return 4 * a + NX * i + c

    def theta_b(self, i: int, r: int) -> int:
        """theta index of the used regressor r's coefficient on state i."""
        return 4 * self.na + self.p * i + r

    def table(self, lpv) -> np.ndarray:
        """(n_speed, n_fuel, n_theta) of the LPV model's coefficients in theta order."""
        ns, nf = lpv.A_lags.shape[:2]
        A = lpv.A_lags.reshape(ns, nf, 4 * self.na)
        B = lpv.B[..., list(self.b_cols)].reshape(ns, nf, NX * self.p)
        return np.ascontiguousarray(np.concatenate([A, B], axis=2))

    def theta_from(self, A_lags, B_used) -> np.ndarray:
        """theta from A_lags (na, 2, 2) and B_used (2, p)."""
        return np.concatenate([np.asarray(A_lags, float).ravel(),
                               np.asarray(B_used, float).ravel()])

    # -- known values w ---------------------------------------------------------------------
    def w_x0(self, i: int) -> int:
        return i

    def w_r(self, i: int) -> int:
        return 2 + i

    def w_ubar(self, c: int) -> int:
        return 4 + c

    def w_dx(self, t: int, i: int) -> int:
        """dx_t, t = 0, -1, ..., 1 - na."""
        return 6 + NX * (-t) + i

    def w_du(self, c: int, t: int) -> int:
        """du_{c, t}, t = -1..-L_c."""
        return 6 + NX * self.na + (self.L[0] if c == 1 else 0) + (-t - 1)

    def w_df(self, t: int) -> int:
        """df_t, t = 0..-L_f."""
        return 6 + NX * self.na + sum(self.L) + (-t)

    def w_dr(self, t: int, i: int) -> int:
        """dr_t = r_t - r_{t-1} of state i, t = 1..n_preview (the previewed reference)."""
        return self.i_dr + NX * (t - 1) + i

    # -- the augmented model ----------------------------------------------------------------
    def xi_maps(self):
        """Affine maps of A_xi (n_xi^2) and B_xi (n_xi 2) in theta: (const, pos, par, coef)."""
        n = self.n_xi
        A = _Dense(n * n)
        B = _Dense(n * NU)
        ie = self.i_e
        for row_off in (0, ie):          # the dx_{j+1} row, and e_{j+1} = e_j + dx_{j+1}
            for i in range(NX):
                row = row_off + i
                for a in range(self.na):
                    for c in range(NX):
                        A.add(row * n + NX * a + c, self.theta_a(a, i, c), 1.0)
                for r, (q, lag) in enumerate(self.regressors):
                    par = self.theta_b(i, r)
                    if q < 2 and lag == 0:
                        B.add(row * NU + q, par, 1.0)
                    elif q < 2:
                        A.add(row * n + self.i_du[q] + lag - 1, par, 1.0)
                    else:
                        A.add(row * n + self.i_df + lag, par, 1.0)
        for i in range(NX):
            A.const[(ie + i) * n + ie + i] = 1.0
        for a in range(1, self.na):          # dx lags shift
            for i in range(NX):
                A.const[(NX * a + i) * n + NX * (a - 1) + i] = 1.0
        for q in range(NU):                  # move registers: du_{j} enters, the rest shift
            if self.L[q] == 0:
                continue
            i0 = self.i_du[q]
            B.const[i0 * NU + q] = 1.0
            for t in range(1, self.L[q]):
                A.const[(i0 + t) * n + i0 + t - 1] = 1.0
        for t in range(1, self.L_f + 1):     # fuel registers: df_{j+1} = 0, the rest shift
            A.const[(self.i_df + t) * n + self.i_df + t - 1] = 1.0
        return A.compile(), B.compile()

    def xi_model(self, theta) -> tuple[np.ndarray, np.ndarray]:
        """(A_xi (n_xi, n_xi), B_xi (n_xi, 2)) for a coefficient vector theta (reference)."""
        (ac, ap, apar, acoef), (bc, bp, bpar, bcoef) = self.xi_maps()
        th = np.asarray(theta, float)
        A = ac.copy()
        np.add.at(A, ap, acoef * th[apar])
        B = bc.copy()
        np.add.at(B, bp, bcoef * th[bpar])
        return A.reshape(self.n_xi, self.n_xi), B.reshape(self.n_xi, NU)

    def q_xi(self, q_e) -> np.ndarray:
        """Q_xi (n_xi, n_xi): the study's weight on e only."""
        Q = np.zeros((self.n_xi, self.n_xi))
        Q[self.i_e, self.i_e], Q[self.i_e + 1, self.i_e + 1] = q_e[0], q_e[1]
        return Q

    def xi_sources(self) -> np.ndarray:
        """(n_xi,) the known value w index each entry of xi_0 reads (e: x_0, minus r)."""
        src = np.empty(self.n_xi, dtype=np.int64)
        for a in range(self.na):
            for i in range(NX):
                src[NX * a + i] = self.w_dx(-a, i)
        for q in range(NU):
            for t in range(1, self.L[q] + 1):
                src[self.i_du[q] + t - 1] = self.w_du(q, -t)
        for t in range(self.L_f + 1):
            src[self.i_df + t] = self.w_df(-t)
        for i in range(NX):
            src[self.i_e + i] = self.w_x0(i)
        return src


class _Dense:
    """A dense flattened matrix whose entries are affine in a parameter vector."""

    def __init__(self, size: int):
        self.const = np.zeros(size)
        self.pos: list[int] = []
        self.par: list[int] = []
        self.coef: list[float] = []

    def add(self, pos: int, par: int, coef: float):
        self.pos.append(pos)
        self.par.append(par)
        self.coef.append(coef)

    def compile(self):
        return (self.const.copy(), np.array(self.pos, np.int64), np.array(self.par, np.int64),
                np.array(self.coef, float))
