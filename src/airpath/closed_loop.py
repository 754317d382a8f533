"""Closed-loop harness: the Case II plant at its integration step, a controller every period
with zero-order hold, set-points and feed-forward from the maps along the trajectory.

The controller sees measured p_im [bar] and the estimated EGR rate x_egr [-] (the plant's
algebraic x_egr, optionally through a sensor model), the set-points r_k, the feed-forward
u_ff_k and the operating point (speed, fuel) of sample k; it returns EGR [% open] and VGT
[% closed]. Controllers implement ``reset`` and ``step`` (see ``Controller``); one that
declares ``preview_steps`` = P > 0 also gets the targets r_k..r_{k+P} each step.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from airpath.control.base import Controller
from airpath.engine.model import OUT
from airpath.engine.params import EngineParams
from airpath.engine.plant import make_plant
from airpath.engine.steady_state import equilibrium
from airpath.units import PA_PER_BAR


@dataclass
class Sensors:
    """Measurement model: p_im = true + offset + noise; x_egr estimate delayed by whole
    samples, scaled by (1 + bias_fraction). Deterministic given the seed."""

    p_im_offset_bar: float = 0.0
    p_im_noise_std_bar: float = 0.0
    x_egr_delay_samples: int = 0
    x_egr_bias_fraction: float = 0.0
    seed: int = 0
    _rng: np.random.Generator = field(init=False, repr=False)
    _hist: list = field(init=False, repr=False)

    def __post_init__(self):
        self._rng = np.random.default_rng(self.seed)
        self._hist = []

    def measure(self, p_im_bar: float, x_egr: float) -> np.ndarray:
        p = p_im_bar + self.p_im_offset_bar
        if self.p_im_noise_std_bar > 0:
            p += self._rng.normal(0.0, self.p_im_noise_std_bar)
        d = self.x_egr_delay_samples
        if d == 0:
            x = x_egr
        else:
            self._hist.append(x_egr)
            x = self._hist[max(0, len(self._hist) - 1 - d)]
            if len(self._hist) > d + 1:
                self._hist.pop(0)
        return np.array([p, x * (1.0 + self.x_egr_bias_fraction)])


# the plant outputs the loop reads (an FMU plant reads no others)
READ = ("p_im_bar", "x_egr", "lambda")


def start_state(params: EngineParams, traj: pd.DataFrame) -> np.ndarray | None:
    """The plant state (NX,) `run_closed_loop` starts ``traj`` from without ``x0``: the
    equilibrium of its first sample's operating point and feed-forward; None for a black-box
    plant (it starts itself). Computed once, it saves the solve in loops that run the same
    trajectory many times."""
    if getattr(params, "black_box", False):
        return None
    first = traj.iloc[0]
    return equilibrium(params, float(first["speed_rpm"]), float(first["fuel_mm3"]),
                       float(first["u_egr_ff_pct"]), float(first["u_vgt_ff_pct"])).x


def run_closed_loop(params: EngineParams, traj: pd.DataFrame, controller: Controller,
                    dt_s: float = 0.02, substeps: int = 4, sensors: Sensors | None = None,
                    x0: np.ndarray | None = None,
                    progress: Callable[[int, int], None] | None = None) -> pd.DataFrame:
    """Simulate the closed loop along ``traj`` (t_s, speed_rpm, fuel_mm3, p_im_trg_bar,
    x_egr_trg, u_egr_ff_pct, u_vgt_ff_pct). Starts at the equilibrium of the first sample's
    operating point with its feed-forward (or at plant state ``x0``).

    Returns one row per sample: t_s, speed_rpm, fuel_mm3, p_im_trg_bar, x_egr_trg, p_im_bar,
    x_egr (true plant values), p_im_meas_bar, x_egr_meas (what the controller saw),
    u_egr_pct, u_vgt_pct (applied), u_egr_ff_pct, u_vgt_ff_pct, solve_time_ms, iterations,
    qp_status, slack, fallback, active_input_bounds and active_state_bounds (bound rows active
    over the horizon), lambda. A controller with ``preview_steps`` = P > 0 gets
    ``preview=`` the targets of samples k..k+P (P + 1, 2), the last sample's repeated beyond
    the trajectory's end.
    """
    speed = traj["speed_rpm"].to_numpy(float)
    fuel = traj["fuel_mm3"].to_numpy(float)
    ref = traj[["p_im_trg_bar", "x_egr_trg"]].to_numpy(float)
    ff = traj[["u_egr_ff_pct", "u_vgt_ff_pct"]].to_numpy(float)
    n = speed.size
    n_pv = int(getattr(controller, "preview_steps", 0) or 0)
    # The targets with the last one repeated P times: row k..k+P is a view, not a copy.
    ref_pv = np.vstack([ref, np.repeat(ref[-1:], n_pv, axis=0)]) if n_pv > 0 else ref
    plant = make_plant(params, transient=True, dt_s=dt_s, substeps=substeps)
    if x0 is None:
        x0 = start_state(params, traj)
    state = (plant.start(speed[0], fuel[0], ff[0, 0], ff[0, 1]) if x0 is None   # a black box
             else plant.new_state(x0))
    y = np.empty(len(OUT))
    i_p, i_x, i_lam = OUT["p_im_pa"], OUT["x_egr"], OUT["lambda"]
    plant.outputs(state, speed[0], fuel[0], y=y, signals=READ)
    sens = sensors or Sensors()
    x_meas = sens.measure(y[i_p] / PA_PER_BAR, y[i_x])
    controller.reset(x_meas, ff[0].copy(), ff[0].copy())
    rec_true = np.empty((n, 2))
    rec_meas = np.empty((n, 2))
    rec_u = np.empty((n, 2))
    rec_lambda = np.empty(n)
    solve_ms = np.empty(n)
    iters = np.zeros(n, dtype=np.int64)
    slack = np.zeros(n)
    fallback = np.zeros(n, dtype=bool)
    active = np.zeros((n, 2), dtype=np.int64)
    status = np.empty(n, dtype=object)
    every = max(1, n // 20)
    for k in range(n):
        if k > 0:
            plant.outputs(state, speed[k], fuel[k], y=y, signals=READ)
            x_meas = sens.measure(y[i_p] / PA_PER_BAR, y[i_x])
        rec_true[k] = (y[i_p] / PA_PER_BAR, y[i_x])
        rec_meas[k] = x_meas
        rec_lambda[k] = y[i_lam]
        t0 = time.perf_counter()
        if n_pv > 0:
            u, info = controller.step(x_meas, ref[k], ff[k], speed[k], fuel[k],
                                      preview=ref_pv[k:k + n_pv + 1])
        else:
            u, info = controller.step(x_meas, ref[k], ff[k], speed[k], fuel[k])
        wall_ms = (time.perf_counter() - t0) * 1e3
        rec_u[k] = u
        solve_ms[k] = info.solve_time_ms if info.solve_time_ms > 0 else wall_ms
        iters[k], slack[k], fallback[k], status[k] = (info.iterations, info.slack,
                                                      info.fallback, str(info.status))
        active[k] = (info.active_input_bounds, info.active_state_bounds)
        plant.step(state, speed[k], fuel[k], u[0], u[1])
        if progress is not None and (k % every == 0 or k == n - 1):
            progress(k + 1, n)
    plant.release(state)
    return pd.DataFrame({
        "t_s": traj["t_s"].to_numpy(float), "speed_rpm": speed, "fuel_mm3": fuel,
        "p_im_trg_bar": ref[:, 0], "x_egr_trg": ref[:, 1],
        "p_im_bar": rec_true[:, 0], "x_egr": rec_true[:, 1],
        "p_im_meas_bar": rec_meas[:, 0], "x_egr_meas": rec_meas[:, 1],
        "u_egr_pct": rec_u[:, 0], "u_vgt_pct": rec_u[:, 1],
        "u_egr_ff_pct": ff[:, 0], "u_vgt_ff_pct": ff[:, 1],
        "solve_time_ms": solve_ms, "iterations": iters, "qp_status": status.astype(str),
        "slack": slack, "fallback": fallback, "active_input_bounds": active[:, 0],
        "active_state_bounds": active[:, 1], "lambda": rec_lambda,
    })


def step_trajectory(maps, speed_rpm: float, fuel_from_mm3: float, fuel_to_mm3: float,
                    t_before_s: float, t_after_s: float, dt_s: float) -> pd.DataFrame:
    """A fuel step at constant speed with set-points and feed-forward from the maps
    (``maps`` an airpath.engine.torque.OperatingMaps): the tuning and tip-in/out experiment."""
    n0 = int(round(t_before_s / dt_s))
    n1 = int(round(t_after_s / dt_s))
    fuel = np.r_[np.full(n0, fuel_from_mm3), np.full(n1, fuel_to_mm3)]
    speed = np.full(fuel.size, float(speed_rpm))
    look = maps.lookup(speed, fuel)
    return pd.DataFrame({"t_s": dt_s * np.arange(fuel.size) - t_before_s, "speed_rpm": speed,
                         "fuel_mm3": fuel, "p_im_trg_bar": look["p_im_bar"],
                         "x_egr_trg": look["x_egr"], "u_egr_ff_pct": look["u_egr_pct"],
                         "u_vgt_ff_pct": look["u_vgt_pct"]})
