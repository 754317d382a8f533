"""Response and tracking metrics of recorded signals, one definition each: the metrics of one
step response (t90, overshoot, steady-state error, tracking error against a desired response),
the plant step comparison's sample-resolution reach time, percentage change, and the
closed-loop tracking errors and actuator travel. Used by engine, tuning, closed loop and report;
it imports no airpath module but ``airpath.errors``, so it can form no import cycle.

Step-response definitions (all times measured from the step instant t_step; S = y_ref - y0 the
step):

* y0, the initial value: given explicitly (e.g. the target before the step, where a settled
  loop sits); else with ``pre_window_s`` > 0 the mean response over the samples in
  [t_step - pre_window_s, t_step) (use that with noise or when the recorded sample at t_step
  may already include the step's effect); else the response at the step instant (the first
  sample with t >= t_step).
* progress p(t) = (y(t) - y0) / S: 0 before the step, 1 at the reference. Rising and falling
  steps are thus handled alike. The reference y_ref is the target y1 (default) or the measured
  final value (``reference="final"``).
* t90_first_s: first time p reaches 0.9. t90_s (the robust variant, used by the search): the
  time after which p stays >= 0.9 until the end of the record. Both are linearly interpolated
  between samples; both are ``inf`` if the record ends without the response being at or beyond
  90 % (``reached`` False); ``window_s`` and ``max_progress`` then say how far it got.
* overshoot_pct: largest excursion beyond the target after the step in % of |S| (for a falling
  step the undershoot below the target), 0 if the target is never passed.
  undershoot_pct: largest wrong-way excursion beyond y0 in % of |S| (information only).
* steady_state_error: mean of y over the last ``final_window_s`` minus the target y1 [output
  units]; steady_state_error_pct: the same in % of |S|, sign kept (positive = above target).
* tracking_mae: mean |y - y_desired| over the samples from the step on [output units], with
  y_desired = G(z) * target (a :class:`DesiredStep`, e.g.
  :class:`airpath.tuning.response.DesiredResponse`) or a given array;
  tracking_mae_norm = tracking_mae / |S| [-].

Zero-size steps (|y1 - y0| <= min_step) give status "zero_step" and NaN metrics (no division by
zero; the search skips them); a response with NaN/inf gives status "nonfinite" (the search
treats it as the worst case). Noise: ``smooth_samples`` applies a centred moving average before
t90 and overshoot are taken (peaks of raw noise would otherwise count as overshoot).

Two other response times are different quantities and stay apart: :func:`settling_time_s`
(first *sample* at a fraction of the change to the window's end value, not interpolated: the
plant step comparison's t90) and the analytic t90 of the continuous desired response G(s),
:func:`airpath.tuning.response.continuous_response_time_90`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Protocol

import numpy as np
import pandas as pd

from airpath.errors import InputError

STATUS_OK = "ok"
STATUS_ZERO_STEP = "zero_step"
STATUS_NONFINITE = "nonfinite"

RESPONSE_FRACTION = 0.9  # the study's "90 percentile response time"


class DesiredStep(Protocol):
    """A desired response to a target step (e.g. airpath.tuning.response.DesiredResponse)."""

    def step(self, t_s, y0: float, y1: float, t_step_s: float = 0.0) -> np.ndarray:
        """Desired output (n,) over times t_s (n,) [s] for a target y0 -> y1 at t_step_s."""


def check_time_vector(t_s, dt_s: float | None = None, field: str = "t_s") -> np.ndarray:
    """A strictly increasing 1-D time vector [s]; if dt_s is given its spacing must be dt_s."""
    t = np.asarray(t_s, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)):
        raise InputError("step response", field, "a finite 1-D time vector of >= 2 samples",
                         t.shape)
    d = np.diff(t)
    if np.any(d <= 0.0):
        raise InputError("step response", field, "strictly increasing times")
    if dt_s is not None and np.max(np.abs(d - dt_s)) > 1e-6 * dt_s + 1e-12:
        raise InputError("step response", field, f"uniform spacing dt_s = {dt_s:g} s",
                         f"spacing in [{d.min():g}, {d.max():g}] s")
    return t


@dataclass(frozen=True)
class StepMetrics:
    """Metrics of one step response; see the module docstring for the definitions."""

    status: str
    y0: float
    y1: float
    step_size: float  # y_ref - y0 [output units]
    t90_s: float  # settled (robust) 90 % response time [s], inf if not reached
    t90_first_s: float  # first 90 % crossing [s], inf if never
    reached: bool
    max_progress: float  # max of (y - y0)/S after the step [-]
    overshoot_pct: float
    undershoot_pct: float
    steady_state_error: float
    steady_state_error_pct: float
    tracking_mae: float  # NaN when no desired response was given
    tracking_mae_norm: float
    window_s: float  # record length after the step [s]

    @property
    def valid(self) -> bool:
        return self.status == STATUS_OK

    @property
    def direction(self) -> int:
        """+1 rising, -1 falling, 0 zero-size or invalid."""
        if not self.valid:
            return 0
        return 1 if self.step_size > 0 else -1

    def as_dict(self) -> dict:
        return asdict(self)


def _invalid(status: str, y0: float, y1: float, window_s: float) -> StepMetrics:
    nan = math.nan
    return StepMetrics(status, y0, y1, y1 - y0, nan, nan, False, nan, nan, nan, nan, nan, nan,
                       nan, window_s)


def _crossing_time(t: np.ndarray, p: np.ndarray, k: int, t_step: float) -> float:
    """Interpolated time of the up-crossing of 0.9 that ends at sample k, relative to t_step."""
    if k == 0 or p[k - 1] >= p[k]:
        return max(float(t[k]) - t_step, 0.0)
    frac = (RESPONSE_FRACTION - p[k - 1]) / (p[k] - p[k - 1])
    tc = t[k - 1] + min(max(frac, 0.0), 1.0) * (t[k] - t[k - 1])
    return max(float(tc) - t_step, 0.0)


def step_metrics(
    t_s,
    y,
    y1: float,
    *,
    t_step_s: float = 0.0,
    y0: float | None = None,
    desired: DesiredStep | None = None,
    y_desired=None,
    reference: str = "target",
    pre_window_s: float = 0.0,
    final_window_s: float = 0.1,
    smooth_samples: int = 1,
    min_step: float | None = None,
) -> StepMetrics:
    """Metrics of the response y (n,) at times t_s (n,) [s] to a target step to y1 at t_step_s.

    desired: G(z) giving y_desired = G(z) * target (target y0 -> y1 at t_step_s; requires the
    spacing of t_s to be desired.dt_s); or y_desired (n,) directly. min_step [output units]:
    steps with |y1 - y0| <= min_step are "zero_step" (default 1e-9 * max(1, |y0|, |y1|)).
    """
    t = check_time_vector(t_s)
    yv = np.asarray(y, dtype=float)
    if yv.shape != t.shape:
        raise InputError("step response", "y", f"shape {t.shape} like t_s", yv.shape)
    if reference not in ("target", "final"):
        raise InputError("step response", "reference", "'target' or 'final'", reference)
    if smooth_samples < 1:
        raise InputError("step response", "smooth_samples", "an integer >= 1", smooth_samples)
    t_step = float(t_step_s)
    post = t >= t_step - 1e-9 * (t[1] - t[0])
    if not post.any():
        raise InputError("step response", "t_step_s", "a time within the record", t_step_s)
    k_step = int(np.argmax(post))
    window_s = float(t[-1] - t_step)
    y1 = float(y1)

    if not np.all(np.isfinite(yv)):
        y0_val = float(y0) if y0 is not None else math.nan
        return _invalid(STATUS_NONFINITE, y0_val, y1, window_s)

    ys = yv
    if smooth_samples > 1:
        from scipy.ndimage import uniform_filter1d  # here: most jobs never smooth (0.3 s import)

        ys = uniform_filter1d(yv, int(smooth_samples), mode="nearest")
    if y0 is None:
        # From the raw response: a centred average would mix post-step samples into y0.
        pre = (t >= t_step - float(pre_window_s) - 1e-12) & (np.arange(t.size) < k_step)
        y0_val = float(yv[pre].mean()) if pre_window_s > 0 and pre.any() else float(yv[k_step])
    else:
        y0_val = float(y0)
    tol = 1e-9 * max(1.0, abs(y0_val), abs(y1)) if min_step is None else float(min_step)
    if abs(y1 - y0_val) <= tol:
        return _invalid(STATUS_ZERO_STEP, y0_val, y1, window_s)

    final = t >= t[-1] - float(final_window_s) - 1e-12
    final = final & post
    y_final = float(yv[final].mean())
    y_ref = y1 if reference == "target" else y_final
    S = y_ref - y0_val
    if abs(S) <= tol:  # only possible for reference="final": the loop did not move
        return _invalid(STATUS_ZERO_STEP, y0_val, y1, window_s)

    tp, pp = t[post], (ys[post] - y0_val) / S
    above = pp >= RESPONSE_FRACTION
    if above.any():
        k_first = int(np.argmax(above))
        t90_first = _crossing_time(tp, pp, k_first, t_step)
        if above[-1]:
            below = np.flatnonzero(~above)
            k_settle = 0 if below.size == 0 else int(below[-1]) + 1
            t90 = _crossing_time(tp, pp, k_settle, t_step)
        else:
            t90 = math.inf
    else:
        t90_first = t90 = math.inf

    # Overshoot is relative to the target (what the spec is about), in % of the target step.
    step_target = y1 - y0_val
    beyond = (ys[post] - y1) * np.sign(step_target)
    overshoot = max(0.0, float(beyond.max())) / abs(step_target) * 100.0
    wrong_way = -(ys[post] - y0_val) * np.sign(step_target)
    undershoot = max(0.0, float(wrong_way.max())) / abs(step_target) * 100.0
    sse = y_final - y1

    if y_desired is None and desired is not None:
        y_desired = desired.step(t, y0_val, y1, t_step)
    if y_desired is not None:
        yd = np.asarray(y_desired, dtype=float)
        if yd.shape != t.shape:
            raise InputError("step response", "y_desired", f"shape {t.shape} like t_s", yd.shape)
        mae = float(np.mean(np.abs(yv[post] - yd[post])))
    else:
        mae = math.nan

    return StepMetrics(
        status=STATUS_OK,
        y0=y0_val,
        y1=y1,
        step_size=S,
        t90_s=t90,
        t90_first_s=t90_first,
        reached=math.isfinite(t90),
        max_progress=float(pp.max()),
        overshoot_pct=overshoot,
        undershoot_pct=undershoot,
        steady_state_error=sse,
        steady_state_error_pct=sse / abs(step_target) * 100.0,
        tracking_mae=mae,
        tracking_mae_norm=mae / abs(step_target),
        window_s=window_s,
    )


# Response and target columns of the closed-loop tables (airpath.closed_loop).
OUTPUT_COLUMNS = {"p_im": ("p_im_bar", "p_im_trg_bar"), "x_egr": ("x_egr", "x_egr_trg")}


def step_metrics_from_table(df, output: str, desired: DesiredStep | None = None, *,
                            t_step_s: float = 0.0, y0_from: str = "target",
                            **kwargs) -> StepMetrics:
    """:func:`step_metrics` of one output of a closed-loop table (columns t_s and
    OUTPUT_COLUMNS[output]): the target after the step is its value in the last row, y0 the
    target just before t_step_s (``y0_from="target"``, where a settled loop sits) or measured
    (``"response"``, see step_metrics). Other keyword arguments go to step_metrics.
    """
    if output not in OUTPUT_COLUMNS:
        raise InputError("closed-loop table", "output", f"one of {sorted(OUTPUT_COLUMNS)}",
                         output)
    y_col, r_col = OUTPUT_COLUMNS[output]
    for col in ("t_s", y_col, r_col):
        if col not in df.columns:
            raise InputError("closed-loop table", col, "column present", "missing")
    if y0_from not in ("target", "response"):
        raise InputError("closed-loop table", "y0_from", "'target' or 'response'", y0_from)
    t = df["t_s"].to_numpy(float)
    r = df[r_col].to_numpy(float)
    before = t < float(t_step_s) - 1e-12
    y0 = None
    if y0_from == "target":
        if not before.any():
            raise InputError("closed-loop table", "t_s", "samples before the step", t_step_s)
        y0 = float(r[before][-1])
    return step_metrics(t, df[y_col].to_numpy(float), float(r[-1]), t_step_s=t_step_s, y0=y0,
                        desired=desired, **kwargs)


def settling_time_s(t_s: np.ndarray, y: np.ndarray, t_step_s: float, t_end_s: float,
                    fraction: float = 0.9, y_final: float | None = None) -> float:
    """Time [s] after t_step_s until y first covers ``fraction`` of its change from the value
    at the step to ``y_final`` (default: the last value before t_end_s); np.inf if never in the
    window. Sample resolution (the first sample at or beyond, no interpolation), unlike
    :func:`step_metrics`' t90_first_s: the plant step comparison's t90 (study Figs. 2-3)."""
    sel = (t_s >= t_step_s) & (t_s < t_end_s)
    tt, yy = t_s[sel], y[sel]
    change = (yy[-1] if y_final is None else y_final) - yy[0]
    if change == 0:
        return 0.0
    progress = (yy - yy[0]) / change
    hit = np.nonzero(progress >= fraction)[0]
    return float(tt[hit[0]] - t_step_s) if hit.size else float("inf")


def change_pct(value: float, ref: float) -> float:
    """Change of value against ref in % of ref (negative = smaller); NaN when ref is 0."""
    return float(100.0 * (value - ref) / ref) if ref != 0 else float("nan")


# The statistics tracking_errors returns, in its order: closed-loop Tables II/III and the
# identification's Table I use the same names so the tables read alike.
TRACKING_ERROR_COLUMNS = ("mean_abs_err_p_im_bar", "mean_abs_err_x_egr",
                          "std_abs_err_p_im_bar", "std_abs_err_x_egr")


def change_column(stat: str) -> str:
    """Name of the column holding the change_pct of statistic column ``stat`` against a
    reference row: mean_abs_err_p_im_bar -> change_mean_abs_err_p_im_pct."""
    return f"change_{stat.removesuffix('_bar')}_pct"


def tracking_errors(df: pd.DataFrame, ddof: int = 1) -> dict[str, float]:
    """Mean and std of the absolute tracking errors |x - r| of a closed-loop table (true plant
    values p_im_bar [bar], x_egr [-] against p_im_trg_bar, x_egr_trg); keys
    TRACKING_ERROR_COLUMNS."""
    e_p = np.abs(df["p_im_bar"] - df["p_im_trg_bar"]).to_numpy()
    e_x = np.abs(df["x_egr"] - df["x_egr_trg"]).to_numpy()
    stats = (e_p.mean(), e_x.mean(), e_p.std(ddof=ddof), e_x.std(ddof=ddof))
    return {name: float(v) for name, v in zip(TRACKING_ERROR_COLUMNS, stats, strict=True)}


def actuator_travel(df: pd.DataFrame) -> dict[str, float]:
    """Actuator travel per actuator of a closed-loop table (t_s [s], u_egr_pct, u_vgt_pct):
    sum |u_k - u_{k-1}| over the run / its duration [%/s]; keys travel_<column>_per_s."""
    t = df["t_s"].to_numpy(float)
    span = float(t[-1] - t[0]) if t.size > 1 else float("nan")
    return {f"travel_{c}_per_s": float(np.abs(np.diff(df[c].to_numpy(float))).sum() / span)
            for c in ("u_egr_pct", "u_vgt_pct")}


def max_reversals(u, dt_s: float, window_s: float = 2.0, min_move: float = 0.5) -> int:
    """The most direction reversals of a command u (n,) [%] within any window of window_s [s];
    moves of at most min_move [%] per sample do not count. A limit cycle of the loop shows as
    many reversals (a 2.5 Hz cycle: 10 in 2 s); a controller at work reverses a few times."""
    du = np.diff(np.asarray(u, float))
    k = np.flatnonzero(np.abs(du) > min_move)          # samples of the counted moves
    d = np.sign(du[k])
    rev = k[1:][d[1:] != d[:-1]]                        # where a move reverses the last one
    if rev.size == 0:
        return 0
    w = max(1, int(round(window_s / dt_s)))
    return int(np.max(np.searchsorted(rev, rev + w) - np.arange(rev.size)))
