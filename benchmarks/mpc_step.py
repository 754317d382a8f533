"""Benchmark of the rate-based LPV MPC step (airpath.mpc.RateBasedMPC).

    python benchmarks/mpc_step.py [--lpv PATH.parquet] [--steps 3000] [--sweep-weights 200]
                                  [--sweep-steps 40] [--refresh-tol 0.1] [--exact-check 300]
                                  [--noise] [--seed 0] [--only-main] [--against-osqp]
                                  [--osqp KEY=VALUE ...] [--active-set-iterations N]

The controller is configured as the study runs it: MPCConfig.from_config(config.yaml's `mpc`
section) (structure `delayed`, Kalman estimate, Model C's fuel as a measured disturbance, the
real-time OSQP defaults, the dynamic feed-forward of mpc.feedforward), the LPV table read
with that structure. Without --lpv a synthetic
11 x 9 first-order table is used (airpath.mpc.synthetic).

Main closed loop (timed): rho = (speed, fuel) ramps and steps across the grid, set-points step
around the model's steady state x_ss(rho), a steady-state-inverse feed-forward, and a linear
LPV plant of the table's own structure (its state lags and lagged inputs, fuel included for
Model C) in deviation form around x_ss(rho), u_ss(rho), with model mismatch: B 20 % larger and
the lag-one A's diagonal 2 % slower (1 - a -> 0.98 (1 - a)). The weights switch by speed
region through step(weights=...). Optional sensor noise (--noise: the estimator's
measurement_std). The timed work is the model loop's step (mpc.feedforward kind "model": the
feedback's feed-forward and reference) and the whole mpc.step() call (Kalman update and prediction,
LPV interpolation, terminal DARE and matrix update when rho moved (config's model_refresh_tol),
QP vectors,
LQR warm start, OSQP solve and read-out), measured with perf_counter_ns around the call, after
a warm-up that runs every code path once (numba compile / cache load).

Named baseline "osqp_setup_each_step", in the same process: the very QP the controller solved
at each step (copies of its P, A, q, l, u values and patterns, and cfg.osqp_settings, recorded
untimed) is, after the loop, assembled as scipy CSC, set up in a NEW osqp.OSQP() and solved
cold; that assembly, setup and solve is timed. Reported: its median/p99, the ratio
baseline median / controller median (speedup_vs_baseline) and the first-move difference
between the two solutions (the controller's in-place updates and exact LQR warm start against
a fresh setup from zero). Where the two differ by more than 0.1 %, up to --exact-check of those
QPs are also solved to 1e-9 (untimed) to tell which one is off.

--against-osqp: named baseline "osqp_constrained_steps", the main loop again in the same
process with active_set_iterations 0 (OSQP on every step the LQR rollout does not answer, the
controller before the active-set step, docs/mpc-active-set-step.md): its median/p99, the
ratios and the largest move difference.

Weight sweep (--sweep-weights W, 0 skips): W weight sets drawn log-uniformly within the tuning
bounds of config.yaml (tuning.search.bounds_log10; q_x_egr = q_p_im * priority *
x_egr_scale^2 as airpath.tuning.experiment.mpc_weights) x every grid point of the table: a short
closed loop (--sweep-steps) on the point's frozen local model (same structure and mismatch as
above) from steady state, with at step 5 a random set-point step (p_im N(0, 0.15) bar, x_egr
N(0, 0.03), target x_egr >= 0.01), a random feed-forward step (N(0, 8) percentage points per
input, clipped to the input bounds) and a random fuel step (-10, 0 or +10 mm^3; the controller
gets the new fuel as rho and, for Model C, as its measured disturbance; Model C's plant takes
it as its fuel input, the frozen plants of Models A and B have none). One controller serves
the whole sweep (weights switched with step(weights=...), reset() per loop). Every step is a QP
from a reachable state; a step whose QP OSQP did not solve within its iteration cap falls back
(StepDiagnostics.fallback): sweep_failure_rate = fallbacks / steps; the first fallbacks are
listed with their weights, point, step and status.

--refresh-tol T (default 0, the study's refresh every step): the main loop again with
model_refresh_tol = T when T differs from the config's (the refresh shortcut's effect),
its time and tracking against the every-step refresh. --only-main: the main loop alone.
The last line printed is JSON.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import sys
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
import osqp
import scipy.sparse as sp
import yaml

from airpath.lpv import LPVModel
from airpath.mpc import MPCConfig, MPCWeights, RateBasedMPC
from airpath.mpc.feedforward import ModelFeedforward
from airpath.mpc.synthetic import synthetic_lpv
from airpath.tuning.experiment import mpc_weights, search_order

ROOT = Path(__file__).resolve().parents[1]
WEIGHTS_LOW = MPCWeights(q_p_im=1.0, q_x_egr=10.0, r_egr=1e-4, r_vgt=1e-4)
WEIGHTS_HIGH = MPCWeights(q_p_im=2.0, q_x_egr=10.0, r_egr=2e-4, r_vgt=1e-4)
SPEED_SWITCH_RPM = 2000.0   # weight region boundary (the study tunes weights per region)
B_GAIN = 1.2                # plant B = 1.2 model B
A_SLOWER = 0.98             # plant 1 - a_ii = 0.98 (1 - model a_ii), lag-one A
SWEEP_CHANGE_STEP = 5       # the sweep's loops change set-point, feed-forward and fuel here
SWEEP_SETPOINT_STD = (0.15, 0.03)   # bar, -
SWEEP_FF_STD_PCT = 8.0
SWEEP_FUEL_STEPS = (-10.0, 0.0, 10.0)
SWEEP_MIN_X_EGR = 0.01
_SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)


# -- plant -----------------------------------------------------------------------------------
def mismatched(A_lags, B):
    """The plant's coefficients from the model's: B 20 % larger, lag-one diagonal 2 % slower."""
    A_p = np.array(A_lags, dtype=float)
    d = np.arange(2)
    A_p[..., 0, d, d] = 1.0 - A_SLOWER * (1.0 - A_p[..., 0, d, d])
    return A_p, B_GAIN * np.asarray(B, dtype=float)


class Plant:
    """Linear plant of the LPV table's own structure in deviation form:

        x_{k+1} = x_ss + sum_a A_a (x_{k+1-a} - x_ss) + B (U_k - u_ss[q])

    with U_k = (u_{q, k-l}) over the structure's input lags (q = EGR, VGT, fuel) and the
    coefficients, x_ss and u_ss of the mismatched table at rho_k (lpv given), or frozen
    (`frozen` = (A_lags, B, x_ss, u_ss), the sweep's local models).
    """

    def __init__(self, structure, x0, u0, lpv: LPVModel | None = None, frozen=None):
        self.lpv = lpv
        self.frozen = frozen
        self.q_of = np.array([q for q, _ in structure.input_lags])
        self.l_of = np.array([lag for _, lag in structure.input_lags])
        self.na = structure.na
        self.reset(x0, u0)

    def reset(self, x0, u0):
        self.xh = np.tile(np.asarray(x0, float), (self.na, 1))             # x_k, x_{k-1}, ..
        self.uh = np.tile(np.asarray(u0, float), (int(self.l_of.max()) + 1, 1))  # u_k, ..

    def step(self, u, speed=None, fuel=None):
        """Apply u_k (m,) and return x_{k+1}."""
        self.uh[1:] = self.uh[:-1]
        self.uh[0] = u
        if self.frozen is not None:
            A_lags, B, x_ss, u_ss = self.frozen
        else:
            loc = self.lpv.at(speed, fuel)
            A_lags, B, x_ss, u_ss = loc.A_lags, loc.B, loc.x_ss, loc.u_ss
        x = x_ss + B @ (self.uh[self.l_of, self.q_of] - u_ss[self.q_of])
        for a in range(self.na):
            x = x + A_lags[a] @ (self.xh[a] - x_ss)
        self.xh[1:] = self.xh[:-1]
        self.xh[0] = x
        return x


def mismatched_lpv(lpv: LPVModel) -> LPVModel:
    A_p, B_p = mismatched(lpv.A_lags, lpv.B)
    return LPVModel(lpv.speed_grid_rpm, lpv.fuel_grid_mm3, A_p[:, :, 0], B_p, lpv.x_ss,
                    lpv.u_ss, name=f"{lpv.name} (plant)", A_lags=A_p, structure=lpv.structure)


def steady_gain(loc) -> np.ndarray:
    """(2, 2) steady-state gain of the local model from (EGR, VGT) [%] to x."""
    q_of = np.array([q for q, _ in loc.structure.input_lags])
    B_sum = np.stack([loc.B[:, q_of == q].sum(axis=1) for q in range(2)], axis=1)
    return np.linalg.solve(np.eye(2) - loc.A_lags.sum(axis=0), B_sum)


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


def feed_forward(loc, r, cfg: MPCConfig):
    """Steady-state inverse of the model at rho (the study's look-up table), clipped."""
    du = np.linalg.lstsq(steady_gain(loc), r - loc.x_ss, rcond=1e-6)[0]
    return np.clip(loc.u_ss[:2] + du, cfg.u_min, cfg.u_max)


def setpoint(loc, offset, cfg: MPCConfig):
    r = loc.x_ss + offset
    return np.clip(r, np.add(cfg.x_min, [0.05, 0.02]), np.subtract(cfg.x_max, [0.05, 0.02]))


def weights_at(speed):
    return WEIGHTS_HIGH if speed >= SPEED_SWITCH_RPM else WEIGHTS_LOW


def pct(a, q):
    return float(np.percentile(a, q)) if len(a) else math.nan


def stats(t_ms):
    return dict(median_ms=float(np.median(t_ms)), p99_ms=pct(t_ms, 99),
                max_ms=float(np.max(t_ms)))


# -- the baseline: the controller's QP, a new OSQP problem each step ---------------------------
def snapshot(mpc: RateBasedMPC) -> dict:
    """Copies of the QP the controller has just solved (values, patterns, vectors)."""
    q = mpc.qp
    return dict(Px=mpc._Px.copy(), Ax=mpc._Ax.copy(), q=mpc._q.copy(), l=mpc._l.copy(),
                u=mpc._u.copy(), qp=q, su=mpc.scaling.su, u_min=mpc.cfg.u_min,
                u_max=mpc.cfg.u_max, settings=mpc.cfg.osqp_settings)


def baseline_solve(snap: dict, settings=None):
    """Set up a recorded QP (``snapshot``) in a new OSQP problem and solve it cold.

    Returns (milliseconds of CSC assembly + setup + solve, u_0 (2,) [%], solved, iterations).
    settings: OSQP settings (default: the controller's).
    """
    q = snap["qp"]
    Px, Pi, Pp = snap["Px"].copy(), q.P_indices.copy(), q.P_indptr.copy()
    Ax, Ai, Ap = snap["Ax"].copy(), q.A_indices.copy(), q.A_indptr.copy()
    qv, lo, hi = snap["q"].copy(), snap["l"].copy(), snap["u"].copy()
    settings = dict(snap["settings"] if settings is None else settings)
    t = time.perf_counter_ns()
    P = sp.csc_matrix((Px, Pi, Pp), shape=(q.n, q.n))
    A = sp.csc_matrix((Ax, Ai, Ap), shape=(q.m, q.n))
    prob = osqp.OSQP()
    prob.setup(P, qv, A, lo, hi, **settings)
    res = prob.solve(raise_error=False)
    t_ms = (time.perf_counter_ns() - t) * 1e-6
    ok = int(res.info.status_val) == _SOLVED
    u0 = (np.clip(res.x[q.iu:q.iu + 2] * snap["su"], snap["u_min"], snap["u_max"]) if ok
          else np.full(2, np.nan))
    return t_ms, u0, ok, int(res.info.iter)


def warm_up(mpc: RateBasedMPC, loc, speed, fuel, baseline=False):
    """Compile / load every kernel and warm the caches before timing: steps at steady state
    (exact LQR start), towards a far set-point (saturated inputs, ADMM and polishing), with a
    weight switch and a fuel change; the baseline's path too."""
    x, u = loc.x_ss, loc.u_ss[:2]
    far = loc.x_ss + np.array([0.6, -0.1])
    for r, w, f in ((x, WEIGHTS_LOW, fuel), (far, WEIGHTS_HIGH, fuel + 5.0),
                    (x, WEIGHTS_LOW, fuel)):
        mpc.reset(x, u, u)
        for _ in range(10):
            mpc.step(x, r, u, speed, f, weights=w)
            if baseline:
                baseline_solve(snapshot(mpc))


def exact_settings(cfg: MPCConfig) -> dict:
    """The controller's OSQP settings solved to 1e-9 with polishing (the exact reference)."""
    return dict(cfg.osqp_settings, eps_abs=1e-9, eps_rel=1e-9, max_iter=200000,
                polishing=True, check_termination=25)


# -- main closed loop --------------------------------------------------------------------------
def closed_loop(lpv, cfg, speed, fuel, offsets, baseline=False, noise=False, seed=0,
                exact_max=0, exact_tol_pct=0.1):
    """The controller on the LPV plant. Returns a dict of per-step arrays and counters.

    baseline: record each step's QP (untimed) and, after the loop, solve every one with
    baseline_solve (so the controller's timing does not share its caches with the baseline);
    exact_max: also solve (untimed) up to this many of the QPs where the two first moves differ
    by more than exact_tol_pct [%] to 1e-9, to tell which of the two is off.
    """
    T = speed.size
    mpc = RateBasedMPC(lpv, cfg, weights_at(speed[0]))
    ff = (ModelFeedforward(lpv, cfg.feedforward, cfg.u_min, cfg.u_max)
          if cfg.feedforward.kind == "model" else None)
    plant_lpv = mismatched_lpv(lpv)
    rng = np.random.default_rng(seed + 7)
    noise_std = np.asarray(cfg.estimator.measurement_std) if noise else np.zeros(2)
    loc = lpv.at(speed[0], fuel[0])
    x = loc.x_ss.copy()
    r = setpoint(loc, offsets[0], cfg)
    u = feed_forward(loc, r, cfg)
    m = lpv.n_inputs

    def u_full(u2, f):
        return np.concatenate([u2, [f]])[:m]

    warm_up(mpc, loc, speed[0], fuel[0], baseline)
    mpc.reset(x, u, u)
    if ff is not None:
        ff.reset(x, u)
        ff.step(r, u, speed[0], fuel[0])   # compile / load the kernel before timing
        ff.reset(x, u)
    plant = Plant(lpv.structure, x, u_full(u, fuel[0]), lpv=plant_lpv)
    out = {k: np.zeros(T) for k in ("t_ms", "iters", "refreshed", "fallback")}
    out.update(x=np.zeros((T, 2)), r=np.zeros((T, 2)), u=np.zeros((T, 2)))
    statuses = Counter()
    snaps = []
    if baseline:
        out.update(base_ms=np.full(T, np.nan), base_u=np.full((T, 2), np.nan),
                   base_ok=np.zeros(T, bool), base_iters=np.zeros(T))
        out["exact"] = []   # (step, controller u, baseline u, exact u)
        exact = exact_settings(cfg)
    gc.collect()
    for k in range(T):
        loc = lpv.at(speed[k], fuel[k])
        r = setpoint(loc, offsets[k], cfg)
        uff = feed_forward(loc, r, cfg)
        y = x + noise_std * rng.standard_normal(2) if noise else x
        w = weights_at(speed[k])
        t = time.perf_counter_ns()
        r_fb = r
        if ff is not None:
            r_fb, uff = ff.step(r, uff, speed[k], fuel[k])
        u, d = mpc.step(y, r_fb, uff, speed[k], fuel[k], weights=w)
        out["t_ms"][k] = (time.perf_counter_ns() - t) * 1e-6
        out["iters"][k] = d.iterations
        out["refreshed"][k] = d.model_refreshed
        out["fallback"][k] = d.fallback
        statuses[d.status] += 1
        out["x"][k], out["r"][k], out["u"][k] = x, r, u
        if baseline and d.status_val > 0:   # a QP was set up and solved this step
            snaps.append((k, snapshot(mpc), d.fallback))
        x = plant.step(u_full(u, fuel[k]), speed[k], fuel[k])
    for k, snap, fell_back in snaps:
        (out["base_ms"][k], out["base_u"][k], out["base_ok"][k],
         out["base_iters"][k]) = baseline_solve(snap)
        if (len(out["exact"]) < exact_max and not fell_back and out["base_ok"][k]
                and np.abs(out["base_u"][k] - out["u"][k]).max() > exact_tol_pct):
            _, ue, ok_e, _ = baseline_solve(snap, exact)
            if ok_e:
                out["exact"].append((k, out["u"][k].copy(), out["base_u"][k].copy(), ue))
    out["failures"] = mpc.failures
    out["lqr_exact"] = mpc.lqr_exact
    out["active_set"] = mpc.active_set
    out["statuses"] = dict(statuses)
    return out


def tracking(run, skip=0):
    """RMS tracking error per state over the run (p_im [bar], x_egr [-])."""
    e = run["x"][skip:] - run["r"][skip:]
    return np.sqrt(np.mean(e**2, axis=0))


# -- the weight sweep --------------------------------------------------------------------------
def draw_weights(n, tuning_cfg, rng):
    """n weight sets log-uniform within tuning.search.bounds_log10: (log10 values, MPCWeights)."""
    bounds = tuning_cfg["search"]["bounds_log10"]
    names = search_order(bounds)   # q_p_im only where it is searched (else fixed)
    lo = np.array([bounds[k][0] for k in names], float)
    hi = np.array([bounds[k][1] for k in names], float)
    logs = rng.uniform(lo, hi, size=(n, len(names)))
    scale = float(tuning_cfg["x_egr_scale"])
    p_im_scale = float(tuning_cfg.get("p_im_scale_bar", 0.1))
    ws = [mpc_weights(dict(zip(names, 10.0 ** row, strict=True)), scale, p_im_scale)
          for row in logs]
    return [dict(zip(names, map(float, row), strict=True)) for row in logs], ws


def sweep(lpv, cfg, n_sets, n_steps, tuning_cfg, seed, max_reported=10):
    rng = np.random.default_rng(seed + 1)
    logs, ws = draw_weights(n_sets, tuning_cfg, rng)
    st = lpv.structure
    m = lpv.n_inputs
    A_p, B_p = mismatched(lpv.A_lags, lpv.B)
    ns, nf = lpv.speed_grid_rpm.size, lpv.fuel_grid_mm3.size
    points = [(i, j) for i in range(ns) for j in range(nf)]
    mpc = RateBasedMPC(lpv, cfg, ws[0])
    plant = Plant(st, lpv.x_ss[0, 0], lpv.u_ss[0, 0], frozen=(A_p[0, 0], B_p[0, 0],
                                                             lpv.x_ss[0, 0], lpv.u_ss[0, 0]))
    u_min, u_max = np.asarray(cfg.u_min), np.asarray(cfg.u_max)
    n_tot = n_sets * len(points) * n_steps
    iters = np.empty(n_tot, dtype=np.int32)
    t_ms = np.empty(n_tot)
    statuses = Counter()
    failures = []
    n_fail = 0
    loops_failing = 0
    dare_failures = 0
    c = 0
    t0 = time.perf_counter()
    for s, w in enumerate(ws):
        for i, j in points:
            speed = float(lpv.speed_grid_rpm[i])
            fuel0 = float(lpv.fuel_grid_mm3[j])
            x_ss, u_ss = lpv.x_ss[i, j], lpv.u_ss[i, j]
            dr = rng.normal(0.0, SWEEP_SETPOINT_STD)
            dff = rng.normal(0.0, SWEEP_FF_STD_PCT, 2)
            dfuel = float(rng.choice(SWEEP_FUEL_STEPS))
            r1 = x_ss + dr
            r1[1] = max(r1[1], SWEEP_MIN_X_EGR)
            uff0 = u_ss[:2].copy()
            uff1 = np.clip(uff0 + dff, u_min, u_max)
            fuel1 = fuel0 + dfuel
            plant.frozen = (A_p[i, j], B_p[i, j], x_ss, u_ss)
            plant.reset(x_ss, u_ss)
            mpc.reset(x_ss, uff0, uff0)
            x = x_ss.copy()
            u_in = u_ss.copy()
            fail_here = 0
            for k in range(n_steps):
                late = k >= SWEEP_CHANGE_STEP
                r, uff, f = (r1, uff1, fuel1) if late else (x_ss, uff0, fuel0)
                t = time.perf_counter_ns()
                u, d = mpc.step(x, r, uff, speed, f, weights=w if k == 0 else None)
                t_ms[c] = (time.perf_counter_ns() - t) * 1e-6
                iters[c] = d.iterations
                c += 1
                statuses[d.status] += 1
                if d.fallback:
                    n_fail += 1
                    fail_here += 1
                    if len(failures) < max_reported:
                        failures.append(dict(
                            weight_set=s, log10=logs[s], weights=w.as_array().tolist(),
                            speed_rpm=speed, fuel_mm3=fuel0, step=k, status=d.status,
                            iterations=int(d.iterations), setpoint_step=dr.tolist(),
                            ff_step_pct=dff.tolist(), fuel_step_mm3=dfuel,
                            x=x.tolist(), r=r.tolist()))
                u_in[:2] = u
                if m == 3:
                    u_in[2] = f
                x = plant.step(u_in)
            loops_failing += fail_here > 0
            dare_failures += mpc.dare_failures
            mpc.dare_failures = 0
    wall = time.perf_counter() - t0
    st_t = stats(t_ms[:c])
    return dict(
        sweep_weight_sets=n_sets, sweep_points=len(points), sweep_steps_per_loop=n_steps,
        sweep_steps=int(c), sweep_failures=int(n_fail),
        sweep_failure_rate=n_fail / c if c else math.nan,
        sweep_loops_with_failures=int(loops_failing),
        sweep_dare_failures=int(dare_failures),
        sweep_iterations_p50=pct(iters[:c], 50), sweep_iterations_p99=pct(iters[:c], 99),
        sweep_iterations_max=int(iters[:c].max()) if c else 0,
        sweep_status_counts=dict(statuses),
        sweep_step_median_ms=st_t["median_ms"], sweep_step_p99_ms=st_t["p99_ms"],
        sweep_step_max_ms=st_t["max_ms"], sweep_wall_s=wall,
        sweep_first_failures=failures)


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
    ap.add_argument("--config", default=str(ROOT / "config" / "config.yaml"),
                    help="study config: its `mpc` section and tuning bounds")
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--noise", action="store_true",
                    help="sensor noise of the estimator's measurement_std in the main loop")
    ap.add_argument("--refresh-tol", type=float, default=0.0,
                    help="model_refresh_tol of the comparison run (fraction of a grid cell; "
                         "default 0: every step); skipped when equal to the config's")
    ap.add_argument("--sweep-weights", type=int, default=200,
                    help="random weight sets of the sweep (x every grid point); 0 skips it")
    ap.add_argument("--sweep-steps", type=int, default=40, help="steps of each sweep loop")
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--exact-check", type=int, default=300,
                    help="re-solve to 1e-9 (untimed) up to this many QPs where the controller's "
                         "and the baseline's first moves differ by > 0.1 %%")
    ap.add_argument("--only-main", action="store_true",
                    help="the timed main loop only (no baseline, sweep or shortcut)")
    ap.add_argument("--osqp", nargs="*", metavar="KEY=VALUE", help="OSQP setting overrides")
    ap.add_argument("--active-set-iterations", type=int, default=None,
                    help="mpc.active_set_iterations instead of the config's (0: OSQP on every "
                         "constrained step)")
    ap.add_argument("--against-osqp", action="store_true",
                    help="the main loop again with OSQP on every constrained step (baseline "
                         "osqp_constrained_steps; also with --only-main)")
    args = ap.parse_args(argv)
    if args.steps < 2000:
        print("note: the benchmark is specified for >= 2000 steps", file=sys.stderr)

    study = yaml.safe_load(Path(args.config).read_text())
    cfg = MPCConfig.from_config(study["mpc"], source=f"{args.config} mpc")
    osqp_over = parse_osqp(args.osqp)
    if osqp_over:
        cfg = cfg.with_osqp(**osqp_over)
    if args.active_set_iterations is not None:
        cfg = replace(cfg, active_set_iterations=args.active_set_iterations)
    if args.lpv:
        import pandas as pd

        lpv = LPVModel.from_table(pd.read_parquet(args.lpv), name=os.path.basename(args.lpv),
                                  source=args.lpv, structure=cfg.structure)
    else:
        lpv = synthetic_lpv(11, 9, n_inputs=2, seed=args.seed)
    speed, fuel, offsets = scenario(lpv, args.steps, args.seed)
    print(f"LPV: {lpv.name or 'synthetic'} {lpv.speed_grid_rpm.size}x{lpv.fuel_grid_mm3.size}, "
          f"{lpv.n_inputs} inputs, structure {lpv.structure.name} ({lpv.structure.spec}); "
          f"{args.steps} steps of {cfg.dt_s * 1e3:.0f} ms, N = {cfg.horizon}, estimator "
          f"{cfg.estimator.kind}, fuel term {cfg.fuel_disturbance and lpv.n_inputs == 3}; load "
          f"average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    print(f"OSQP settings: {cfg.osqp_settings}")
    with_base = not (args.no_baseline or args.only_main)

    # Timed alone; the baseline's QPs are recorded in a second, identical (deterministic) loop,
    # so that recording them does not share the timed steps' caches.
    main_run = closed_loop(lpv, cfg, speed, fuel, offsets, noise=args.noise, seed=args.seed)
    st = stats(main_run["t_ms"])
    rm = tracking(main_run, 50)
    it = main_run["iters"]
    print(f"controller (feed-forward {cfg.feedforward.kind} + whole mpc.step, refresh tol "
          f"{cfg.model_refresh_tol}): median "
          f"{st['median_ms']:.3f} ms, p99 {st['p99_ms']:.3f} ms, max {st['max_ms']:.3f} ms; "
          f"iterations median {np.median(it):.0f} / p99 {pct(it, 99):.0f} / max {it.max():.0f}; "
          f"fallbacks {main_run['failures']}; exact LQR starts {main_run['lqr_exact']}; "
          f"active-set steps {main_run['active_set']}; RMS "
          f"error p_im {rm[0] * 1e3:.2f} mbar, x_egr {rm[1] * 1e3:.3f} e-3")
    result = dict(lpv=lpv.name or "synthetic", structure=lpv.structure.spec,
                  estimator=cfg.estimator.kind, feedforward=cfg.feedforward.kind,
                  noise=args.noise, steps=args.steps, **st,
                  fallbacks=int(main_run["failures"]),
                  iterations_median=float(np.median(it)), iterations_p99=pct(it, 99),
                  iterations_max=int(it.max()),
                  lqr_exact_fraction=main_run["lqr_exact"] / args.steps,
                  active_set_fraction=main_run["active_set"] / args.steps,
                  status_counts=main_run["statuses"],
                  rms_error_p_im_bar=float(rm[0]), rms_error_x_egr=float(rm[1]),
                  model_refresh_tol=cfg.model_refresh_tol)

    if with_base:
        rec = closed_loop(lpv, cfg, speed, fuel, offsets, baseline=True, noise=args.noise,
                          seed=args.seed, exact_max=args.exact_check)
        assert np.array_equal(rec["u"], main_run["u"]), "the recording loop is not the same"
        for key in ("base_ok", "base_ms", "base_u", "base_iters", "exact"):
            main_run[key] = rec[key]
        ok = main_run["base_ok"]
        bt = main_run["base_ms"][np.isfinite(main_run["base_ms"])]
        bst = stats(bt)
        both = ok & ~main_run["fallback"].astype(bool)
        du = np.abs(main_run["base_u"][both] - main_run["u"][both]).max(axis=1)
        bi = main_run["base_iters"][np.isfinite(main_run["base_ms"])]
        print(f"baseline osqp_setup_each_step (the controller's QP, CSC assembly + new OSQP setup "
              f"+ cold solve): median {bst['median_ms']:.3f} ms, p99 {bst['p99_ms']:.3f} ms, "
              f"iterations median {np.median(bi):.0f}, not solved {int(np.sum(~ok))}; ratio "
              f"{bst['median_ms'] / st['median_ms']:.1f}x; |u0 - controller u0| median "
              f"{np.median(du):.4f} %, max {du.max():.4f} %")
        result.update(baseline="osqp_setup_each_step", baseline_median_ms=bst["median_ms"],
                      baseline_p99_ms=bst["p99_ms"], baseline_max_ms=bst["max_ms"],
                      baseline_iterations_median=float(np.median(bi)),
                      baseline_not_solved=int(np.sum(~ok)),
                      speedup_vs_baseline=bst["median_ms"] / st["median_ms"],
                      baseline_u0_diff_median_pct=float(np.median(du)),
                      baseline_u0_diff_p99_pct=pct(du, 99),
                      baseline_u0_diff_max_pct=float(du.max()),
                      baseline_u0_diff_over_0p1_pct=int(np.sum(du > 0.1)),
                      baseline_u0_diff_over_1_pct=int(np.sum(du > 1.0)))
        ex = main_run["exact"]
        if ex:
            ec = np.array([np.abs(c - e).max() for _, c, _, e in ex])
            eb = np.array([np.abs(b - e).max() for _, _, b, e in ex])
            worst = int(np.argmax(ec))
            print(f"where the two differ by > 0.1 % ({len(ex)} steps re-solved to 1e-9): "
                  f"|u0 - exact| controller median {np.median(ec):.3f} % / max {ec.max():.3f} "
                  f"% ({np.sum(ec > 1.0)} over 1 %), baseline median {np.median(eb):.3f} % / "
                  f"max {eb.max():.3f} % ({np.sum(eb > 1.0)} over 1 %); the "
                  f"controller's worst at step {ex[worst][0]}: u0 {np.round(ex[worst][1], 2)}, "
                  f"exact {np.round(ex[worst][3], 2)}")
            result["u0_vs_exact_where_differing"] = dict(
                steps=len(ex), controller_median_pct=float(np.median(ec)),
                controller_max_pct=float(ec.max()),
                controller_over_1_pct=int(np.sum(ec > 1.0)),
                baseline_median_pct=float(np.median(eb)), baseline_max_pct=float(eb.max()),
                baseline_over_1_pct=int(np.sum(eb > 1.0)), controller_worst_step=ex[worst][0])
    else:
        result.update(baseline=None, baseline_median_ms=None, speedup_vs_baseline=None)

    if args.against_osqp and cfg.active_set_iterations > 0:
        # named baseline "osqp_constrained_steps": the same loop with OSQP on every step the
        # LQR rollout does not answer (active_set_iterations 0, docs/mpc-active-set-step.md)
        o_run = closed_loop(lpv, replace(cfg, active_set_iterations=0), speed, fuel, offsets,
                            noise=args.noise, seed=args.seed)
        ost = stats(o_run["t_ms"])
        du = np.abs(main_run["u"] - o_run["u"]).max(axis=1)
        print(f"baseline osqp_constrained_steps: median {ost['median_ms']:.3f} ms, p99 "
              f"{ost['p99_ms']:.3f} ms; ratio median {ost['median_ms'] / st['median_ms']:.2f}x, "
              f"p99 {ost['p99_ms'] / st['p99_ms']:.2f}x; |u - baseline u| max {du.max():.2e} %, "
              f"median {np.median(du):.2e} %")
        result.update(osqp_constrained_median_ms=ost["median_ms"],
                      osqp_constrained_p99_ms=ost["p99_ms"],
                      speedup_vs_osqp_constrained=ost["median_ms"] / st["median_ms"],
                      u_diff_vs_osqp_constrained_max_pct=float(du.max()))

    if args.only_main:
        result["load_average"] = float(os.getloadavg()[0])
        print(json.dumps(result))
        return

    if args.refresh_tol != cfg.model_refresh_tol:
        sc_run = closed_loop(lpv, replace(cfg, model_refresh_tol=args.refresh_tol), speed, fuel,
                             offsets, noise=args.noise, seed=args.seed)
        sst = stats(sc_run["t_ms"])
        rs = tracking(sc_run, 50)
        du = np.abs(main_run["u"] - sc_run["u"])
        frac = float(np.mean(sc_run["refreshed"]))
        print(f"shortcut model_refresh_tol {args.refresh_tol}: refreshed {frac * 100:.1f} % of "
              f"steps, median {sst['median_ms']:.3f} ms, p99 {sst['p99_ms']:.3f} ms, max "
              f"{sst['max_ms']:.3f} ms, fallbacks {sc_run['failures']}; RMS error p_im "
              f"{rs[0] * 1e3:.2f} mbar ({(rs[0] / rm[0] - 1) * 100:+.1f} %), x_egr "
              f"{rs[1] * 1e3:.3f} e-3 ({(rs[1] / rm[1] - 1) * 100:+.1f} %); |u| vs every-step "
              f"refresh: max {du.max():.3f} %, mean {du.mean():.4f} %")
        result["shortcut"] = dict(
            model_refresh_tol=args.refresh_tol, refreshed_fraction=frac, **sst,
            fallbacks=int(sc_run["failures"]), rms_error_p_im_bar=float(rs[0]),
            rms_error_x_egr=float(rs[1]),
            rms_error_change_p_im_pct=float((rs[0] / rm[0] - 1) * 100),
            rms_error_change_x_egr_pct=float((rs[1] / rm[1] - 1) * 100),
            u_diff_max_pct=float(du.max()), u_diff_mean_pct=float(du.mean()))

    if args.sweep_weights > 0:
        sw = sweep(lpv, cfg, args.sweep_weights, args.sweep_steps, study["tuning"], args.seed)
        print(f"weight sweep: {sw['sweep_weight_sets']} weight sets x {sw['sweep_points']} "
              f"points x {sw['sweep_steps_per_loop']} steps = {sw['sweep_steps']} QPs in "
              f"{sw['sweep_wall_s']:.0f} s: fallbacks {sw['sweep_failures']} (rate "
              f"{sw['sweep_failure_rate']:.2e}, {sw['sweep_loops_with_failures']} loops); "
              f"iterations p50 {sw['sweep_iterations_p50']:.0f} / p99 "
              f"{sw['sweep_iterations_p99']:.0f} / max {sw['sweep_iterations_max']}; step "
              f"median {sw['sweep_step_median_ms']:.3f} ms, p99 {sw['sweep_step_p99_ms']:.3f} "
              f"ms, max {sw['sweep_step_max_ms']:.3f} ms; statuses {sw['sweep_status_counts']}")
        for f in sw["sweep_first_failures"]:
            print(f"  fallback: set {f['weight_set']} log10 {f['log10']} at "
                  f"({f['speed_rpm']:.0f} rpm, {f['fuel_mm3']:.0f} mm3) step {f['step']}: "
                  f"{f['status']} after {f['iterations']} iterations")
        result.update(sw)
    result["load_average"] = float(os.getloadavg()[0])
    print(json.dumps(result))


if __name__ == "__main__":
    main()
