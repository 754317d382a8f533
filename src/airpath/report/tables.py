"""The study's closed-loop tables (II, III) with computational evidence, and tip-in/out."""

from __future__ import annotations

import numpy as np
import pandas as pd

from airpath.bounds import ControlBounds
from airpath.metrics import (
    TRACKING_ERROR_COLUMNS,
    actuator_travel,
    change_column,
    change_pct,
    tracking_errors,
)


def constraint_violations(df: pd.DataFrame, bounds: ControlBounds) -> dict[str, float]:
    """Largest excursion of the true states beyond the soft bounds [bar, -] and of the applied
    inputs beyond the hard bounds [%] (0 when inside)."""
    (x_min, x_max), u_min, u_max = bounds.state("constraint violations"), bounds.u_min, bounds.u_max
    p, x = df.p_im_bar.to_numpy(), df.x_egr.to_numpy()
    u = df[["u_egr_pct", "u_vgt_pct"]].to_numpy()
    return {
        "max_violation_p_im_bar": float(max(0.0, np.max(x_min[0] - p), np.max(p - x_max[0]))),
        "max_violation_x_egr": float(max(0.0, np.max(x_min[1] - x), np.max(x - x_max[1]))),
        "max_violation_u_pct": float(max(0.0, np.max(np.asarray(u_min) - u),
                                         np.max(u - np.asarray(u_max)))),
    }


def closed_loop_table(cycle: str, runs: dict[str, pd.DataFrame], bounds: ControlBounds,
                      reference: str = "mpc_A", ddof: int = 1) -> pd.DataFrame:
    """One row per controller: tracking error statistics (|x - r| of the true plant states),
    their change against ``reference`` in %, controller step times (median, p99, max [ms]),
    QP iterations, QP failures (fallback steps), constraint violations and actuator travel
    (travel_u_egr_pct_per_s, travel_u_vgt_pct_per_s: sum |du| over the window / its duration)."""
    rows = []
    for name, df in runs.items():
        row = {"cycle": cycle, "controller": name, "n_samples": len(df)}
        row.update(tracking_errors(df, ddof=ddof))
        t = df.solve_time_ms.to_numpy()
        row.update(solve_time_median_ms=float(np.median(t)),
                   solve_time_p99_ms=float(np.percentile(t, 99)), solve_time_max_ms=float(t.max()),
                   iterations_median=float(np.median(df.iterations)),
                   iterations_max=int(df.iterations.max()), qp_failures=int(df.fallback.sum()),
                   max_slack=float(df.slack.max()))
        row.update(constraint_violations(df, bounds))
        row.update(actuator_travel(df))
        rows.append(row)
    table = pd.DataFrame(rows)
    if reference in runs:
        ref = table.set_index("controller").loc[reference]
        for col in TRACKING_ERROR_COLUMNS:
            table[change_column(col)] = [change_pct(v, ref[col]) for v in table[col]]
    first = ["cycle", "controller", *TRACKING_ERROR_COLUMNS]
    return table[first + [c for c in table.columns if c not in first]]


def tip_in_out_table(metrics: dict[tuple[str, str], dict]) -> pd.DataFrame:
    """Rows (controller, direction): response times [s], overshoots [%] and steady-state errors
    [% of the step] of p_im and x_egr; metrics[(controller, direction)] = {output: StepMetrics}."""
    rows = []
    for (ctl, direction), m in metrics.items():
        row = {"controller": ctl, "direction": direction}
        for o in ("p_im", "x_egr"):
            row[f"response_time_{o}_s"] = m[o].t90_s
            row[f"overshoot_{o}_pct"] = m[o].overshoot_pct
            row[f"steady_state_error_{o}_pct"] = m[o].steady_state_error_pct
            row["step_p_im_bar" if o == "p_im" else "step_x_egr"] = m[o].step_size
        rows.append(row)
    return pd.DataFrame(rows)


def tip_in_out_with_limits(table: pd.DataFrame, limits: pd.DataFrame, t90_max_s: float = 2.0,
                           overshoot_max_pct: float = 5.0, sse_max_pct: float = 2.0,
                           factor: float = 1.25, sse_margin_pct: float = 1.0) -> pd.DataFrame:
    """The tip-in/out table with the plant's response limit beside each controller
    (``response_time_{o}_limit_s``, ``steady_state_error_{o}_limit_pct``; limits: the tip rows
    of the response-limits table, case = direction) and two verdicts per output:
    ``meets_spec_or_limit_{o}``: t90 <= t90_max_s with overshoot <= overshoot_max_pct, or the
    effective t90 within ``factor`` x the limit's; ``sse_ok_{o}``: |steady-state error| <=
    sse_max_pct, or at most sse_margin_pct points above the limit's own. Without limits (None:
    a black-box plant, airpath.engines) the limit columns are NaN and the verdicts the spec's."""
    out = table.copy()
    lim = None if limits is None or limits.empty else limits.set_index(["case", "output"])

    def at(d, o, col):
        return np.nan if lim is None else float(lim.loc[(d, o), col])

    for o in ("p_im", "x_egr"):
        t_lim = [at(d, o, "t90_s") for d in out["direction"]]
        t_eff_lim = [at(d, o, "t90_eff_s") for d in out["direction"]]
        sse_lim = [at(d, o, "steady_state_error_pct") for d in out["direction"]]
        out[f"response_time_{o}_limit_s"] = t_lim
        out[f"steady_state_error_{o}_limit_pct"] = sse_lim
        t = out[f"response_time_{o}_s"].to_numpy(float)
        t_eff = np.where(np.isfinite(t), t, np.inf)
        spec = (t <= t90_max_s) & (out[f"overshoot_{o}_pct"].to_numpy(float) <= overshoot_max_pct)
        near = t_eff <= factor * np.asarray(t_eff_lim)
        out[f"meets_spec_or_limit_{o}"] = spec | near
        sse = np.abs(out[f"steady_state_error_{o}_pct"].to_numpy(float))
        out[f"sse_ok_{o}"] = (sse <= sse_max_pct) | (sse <= np.abs(sse_lim) + sse_margin_pct)
    return out


def robustness_table(cycle: str, samples: pd.DataFrame) -> pd.DataFrame:
    """Per controller over the Monte Carlo samples: mean and worst (max) of each tracking-error
    statistic, the worst constraint violations and the total QP failures."""
    rows = []
    for name, g in samples.groupby("controller", sort=False):
        row = {"cycle": cycle, "controller": name, "n_samples": len(g)}
        for col in TRACKING_ERROR_COLUMNS:
            row[f"{col}_mean"] = float(g[col].mean())
            row[f"{col}_worst"] = float(g[col].max())
        for col in ("max_violation_p_im_bar", "max_violation_x_egr", "max_violation_u_pct"):
            row[f"{col}_worst"] = float(g[col].max())
        row["qp_failures_total"] = int(g["qp_failures"].sum())
        rows.append(row)
    return pd.DataFrame(rows)


def tip_in_out_verdicts(metrics: dict, limits: pd.DataFrame | None, spec: dict) -> pd.DataFrame:
    """The tip-in/out table of ``metrics`` ({(controller, direction): step metrics}) with the
    limits beside it and the verdicts against config ``tuning.spec`` (its largest t90 and
    overshoot bounds): tip_in_out_with_limits of tip_in_out_table."""
    return tip_in_out_with_limits(tip_in_out_table(metrics), limits,
                                  t90_max_s=max(spec["t90_max_s"].values()),
                                  overshoot_max_pct=max(spec["overshoot_max_pct"].values()))
