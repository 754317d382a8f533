"""Rate-based LPV MPC (the study's Section III, problem "modified MPC") solved with OSQP.

The OSQP problem is set up once per controller with a fixed sparsity pattern (`qp.py`); each
step updates vectors in place, and matrix values only when the model (rho) or the weights
changed. Units at this edge: x = (p_im [bar], x_egr [-]), u = (EGR [% open], VGT [% closed]),
rho = (speed [rpm], fuel [mm^3/stroke]).
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np
import osqp
import scipy.sparse as sp

from airpath.errors import InputError
from airpath.lpv import LPVModel
from airpath.mpc.active_set import active_pattern, active_set_solve, clip_pattern
from airpath.mpc.config import MPCConfig, MPCWeights
from airpath.mpc.estimator import input_term, kf_correct, transition
from airpath.mpc.kernels import (
    affine_into,
    fill_rhs,
    interp_model,
    known_values,
    lqr_rollout,
    preview_moves,
    reference_stages,
    refresh_values,
    stage_state_bounds,
)
from airpath.mpc.layout import RateLayout
from airpath.mpc.qp import qp_structure
from airpath.mpc.solver import OSQPHotPath
from airpath.mpc.step_kernels import finish_step, plan_start, remember

_SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)
_RESCALE_LOG = math.log(4.0)   # re-scale the cost when it is off by more than this factor
# The smallest cost the scaling follows (the study's J: e.g. q 1/bar^2 on 1 mbar over N): a
# smaller plan cost would only inflate P (ill-conditioned polishing, no better duals).
_COST_FLOOR = 1e-6
_SOLVED_INACCURATE = int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE)


class StepDiagnostics(NamedTuple):
    """What one controller step did.

    solve_time_ms: wall time of the whole step [ms]; osqp_time_ms: OSQP's own solve time [ms];
    iterations: ADMM iterations; status/status_val: OSQP status text and code ("invalid
    input" / 0 when a non-finite input skipped the QP, "solver error: ..." / -1 when OSQP
    raised); solved: the QP solution was applied; slack: eps (2,) [bar, -];
    n_active_input_bounds / n_active_state_bounds: bound rows active over the horizon;
    fallback: the shifted previous plan (or a hold) was applied instead; model_refreshed: A, B
    and the terminal cost were recomputed this step.
    """

    solve_time_ms: float
    iterations: int
    status: str
    status_val: int
    solved: bool
    slack: np.ndarray
    n_active_input_bounds: int
    n_active_state_bounds: int
    fallback: bool
    model_refreshed: bool
    osqp_time_ms: float


class RateBasedMPC:
    """The study's rate-based MPC on an LPV model of any structure (airpath.structure).

    lpv: airpath.lpv.LPVModel with 2 inputs (Models A, B) or 3 (Model C). With
    cfg.fuel_disturbance, Model C's fuel regressors carry the measured fuel change
    (df_0 = fuel_k - fuel_{k-1}, held afterwards); otherwise the fuel column is dropped as in
    the study's form, where scheduling on the current fuel makes it inert. The state estimate
    is cfg.estimator (`estimator.py`). Call reset() before the first step.

    Counters since reset(): failures (fallback events), steps, refreshes (model, DARE and gain
    recomputed), dare_failures, lqr_exact (steps whose unconstrained optimum was feasible: their
    answer, without a solver call), active_set (steps solved by airpath.mpc.active_set, no
    solver call either); setups counts OSQP setups (always 1). cfg.dt_s must be the LPV
    model's sample time (the model is used as identified, not resampled).

    Reference preview (cfg.preview_s > 0, docs/mpc-preview.md): preview_steps = P future
    targets per step (step's ``preview``); the QP previews min(P, N - na) stages.
    """

    def __init__(self, lpv: LPVModel, cfg: MPCConfig, weights: MPCWeights):
        if lpv.n_inputs not in (2, 3):
            raise InputError(lpv.name or "LPV model", "B", "2 or 3 inputs", lpv.n_inputs)
        if not isinstance(cfg, MPCConfig):
            raise InputError("RateBasedMPC", "cfg", "an MPCConfig", type(cfg).__name__)
        self.lpv = lpv
        self.cfg = cfg
        self.N = cfg.horizon
        self.preview_steps = cfg.preview_steps
        self.layout = lay = RateLayout.build(
            lpv.structure, cfg.fuel_disturbance and lpv.n_inputs == 3,
            min(cfg.preview_steps, max(cfg.horizon - lpv.structure.na, 0)))
        self._table = lay.table(lpv)
        self._sgrid = np.ascontiguousarray(lpv.speed_grid_rpm, dtype=float)
        self._fgrid = np.ascontiguousarray(lpv.fuel_grid_mm3, dtype=float)
        self._cell = np.array([np.mean(np.diff(self._sgrid)), np.mean(np.diff(self._fgrid))])
        self._xi_maps = tuple(a for m in lay.xi_maps() for a in m)
        self._set_weights(weights)
        self._mu = np.asarray(cfg.slack_weight, dtype=float)
        self.qp = q = qp_structure(lay, self.N, cfg.x_min, cfg.x_max, cfg.u_min, cfg.u_max,
                                   cfg.prestabilise)
        self.scaling = sc = q.scaling
        self._lin_sx = cfg.slack_linear_weight * sc.sx
        self._u_min = np.asarray(cfg.u_min, float)
        self._u_max = np.asarray(cfg.u_max, float)
        self._auth = None if cfg.authority_pct is None else np.asarray(cfg.authority_pct, float)
        self._lo = self._u_min.copy()   # the input box of this step [%]
        self._hi = self._u_max.copy()
        n = lay.n_xi
        self._phi = np.zeros(q.n_phi)
        self._psi = np.zeros(q.n_psi)
        self._A_xi = np.zeros((n, n))
        self._B_xi = np.zeros((n, 2))
        self._P_xi = np.zeros((n, n))
        self._K = np.zeros((2, n))
        self._K0 = np.zeros((2, n))
        self._W0 = np.zeros((2, 2))
        self._y_ws = np.zeros(q.m)
        self._Ax = np.empty(q.A_map[0].shape[0])
        self._Px = np.empty(q.P_map[0].shape[0])
        self._q = np.zeros(q.n)
        # The extension takes bounds as they are: infinities must be OSQP's own.
        big = self._big = float(osqp.constant("OSQP_INFTY"))
        self._l = np.maximum(q.l_base, -big)
        self._u = np.minimum(q.u_base, big)
        # Any valid model will do for the setup: every value is overwritten before each solve.
        mid = (0.5 * (self._sgrid[0] + self._sgrid[-1]), 0.5 * (self._fgrid[0] + self._fgrid[-1]))
        if self._refresh(*mid) < 0:
            raise InputError(lpv.name or "LPV model", "A, B",
                             "a stabilisable model at the grid centre (terminal DARE failed)")
        P = sp.csc_matrix((self._Px, q.P_indices, q.P_indptr), shape=(q.n, q.n))
        A = sp.csc_matrix((self._Ax, q.A_indices, q.A_indptr), shape=(q.m, q.n))
        self._prob = osqp.OSQP()
        self._prob.setup(P, self._q, A, self._l, self._u, **cfg.osqp_settings)
        self._solver = OSQPHotPath(self._prob)
        self._osqp_stale = False   # the matrix values OSQP has not been given yet
        self.setups = 1   # OSQP setups done by this controller; stays 1 (values change in place)
        self._cost_scale = 1.0
        self._su_lo = q.l_base[q.r_u:q.r_u + 2].copy()
        self._su_hi = q.u_base[q.r_u:q.r_u + 2].copy()
        self._plan_new = np.zeros((self.N, 2))
        self._eps = np.zeros(2)
        self._zeros_n = np.zeros(q.n)
        self._zeros_m = np.zeros(q.m)
        self._z_ws = np.zeros(q.n)
        self._z_buf = (np.zeros(q.n), np.zeros(q.n))   # the kept solutions (finish_step)
        self._y_buf = (np.zeros(q.m), np.zeros(q.m))
        self._sx_lo = np.zeros((1, 2))   # plan_start's bounds on x - r_k, xi_0, x_0 - r_k
        self._sx_hi = np.zeros((1, 2))
        self._xi0 = np.zeros(lay.n_xi)
        self._e0 = np.zeros(2)
        self._kalman = cfg.estimator.kind == "kalman"
        self._z_as = np.zeros(q.n)
        self._y_as = np.zeros(q.m)
        self._fixed = np.zeros((self.N, 2), dtype=np.int8)
        self._as_iter = cfg.active_set_iterations
        # the active-set solves' Riccati stages (airpath.mpc.active_set), kept between steps
        # while the model, the weights and the input box stay
        nsx = lay.n_xi + 2
        self._as_V = np.zeros((self.N + 1, nsx, nsx))
        self._as_v = np.zeros((self.N + 1, nsx))
        self._as_L = np.zeros((self.N, 2, nsx))
        self._as_l = np.zeros((self.N, 2))
        self._as_fixed = np.zeros((self.N, 2), dtype=np.int8)
        self._as_valid = False
        self._w = np.zeros(lay.n_w)
        self._xi_w = lay.xi_sources()   # xi_0 = w[_xi_w], then e -= r
        # The previewed reference: stages' targets, offsets from r_k, the plan's feed-forward,
        # per-stage bounds on x - r, scratch (ff of 0 rows: no preview in the rollout).
        self._r_st = np.zeros((self.N + 1, 2))
        self._off = np.zeros((self.N + 1, 2))
        self._ff = np.zeros((self.N, 2))
        self._ff_none = np.zeros((0, 2))
        self._z_lo = np.zeros((self.N, 2))
        self._z_hi = np.zeros((self.N, 2))
        self._s_pv = np.zeros(lay.n_xi)
        self._t_pv = np.zeros(lay.n_xi)
        self._no_preview = np.zeros((0, 2))
        self._r_solved = np.zeros(2)
        self._r_pv_solved = np.zeros((self.N, 2))
        self._reg_q = np.array([qq for qq, _ in lay.regressors], dtype=np.int64)
        self._reg_l = np.array([ll for _, ll in lay.regressors], dtype=np.int64)
        self._n_eta = 2 + 2 * lay.na
        est = cfg.estimator
        self._r_v = np.square(np.asarray(est.measurement_std, float))
        self._q_w = np.square(np.asarray(est.process_std, float))
        self.dare_failures = 0   # over the controller's life (reset keeps it)
        self._zero_counts()
        self._z_prev = None
        self._plan = np.zeros((self.N, 2))
        self._warm_up(mid)
        self._ready = False

    def _warm_up(self, rho):
        """One step at a steady state, so that the compiled kernels are loaded before a run's
        first step (which would otherwise take 30-50 ms, over the control period)."""
        th = self.lpv.at(*rho)
        x0, u0 = th.x_ss, th.u_ss[:2]
        self.reset(x0, u0, u0)
        self.step(x0, x0, u0, *rho)

    # -- state ------------------------------------------------------------------------------
    def _set_weights(self, w: MPCWeights):
        if not isinstance(w, MPCWeights):
            raise InputError("RateBasedMPC", "weights", "an MPCWeights", type(w).__name__)
        self.weights = w
        self._as_valid = False   # the active-set stages hold the old weights
        self._qe = np.array([w.q_p_im, w.q_x_egr])
        self._r = np.array([w.r_egr, w.r_vgt])

    def reset(self, x0, u0, u_ff0):
        """Start a run: x_{-1} = x0 (2,) [bar, -], u_{-1} = u0 and u_ff_{-1} = u_ff0 (2,) [%].

        The history before the start is steady (no moves, no fuel change). Also clears the
        counters, the stored plan, the estimate's covariance and the solver's warm start.
        """
        self._x_prev = _vec2(x0, "x0")
        self._u_prev = _vec2(u0, "u0")
        self._uff_prev = _vec2(u_ff0, "u_ff0")
        lay = self.layout
        self._eta = np.zeros(self._n_eta)
        self._eta[:2] = self._x_prev
        self._P_eta = np.diag(np.concatenate([self._r_v, np.tile(self._q_w, lay.na)]))
        self._y_prev = self._x_prev.copy()
        self._du_hist = np.zeros((2, max(lay.L) + 1))
        self._df_hist = np.zeros(lay.L_f + 2)
        self._fuel_prev = math.nan
        self._plan = np.zeros((self.N, 2))   # planned du_j of the last accepted solution
        self._plan_age = 0
        self._z_prev = None
        self._yd_prev = None
        self._rho_applied = None
        self._zero_counts()
        self._cost_scale = 1.0
        self._ready = True

    def _zero_counts(self):
        """The per-run counts: failures, steps, refreshes, lqr_exact, active_set."""
        self.failures = 0
        self.steps = 0
        self.refreshes = 0
        self.lqr_exact = 0
        self.active_set = 0

    def update_osqp_settings(self, **settings):
        """Change OSQP settings that need no new setup (tolerances, max_iter, time_limit, ...)."""
        cfg = self.cfg.with_osqp(**settings)   # validates
        self._prob.update_settings(**settings)
        self.cfg = cfg

    @property
    def last_solution(self) -> dict[str, np.ndarray] | None:
        """The last accepted QP solution in physical units, or None before the first one.

        x (N, 2) predicted x_1..x_N [bar, -] (solved as x - r_j), u (N, 2) planned u_0..u_{N-1}
        [%], du (N, 2) [%],
        eps (2,) slack [bar, -].
        """
        if self._z_prev is None:
            return None
        q, sc = self.qp, self.scaling
        z = self._z_prev
        return {"x": z[q.ix:q.iu].reshape(self.N, 2) * sc.sx + self._r_solved,
                "u": z[q.iu:q.iv].reshape(self.N, 2) * sc.su,
                "du": self._plan.copy(),
                "eps": np.maximum(z[q.ie:], 0.0) * sc.sx}

    @property
    def memory(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x_{k-1}, u_{k-1}, u_ff_{k-1}) the next step will use, as copies."""
        return self._x_prev.copy(), self._u_prev.copy(), self._uff_prev.copy()

    @property
    def theta(self) -> np.ndarray:
        """The model's coefficient vector (layout order) at the last refresh."""
        return self._phi[:self.layout.n_theta].copy()

    @property
    def estimate(self) -> np.ndarray:
        """The state estimate eta = [x_hat (2), dx_hat (2 na)] the last step used or predicted."""
        return self._eta.copy()

    @property
    def terminal_cost(self) -> np.ndarray:
        """P (n_xi, n_xi) on the augmented state xi at the last refresh (physical units)."""
        return self._P_xi.copy()

    @property
    def gain(self) -> np.ndarray:
        """K (2, n_xi) of the DARE at the last refresh: the unconstrained move is -K xi_0."""
        return self._K.copy()

    @property
    def augmented_model(self) -> tuple[np.ndarray, np.ndarray]:
        """(A_xi, B_xi) at the last refresh."""
        return self._A_xi.copy(), self._B_xi.copy()

    def theta_at(self, speed_rpm: float, fuel_mm3: float) -> np.ndarray:
        """The model's coefficient vector theta (layout order) the controller uses at rho."""
        out = np.empty(self._table.shape[2])
        interp_model(self._table, self._sgrid, self._fgrid, float(speed_rpm), float(fuel_mm3),
                     out)
        return out

    def _refresh(self, speed: float, fuel: float) -> int:
        q = self.qp
        return refresh_values(self._table, self._sgrid, self._fgrid, speed, fuel, self._qe,
                              self._r, self._mu, self.cfg.prestabilise, *self._xi_maps,
                              self.layout.i_e, *q.A_map, *q.P_map, self._phi, self._psi,
                              self._A_xi, self._B_xi, self._P_xi, self._K, self._K0, self._W0,
                              self._Ax, self._Px)

    def _needs_refresh(self, speed: float, fuel: float) -> bool:
        if self._rho_applied is None:
            return True
        tol = self.cfg.model_refresh_tol
        if tol <= 0:
            return True
        ds = abs(speed - self._rho_applied[0]) / self._cell[0]
        df = abs(fuel - self._rho_applied[1]) / self._cell[1]
        return max(ds, df) > tol

    # -- estimate and memory ------------------------------------------------------------------
    def _estimate(self, y):
        """Measurement update of eta with y_k (2,)."""
        if self._kalman:
            kf_correct(self._eta, self._P_eta, y, self._r_v)
        else:   # the study's: x_hat = y_k, dx_hat = y_k - y_{k-1} (older lags shift)
            self._eta[4:] = self._eta[2:-2].copy()
            self._eta[2:4] = y - self._y_prev
            self._eta[:2] = y
        self._y_prev = y

    def _known_values(self, r_k, u_bar, df0):
        lay = self.layout
        known_values(self._eta, r_k, u_bar, self._du_hist, self._df_hist, df0, lay.na,
                     lay.L[0], lay.L[1], lay.L_f, self._w)
        return self._w

    def _remember(self, u_k, u_bar, u_ff_k, df0, x_k):
        """Shift the move and fuel registers and predict eta_{k+1} with the model at rho_k."""
        remember(u_k, u_bar, self._du_hist, self._df_hist, df0, self._kalman, self._eta,
                 self._P_eta, self._phi, self.layout.na, self._reg_q, self._reg_l, self._q_w)
        self._u_prev = u_k
        self._uff_prev = u_ff_k
        if x_k is not None:
            self._x_prev = x_k

    # -- the control step ---------------------------------------------------------------------
    def step(self, x_k, r_k, u_ff_k, speed_rpm, fuel_mm3, weights: MPCWeights | None = None,
             preview=None):
        """One control step. Returns (u_k (2,) [%], StepDiagnostics).

        x_k measured state and r_k set-points (2,) [bar, -]; u_ff_k feed-forward (2,) [%];
        rho_k = (speed_rpm, fuel_mm3). weights: switch to these weights from this step on
        (values updated in place, no re-setup). preview (m, 2): the targets of steps
        k..k+m-1 (row 0 is r_k), used with cfg.preview_s > 0 (its last row held when shorter
        than preview_steps + 1; None: r_k held); ignored otherwise. u_k = u_bar_{k-1} + du_0
        with u_bar_{k-1} = u_{k-1} + u_ff_k - u_ff_{k-1}.
        """
        t0 = time.perf_counter()
        if not self._ready:
            raise RuntimeError("RateBasedMPC.step() before reset()")
        x_k = np.array(x_k, dtype=float)
        r_k = np.array(r_k, dtype=float)
        u_ff_k = np.array(u_ff_k, dtype=float)
        if x_k.shape != (2,) or r_k.shape != (2,) or u_ff_k.shape != (2,):
            raise InputError("RateBasedMPC.step", "x_k/r_k/u_ff_k", "arrays of shape (2,)",
                             (x_k.shape, r_k.shape, u_ff_k.shape))
        speed = float(speed_rpm)
        fuel = float(fuel_mm3)
        self.steps += 1
        ff_ok = math.isfinite(u_ff_k[0]) and math.isfinite(u_ff_k[1])
        u_bar = self._u_prev + u_ff_k - self._uff_prev if ff_ok else self._u_prev.copy()
        fuel_ok = math.isfinite(fuel)
        df0 = fuel - self._fuel_prev if fuel_ok and math.isfinite(self._fuel_prev) else 0.0
        if fuel_ok:
            self._fuel_prev = fuel
        x_ok = math.isfinite(x_k[0]) and math.isfinite(x_k[1])
        lay = self.layout
        pv_ok, varying = True, False
        if lay.n_preview > 0:
            pv = self._no_preview if preview is None else np.asarray(preview, dtype=float)
            if pv.ndim != 2 or pv.shape[1] != 2:
                raise InputError("RateBasedMPC.step", "preview", "an array of shape (m, 2)",
                                 pv.shape)
            pv_ok, varying = reference_stages(r_k, pv, lay.n_preview, self._r_st, self._off,
                                              self._w, lay.i_dr)
        if not (ff_ok and math.isfinite(speed) and fuel_ok and x_ok and pv_ok
                and math.isfinite(r_k[0]) and math.isfinite(r_k[1])):
            # A bad sample must not stop the engine's controller: fall back, count, carry on.
            return self._fallback(t0, u_bar, "invalid input", 0, 0, False,
                                  x_k if x_ok else None, u_ff_k if ff_ok else self._uff_prev,
                                  df0)
        self._estimate(x_k)
        if self._auth is not None:
            self._authority_box(u_ff_k)

        refreshed = False
        if weights is not None and weights != self.weights:
            self._set_weights(weights)
            self._rho_applied = None
        sc, q = self.scaling, self.qp
        try:
            if self._needs_refresh(speed, fuel):
                self._as_valid = False
                if self._refresh(speed, fuel) >= 0:
                    self._rho_applied = (speed, fuel)
                    self.refreshes += 1
                    refreshed = True
                else:   # keep the last good model and terminal cost
                    self.dare_failures += 1
            if lay.n_preview > 0:   # bounds on x_j - r_j per stage
                w = self._known_values(r_k, u_bar, df0)
                fill_rhs(self._phi, *q.rhs_map, w, q.n_eq, self._lin_sx, q.ie, self._q,
                         self._l, self._u)
                ff = self._ff_none
                stage_state_bounds(q.x_min_scaled, q.x_max_scaled, self._r_st, sc.sx, self.N,
                                   q.r_xlo, q.r_xhi, self._l, self._u, self._big, self._z_lo,
                                   self._z_hi)
                sx_lo, sx_hi = self._z_lo, self._z_hi
                if varying:   # the unconstrained optimum's feed-forward of the preview
                    preview_moves(self._A_xi, self._B_xi, self._K, self._P_xi, self._qe,
                                  self._r, self._off, self.N, self._s_pv, self._t_pv,
                                  self._ff)
                    ff = self._ff
                xi0 = w[self._xi_w]
                xi0[self.layout.i_e:] -= r_k
                e0 = w[0:2] - r_k
                exact, cost = lqr_rollout(self._A_xi, self._B_xi, self._K, self._K0,
                                          self._P_xi, self._qe, self._r, self._mu, xi0, e0,
                                          u_bar, self.N, sc.sx, sc.su, self._su_lo,
                                          self._su_hi, sx_lo, sx_hi, q.ix, q.iu, q.iv, q.ie,
                                          self._phi[q.phi_sv:q.phi_sv + 2], ff, self._off,
                                          self._z_ws)
            else:   # one compiled call: the QP's values and the saturated LQR plan
                sx_lo, sx_hi, xi0, e0 = self._sx_lo, self._sx_hi, self._xi0, self._e0
                exact, cost = plan_start(
                    self._eta, r_k, u_bar, self._du_hist, self._df_hist, df0, lay.na, lay.L[0],
                    lay.L[1], lay.L_f, self._w, self._phi, *q.rhs_map, q.n_eq, self._lin_sx,
                    q.ie, self._q, self._l, self._u, q.x_min_scaled, q.x_max_scaled, sc.sx,
                    self.N, q.r_xlo, q.r_xhi, self._big, sx_lo, sx_hi, self._xi_w, lay.i_e,
                    xi0, e0, self._A_xi, self._B_xi, self._K, self._K0, self._P_xi, self._qe,
                    self._r, self._mu, sc.su, self._su_lo, self._su_hi, q.ix, q.iu, q.iv,
                    q.phi_sv, self._ff_none, self._off, self._z_ws)
            # The cost is scaled by the saturated plan's cost (an upper bound of the optimum),
            # so the duals of active bounds are O(1) for ADMM whatever the weights and the
            # distance to the target (docs/mpc-qp-conditioning.md).
            c_new = self._cost_scale
            if not exact and math.isfinite(cost):
                c_new = 1.0 / max(cost, _COST_FLOOR)
            if refreshed or abs(math.log(c_new / self._cost_scale)) > _RESCALE_LOG:
                self._cost_scale = c_new
                affine_into(*q.P_map, self._psi * c_new, self._Px)
                # OSQP gets the values when it next solves: most steps are answered by the LQR
                # plan or the active set, and each update refactors its KKT matrix (~65 us).
                self._osqp_stale = True
            self._q[q.ie:] = self._lin_sx * self._cost_scale
            mode = self.cfg.warm_start
            solved = duals = False
            if mode == "lqr" and exact:
                # The feasible LQR rollout is the QP's optimum and its duals follow by
                # substitution (finish_step): OSQP would stop at its first check on this very
                # point (docs/mpc-exact-step.md), so it is not called.
                self.lqr_exact += 1
                z, y = self._z_ws, self._y_ws
                solved = duals = True
            elif (mode == "lqr" and self._as_iter > 0 and lay.n_preview == 0
                  and math.isfinite(cost) and self._z_ws[q.ie] <= 0.0
                  and self._z_ws[q.ie + 1] <= 0.0):
                # The rollout clipped an input and crossed no state bound: the last step's
                # active set (else the rollout's clips), corrected by a few active-set solves,
                # is usually the QP's (docs/mpc-active-set-step.md). A set that passes the
                # QP's KKT check gives its optimum; otherwise OSQP solves the step from the
                # rollout, as before.
                # (the last step's set, from its input-box duals, matches the cached stages)
                if self._yd_prev is None or not active_pattern(
                        self._yd_prev[q.r_u:q.r_xlo], self._fixed):
                    clip_pattern(self._A_xi, self._B_xi, self._K, xi0, u_bar, self.N,
                                 self._su_lo, self._su_hi, sc.su, self._fixed)
                if active_set_solve(
                        self._A_xi, self._B_xi, self._K, self._K0, self._P_xi, self._qe,
                        self._r, xi0, e0, u_bar, self.N, sc.sx, sc.su,
                        self._phi[q.phi_sv:q.phi_sv + 2], self._su_lo, self._su_hi, sx_lo[0],
                        sx_hi[0], self._Px, q.P_indices, q.P_indptr, self._Ax, q.A_indices,
                        q.A_indptr, self._q, self._l, q.ix, q.iu, q.iv, q.ie, q.r_dyn,
                        q.r_u, self._as_iter, self._fixed, self._as_valid,
                        self._as_fixed, self._as_V, self._as_v, self._as_L, self._as_l,
                        self._z_as, self._y_as) > 0:
                    self.active_set += 1
                    z, y = self._z_as, self._y_as
                    solved = True
                self._as_valid = True   # its stages hold this step's model and bounds
            if solved:
                status_val, status, iters, osqp_s = _SOLVED, "solved", 0, 0.0
            else:
                if self._osqp_stale:
                    self._solver.update_mat(self._Px, self._Ax)
                    self._osqp_stale = False
                self._solver.update_vec(self._q, self._l, self._u)
                if mode == "lqr":
                    if self._yd_prev is None:
                        self._solver.warm_start(self._z_ws, self._zeros_m)
                    else:   # the bounds active last step are likely active now: their duals
                        self._solver.warm_start(self._z_ws, self._yd_prev[q.shift_y]
                                                * (self._cost_scale / self._c_solved))
                elif mode == "shift" and self._z_prev is not None:
                    self._solver.warm_start(self._z_prev[q.shift_z], self._yd_prev[q.shift_y])
                elif mode == "none":
                    self._solver.warm_start(self._zeros_n, self._zeros_m)
                z, y, status_val, status, iters, osqp_s = self._solver.solve()
        except (ValueError, RuntimeError, osqp.OSQPException) as exc:
            # e.g. a KKT matrix OSQP cannot factorise: the engine still gets a safe input.
            return self._fallback(t0, u_bar, f"solver error: {exc}", -1, 0, refreshed, x_k,
                                  u_ff_k, df0)
        ok = status_val == _SOLVED or (self.cfg.accept_inaccurate
                                       and status_val == _SOLVED_INACCURATE)
        if ok:
            # The kept solution goes to the buffer the last step's is not in (its duals are
            # the next warm start); the QP enforces the bounds to its tolerance, the clip of
            # u_k makes them exact.
            z_out = self._z_buf[1] if self._z_prev is self._z_buf[0] else self._z_buf[0]
            y_out = self._y_buf[1] if self._yd_prev is self._y_buf[0] else self._y_buf[0]
            u_k = np.empty(2)
            ok, n_u, n_x = finish_step(
                duals, z, y, z_out, y_out, self._Px, q.P_indices, q.P_indptr, self._Ax,
                q.A_indices, q.A_indptr, self._q, q.ix, q.iu, q.iv, q.ie, q.r_dyn, q.r_def,
                self.N, sc.su, sc.sx, u_bar, self._su_lo, self._su_hi, sx_lo, sx_hi,
                self.cfg.active_tol, self._plan_new, self._eps,
                self._lo, self._hi, u_k, self._du_hist, self._df_hist, df0, self._kalman,
                self._eta, self._P_eta, self._phi, lay.na, self._reg_q, self._reg_l, self._q_w)
        if not ok:
            return self._fallback(t0, u_bar, status, status_val, iters, refreshed, x_k, u_ff_k,
                                  df0, osqp_s)
        self._plan, self._plan_new = self._plan_new, self._plan
        self._plan_age = 0
        self._z_prev = z_out
        self._yd_prev = y_out
        if lay.n_preview > 0:
            self._r_pv_solved[:] = self._r_st[1:]
            self._r_solved = self._r_pv_solved
        else:
            self._r_solved = r_k
        self._c_solved = self._cost_scale
        self._u_prev = u_k   # finish_step shifted the registers and predicted eta
        self._uff_prev = u_ff_k
        self._x_prev = x_k
        dt = (time.perf_counter() - t0) * 1e3
        return u_k.copy(), StepDiagnostics(dt, iters, status, status_val, True, self._eps.copy(),
                                           n_u, n_x, False, refreshed, osqp_s * 1e3)

    def _authority_box(self, u_ff_k: np.ndarray) -> None:
        """This step's input box: u_ff +- authority inside the hard bounds, over the horizon
        (the feed-forward of the step is held, as in the prediction)."""
        np.minimum(np.maximum(u_ff_k - self._auth, self._u_min), self._u_max, out=self._lo)
        np.maximum(np.minimum(u_ff_k + self._auth, self._u_max), self._u_min, out=self._hi)
        su = self.scaling.su
        self._as_valid = False   # the active-set stages hold another box
        self._su_lo[:] = self._lo / su
        self._su_hi[:] = self._hi / su
        q = self.qp
        self._l[q.r_u:q.r_xlo] = np.tile(self._su_lo, self.N)
        self._u[q.r_u:q.r_xlo] = np.tile(self._su_hi, self.N)

    def _fallback(self, t0, u_bar, status, status_val, iters, refreshed, x_k, u_ff_k, df0,
                  osqp_s=0.0):
        """Apply the shifted previous plan (a hold once it is used up); never NaN, in bounds."""
        self.failures += 1
        self._plan_age += 1
        du = self._plan[self._plan_age] if self._plan_age < self.N else np.zeros(2)
        u_k = u_bar + du
        if not np.isfinite(u_k).all():
            u_k = self._u_prev.copy()
        u_k = np.minimum(np.maximum(u_k, self._lo), self._hi)
        # The solver's iterate is not a solution: the next warm start uses the last solution.
        self._remember(u_k, u_bar, u_ff_k, df0, x_k)
        dt = (time.perf_counter() - t0) * 1e3
        return u_k.copy(), StepDiagnostics(dt, int(iters), str(status), int(status_val), False,
                                           np.zeros(2), 0, 0, True, refreshed, osqp_s * 1e3)

    # -- the linear controller (stability certificate) ------------------------------------
    def linear_feedback(self, speed_rpm: float, fuel_mm3: float):
        """The unconstrained controller at a frozen point as a linear system (Ac, Bc, Cc, Dc).

        Deviation variables around the point (reference, feed-forward and fuel held): the
        controller state c = [eta_{k|k-1} (kalman) or the past measurement(s) (difference),
        the move registers du_{q, k-1..k-L_q}, u_{k-1} (2)], c_{k+1} = Ac c_k + Bc y_k,
        u_k = Cc c_k + Dc y_k with y = (p_im [bar], x_egr [-]) and u = (EGR, VGT) [%]. The
        Kalman filter enters with its stationary gain; the QP's unconstrained move is -K xi_0.
        """
        lay = self.layout
        scratch = RateBasedMPC.__new__(RateBasedMPC)
        scratch.__dict__.update({k: (v.copy() if isinstance(v, np.ndarray) else v)
                                 for k, v in self.__dict__.items()})
        if scratch._refresh(float(speed_rpm), float(fuel_mm3)) < 0:
            raise InputError(self.lpv.name or "LPV model", "DARE",
                             f"a stabilisable model at {speed_rpm} rpm, {fuel_mm3} mm3")
        theta, K = scratch._phi[:lay.n_theta].copy(), scratch._K.copy()
        kalman = self.cfg.estimator.kind == "kalman"
        if kalman:
            from airpath.mpc.estimator import steady_state_gain

            L_kf = steady_state_gain(theta, lay.na, self.cfg.estimator)
        n_eta = self._n_eta
        n_reg = sum(lay.L)
        n_c = n_eta + n_reg + 2
        F = np.empty((n_eta, n_eta))
        transition(theta, lay.na, F)
        Lmax = max(lay.L) + 1

        def step(c, y):
            eta_p, regs, u_prev = c[:n_eta], c[n_eta:n_eta + n_reg], c[n_eta + n_reg:]
            if kalman:
                eta = eta_p + L_kf @ (y - eta_p[:2])
            else:   # c holds y_{k-1} (and the older differences)
                eta = np.concatenate([y, y - eta_p[:2], eta_p[2:-2]])
            xi = np.zeros(lay.n_xi)
            xi[:2 * lay.na] = eta[2:]
            hist = np.zeros((2, Lmax))
            o = 0
            for qq in range(2):
                L = lay.L[qq]
                xi[lay.i_du[qq]:lay.i_du[qq] + L] = regs[o:o + L]
                hist[qq, 1:L + 1] = regs[o:o + L]
                o += L
            xi[lay.i_e:] = eta[:2]
            du = -K @ xi
            u = u_prev + du
            hist[:, 0] = du
            new_regs = np.concatenate([hist[qq, :lay.L[qq]] for qq in range(2)])
            if kalman:
                g = np.empty(2)
                input_term(theta, lay.na, self._reg_q, self._reg_l, hist,
                           np.zeros(lay.L_f + 2), g)
                eta_n = F @ eta
                eta_n[:2] += g
                eta_n[2:4] += g
            else:
                eta_n = np.concatenate([y, eta[2:]])
            return np.concatenate([eta_n, new_regs, u]), u

        cols = [step(e, np.zeros(2)) for e in np.eye(n_c)]
        Ac = np.column_stack([c for c, _ in cols])
        Cc = np.column_stack([u for _, u in cols])
        cols = [step(np.zeros(n_c), e) for e in np.eye(2)]
        Bc = np.column_stack([c for c, _ in cols])
        Dc = np.column_stack([u for _, u in cols])
        return Ac, Bc, Cc, Dc


def _vec2(v, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (2,) or not np.isfinite(a).all():
        raise InputError("RateBasedMPC.reset", name, "2 finite numbers", v)
    return a.copy()
