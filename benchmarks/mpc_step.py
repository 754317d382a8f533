"""Benchmark of the rate-based LPV MPC step (airpath.mpc.RateBasedMPC).

    python benchmarks/mpc_step.py [--lpv PATH.parquet] [--steps 3000] [--refresh-tol 0.1]

Closed loop over a simulated trajectory: rho = (speed, fuel) ramps and steps across the grid,
set-points step around the model's steady state, a linear LPV plant whose gains differ from the
model (B 20 % larger, A diagonal 2 % slower) and a steady-state-inverse feed-forward. The timed
step is the whole controller step (LPV interpolation, terminal DARE, QP update and solve).

In the same run, the very same QPs are solved by
- the baseline "osqp_setup_each_step": the same scaled QP and settings, but the model by
  LPVModel.at, the DARE by scipy, the matrices assembled as scipy CSC and a new OSQP problem set
  up and solved cold each step (replayed after the closed loop, or with --interleave right after
  each controller step);
- a naive build in physical units (scipy.sparse blocks, OSQP's own scaling and default
  settings, new setup each step), on the first --naive-steps steps;
- a condensed formulation (decision variables du, eps; dense P and A) set up once and updated
  in place, on the first --condensed-steps steps.
A second closed loop with model_refresh_tol > 0 measures the refresh shortcut and its effect on
tracking, and a closed loop with tight OSQP tolerances measures the effect of the real-time
tolerances. The last line printed is JSON.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import sys
import time

import numpy as np
import osqp
import scipy.linalg
import scipy.sparse as sp

from airpath.lpv import LPVModel
from airpath.mpc import (
    MODEL_STRUCTURE,
    MPCConfig,
    MPCWeights,
    RateBasedMPC,
    terminal_cost_reference,
)
from airpath.mpc.model import augmented_model, extended_weights
from airpath.mpc.synthetic import synthetic_lpv

X_MIN = (0.9, 0.0)
X_MAX = (3.4, 0.45)
U_MIN = (0.0, 0.0)
U_MAX = (100.0, 100.0)
WEIGHTS_LOW = MPCWeights(q_p_im=1.0, q_x_egr=10.0, r_egr=1e-4, r_vgt=1e-4)
WEIGHTS_HIGH = MPCWeights(q_p_im=2.0, q_x_egr=10.0, r_egr=2e-4, r_vgt=1e-4)
SPEED_SWITCH_RPM = 2000.0   # weight region boundary (the study tunes weights per region)


# -- scenario --------------------------------------------------------------------------------
def scenario(lpv: LPVModel, steps: int, seed: int):
    """speed (T,), fuel (T,) [rpm, mm^3] and set-point offsets (T, 2) [bar, -]."""
    rng = np.random.default_rng(seed)
    s_lo, s_hi = lpv.speed_grid_rpm[[0, -1]]
    f_lo, f_hi = lpv.fuel_grid_mm3[[0, -1]]
    speed = np.empty(steps)
    fuel = np.empty(steps)
    k = 0
    s_now = s_lo + 0.3 * (s_hi - s_lo)
    f_now = f_lo + 0.3 * (f_hi - f_lo)
    while k < steps:
        n = int(rng.integers(50, 200))               # 1 to 4 s segments
        s_new = rng.uniform(s_lo, s_hi)
        f_new = rng.uniform(f_lo, f_hi)
        kind = rng.integers(3)
        if kind == 0:                                # ramp
            seg_s = np.linspace(s_now, s_new, n)
            seg_f = np.linspace(f_now, f_new, n)
        elif kind == 1:                              # step then hold
            seg_s = np.full(n, s_new)
            seg_f = np.full(n, f_new)
        else:                                        # hold with a fuel ramp (tip-in/out)
            seg_s = np.full(n, s_now)
            seg_f = np.linspace(f_now, f_new, n)
            s_new = s_now
        m = min(n, steps - k)
        speed[k:k + m] = seg_s[:m]
        fuel[k:k + m] = seg_f[:m]
        s_now, f_now = s_new, f_new
        k += m
    offsets = np.zeros((steps, 2))
    k = 0
    while k < steps:
        n = int(rng.integers(75, 150))
        offsets[k:k + n] = [rng.uniform(-0.15, 0.15), rng.uniform(-0.03, 0.03)]
        k += n
    return speed, fuel, offsets


class Plant:
    """x_{k+1} = x_ss + A_p (x_k - x_ss) + B_p (u_k - u_ss) at rho_k, with model mismatch."""

    def __init__(self, lpv: LPVModel):
        self.lpv = lpv

    def step(self, x, u, speed, fuel):
        loc = self.lpv.at(speed, fuel)
        A_p = loc.A.copy()
        A_p[np.diag_indices(2)] = 1.0 - 0.98 * (1.0 - np.diag(loc.A))
        B_p = 1.2 * loc.B
        u_full = np.concatenate([u, [fuel]])[: loc.B.shape[1]]
        return loc.x_ss + A_p @ (x - loc.x_ss) + B_p @ (u_full - loc.u_ss)


def feed_forward(lpv: LPVModel, r, speed, fuel):
    """Steady-state inverse of the model at rho (the study's look-up table), clipped."""
    loc = lpv.at(speed, fuel)
    G = np.linalg.solve(np.eye(2) - loc.A, loc.B[:, :2])
    du = np.linalg.lstsq(G, r - loc.x_ss, rcond=1e-6)[0]
    return np.clip(loc.u_ss[:2] + du, U_MIN, U_MAX)


def setpoint(lpv: LPVModel, offset, speed, fuel):
    r = lpv.at(speed, fuel).x_ss + offset
    return np.clip(r, np.add(X_MIN, [0.05, 0.02]), np.subtract(X_MAX, [0.05, 0.02]))


def weights_at(speed):
    return WEIGHTS_HIGH if speed >= SPEED_SWITCH_RPM else WEIGHTS_LOW


# -- closed loop -----------------------------------------------------------------------------
def closed_loop(lpv, cfg, speed, fuel, offsets, record=False, baseline=False):
    """Run the controller on the plant. Returns a dict of per-step arrays.

    record: keep each step's QP data; baseline: also solve each step's QP with Baseline right
    after the controller step, so both see the same machine load.
    """
    T = speed.size
    mpc = RateBasedMPC(lpv, cfg, weights_at(speed[0]))
    plant = Plant(lpv)
    x = lpv.at(speed[0], fuel[0]).x_ss.copy()
    r = setpoint(lpv, offsets[0], speed[0], fuel[0])
    u = feed_forward(lpv, r, speed[0], fuel[0])
    mpc.reset(x, u, u)
    # Compile and warm caches before timing.
    for _ in range(3):
        mpc.step(x, r, u, speed[0], fuel[0])
    mpc.reset(x, u, u)
    out = {k: np.zeros(T) for k in ("t_ms", "iters", "refreshed", "fallback")}
    out.update(x=np.zeros((T, 2)), r=np.zeros((T, 2)), u=np.zeros((T, 2)))
    qp_data = []
    base = None
    if baseline:
        base = Baseline(lpv, cfg, weights_at(speed[0]))
        out.update(base_ms=np.zeros(T), base_u=np.zeros((T, 2)), base_ok=np.zeros(T, bool))
    gc.collect()
    for k in range(T):
        r = setpoint(lpv, offsets[k], speed[k], fuel[k])
        uff = feed_forward(lpv, r, speed[k], fuel[k])
        w = weights_at(speed[k])
        if record or base is not None:
            x_prev, u_prev, uff_prev = mpc.memory
            data = (x.copy(), x_prev, r.copy(), u_prev + uff - uff_prev, speed[k], fuel[k], w)
            qp_data.append(data)
        t = time.perf_counter_ns()
        u, d = mpc.step(x, r, uff, speed[k], fuel[k], weights=w)
        out["t_ms"][k] = (time.perf_counter_ns() - t) * 1e-6
        out["iters"][k] = d.iterations
        out["refreshed"][k] = d.model_refreshed
        out["fallback"][k] = d.fallback
        out["x"][k], out["r"][k], out["u"][k] = x, r, u
        if base is not None:
            out["base_ms"][k], out["base_u"][k], out["base_ok"][k] = base.step(data)
        x = plant.step(x, u, speed[k], fuel[k])
    out["failures"] = mpc.failures
    out["qp_data"] = qp_data
    return out


def tracking(run, skip=0):
    """RMS tracking error per state over the run (p_im [bar], x_egr [-])."""
    e = run["x"][skip:] - run["r"][skip:]
    return np.sqrt(np.mean(e**2, axis=0))


def stats(t_ms):
    return dict(median_ms=float(np.median(t_ms)), p99_ms=float(np.percentile(t_ms, 99)),
                max_ms=float(np.max(t_ms)))


# -- baselines: new OSQP problem every step -----------------------------------------------------
def baseline_qp(lpv, cfg, data):
    """The same QP, built the straightforward way (physical units, scipy.sparse blocks)."""
    x_k, x_prev, r, u_bar, speed, fuel, w = data
    N = cfg.horizon
    loc = lpv.at(speed, fuel)
    A, B = loc.A, loc.B[:, :2]
    Q, R = w.Q_e, w.R
    Pinf = terminal_cost_reference(A, B, Q, R)
    I2, I_N = sp.eye(2), sp.eye(N)
    # Dynamics: x_{j+1} - (I + A) x_j + A x_{j-1} - B u_j + B u_{j-1} = 0
    S1 = sp.eye(N, k=-1)
    S2 = sp.eye(N, k=-2)
    Ax_ = sp.kron(I_N, I2) - sp.kron(S1, I2 + A) + sp.kron(S2, A)
    Au_ = -sp.kron(I_N, B) + sp.kron(S1, B)
    Aeq = sp.hstack([Ax_, Au_, sp.csc_matrix((2 * N, 2))])
    beq = np.zeros(2 * N)
    beq[:2] = x_k + A @ (x_k - x_prev) - B @ u_bar
    beq[2:4] = -A @ x_k
    Aineq_u = sp.hstack([sp.csc_matrix((2 * N, 2 * N)), sp.eye(2 * N), sp.csc_matrix((2 * N, 2))])
    ones = sp.csc_matrix(np.tile(np.eye(2), (N, 1)))
    Alo = sp.hstack([sp.eye(2 * N), sp.csc_matrix((2 * N, 2 * N)), ones])
    Ahi = sp.hstack([sp.eye(2 * N), sp.csc_matrix((2 * N, 2 * N)), -ones])
    Aeps = sp.hstack([sp.csc_matrix((2, 4 * N)), sp.eye(2)])
    Acon = sp.vstack([Aeq, Aineq_u, Alo, Ahi, Aeps], format="csc")
    inf = np.inf
    lo = np.concatenate([beq, np.tile(U_MIN, N), np.tile(cfg.x_min, N), np.full(2 * N, -inf),
                         np.zeros(2)])
    hi = np.concatenate([beq, np.tile(U_MAX, N), np.full(2 * N, inf), np.tile(cfg.x_max, N),
                         np.full(2, inf)])
    # Cost (OSQP form): error on x_1..x_{N-1}, terminal on [x_N - x_{N-1}; x_N - r], du.
    T = np.block([[-np.eye(2), np.eye(2)], [np.zeros((2, 2)), np.eye(2)]])
    Wx = sp.kron(sp.diags(np.r_[np.ones(N - 1), 0.0]), Q).tolil()
    Wx[2 * N - 4:, 2 * N - 4:] += T.T @ Pinf @ T
    D = sp.eye(N) - sp.eye(N, k=-1)
    Wu = sp.kron(D.T @ D, R)
    mu = np.asarray(cfg.slack_weight)
    P = 2 * sp.block_diag([Wx.tocsc(), Wu, sp.diags(mu)], format="csc")
    qx = np.tile(-Q @ r, N)
    qx[-2:] = 0.0
    qx[2 * N - 4:] += -(T.T @ Pinf @ np.r_[0.0, 0.0, r])
    qu = np.zeros(2 * N)
    qu[:2] = -R @ u_bar
    q = 2 * np.concatenate([qx, qu, np.full(2, 0.5 * cfg.slack_linear_weight)])
    return sp.triu(P, format="csc"), q, Acon, lo, hi


class Baseline:
    """The controller's own scaled QP, but re-created each step: lpv.at, scipy's DARE, the
    matrices assembled as scipy CSC, a new OSQP problem set up and solved cold (the
    controller's settings unless given)."""

    def __init__(self, lpv, cfg, w0, settings=None):
        from airpath.mpc.qp import SparseQPStructure, default_scaling

        self.lpv, self.cfg = lpv, cfg
        self.settings = settings or cfg.osqp_settings
        self.big = float(osqp.constant("OSQP_INFTY"))
        # Pattern and scaling are fixed by the first weights, as in the controller; building
        # the pattern is not part of the timed work.
        self.sc = default_scaling(cfg.x_min, cfg.x_max, cfg.u_min, cfg.u_max,
                                  [w0.q_p_im, w0.q_x_egr], [w0.r_egr, w0.r_vgt])
        self.S = SparseQPStructure(cfg.horizon, cfg.x_min, cfg.x_max, cfg.u_min, cfg.u_max,
                                   self.sc)

    def step(self, data):
        """(milliseconds, u_0 (2,), solved) for one recorded QP."""
        from airpath.mpc.kernels import fill_vectors

        x_k, x_prev, r, u_bar, speed, fuel, w = data
        cfg, S, sc = self.cfg, self.S, self.sc
        t = time.perf_counter_ns()
        loc = self.lpv.at(speed, fuel)
        A, B = loc.A, np.ascontiguousarray(loc.B[:, :2])
        qe, rr = np.array([w.q_p_im, w.q_x_egr]), np.array([w.r_egr, w.r_vgt])
        Pinf = terminal_cost_reference(A, B, w.Q_e, w.R)
        P, Acon = S.matrices(A, B, qe, rr, cfg.slack_weight, Pinf)
        q = np.zeros(S.n)
        lo = np.maximum(S.l_base, -self.big)
        hi = np.minimum(S.u_base, self.big)
        fill_vectors(np.r_[A.ravel(), B.ravel()], Pinf, qe, rr, cfg.slack_linear_weight, sc.sx,
                     sc.su, sc.cost, cfg.horizon, x_k, x_prev, r, u_bar, q, lo, hi)
        prob = osqp.OSQP()
        prob.setup(P, q, Acon, lo, hi, **self.settings)
        res = prob.solve(raise_error=False)
        t_ms = (time.perf_counter_ns() - t) * 1e-6
        u0 = np.clip(res.x[S.iu:S.iu + 2] * sc.su, U_MIN, U_MAX)
        return t_ms, u0, res.info.status_val == osqp.SolverStatus.OSQP_SOLVED


def run_baseline(lpv, cfg, qp_data, settings=None):
    """Baseline.step over recorded QPs: (milliseconds (n,), u_0 (n, 2), failures)."""
    b = Baseline(lpv, cfg, qp_data[0][6], settings)
    out = [b.step(d) for d in qp_data]
    return (np.array([o[0] for o in out]), np.array([o[1] for o in out]),
            sum(not o[2] for o in out))


def run_naive(lpv, cfg, qp_data):
    """Physical units, OSQP's own scaling and defaults (tolerances as the controller)."""
    s = cfg.osqp_settings
    settings = dict(eps_abs=s["eps_abs"], eps_rel=s["eps_rel"], polishing=False, verbose=False)
    t_ms, u0, fails = [], [], 0
    for data in qp_data:
        t = time.perf_counter_ns()
        P, q, Acon, lo, hi = baseline_qp(lpv, cfg, data)
        prob = osqp.OSQP()
        prob.setup(P, q, Acon, lo, hi, **settings)
        res = prob.solve(raise_error=False)
        t_ms.append((time.perf_counter_ns() - t) * 1e-6)
        N = cfg.horizon
        fails += res.info.status_val != osqp.SolverStatus.OSQP_SOLVED
        u0.append(np.clip(res.x[2 * N:2 * N + 2], U_MIN, U_MAX))
    return np.array(t_ms), np.array(u0), fails


# -- condensed formulation ---------------------------------------------------------------------
class Condensed:
    """Decision variables (du_0..du_{N-1}, eps), scaled; OSQP set up once, updated in place."""

    def __init__(self, lpv, cfg):
        self.lpv, self.cfg, self.N = lpv, cfg, cfg.horizon
        N = self.N
        self.sx = np.subtract(cfg.x_max, cfg.x_min)
        self.su = np.subtract(cfg.u_max, cfg.u_min)
        self.dcol = np.r_[np.tile(self.su, N), self.sx]
        # Lower-triangular cumulative sum for u_j = u_bar + sum_{i<=j} du_i
        self.Lu = np.kron(np.tril(np.ones((N, N))), np.eye(2))
        n = 2 * N + 2
        self.n = n
        self.m = 2 * N + 4 * N + 2
        self.prob = None
        self.iu = np.triu_indices(n)

    def build(self, data):
        x_k, x_prev, r, u_bar, speed, fuel, w = data
        N, cfg = self.N, self.cfg
        loc = self.lpv.at(speed, fuel)
        A, B = loc.A, loc.B[:, :2]
        A_ext, B_ext = augmented_model(A, B)
        Q_ext, R_ext = extended_weights(w.Q_e, w.R)
        Pinf = terminal_cost_reference(A, B, w.Q_e, w.R)
        P_N = np.zeros((8, 8))
        P_N[:4, :4] = Pinf
        # Impulse responses A_ext^i B_ext and powers A_ext^j (j = 0..N)
        pw = [np.eye(8)]
        for _ in range(N):
            pw.append(A_ext @ pw[-1])
        imp = [p @ B_ext for p in pw[:N]]
        Gam = np.zeros((N * 8, N * 2))   # rows: x_ext_1..x_ext_N
        for j in range(1, N + 1):
            for i in range(j):
                Gam[(j - 1) * 8:j * 8, 2 * i:2 * i + 2] = imp[j - 1 - i]
        Phi = np.vstack(pw[1:])
        x0 = np.r_[x_k - x_prev, x_k - r, x_prev, u_bar]
        Qbar = scipy.linalg.block_diag(*([Q_ext] * (N - 1) + [P_N]))
        H = Gam.T @ Qbar @ Gam + np.kron(np.eye(N), R_ext)
        f = Gam.T @ Qbar @ (Phi @ x0)
        mu = np.asarray(cfg.slack_weight)
        n = self.n
        Pd = np.zeros((n, n))
        Pd[:2 * N, :2 * N] = 2 * H
        Pd[2 * N:, 2 * N:] = 2 * np.diag(mu)
        q = np.r_[2 * f, np.full(2, cfg.slack_linear_weight)]
        # states x_j (j = 1..N) = rows 4:6 + rows 0:2 of x_ext_j ... x_j = x_{j-1} + dx_j
        sel = np.zeros((2, 8))
        sel[:, 0:2] = np.eye(2)
        sel[:, 4:6] = np.eye(2)
        Sx = np.kron(np.eye(N), sel)
        Gx = Sx @ Gam
        x_free = Sx @ (Phi @ x0)
        ones = np.tile(np.eye(2), (N, 1))
        Ad = np.zeros((self.m, n))
        Ad[:2 * N, :2 * N] = self.Lu
        Ad[2 * N:4 * N, :2 * N] = Gx
        Ad[2 * N:4 * N, 2 * N:] = ones
        Ad[4 * N:6 * N, :2 * N] = Gx
        Ad[4 * N:6 * N, 2 * N:] = -ones
        Ad[6 * N:, 2 * N:] = np.eye(2)
        ub_rep = np.tile(u_bar, N)
        lo = np.r_[np.tile(U_MIN, N) - ub_rep, np.tile(cfg.x_min, N) - x_free,
                   np.full(2 * N, -np.inf), np.zeros(2)]
        hi = np.r_[np.tile(U_MAX, N) - ub_rep, np.full(2 * N, np.inf),
                   np.tile(cfg.x_max, N) - x_free, np.full(2, np.inf)]
        # scaling: variables by ranges, state rows by state ranges, u rows by input ranges
        rs = np.r_[np.tile(1 / self.su, N), np.tile(1 / self.sx, 2 * N), 1 / self.sx]
        D = self.dcol
        c = 1.0 / np.max(np.abs(np.diag(Pd)) * D**2)
        Pd = c * (D[:, None] * Pd * D[None, :])
        q = c * D * q
        Ad = rs[:, None] * Ad * D[None, :]
        lo, hi = rs * lo, rs * hi
        return Pd, q, Ad, lo, hi

    def step(self, data):
        """(u_0, status, milliseconds of the OSQP update and solve alone)."""
        Pd, q, Ad, lo, hi = self.build(data)
        lo = np.maximum(lo, -1e30)
        hi = np.minimum(hi, 1e30)
        Pu = Pd[self.iu[0], self.iu[1]]
        if self.prob is None:
            self.P_csc = sp.csc_matrix(np.triu(np.ones((self.n, self.n))))
            tri = np.kron(np.tril(np.ones((self.N, self.N))), np.ones((2, 2)))
            self.A_mask = np.vstack([tri, tri, tri, np.zeros((2, 2 * self.N))]) > 0
            self.A_mask = np.hstack([self.A_mask, np.ones((self.m, 2), bool)])
            self.A_csc = sp.csc_matrix(self.A_mask.astype(float))
            self.P_order = np.lexsort((self.iu[0], self.iu[1]))
            rows, cols = np.nonzero(self.A_mask.T)   # column-major order
            self.A_rows, self.A_cols = cols, rows
            P = sp.csc_matrix((Pu[self.P_order], self.P_csc.indices, self.P_csc.indptr),
                              shape=(self.n, self.n))
            Acon = sp.csc_matrix((Ad[self.A_rows, self.A_cols], self.A_csc.indices,
                                  self.A_csc.indptr), shape=(self.m, self.n))
            self.prob = osqp.OSQP()
            self.prob.setup(P, q, Acon, lo, hi, **self.cfg.osqp_settings)
        Px, Ax = Pu[self.P_order], Ad[self.A_rows, self.A_cols]
        t = time.perf_counter_ns()
        self.prob.update(Px=Px, Ax=Ax, q=q, l=lo, u=hi)
        res = self.prob.solve(raise_error=False)
        t_solve = (time.perf_counter_ns() - t) * 1e-6
        du0 = res.x[:2] * self.su
        return data[3] + du0, res.info.status_val, t_solve


def run_condensed(lpv, cfg, qp_data):
    c = Condensed(lpv, cfg)
    c.step(qp_data[0])   # setup outside the timing
    t_ms, t_solve, u0, fails = [], [], [], 0
    for data in qp_data:
        t = time.perf_counter_ns()
        u, status, ts = c.step(data)
        t_ms.append((time.perf_counter_ns() - t) * 1e-6)
        t_solve.append(ts)
        fails += status != osqp.SolverStatus.OSQP_SOLVED
        u0.append(np.clip(u, U_MIN, U_MAX))
    return np.array(t_ms), np.array(t_solve), np.array(u0), fails


# -- main --------------------------------------------------------------------------------------
def parse_osqp(items):
    out = {}
    for it in items or []:
        k, v = it.split("=", 1)
        out[k] = json.loads(v.lower()) if v.lower() in ("true", "false") else (
            int(v) if v.lstrip("-").isdigit() else float(v))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lpv", help="LPV table (Parquet) to load instead of the synthetic 11x9")
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--refresh-tol", type=float, default=0.1,
                    help="model_refresh_tol of the shortcut run (fraction of a grid cell)")
    ap.add_argument("--main-refresh-tol", type=float, default=0.0,
                    help="model_refresh_tol of the main (timed, reported) run")
    ap.add_argument("--condensed-steps", type=int, default=300)
    ap.add_argument("--naive-steps", type=int, default=200)
    ap.add_argument("--exact-steps", type=int, default=500,
                    help="steps whose QP is also solved exactly, to measure the solver error")
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--interleave", action="store_true",
                    help="solve each baseline QP right after the controller step (both then see "
                         "the same load, and the controller a cache the baseline has churned)")
    ap.add_argument("--only-main", action="store_true",
                    help="time the main run only (for settings sweeps)")
    ap.add_argument("--warm-start", default="shift", choices=("shift", "previous", "none"))
    ap.add_argument("--osqp", nargs="*", metavar="KEY=VALUE", help="OSQP setting overrides")
    args = ap.parse_args(argv)
    if args.steps < 2000:
        print("note: the benchmark is specified for >= 2000 steps", file=sys.stderr)

    if args.lpv:
        import pandas as pd

        lpv = LPVModel.from_table(pd.read_parquet(args.lpv), name=os.path.basename(args.lpv),
                                  source=args.lpv, structure=MODEL_STRUCTURE)
    else:
        lpv = synthetic_lpv(11, 9, n_inputs=2, seed=args.seed)
    speed, fuel, offsets = scenario(lpv, args.steps, args.seed)
    base = dict(horizon=50, dt_s=0.02, x_min=X_MIN, x_max=X_MAX, u_min=U_MIN, u_max=U_MAX,
                slack_weight=1e4)
    osqp_over = parse_osqp(args.osqp)
    base["warm_start"] = args.warm_start
    cfg = MPCConfig(**base, osqp=osqp_over, model_refresh_tol=args.main_refresh_tol)
    print(f"LPV: {lpv.name or 'synthetic'} {lpv.speed_grid_rpm.size}x{lpv.fuel_grid_mm3.size}, "
          f"{lpv.n_inputs} inputs; {args.steps} steps of {cfg.dt_s * 1e3:.0f} ms, N = "
          f"{cfg.horizon}; load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    print(f"OSQP settings: {cfg.osqp_settings}")

    main_run = closed_loop(lpv, cfg, speed, fuel, offsets, record=True,
                           baseline=args.interleave and not args.no_baseline)
    st = stats(main_run["t_ms"])
    rm = tracking(main_run, 50)
    print(f"controller (sparse, in-place, refresh tol {cfg.model_refresh_tol}): median "
          f"{st['median_ms']:.3f} ms, p99 {st['p99_ms']:.3f} ms, max {st['max_ms']:.3f} ms, "
          f"iterations median {np.median(main_run['iters']):.0f} / max "
          f"{main_run['iters'].max():.0f}, failures {main_run['failures']}, "
          f"RMS error p_im {rm[0] * 1e3:.2f} mbar, x_egr {rm[1] * 1e3:.3f} e-3")
    result = dict(steps=args.steps, **st, failures=int(main_run["failures"]),
                  iterations_median=float(np.median(main_run["iters"])),
                  iterations_max=int(main_run["iters"].max()),
                  rms_error_p_im_bar=float(rm[0]), rms_error_x_egr=float(rm[1]),
                  model_refresh_tol=cfg.model_refresh_tol,
                  load_average=float(os.getloadavg()[0]))

    # Solver accuracy: the controller's first moves against the same QPs solved to 1e-9 with
    # polishing.
    n = min(args.exact_steps, args.steps)
    if n > 0:
        exact = dict(cfg.osqp_settings, eps_abs=1e-9, eps_rel=1e-9, max_iter=100000,
                     time_limit=100.0, polishing=True, check_termination=25)
        _, eu, ef = run_baseline(lpv, cfg, main_run["qp_data"][:n], exact)
        du = np.abs(eu - main_run["u"][:n]).max(axis=1)
        ok = ~main_run["fallback"][:n].astype(bool)
        du = du[ok]
        print(f"first move vs the exact QP solution ({n} steps, exact solve failures {ef}): "
              f"median {np.median(du):.4f} %, p99 {np.percentile(du, 99):.4f} %, max "
              f"{du.max():.4f} %")
        result["u0_error_vs_exact"] = dict(steps=n, median_pct=float(np.median(du)),
                                           p99_pct=float(np.percentile(du, 99)),
                                           max_pct=float(du.max()))

    if args.only_main:
        print(json.dumps(result))
        return

    # Effect of the real-time tolerances: the same loop with tight ones.
    tight = cfg.with_osqp(eps_abs=1e-7, eps_rel=1e-7, max_iter=20000, time_limit=10.0,
                          check_termination=25)
    ref = closed_loop(lpv, tight, speed, fuel, offsets)
    rr = tracking(ref, 50)
    du = np.abs(main_run["u"] - ref["u"])
    print(f"tight tolerances (1e-7): RMS error p_im {rr[0] * 1e3:.2f} mbar, x_egr "
          f"{rr[1] * 1e3:.3f} e-3; |u - u_tight| max {du.max():.3f} %, mean {du.mean():.4f} %")
    result["tight_tolerance"] = dict(rms_error_p_im_bar=float(rr[0]), rms_error_x_egr=float(rr[1]),
                                     u_diff_max_pct=float(du.max()),
                                     u_diff_mean_pct=float(du.mean()),
                                     failures=int(ref["failures"]))

    # The refresh shortcut.
    sc_cfg = MPCConfig(**base, osqp=osqp_over, model_refresh_tol=args.refresh_tol)
    sc_run = closed_loop(lpv, sc_cfg, speed, fuel, offsets)
    sst = stats(sc_run["t_ms"])
    rs = tracking(sc_run, 50)
    du = np.abs(main_run["u"] - sc_run["u"])
    frac = float(np.mean(sc_run["refreshed"]))
    print(f"shortcut model_refresh_tol {args.refresh_tol}: refreshed {frac * 100:.1f} % of "
          f"steps, median {sst['median_ms']:.3f} ms, p99 {sst['p99_ms']:.3f} ms, max "
          f"{sst['max_ms']:.3f} ms, failures {sc_run['failures']}; RMS error p_im "
          f"{rs[0] * 1e3:.2f} mbar ({(rs[0] / rm[0] - 1) * 100:+.1f} %), x_egr "
          f"{rs[1] * 1e3:.3f} e-3 ({(rs[1] / rm[1] - 1) * 100:+.1f} %); |du| vs every-step "
          f"refresh: max {du.max():.3f} %, mean {du.mean():.4f} %")
    result["shortcut"] = dict(
        model_refresh_tol=args.refresh_tol, refreshed_fraction=frac, **sst,
        failures=int(sc_run["failures"]), rms_error_p_im_bar=float(rs[0]),
        rms_error_x_egr=float(rs[1]),
        rms_error_change_p_im_pct=float((rs[0] / rm[0] - 1) * 100),
        rms_error_change_x_egr_pct=float((rs[1] / rm[1] - 1) * 100),
        u_diff_max_pct=float(du.max()), u_diff_mean_pct=float(du.mean()))

    if not args.no_baseline:
        if args.interleave:
            bt, bu = main_run["base_ms"], main_run["base_u"]
            bf = int(np.sum(~main_run["base_ok"]))
        else:
            bt, bu, bf = run_baseline(lpv, cfg, main_run["qp_data"])
        bst = stats(bt)
        du = np.abs(bu - main_run["u"])
        print(f"baseline osqp_setup_each_step (same scaled QP, scipy DARE, CSC assembly, new "
              f"OSQP setup, cold): median {bst['median_ms']:.3f} ms, p99 {bst['p99_ms']:.3f} ms, "
              f"failures {bf}; |u0 - controller u0| median {np.median(du):.4f} %, max "
              f"{du.max():.3f} %")
        result.update(baseline="osqp_setup_each_step", baseline_median_ms=bst["median_ms"],
                      baseline_p99_ms=bst["p99_ms"], baseline_failures=int(bf),
                      speedup_vs_baseline=bst["median_ms"] / st["median_ms"],
                      baseline_u0_diff_median_pct=float(np.median(du)))
    else:
        result.update(baseline=None, baseline_median_ms=None, speedup_vs_baseline=None)

    if args.naive_steps > 0:
        n = min(args.naive_steps, args.steps)
        nt, nu_, nf = run_naive(lpv, cfg, main_run["qp_data"][:n])
        nst = stats(nt)
        ok = np.isfinite(nu_).all(axis=1)
        du = np.abs(nu_ - main_run["u"][:n])[ok]
        print(f"naive (physical units, scipy.sparse blocks, OSQP scaling and defaults, new "
              f"setup) on {n} steps: median {nst['median_ms']:.3f} ms, p99 {nst['p99_ms']:.3f} "
              f"ms, failures {nf}; |u0 - controller u0| median {np.median(du):.4f} %")
        result["naive_physical"] = dict(steps=n, **nst, failures=int(nf),
                                        u0_diff_median_pct=float(np.median(du)))

    if args.condensed_steps > 0:
        n = min(args.condensed_steps, args.steps)
        ct, cs, cu, cf = run_condensed(lpv, cfg, main_run["qp_data"][:n])
        cst = stats(ct)
        css = stats(cs)
        du = np.abs(cu - main_run["u"][:n])
        print(f"condensed (du, eps; dense P, A; in-place update) on {n} steps: whole step "
              f"median {cst['median_ms']:.3f} ms, p99 {cst['p99_ms']:.3f} ms; OSQP update + "
              f"solve alone median {css['median_ms']:.3f} ms, p99 {css['p99_ms']:.3f} ms; "
              f"failures {cf}; |u0 - sparse u0| median {np.median(du):.4f} %")
        result["condensed"] = dict(steps=n, **cst, solve_median_ms=css["median_ms"],
                                   solve_p99_ms=css["p99_ms"], failures=int(cf),
                                   u0_diff_median_pct=float(np.median(du)))
    print(json.dumps(result))


if __name__ == "__main__":
    main()
