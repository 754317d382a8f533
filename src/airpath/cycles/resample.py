"""Resampling of a 1 Hz denormalised cycle to the controller period (linear between points)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from airpath.cycles.regulations import DenormalisedCycle
from airpath.errors import InputError

__all__ = ["resample"]

_TRACE_COLUMNS = ("t_s", "speed_rpm", "torque_nm", "motoring")


def resample(cycle: DenormalisedCycle | pd.DataFrame, dt_s: float = 0.02,
             t_start_s: float | None = None, t_end_s: float | None = None) -> pd.DataFrame:
    """Resample a 1 Hz denormalised cycle to period ``dt_s`` [s] on the window
    [t_start_s, t_end_s) (default: the whole cycle, [t_first, t_last + 1)).

    Speed and torque are interpolated linearly between the 1 Hz points: the regulations define
    only 1 Hz reference points and test-bench controllers ramp linearly between set points;
    linear interpolation reproduces every 1 Hz point exactly and cannot overshoot (no speed
    below idle, no torque beyond its neighbours). After the last point (its second [t_last,
    t_last + 1)) the last values are held. The motoring flag is held from the previous second.
    Returns a DataFrame with ``t_s``, ``speed_rpm``, ``torque_nm``, ``motoring``; shape (k, 4).
    """
    src = "<resample>"
    df = cycle.table if isinstance(cycle, DenormalisedCycle) else cycle
    if isinstance(cycle, DenormalisedCycle):
        src = cycle.source
    missing = [c for c in _TRACE_COLUMNS if c not in df.columns]
    if missing:
        raise InputError(src, missing[0], f"columns {list(_TRACE_COLUMNS)}", "missing")
    t = df["t_s"].to_numpy(dtype=float)
    if t.size == 0 or not np.array_equal(t, t[0] + np.arange(t.size)):
        raise InputError(src, "t_s", "1 Hz times increasing by exactly 1 s", "irregular")
    dt_s = float(dt_s)
    if not (math.isfinite(dt_s) and 0.0 < dt_s <= 1.0):
        raise InputError(src, "dt_s", "a period in (0, 1] s", dt_s)
    t_lo, t_hi = float(t[0]), float(t[-1]) + 1.0
    t0 = t_lo if t_start_s is None else float(t_start_s)
    t1 = t_hi if t_end_s is None else float(t_end_s)
    if not t_lo <= t0 < t_hi:
        raise InputError(src, "t_start_s", f"a start time in [{t_lo}, {t_hi}) s", t0)
    if not t0 < t1 <= t_hi:
        raise InputError(src, "t_end_s", f"an end time in ({t0}, {t_hi}] s", t1)

    n = int(math.ceil((t1 - t0) / dt_s - 1e-9))
    k = np.arange(n)
    per_second = round(1.0 / dt_s)
    if abs(per_second * dt_s - 1.0) < 1e-12:
        # k / 50 is exact at whole seconds, so the 1 Hz points are hit bit-for-bit.
        tt = t0 + k / per_second
    else:
        tt = t0 + k * dt_s
    tt = tt[tt < t1]
    speed = np.interp(tt, t, df["speed_rpm"].to_numpy(dtype=float))
    torque = np.interp(tt, t, df["torque_nm"].to_numpy(dtype=float))
    idx = np.clip(np.floor(tt - t[0] + 1e-9).astype(np.int64), 0, t.size - 1)
    mot = df["motoring"].to_numpy(dtype=bool)[idx]
    return pd.DataFrame({"t_s": tt, "speed_rpm": speed, "torque_nm": torque, "motoring": mot})
