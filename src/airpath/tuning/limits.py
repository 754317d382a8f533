"""The plant's response limit: the best step response any controller could give.

For one fuel-step experiment (a trajectory of ``airpath.closed_loop.step_trajectory``, the step
at t = 0) the inputs [u_egr_pct, u_vgt_pct] from the step instant on are optimised open loop on
the Case II plant with perfect knowledge (the nonlinear plant itself is the model, its state at
the step is known), within the actuator bounds. Before the step the inputs are the feed-forward.

Inputs are piecewise constant over blocks (:func:`block_layout`): ``block_s`` long over the first
``fine_s`` after the step, then each block ``growth`` times the previous one, at most
``max_block_s`` (the first seconds decide t90; later blocks only hold the settled value).

Objective [s], over the samples k from the step instant on (dt the sample period):

    J = sum_k dt * sum_o ((y_o,k - r_o,k) / s_o)^2
        + move_weight_s * sum_b sum_i ((u_i,b - u_i,b-1) / 100 %)^2

with both outputs o = p_im, x_egr weighted together, each normalised by its target step
s_o = max(|r_o(end) - r_o(before)|, floor_o) (``output_floor``, by default the calibration's
``min_step``: a smaller target change is not scored as a step by the metrics either, so its
errors count at the size of the smallest step that would be), and u_i,-1 the feed-forward before
the step. J is the integral of the squared normalised errors: a unit step left untracked for
1 s costs 1 s per output.

The optimiser starts at the feed-forward and keeps the bounds. Derivatives are forward
differences (one-sided away from an active bound, ``fd_step_pct`` of travel), all perturbed input
sequences and the nominal one simulated together as ONE batch of engines (``Plant.simulate`` on
n + 1 engines). ``solver="least_squares"`` (default): J is a sum of squares, so SciPy's bounded
Gauss-Newton (``least_squares``, method "trf") on the residuals, one batched Jacobian per
iteration and single-engine trial steps; ``solver="l-bfgs-b"``: ``minimize(method="L-BFGS-B")``
on J with the batched gradient. On the study's cases the first reaches a lower J in a third of
the CPU (docs/response-limits.md). ``max_iterations`` is least_squares' max_nfev (residual
evaluations, about one per iteration) or L-BFGS-B's maxiter.

The optimal response is returned as a closed-loop-like table (the columns of
``airpath.closed_loop.run_closed_loop`` that describe the physics), so the metrics are those of
the controllers: ``airpath.tuning.experiment.step_response_metrics``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.optimize import least_squares, minimize

from airpath.engine.model import OUT
from airpath.engine.params import EngineParams
from airpath.engine.simulate import Plant, PlantState
from airpath.errors import InputError
from airpath.tuning.config import LimitSettings
from airpath.tuning.experiment import step_cases, step_response_metrics, tip_in_out_steps
from airpath.tuning.objective import OUTPUTS, effective_t90_s
from airpath.units import PA_PER_BAR

DEFAULT_FLOOR = {"p_im": 0.02, "x_egr": 0.01}   # the calibration's min_step [bar, -]
SERIES_COLUMNS = ("t_s", "speed_rpm", "fuel_mm3", "p_im_trg_bar", "x_egr_trg", "p_im_bar",
                  "x_egr", "u_egr_pct", "u_vgt_pct", "u_egr_ff_pct", "u_vgt_ff_pct", "lambda")
TABLE_COLUMNS = ("region", "point", "speed_rpm", "fuel_mm3", "fuel_to_mm3", "case", "output",
                 "t90_s", "t90_eff_s", "t90_first_s", "overshoot_pct", "steady_state_error_pct",
                 "max_progress", "status", "objective_s", "objective_ff_s", "iterations",
                 "evaluations", "converged", "n_blocks", "run_time_cpu_s")


def block_layout(n_samples: int, dt_s: float, block_s: float = 0.1, fine_s: float = 2.0,
                 growth: float = 1.5, max_block_s: float = 2.0) -> np.ndarray:
    """Block index (n_samples,) of every sample after the step: whole samples per block,
    ``block_s`` until ``fine_s``, then growing by ``growth`` up to ``max_block_s``."""
    if n_samples < 1:
        raise InputError("response limit", "n_samples", ">= 1 sample after the step", n_samples)
    lengths: list[int] = []
    total, length = 0, float(block_s)
    while total < n_samples:
        if lengths and total * dt_s >= fine_s - 1e-9:
            length = min(length * growth, max_block_s)
        n = min(max(1, int(round(length / dt_s))), n_samples - total)
        lengths.append(n)
        total += n
    return np.repeat(np.arange(len(lengths)), lengths)


def _replicate(state: PlantState, n: int) -> PlantState:
    return PlantState(np.repeat(state.x, n, axis=0), np.repeat(state.buf, n, axis=0), state.pos)


def _check_traj(traj: pd.DataFrame) -> None:
    need = ("t_s", "speed_rpm", "fuel_mm3", "p_im_trg_bar", "x_egr_trg", "u_egr_ff_pct",
            "u_vgt_ff_pct")
    for col in need:
        if col not in traj.columns:
            raise InputError("step trajectory", col, "column present", "missing")


def response_limit(params: EngineParams, traj: pd.DataFrame, x0: np.ndarray, dt_s: float,
                   substeps: int, u_min, u_max, *, block_s: float = 0.1, fine_s: float = 2.0,
                   growth: float = 1.5, max_block_s: float = 2.0, move_weight_s: float = 0.01,
                   output_floor: dict[str, float] | None = None, fd_step_pct: float = 0.1,
                   max_iterations: int = 20, solver: str = "least_squares",
                   output_weights=(1.0, 1.0), overshoot_weight: float = 1.0
                   ) -> tuple[pd.DataFrame, dict]:
    """The optimal open-loop response of the Case II plant to the step of ``traj`` from the
    equilibrium ``x0``; see the module docstring for the objective. output_weights (2,)
    multiply the normalised errors of p_im and x_egr; overshoot_weight multiplies an error
    beyond the target in the step's direction (1: the module's J; larger: the least overshoot
    the plant allows for its speed, benchmarks/overshoot_limit.py).

    Returns (df, info): df one row per sample of ``traj`` with SERIES_COLUMNS (the column names
    of ``run_closed_loop``; u_* the optimised inputs, feed-forward before the step); info the
    objective [s] at the optimum and of the feed-forward inputs, iterations, evaluations
    (batched simulations), converged, n_blocks, cpu_s (process time) and the scales s_o.
    """
    t_cpu = time.process_time()
    _check_traj(traj)
    lo = np.asarray(u_min, dtype=float).reshape(2)
    hi = np.asarray(u_max, dtype=float).reshape(2)
    if not np.all(hi > lo):
        raise InputError("response limit", "u_min/u_max", "u_max > u_min per input",
                         (list(lo), list(hi)))
    t = traj["t_s"].to_numpy(float)
    post = t >= -1e-9 * dt_s
    if not post.any() or post.all():
        raise InputError("step trajectory", "t_s", "samples before and after the step at t=0")
    k0 = int(np.argmax(post))
    speed = traj["speed_rpm"].to_numpy(float)
    fuel = traj["fuel_mm3"].to_numpy(float)
    ref = traj[["p_im_trg_bar", "x_egr_trg"]].to_numpy(float)
    ff = np.clip(traj[["u_egr_ff_pct", "u_vgt_ff_pct"]].to_numpy(float), lo, hi)
    n_post = t.size - k0
    floor = {**DEFAULT_FLOOR, **(output_floor or {})}
    scale = np.array([max(abs(ref[-1, i] - ref[k0 - 1, i]), float(floor[o]))
                      for i, o in enumerate(OUTPUTS)])

    if getattr(params, "black_box", False):
        from airpath.engines import BLACK_BOX_SKIPS

        raise InputError("config: plant", "kind", "the built-in engine for response_limits: "
                         + BLACK_BOX_SKIPS["response_limits"], "fmu")
    plant = Plant(params, transient=True, dt_s=dt_s, substeps=substeps)
    state0 = plant.new_state(x0)
    y_pre = plant.simulate(state0, speed[:k0], fuel[:k0], ff[:k0, 0], ff[:k0, 1])[0]
    blocks = block_layout(n_post, dt_s, block_s, fine_s, growth, max_block_s)
    nb = int(blocks[-1]) + 1
    nv = 2 * nb
    width = hi - lo
    # decision variables z in [0, 1]: z = (u - lo) / (hi - lo), EGR blocks then VGT blocks
    u_prev = ff[k0 - 1]
    sp, fu = speed[k0:], fuel[k0:]
    r = ref[k0:]
    h = float(fd_step_pct) / 100.0 * 100.0 / width   # step in z for fd_step_pct of travel [%]
    h = np.repeat(h, nb)    # per variable, EGR blocks then VGT blocks

    def inputs(z):   # (m, nv) -> (m, n_post) EGR, VGT
        u_e = lo[0] + width[0] * z[:, :nb]
        u_v = lo[1] + width[1] * z[:, nb:]
        return u_e[:, blocks], u_v[:, blocks]

    sq_dt, sq_w = np.sqrt(dt_s), np.sqrt(move_weight_s)
    out_w = np.asarray(output_weights, float).reshape(2)
    direction = np.sign(ref[-1] - ref[k0 - 1])   # of each target's step

    def residuals(z):    # (m, nv) -> residuals (m, 2 n_post + 2 nb), J = sum of squares
        m = z.shape[0]
        u_e, u_v = inputs(z)
        st = _replicate(state0, m)
        y = plant.simulate(st, np.broadcast_to(sp, (m, n_post)),
                           np.broadcast_to(fu, (m, n_post)), u_e, u_v)
        e_p = out_w[0] * (y[:, :, OUT["p_im_pa"]] / PA_PER_BAR - r[:, 0]) / scale[0]
        e_x = out_w[1] * (y[:, :, OUT["x_egr"]] - r[:, 1]) / scale[1]
        if overshoot_weight != 1.0:
            e_p = np.where(e_p * direction[0] > 0, overshoot_weight * e_p, e_p)
            e_x = np.where(e_x * direction[1] > 0, overshoot_weight * e_x, e_x)
        ub = np.stack([lo[0] + width[0] * z[:, :nb], lo[1] + width[1] * z[:, nb:]], axis=2)
        du = np.diff(np.concatenate([np.broadcast_to(u_prev, (m, 1, 2)), ub], axis=1), axis=1)
        res = np.concatenate([sq_dt * e_p, sq_dt * e_x, sq_w * du.reshape(m, -1) / 100.0],
                             axis=1)
        res[~np.isfinite(res)] = 1e6
        return res, y

    def costs(z):
        res, y = residuals(z)
        return np.sum(res ** 2, axis=1), y

    def perturbed(zv):   # the nominal and every forward-perturbed vector, one batch
        step = np.where(zv + h <= 1.0, h, -h)
        z = np.repeat(zv[None, :], nv + 1, axis=0)
        z[1 + np.arange(nv), np.arange(nv)] += step
        return z, step

    n_eval = [0]

    def fun(zv):
        z, step = perturbed(np.clip(zv, 0.0, 1.0))
        j, _ = costs(z)
        n_eval[0] += 1
        return float(j[0]), (j[1:] - j[0]) / step

    def lsq_fun(zv):
        n_eval[0] += 1
        return residuals(np.clip(zv, 0.0, 1.0)[None, :])[0][0]

    def lsq_jac(zv):
        z, step = perturbed(np.clip(zv, 0.0, 1.0))
        res, _ = residuals(z)
        n_eval[0] += 1
        return ((res[1:] - res[0]) / step[:, None]).T

    z_ff = np.concatenate([
        np.array([ff[k0:][blocks == b, i].mean() for b in range(nb)]) for i in (0, 1)])
    z_ff = (z_ff - np.repeat(lo, nb)) / np.repeat(width, nb)
    j_ff = float(costs(z_ff[None, :])[0][0])
    if solver == "l-bfgs-b":
        res = minimize(fun, z_ff, jac=True, method="L-BFGS-B", bounds=[(0.0, 1.0)] * nv,
                       options={"maxiter": int(max_iterations), "ftol": 1e-9, "gtol": 1e-7})
        n_iter = int(res.nit)
    elif solver == "least_squares":
        res = least_squares(lsq_fun, z_ff, jac=lsq_jac, bounds=(0.0, 1.0), method="trf",
                            x_scale="jac", max_nfev=int(max_iterations), ftol=1e-8,
                            xtol=1e-8, gtol=1e-8)
        n_iter = int(res.njev)
    else:
        raise InputError("response limit", "solver", "'l-bfgs-b' or 'least_squares'", solver)
    z_opt = np.clip(res.x, 0.0, 1.0)
    j_opt, y_post = costs(z_opt[None, :])
    if not float(j_opt[0]) <= j_ff:   # never worse than the start (a failed line search)
        z_opt, j_opt = z_ff, np.array([j_ff])
        y_post = costs(z_opt[None, :])[1]
    u_e, u_v = inputs(z_opt[None, :])
    y = np.concatenate([y_pre, y_post[0]], axis=0)
    df = pd.DataFrame({
        "t_s": t, "speed_rpm": speed, "fuel_mm3": fuel,
        "p_im_trg_bar": ref[:, 0], "x_egr_trg": ref[:, 1],
        "p_im_bar": y[:, OUT["p_im_pa"]] / PA_PER_BAR, "x_egr": y[:, OUT["x_egr"]],
        "u_egr_pct": np.r_[ff[:k0, 0], u_e[0]], "u_vgt_pct": np.r_[ff[:k0, 1], u_v[0]],
        "u_egr_ff_pct": ff[:, 0], "u_vgt_ff_pct": ff[:, 1], "lambda": y[:, OUT["lambda"]],
    })
    info = {"objective_s": float(j_opt[0]), "objective_ff_s": j_ff, "iterations": n_iter,
            "evaluations": int(n_eval[0]), "converged": bool(res.success),
            "message": str(res.message), "n_blocks": nb,
            "scale_p_im_bar": float(scale[0]), "scale_x_egr": float(scale[1]),
            "cpu_s": time.process_time() - t_cpu}
    return df, info


@dataclass
class LimitCase:
    """One experiment of the response-limit table: region (0 for the tip-in/out), point label,
    case ('rise'/'fall' or 'tip_in'/'tip_out'), trajectory and starting equilibrium."""

    region: int
    speed_rpm: float
    fuel_mm3: float
    case: str
    traj: pd.DataFrame
    x0: np.ndarray

    @property
    def point(self) -> str:
        return f"{self.speed_rpm:g}/{self.fuel_mm3:g}"


def calibration_limit_cases(params: EngineParams, maps, points, exp, dt_s: float
                            ) -> list[LimitCase]:
    """The calibration's fuel steps (airpath.tuning.experiment.step_cases) at ``points``
    (OperatingPoints of one region) as LimitCases."""
    return [LimitCase(int(c.point.region), float(c.point.speed_rpm), float(c.point.fuel_mm3),
                      c.case, c.traj, c.x0)
            for c in step_cases(params, maps, points, exp, dt_s)]


def tip_limit_cases(params: EngineParams, maps, speed_rpm: float, fuel_low_mm3: float,
                    fuel_high_mm3: float, t_before_s: float, t_after_s: float, dt_s: float
                    ) -> list[LimitCase]:
    """The tip-in (low -> high fuel) and tip-out (high -> low) of config closed_loop.tip_in_out,
    as the tip_in_out rule runs them (airpath.tuning.experiment.tip_in_out_steps); region 0, point =
    the starting point."""
    return [LimitCase(0, float(speed_rpm), f0, case, traj, x0)
            for case, f0, traj, x0 in tip_in_out_steps(params, maps, speed_rpm, fuel_low_mm3,
                                                       fuel_high_mm3, t_before_s, t_after_s,
                                                       dt_s)]


def empty_limit_table() -> pd.DataFrame:
    """The response-limit table with its columns and no row (a region without grid points)."""
    types = {"region": "int64", "speed_rpm": "float64", "fuel_mm3": "float64",
             "fuel_to_mm3": "float64", "t90_s": "float64", "t90_eff_s": "float64",
             "t90_first_s": "float64",
             "overshoot_pct": "float64", "steady_state_error_pct": "float64",
             "max_progress": "float64", "objective_s": "float64", "objective_ff_s": "float64",
             "iterations": "int64", "evaluations": "int64", "converged": "bool",
             "n_blocks": "int64", "run_time_cpu_s": "float64"}
    return pd.DataFrame({c: pd.Series(dtype=types.get(c, "object")) for c in TABLE_COLUMNS})


def response_limits(params: EngineParams, cases: list[LimitCase], dt_s: float, substeps: int,
                    u_min, u_max, desired: dict, min_step: dict[str, float] | None = None,
                    settings: LimitSettings | None = None, log=None
                    ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """:func:`response_limit` of every case and its metrics (as for the controllers:
    ``step_response_metrics(df, desired, min_step)``; desired the G(z) of each output).

    Returns (table, series): table one row per (case, output) with TABLE_COLUMNS (t90_s inf
    where 90 % is not held by the end of the window, NaN for a target change below min_step);
    series the optimal responses, one row per sample, with region, point and case columns.
    """
    s = settings or LimitSettings()
    floor = {**DEFAULT_FLOOR, **(min_step or {})}
    rows, runs = [], []
    for c in cases:
        df, info = response_limit(params, c.traj, c.x0, dt_s, substeps, u_min, u_max,
                                  block_s=s.block_s, fine_s=s.fine_s, growth=s.growth,
                                  max_block_s=s.max_block_s, move_weight_s=s.move_weight_s,
                                  output_floor=floor, fd_step_pct=s.fd_step_pct,
                                  max_iterations=s.max_iterations, solver=s.solver)
        metrics = step_response_metrics(df, desired, min_step)
        for o in OUTPUTS:
            m = metrics[o]
            rows.append({"region": int(c.region), "point": c.point, "speed_rpm": c.speed_rpm,
                         "fuel_mm3": c.fuel_mm3, "fuel_to_mm3": float(c.traj.fuel_mm3.iloc[-1]),
                         "case": c.case, "output": o, "t90_s": m.t90_s,
                         # graded like the search grades a controller (NaN: no step)
                         "t90_eff_s": effective_t90_s(m) if m.valid else float("nan"),
                         "t90_first_s": m.t90_first_s, "overshoot_pct": m.overshoot_pct,
                         "steady_state_error_pct": m.steady_state_error_pct,
                         "max_progress": m.max_progress, "status": m.status,
                         "objective_s": info["objective_s"],
                         "objective_ff_s": info["objective_ff_s"],
                         "iterations": info["iterations"], "evaluations": info["evaluations"],
                         "converged": info["converged"], "n_blocks": info["n_blocks"],
                         "run_time_cpu_s": info["cpu_s"]})
        if log is not None:
            log.info("%s %s: J %.4f s (feed-forward %.4f s), %d iterations, %d batched "
                     "simulations, %.1f s CPU; t90 p_im %s s, x_egr %s s", c.point, c.case,
                     info["objective_s"], info["objective_ff_s"], info["iterations"],
                     info["evaluations"], info["cpu_s"], _fmt(metrics["p_im"].t90_s),
                     _fmt(metrics["x_egr"].t90_s))
        df.insert(0, "case", c.case)
        df.insert(0, "point", c.point)
        df.insert(0, "region", int(c.region))
        runs.append(df)
    if not rows:
        return empty_limit_table(), pd.DataFrame(columns=["region", "point", "case",
                                                          *SERIES_COLUMNS])
    table = pd.DataFrame(rows, columns=list(TABLE_COLUMNS))
    return table, pd.concat(runs, ignore_index=True)


def _fmt(v: float) -> str:
    return "n/a" if not math.isfinite(v) else f"{v:.2f}"
