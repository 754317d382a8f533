"""Error statistics: per-point one-step / free-run MAE and the study's Table I.

State columns are airpath.lpv.STATE_NAMES = (p_im_bar, x_egr); x arrays are (n, 2) in bar and
[-], inputs (n, m) in % and mm^3/stroke.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from airpath.errors import InputError
from airpath.lpv import STATE_NAMES
from airpath.lti import free_run, one_step, rate_predict
from airpath.metrics import TRACKING_ERROR_COLUMNS, change_column, change_pct
from airpath.structure import ModelStructure

# The MPC's horizon (N = 50 at 20 ms): prediction errors are measured this far ahead.
H_STEPS = 50

# Table I: the closed-loop tables' error statistics (the same |x_model - x_plant| statistics,
# so the tables read alike), then their change against the reference model.
TABLE_COLUMNS = [
    "cycle",
    "model",
    *TRACKING_ERROR_COLUMNS,
    *(change_column(c) for c in TRACKING_ERROR_COLUMNS),
]


def point_errors(A, B, x_ss, u_ss, x, u, prefix: str = "",
                 structure: ModelStructure | None = None,
                 horizon: int = H_STEPS) -> dict[str, float]:
    """One-step, free-run and h-step mean absolute errors of the local model on one series.

    x (n, 2) measured states, u (n, m) inputs, x_ss (2,), u_ss (m,); A (2, 2) or A_lags
    (na, 2, 2) and B (2, p) of ``structure`` (default: the first-order model, B (2, m)).
    One-step: x_hat[k+1] from the measured x[k], x[k-1], ...; free run: the same recursion
    fed with its own x_hat from the first h = structure.history measured samples; both
    averaged over k = h..n-1. h-step: the rate-based prediction ``horizon`` steps ahead (as
    the MPC predicts, ``simulate.rate_predict``) from every sample k >= h with k + horizon < n,
    error at k + horizon. Keys ``{prefix}onestep_mae_p_im_bar``, ``..._x_egr``,
    ``{prefix}freerun_mae_...``, ``{prefix}h50_mae_...`` (for horizon 50).
    """
    x = np.asarray(x, dtype=float)
    dx = x - np.asarray(x_ss, dtype=float)
    du = np.asarray(u, dtype=float) - np.asarray(u_ss, dtype=float)
    st = structure or ModelStructure.first_order(du.shape[1])
    A = np.asarray(A, dtype=float)
    A = A if A.ndim == 3 else A[None]
    U = st.lagged_inputs(du)
    h = st.history
    out = {}
    preds = (("onestep", one_step(A, B, dx, U)), ("freerun", free_run(A, B, dx[:h], U)))
    for kind, pred in preds:
        mae = np.mean(np.abs(pred[h:] - dx[h:]), axis=0)
        for name, v in zip(STATE_NAMES, mae, strict=True):
            out[f"{prefix}{kind}_mae_{name}"] = float(v)
    starts = np.arange(h, dx.shape[0] - horizon)
    if starts.size:
        mae = np.mean(np.abs(rate_predict(A, B, dx, U, starts, horizon) - dx[starts + horizon]),
                      axis=0)
    else:
        mae = np.full(2, np.nan)
    for name, v in zip(STATE_NAMES, mae, strict=True):
        out[f"{prefix}h{horizon}_mae_{name}"] = float(v)
    return out


def error_table(
    cycle: str, plant_x, predictions: dict, reference: str = "A", ddof: int = 1
) -> pd.DataFrame:
    """Table I of the study: mean and std of |prediction - plant| per model and state.

    plant_x (n, 2) plant states [bar, -]; predictions {model name: (n, 2)} on the same samples.
    e = |x_model - x_plant| over all n samples; mean = e.mean(), std = e.std(ddof=ddof)
    (default ddof=1, the sample std, as MATLAB's std). change_* =
    :func:`airpath.metrics.change_pct` (stat, stat_ref) = 100 (stat - stat_ref) / stat_ref
    against the reference model (negative = smaller error than the reference; the reference
    row is 0; NaN if the reference statistic is 0). One row per model, the reference first,
    then in dict order.
    """
    src = f"error table {cycle}"
    plant = np.asarray(plant_x, dtype=float)
    if plant.ndim != 2 or plant.shape[1] != 2:
        raise InputError(src, "plant_x", "shape (n, 2)", plant.shape)
    if not np.all(np.isfinite(plant)):
        raise InputError(src, "plant_x", "finite values", "NaN/inf")
    if reference not in predictions:
        raise InputError(
            src,
            "predictions",
            f"a prediction for reference model {reference!r}",
            sorted(predictions),
        )
    stats = {}
    for name in [reference] + [k for k in predictions if k != reference]:
        pred = np.asarray(predictions[name], dtype=float)
        if pred.shape != plant.shape:
            raise InputError(src, f"predictions[{name!r}]", f"shape {plant.shape}", pred.shape)
        if not np.all(np.isfinite(pred)):
            raise InputError(src, f"predictions[{name!r}]", "finite values", "NaN/inf")
        e = np.abs(pred - plant)
        stats[name] = (e.mean(axis=0), e.std(axis=0, ddof=ddof))
    ref_mean, ref_std = stats[reference]
    ref_stats = (*ref_mean, *ref_std)  # in TRACKING_ERROR_COLUMNS order
    rows = []
    for name, (mean, std) in stats.items():
        row = {"cycle": cycle, "model": name}
        row.update(zip(TRACKING_ERROR_COLUMNS, (*mean, *std), strict=True))
        for col, ref in zip(TRACKING_ERROR_COLUMNS, ref_stats, strict=True):
            row[change_column(col)] = change_pct(row[col], ref)
        rows.append(row)
    return pd.DataFrame(rows, columns=TABLE_COLUMNS)
