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
from airpath.mpc.config import MPCConfig, MPCWeights
from airpath.mpc.kernels import fill_vectors, interp_model, read_solution, refresh_values
from airpath.mpc.model import MODEL_STRUCTURE
from airpath.mpc.qp import SparseQPStructure, default_scaling

_SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)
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


class _Solver:
    """The OSQP calls of the hot path.

    osqp.OSQP.solve() copies every info field into a fresh namespace and update() re-clips the
    bounds and refreshes a derivative cache on each call, together ~25 us per step; the
    compiled extension object underneath takes the same arrays directly. Used when present
    (osqp 1.x); otherwise the public API.
    """

    def __init__(self, prob: osqp.OSQP):
        self.prob = prob
        ext = getattr(prob, "_solver", None)
        needed = ("update_data_vec", "update_data_mat", "solve", "warm_start", "info", "solution")
        self.raw = ext if ext is not None and all(hasattr(ext, a) for a in needed) else None

    def update_vec(self, q, l, u):
        if self.raw is not None:
            self.raw.update_data_vec(q=q, l=l, u=u)
        else:
            self.prob.update(q=q, l=l, u=u)

    def update_mat(self, Px, Ax):
        if self.raw is not None:
            self.raw.update_data_mat(P_x=Px, P_i=None, A_x=Ax, A_i=None)
        else:
            self.prob.update(Px=Px, Ax=Ax)

    def warm_start(self, x, y):
        self.prob.warm_start(x=x, y=y)

    def solve(self):
        """(x, y, status_val, status, iterations, solve_time_s)."""
        if self.raw is not None:
            self.raw.solve()
            info = self.raw.info
            sol = self.raw.solution
            return sol.x, sol.y, int(info.status_val), info.status, int(info.iter), \
                info.solve_time
        res = self.prob.solve(raise_error=False)
        i = res.info
        return res.x, res.y, int(i.status_val), i.status, int(i.iter), i.solve_time


class RateBasedMPC:
    """The study's rate-based MPC on an LPV model.

    lpv: airpath.lpv.LPVModel with 2 inputs (Models A, B) or 3 (Model C; the fuel column of B
    is dropped because fuel is fixed over the horizon). The controller keeps x_{k-1}, u_{k-1}
    and u_ff_{k-1}; call reset() before the first step.

    Counters since reset(): failures (fallback events), steps, refreshes (model and terminal
    cost recomputed), dare_failures; setups counts OSQP setups (always 1). cfg.dt_s must be the
    LPV model's sample time (the model is used as identified, not resampled).
    """

    def __init__(self, lpv: LPVModel, cfg: MPCConfig, weights: MPCWeights):
        if lpv.n_inputs not in (2, 3):
            raise InputError(lpv.name or "LPV model", "B", "2 or 3 inputs", lpv.n_inputs)
        if lpv.structure.name != MODEL_STRUCTURE:
            raise InputError(lpv.name or "LPV model", "structure",
                             f"the {MODEL_STRUCTURE!r} structure this QP is written for",
                             lpv.structure.spec)
        if not isinstance(cfg, MPCConfig):
            raise InputError("RateBasedMPC", "cfg", "an MPCConfig", type(cfg).__name__)
        self.lpv = lpv
        self.cfg = cfg
        self.N = cfg.horizon
        ns, nf = lpv.A.shape[:2]
        self._table = np.ascontiguousarray(np.concatenate(
            [lpv.A.reshape(ns, nf, 4), lpv.B[..., :2].reshape(ns, nf, 4)], axis=2))
        self._sgrid = np.ascontiguousarray(lpv.speed_grid_rpm, dtype=float)
        self._fgrid = np.ascontiguousarray(lpv.fuel_grid_mm3, dtype=float)
        self._cell = np.array([np.mean(np.diff(self._sgrid)), np.mean(np.diff(self._fgrid))])
        self._set_weights(weights)
        self._mu = np.asarray(cfg.slack_weight, dtype=float)
        self._lin = float(cfg.slack_linear_weight)
        self.scaling = default_scaling(cfg.x_min, cfg.x_max, cfg.u_min, cfg.u_max,
                                       self._qe, self._r)
        self.qp = SparseQPStructure(self.N, cfg.x_min, cfg.x_max, cfg.u_min, cfg.u_max,
                                    self.scaling)
        self._u_min = np.asarray(cfg.u_min, float)
        self._u_max = np.asarray(cfg.u_max, float)
        q = self.qp
        self._Ax = np.empty(q.A_map[0].shape[0])
        self._Px = np.empty(q.P_map[0].shape[0])
        self._flat = np.empty(8)
        self._P_inf = np.empty((4, 4))
        self._q = np.zeros(q.n)
        # The extension takes bounds as they are: infinities must be OSQP's own.
        big = float(osqp.constant("OSQP_INFTY"))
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
        self._solver = _Solver(self._prob)
        self.setups = 1   # OSQP setups done by this controller; stays 1 (values change in place)
        self._su_lo = q.l_base[q.r_u:q.r_u + 2].copy()
        self._su_hi = q.u_base[q.r_u:q.r_u + 2].copy()
        self._sx_lo = q.l_base[q.r_xlo:q.r_xlo + 2].copy()
        self._sx_hi = q.u_base[q.r_xhi:q.r_xhi + 2].copy()
        self._plan_new = np.zeros((self.N, 2))
        self._eps = np.zeros(2)
        self._zeros_n = np.zeros(q.n)
        self._zeros_m = np.zeros(q.m)
        self.failures = 0
        self.steps = 0
        self.refreshes = 0
        self.dare_failures = 0
        self._z_prev = None
        self._plan = np.zeros((self.N, 2))
        self._ready = False

    # -- state ------------------------------------------------------------------------------
    def _set_weights(self, w: MPCWeights):
        if not isinstance(w, MPCWeights):
            raise InputError("RateBasedMPC", "weights", "an MPCWeights", type(w).__name__)
        self.weights = w
        self._qe = np.array([w.q_p_im, w.q_x_egr])
        self._r = np.array([w.r_egr, w.r_vgt])

    def reset(self, x0, u0, u_ff0):
        """Start a run: x_{-1} = x0 (2,) [bar, -], u_{-1} = u0 and u_ff_{-1} = u_ff0 (2,) [%].

        Also clears the failure count, the stored plan and the solver's warm start.
        """
        self._x_prev = _vec2(x0, "x0")
        self._u_prev = _vec2(u0, "u0")
        self._uff_prev = _vec2(u_ff0, "u_ff0")
        self._plan = np.zeros((self.N, 2))   # planned du_j of the last accepted solution
        self._plan_age = 0
        self._z_prev = None
        self._y_prev = None
        self._rho_applied = None
        self.failures = 0
        self.steps = 0
        self.refreshes = 0
        self._ready = True

    def update_osqp_settings(self, **settings):
        """Change OSQP settings that need no new setup (tolerances, max_iter, time_limit, ...)."""
        cfg = self.cfg.with_osqp(**settings)   # validates
        self._prob.update_settings(**settings)
        self.cfg = cfg

    @property
    def last_solution(self) -> dict[str, np.ndarray] | None:
        """The last accepted QP solution in physical units, or None before the first one.

        x (N, 2) predicted x_1..x_N [bar, -], u (N, 2) planned u_0..u_{N-1} [%], du (N, 2) [%],
        eps (2,) slack [bar, -].
        """
        if self._z_prev is None:
            return None
        q, sc = self.qp, self.scaling
        z = self._z_prev
        return {"x": z[q.ix:q.iu].reshape(self.N, 2) * sc.sx,
                "u": z[q.iu:q.ie].reshape(self.N, 2) * sc.su,
                "du": self._plan.copy(),
                "eps": np.maximum(z[q.ie:], 0.0) * sc.sx}

    @property
    def memory(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x_{k-1}, u_{k-1}, u_ff_{k-1}) the next step will use, as copies."""
        return self._x_prev.copy(), self._u_prev.copy(), self._uff_prev.copy()

    @property
    def terminal_cost(self) -> np.ndarray:
        """P_inf (4, 4) on [dx, e] at the last refresh (physical units)."""
        return self._P_inf.copy()

    @property
    def model(self) -> tuple[np.ndarray, np.ndarray]:
        """(A (2, 2), B (2, 2)) used by the QP at the last refresh."""
        return self._flat[:4].reshape(2, 2).copy(), self._flat[4:].reshape(2, 2).copy()

    def model_at(self, speed_rpm: float, fuel_mm3: float) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) the controller would use at rho, fuel column dropped."""
        out = np.empty(8)
        interp_model(self._table, self._sgrid, self._fgrid, float(speed_rpm), float(fuel_mm3),
                     out)
        return out[:4].reshape(2, 2), out[4:].reshape(2, 2)

    def _refresh(self, speed: float, fuel: float) -> int:
        q = self.qp
        return refresh_values(self._table, self._sgrid, self._fgrid, speed, fuel, self._qe,
                              self._r, self._mu, *q.A_map, *q.P_map, self._flat, self._P_inf,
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

    # -- the control step ---------------------------------------------------------------------
    def step(self, x_k, r_k, u_ff_k, speed_rpm, fuel_mm3, weights: MPCWeights | None = None):
        """One control step. Returns (u_k (2,) [%], StepDiagnostics).

        x_k measured state and r_k set-points (2,) [bar, -]; u_ff_k feed-forward (2,) [%];
        rho_k = (speed_rpm, fuel_mm3). weights: switch to these weights from this step on
        (values updated in place, no re-setup). u_k = u_bar_{k-1} + du_0 with
        u_bar_{k-1} = u_{k-1} + u_ff_k - u_ff_{k-1}.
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
        if not (ff_ok and math.isfinite(speed) and math.isfinite(fuel)
                and math.isfinite(x_k[0]) and math.isfinite(x_k[1])
                and math.isfinite(r_k[0]) and math.isfinite(r_k[1])):
            # A bad sample must not stop the engine's controller: fall back, count, carry on.
            return self._fallback(t0, u_bar, "invalid input", 0, 0, False,
                                  x_k if math.isfinite(x_k.sum()) else None,
                                  u_ff_k if ff_ok else None)

        refreshed = False
        if weights is not None and weights != self.weights:
            self._set_weights(weights)
            self._rho_applied = None
        sc = self.scaling
        try:
            if self._needs_refresh(speed, fuel):
                if self._refresh(speed, fuel) >= 0:
                    self._solver.update_mat(self._Px, self._Ax)
                    self._rho_applied = (speed, fuel)
                    self.refreshes += 1
                    refreshed = True
                else:   # keep the last good model and terminal cost
                    self.dare_failures += 1
            fill_vectors(self._flat, self._P_inf, self._qe, self._r, self._lin, sc.sx, sc.su,
                         sc.cost, self.N, x_k, self._x_prev, r_k, u_bar, self._q, self._l,
                         self._u)
            self._solver.update_vec(self._q, self._l, self._u)
            mode = self.cfg.warm_start
            if mode == "shift" and self._z_prev is not None:
                self._solver.warm_start(self._z_prev[self.qp.shift_z],
                                        self._y_prev[self.qp.shift_y])
            elif mode == "none":
                self._solver.warm_start(self._zeros_n, self._zeros_m)
            z, y, status_val, status, iters, osqp_s = self._solver.solve()
        except (ValueError, RuntimeError, osqp.OSQPException) as exc:
            # e.g. a KKT matrix OSQP cannot factorise: the engine still gets a safe input.
            return self._fallback(t0, u_bar, f"solver error: {exc}", -1, 0, refreshed, x_k,
                                  u_ff_k)
        ok = status_val == _SOLVED or (self.cfg.accept_inaccurate
                                       and status_val == _SOLVED_INACCURATE)
        if ok:
            ok, n_u, n_x = read_solution(
                z, self.N, sc.su, sc.sx, u_bar, self._su_lo, self._su_hi, self._sx_lo,
                self._sx_hi, self.cfg.active_tol, self._plan_new, self._eps)
        if not ok:
            return self._fallback(t0, u_bar, status, status_val, iters, refreshed, x_k, u_ff_k,
                                  osqp_s)
        self._plan, self._plan_new = self._plan_new, self._plan
        self._plan_age = 0
        # The QP enforces the bounds to its tolerance; the clip makes them exact.
        u_k = np.minimum(np.maximum(u_bar + self._plan[0], self._u_min), self._u_max)
        self._z_prev = z
        self._y_prev = y
        self._x_prev = x_k
        self._u_prev = u_k
        self._uff_prev = u_ff_k
        dt = (time.perf_counter() - t0) * 1e3
        return u_k.copy(), StepDiagnostics(dt, iters, status, status_val, True, self._eps.copy(),
                                           n_u, n_x, False, refreshed, osqp_s * 1e3)

    def _fallback(self, t0, u_bar, status, status_val, iters, refreshed, x_k, u_ff_k,
                  osqp_s=0.0):
        """Apply the shifted previous plan (a hold once it is used up); never NaN, in bounds."""
        self.failures += 1
        self._plan_age += 1
        du = self._plan[self._plan_age] if self._plan_age < self.N else np.zeros(2)
        u_k = u_bar + du
        if not np.isfinite(u_k).all():
            u_k = self._u_prev.copy()
        u_k = np.minimum(np.maximum(u_k, self._u_min), self._u_max)
        # The solver's iterate is not a solution: the next warm start uses the last solution.
        self._u_prev = u_k
        if x_k is not None:
            self._x_prev = x_k
        if u_ff_k is not None:
            self._uff_prev = u_ff_k
        dt = (time.perf_counter() - t0) * 1e3
        return u_k.copy(), StepDiagnostics(dt, int(iters), str(status), int(status_val), False,
                                           np.zeros(2), 0, 0, True, refreshed, osqp_s * 1e3)


def _vec2(v, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (2,) or not np.isfinite(a).all():
        raise InputError("RateBasedMPC.reset", name, "2 finite numbers", v)
    return a.copy()
