"""The report's summary, the answer first: per cycle window, each controller's mean |e| of p_im
and x_egr with the change against feed-forward only, beside what the plant allows (the cycle
limits of tables/cycle_limits.csv); the tip-in/out t90 against the plant's response limit; the
controller step times against the control period; how many findings hold.

Every number comes from the tables passed in (the closed-loop, cycle-limits and tip-in/out
tables as written by the study); nothing is typed in here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from airpath.study import CONTROLLERS, CYCLE_LIMITS, MPC_CONTROLLERS

ERRORS = {"p_im": "mean_abs_err_p_im_bar", "x_egr": "mean_abs_err_x_egr"}
OUTPUTS = tuple(ERRORS)
DIRECTIONS = ("tip_in", "tip_out")
#: The order of the summary's rows: the baselines, the study's MPCs, then the rows beyond it.
ORDER = ("ff_only", "pi", "mpc_A", "mpc_B", "mpc_C", "mpc_C_fuel_off", "mpc_A_preview")
SUMMARY_COLUMNS = ("kind", "name", "label", "mean_abs_err_p_im_bar", "change_p_im_vs_ff_pct",
                   "mean_abs_err_x_egr", "change_x_egr_vs_ff_pct", "solve_time_median_ms",
                   "solve_time_p99_ms")


def controller_order(names: Sequence[str]) -> list[str]:
    """``names`` in the summary's order (unknown names last, in their order)."""
    known = [n for n in ORDER if n in names]
    return known + [n for n in names if n not in ORDER]


def label(name: str) -> str:
    """The report's short name of a controller ('mpc_A' -> 'MPC-A')."""
    return CONTROLLERS[name].short if name in CONTROLLERS else name


def limit_label(row: Mapping) -> str:
    """The summary's name of a cycle limit (a row of tables/cycle_limits.csv)."""
    name = str(row["limit"])
    if name == "causal":
        return "limit: causal"
    if name == "causal_p_im":
        return "limit: causal, p_im end"
    if name == "preview":
        return f"limit: {float(row.get('preview_s', float('nan'))):g} s preview"
    return f"limit: {name}"


def _change(v: float, ref: float) -> float:
    return 100.0 * (v / ref - 1.0) if ref > 0 else float("nan")


def cycle_summary(closed_loop: pd.DataFrame, limits: pd.DataFrame | None) -> pd.DataFrame:
    """One row per controller of one cycle's closed-loop table (kind 'controller', in ORDER),
    then one per cycle limit of that cycle (kind 'limit', in CYCLE_LIMITS order): both mean
    |e| [bar, -], their change against feed-forward only [%] (NaN without an ff_only row) and
    the controller step time median and p99 [ms] (NaN for the limits). Columns
    SUMMARY_COLUMNS."""
    ctl = closed_loop.set_index("controller")
    ff = ctl.loc["ff_only"] if "ff_only" in ctl.index else None
    rows = []

    def errors(r) -> dict:
        out = {}
        for o, col in ERRORS.items():
            v = float(r[col])
            out[col] = v
            out[f"change_{o}_vs_ff_pct"] = _change(v, float(ff[col])) if ff is not None \
                else float("nan")
        return out

    for name in controller_order(list(ctl.index)):
        r = ctl.loc[name]
        rows.append({"kind": "controller", "name": name, "label": label(name), **errors(r),
                     "solve_time_median_ms": float(r.get("solve_time_median_ms", np.nan)),
                     "solve_time_p99_ms": float(r.get("solve_time_p99_ms", np.nan))})
    if limits is not None and len(closed_loop):
        cycle = str(closed_loop["cycle"].iloc[0])
        lim = limits[limits["cycle"] == cycle].set_index("limit")
        for name in [n for n in CYCLE_LIMITS if n in lim.index] + \
                [n for n in lim.index if n not in CYCLE_LIMITS]:
            r = lim.loc[name]
            rows.append({"kind": "limit", "name": name,
                         "label": limit_label({"limit": name, **r.to_dict()}), **errors(r),
                         "solve_time_median_ms": float("nan"),
                         "solve_time_p99_ms": float("nan")})
    return pd.DataFrame(rows, columns=list(SUMMARY_COLUMNS))


def tip_summary(tip: pd.DataFrame, baselines: pd.DataFrame | None = None) -> pd.DataFrame:
    """t90 [s] of p_im and x_egr after the tip-in and the tip-out: one row per controller of
    the tip-in/out table and of the baselines' (feed-forward only, PI), in ORDER's order with
    the MPCs first, then a row 'limit' with the plant's response limit (the table's
    response_time_{o}_limit_s). Columns name, label, t90_{direction}_{o}_s; inf = never
    within 90 % of the change."""
    frames = [tip] + ([baselines] if baselines is not None else [])
    table = pd.concat(frames, ignore_index=True)
    names = list(dict.fromkeys(table.controller))
    mpcs = [n for n in controller_order(names) if n in MPC_CONTROLLERS]
    order = mpcs + [n for n in controller_order(names) if n not in mpcs]
    cols = [f"t90_{d}_{o}_s" for d in DIRECTIONS for o in OUTPUTS]
    rows = []
    t = table.set_index(["controller", "direction"])
    for name in order:
        row = {"name": name, "label": label(name)}
        for d in DIRECTIONS:
            for o in OUTPUTS:
                key = (name, d)
                row[f"t90_{d}_{o}_s"] = (float(t.loc[key, f"response_time_{o}_s"])
                                         if key in t.index else float("nan"))
        rows.append(row)
    lim = {"name": "limit", "label": "limit (the plant's best)"}
    for d in DIRECTIONS:
        for o in OUTPUTS:
            col = f"response_time_{o}_limit_s"
            vals = table.loc[table.direction == d, col].to_numpy(float) if col in table else []
            lim[f"t90_{d}_{o}_s"] = float(vals[0]) if len(vals) else float("nan")
    rows.append(lim)
    return pd.DataFrame(rows, columns=["name", "label", *cols])


def step_time_summary(closed_loop: pd.DataFrame, period_ms: float) -> dict | None:
    """The MPCs' step times of one cycle: the largest median and p99 [ms] over the MPC rows,
    with the controller names, and the p99 as a share of the period [%]; also the largest
    maximum and the QP fallbacks in total. None without an MPC row."""
    m = closed_loop[closed_loop.controller.astype(str).isin(MPC_CONTROLLERS)]
    if m.empty or "solve_time_p99_ms" not in m:
        return None
    i_med = int(np.argmax(m.solve_time_median_ms.to_numpy()))
    i_p99 = int(np.argmax(m.solve_time_p99_ms.to_numpy()))
    i_max = int(np.argmax(m.solve_time_max_ms.to_numpy()))
    p99 = float(m.solve_time_p99_ms.iloc[i_p99])
    return {"median_ms": float(m.solve_time_median_ms.iloc[i_med]),
            "median_of": str(m.controller.iloc[i_med]), "p99_ms": p99,
            "p99_of": str(m.controller.iloc[i_p99]), "p99_share_pct": 100.0 * p99 / period_ms,
            "max_ms": float(m.solve_time_max_ms.iloc[i_max]),
            "max_of": str(m.controller.iloc[i_max]),
            "fallbacks": int(m.qp_failures.sum()) if "qp_failures" in m else 0,
            "steps": int(m.n_samples.sum()) if "n_samples" in m else 0,
            "period_ms": float(period_ms)}


def finding_counts(verdicts: Sequence[str]) -> dict[str, int]:
    """{'holds': n, 'does not hold': n, 'not tested': n, 'total': n} of the findings'
    verdicts."""
    out = {v: sum(x == v for x in verdicts) for v in ("holds", "does not hold", "not tested")}
    out["total"] = len(verdicts)
    return out


def worst_window(t_s: np.ndarray, err: np.ndarray, width_s: float = 20.0) -> tuple[float, float]:
    """The window of ``width_s`` with the largest sum of ``err`` (samples at ``t_s``, uniform):
    (start, end) [s]; the whole span when it is shorter than ``width_s``."""
    t = np.asarray(t_s, float)
    e = np.nan_to_num(np.abs(np.asarray(err, float)))
    if t.size < 2 or t[-1] - t[0] <= width_s:
        return float(t[0]), float(t[-1])
    dt = float(np.median(np.diff(t)))
    n = max(1, int(round(width_s / dt)))
    c = np.convolve(e, np.ones(n), mode="valid")
    k = int(np.argmax(c))
    return float(t[k]), float(t[k] + width_s)


def fmt_seconds(v: float) -> str:
    """A t90 for the report: 'never' for inf, '—' for NaN, else 3 significant digits."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    if math.isinf(v):
        return "never"
    return f"{v:.3g}"
