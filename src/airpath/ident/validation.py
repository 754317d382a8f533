"""Open-loop validation of the LPV models over a test cycle (the study's Table I).

The Case II plant is driven by the feed-forward inputs along the cycle with a random +-5 %
perturbation of EGR and VGT at every controller step (to stand in for closed-loop activity);
the LPV models are simulated with the same inputs and operating points from the same initial
state, and their predictions of p_im and x_egr are compared with the plant's.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from airpath.engine.params import EngineParams
from airpath.engine.plant import make_plant
from airpath.engine.simulate import p_im_bar_x_egr
from airpath.errors import InputError
from airpath.ident.metrics import H_STEPS, error_table
from airpath.lpv import LPVModel


def perturbed_feedforward(traj: pd.DataFrame, fraction: float, seed: int) -> np.ndarray:
    """EGR [% open] and VGT [% closed] inputs (n, 2): feed-forward times (1 + fraction * U(-1, 1)),
    drawn independently at every step and for each actuator, clipped to [0, 100] %."""
    if not 0.0 <= fraction < 1.0:
        raise InputError("config: validation", "perturbation_fraction", "a value in [0, 1)",
                         fraction)
    rng = np.random.default_rng(seed)
    ff = traj[["u_egr_ff_pct", "u_vgt_ff_pct"]].to_numpy(float)
    return np.clip(ff * (1.0 + fraction * rng.uniform(-1.0, 1.0, ff.shape)), 0.0, 100.0)


def open_loop_validation(params: EngineParams, traj: pd.DataFrame, models: dict[str, LPVModel],
                         fraction: float, seed: int, dt_s: float, substeps: int) -> pd.DataFrame:
    """Plant (Case II) and LPV free-run predictions along a cycle trajectory (t_s, speed_rpm,
    fuel_mm3, u_egr_ff_pct, u_vgt_ff_pct, ...). Returns t_s, speed_rpm, fuel_mm3, u_egr_pct,
    u_vgt_pct, p_im_bar, x_egr (plant) and p_im_bar_<name>, x_egr_<name> for each model name
    (e.g. 'A_delayed')."""
    u = perturbed_feedforward(traj, fraction, seed)
    speed = traj["speed_rpm"].to_numpy(float)
    fuel = traj["fuel_mm3"].to_numpy(float)
    plant = make_plant(params, transient=True, dt_s=dt_s, substeps=substeps)
    state = plant.start(speed[0], fuel[0], float(traj["u_egr_ff_pct"].iloc[0]),
                        float(traj["u_vgt_ff_pct"].iloc[0]))
    out = plant.simulate(state, speed, fuel, u[:, 0], u[:, 1],
                         signals=("p_im_bar", "x_egr"))[0]
    plant.release(state)
    x_plant = np.column_stack(p_im_bar_x_egr(out))
    res = pd.DataFrame({"t_s": traj["t_s"].to_numpy(float), "speed_rpm": speed, "fuel_mm3": fuel,
                        "u_egr_pct": u[:, 0], "u_vgt_pct": u[:, 1],
                        "p_im_bar": x_plant[:, 0], "x_egr": x_plant[:, 1]})
    inputs = np.column_stack([u, fuel])
    for name, lpv in models.items():
        pred = lpv.simulate(x_plant[0], inputs, speed, fuel)
        res[f"p_im_bar_{name}"] = pred[:, 0]
        res[f"x_egr_{name}"] = pred[:, 1]
        res[f"x_egr_{name}_linear"] = lpv.simulate(x_plant[0], inputs, speed, fuel,
                                                   x_range=None)[:, 1]
    return res


def predictions(res: pd.DataFrame, names) -> dict[str, np.ndarray]:
    """The (n, 2) predictions of each model from a validation table."""
    return {n: res[[f"p_im_bar_{n}", f"x_egr_{n}"]].to_numpy() for n in names}


def model_key(model: str, structure: str) -> str:
    """Column suffix of a model in a validation series: 'A_delayed', 'C_first_order'."""
    return f"{model}_{structure}"


def median_time_constants_s(lpv: LPVModel, dt_s: float) -> np.ndarray:
    """Median over the nodes of each state's own time constant -dt / ln(r) [s] (2,), r the
    largest root modulus of the state's own autoregression z^na - sum_a A_a[i, i] z^(na-a)
    (A_ii itself for one state lag); nodes where r is not in (0, 1) are left out."""
    A = lpv.A_lags.reshape(-1, lpv.structure.na, 2, 2)
    tau = np.full((A.shape[0], 2), np.nan)
    for n in range(A.shape[0]):
        for i in range(2):
            r = np.max(np.abs(np.roots(np.concatenate([[1.0], -A[n, :, i, i]]))))
            if 0.0 < r < 1.0:
                tau[n, i] = -dt_s / np.log(r)
    return np.array([np.median(t[np.isfinite(t)]) if np.isfinite(t).any() else np.inf
                     for t in tau.T])


def _linear_min(res: pd.DataFrame, key: str) -> float:
    col = f"x_egr_{key}_linear"
    return float(res[col].min()) if col in res else float("nan")


def validation_table(cycle: str, res: pd.DataFrame, models: dict[tuple[str, str], LPVModel],
                     structures, horizon: int = H_STEPS, dt_s: float = 0.02) -> pd.DataFrame:
    """Table I per structure, plus what the MPC asks of a model and the free-run range.

    res: ``open_loop_validation`` output whose model columns are ``model_key(model,
    structure)``; models {(model, structure): LPVModel}; structures in the order of the rows.
    Per structure the study's Table I (``error_table``, reference Model A of the same
    structure), then mean_abs_err_p_im_bar_h50 / mean_abs_err_x_egr_h50: the rate-based
    prediction ``horizon`` steps ahead from every sample (``LPVModel.rate_predictions``, the
    plant's states and inputs), and freerun_{min,max}_{p_im_bar,x_egr}: the range of the free
    run (freerun_min_x_egr_linear: the linear model's own minimum, without the physical
    saturation), and time_constant_{p_im,x_egr}_s: the median over the nodes of each state's own
    time constant (``median_time_constants_s``). Columns: structure, then
    ``metrics.TABLE_COLUMNS``, then those.
    """
    x = res[["p_im_bar", "x_egr"]].to_numpy(float)
    u = res[["u_egr_pct", "u_vgt_pct", "fuel_mm3"]].to_numpy(float)
    speed, fuel = res["speed_rpm"].to_numpy(float), res["fuel_mm3"].to_numpy(float)
    frames = []
    for st in structures:
        names = sorted(m for m, s in models if s == st)
        preds = {m: res[[f"p_im_bar_{model_key(m, st)}", f"x_egr_{model_key(m, st)}"]]
                 .to_numpy(float) for m in names}
        table = error_table(cycle, x, preds)
        extra = []
        for m in table["model"]:
            starts, x_hat = models[(m, st)].rate_predictions(x, u, speed, fuel, horizon)
            err = np.mean(np.abs(x_hat - x[starts + horizon]), axis=0)
            free = preds[m]
            tau = median_time_constants_s(models[(m, st)], dt_s)
            extra.append({f"mean_abs_err_p_im_bar_h{horizon}": err[0],
                          f"mean_abs_err_x_egr_h{horizon}": err[1],
                          "freerun_min_p_im_bar": free[:, 0].min(),
                          "freerun_max_p_im_bar": free[:, 0].max(),
                          "freerun_min_x_egr": free[:, 1].min(),
                          "freerun_max_x_egr": free[:, 1].max(),
                          "freerun_min_x_egr_linear": _linear_min(res, model_key(m, st)),
                          "time_constant_p_im_s": tau[0], "time_constant_x_egr_s": tau[1]})
        table = pd.concat([table, pd.DataFrame(extra)], axis=1)
        table.insert(0, "structure", st)
        frames.append(table)
    return pd.concat(frames, ignore_index=True)
