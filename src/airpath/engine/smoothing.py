"""The turbine efficiency's c_m near c_m2, published vs smooth: the curve, the steady states and
the VGT-to-p_im gain over the grid (docs/turbine-efficiency-smoothing.md).

The published fit has c_m jump from 0 to about 1.4 over w_tlin - c_m2 (about 39 rad/s after the
rescaling); the smooth form spreads it over the band [c_m2 - c_m_band, w_tlin + c_m_band] and
equals the fit outside it (``airpath.engine.model.turbine_c_m``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd

from airpath.engine.maps import SetpointSpec, build_setpoint_maps
from airpath.engine.model import OUT, turbine_c_m
from airpath.engine.params import EngineParams
from airpath.engine.steady_state import GAS, equilibrium, settle_batch

MODES = ("published", "smooth")
GAIN_COLUMN = "dp_im_du_vgt_bar_per_pct"


def with_mode(params: EngineParams, mode: str) -> EngineParams:
    """The same plant with the published or the smooth c_m."""
    if mode not in MODES:
        raise ValueError(f"turbine efficiency mode {mode!r} is not one of {MODES}")
    return replace(params, turbine_eff_smooth=1.0 if mode == "smooth" else 0.0)


def c_m_curve(params: EngineParams, w_t_rad_s) -> np.ndarray:
    """c_m [-] at the turbo speeds w_t_rad_s (the plant's own kernel, its mode included)."""
    p = params.to_vector()
    return np.array([turbine_c_m(float(w), p) for w in np.ravel(w_t_rad_s)])


def c_m_curves(params: EngineParams, n: int = 801) -> pd.DataFrame:
    """c_m [-] of both modes over the smoothing band and half a band either side: columns
    w_t_rad_s, published, smooth (n rows)."""
    lo, hi = band(params)
    w = np.linspace(lo - 0.5 * params.c_m_band, hi + 0.5 * params.c_m_band, n)
    return pd.DataFrame({"w_t_rad_s": w, "published": c_m_curve(with_mode(params, "published"), w),
                         "smooth": c_m_curve(with_mode(params, "smooth"), w)})


def band(params: EngineParams) -> tuple[float, float]:
    """Turbo speeds [rad/s] outside which the smooth c_m equals the published fit."""
    return params.c_m2 - params.c_m_band, params.w_tlin + params.c_m_band


def vgt_gain_map(params: EngineParams, table: pd.DataFrame, step_pct: float = 1.0
                 ) -> np.ndarray:
    """Steady-state gain d p_im / d u_vgt [bar per % closed] at every row of a set-point table
    (its speed_rpm, fuel_mm3, u_egr_pct, u_vgt_pct), EGR held: central difference over
    +- step_pct, each equilibrium a Newton polish from the row's own (the rows settled as one
    batch first)."""
    speed = table["speed_rpm"].to_numpy(float)
    fuel = table["fuel_mm3"].to_numpy(float)
    egr = table["u_egr_pct"].to_numpy(float)
    vgt = table["u_vgt_pct"].to_numpy(float)
    z0 = settle_batch(params, speed, fuel, egr, vgt)
    out = np.empty(speed.size)
    for i in range(speed.size):
        mid = equilibrium(params, speed[i], fuel[i], egr[i], vgt[i], z_guess=z0[i])
        p = [equilibrium(params, speed[i], fuel[i], egr[i], vgt[i] + d, z_guess=mid.x[GAS]
                         ).p_im_bar for d in (-step_pct, step_pct)]
        out[i] = (p[1] - p[0]) / (2.0 * step_pct)
    return out


def compare_turbine_efficiency(params: EngineParams, speed_grid_rpm, fuel_grid_mm3,
                               spec: SetpointSpec, step_pct: float = 1.0) -> pd.DataFrame:
    """Set-point maps and VGT-to-p_im gains of the plant with the published and with the smooth
    c_m (everything else as ``params``). One row per grid point and mode (speed-major order);
    columns turbine_efficiency, speed_rpm, fuel_mm3, p_im_bar, x_egr, u_egr_pct, u_vgt_pct,
    torque_nm, turbo_speed_rad_s, solver_residual, in_band (turbo speed inside the smoothing
    band), dp_im_du_vgt_bar_per_pct."""
    parts = []
    for mode in MODES:
        pm = with_mode(params, mode)
        t = build_setpoint_maps(pm, speed_grid_rpm, fuel_grid_mm3, spec)
        lo, hi = band(pm)
        w = t["turbo_speed_rad_s"].to_numpy(float)
        part = t[["speed_rpm", "fuel_mm3", "p_im_bar", "x_egr", "u_egr_pct", "u_vgt_pct",
                  "torque_nm", "turbo_speed_rad_s", "solver_residual"]].copy()
        part.insert(0, "turbine_efficiency", mode)
        part["in_band"] = (w >= lo) & (w <= hi)
        part[GAIN_COLUMN] = vgt_gain_map(pm, t, step_pct)
        parts.append(part)
    return pd.concat(parts, ignore_index=True)


def roughness(gain: np.ndarray) -> float:
    """Largest second difference of a (speed x fuel) gain grid along fuel, relative to the
    grid's largest gain: 0 for a gain linear in fuel, about 1 for a spike."""
    g = np.asarray(gain, float)
    d2 = np.abs(np.diff(g, n=2, axis=1))
    return float(d2.max() / np.abs(g).max())


def gain_dips(gain, ratio: float = 0.7) -> int:
    """Interior points of a (speed x fuel) gain grid whose gain is below ``ratio`` times both
    fuel neighbours' (isolated dips: where the turbo speed sits on a c_m step)."""
    g = np.asarray(gain, float)
    mid, lo, hi = g[:, 1:-1], g[:, :-2], g[:, 2:]
    return int(np.sum(mid < ratio * np.minimum(lo, hi)))


def fine_line(params: EngineParams, speed_rpm: float, fuel_mm3, u_egr_pct: float,
              u_vgt_pct: float, step_pct: float = 1.0) -> pd.DataFrame:
    """p_im, turbo speed and the VGT-to-p_im gain along a fine fuel line at fixed actuators,
    each point settled and polished on its own (no continuation): fuel_mm3, p_im_bar,
    turbo_speed_rad_s, dp_im_du_vgt_bar_per_pct."""
    rows = []
    for f in np.asarray(fuel_mm3, float):
        mid = equilibrium(params, speed_rpm, f, u_egr_pct, u_vgt_pct)
        p = [equilibrium(params, speed_rpm, f, u_egr_pct, u_vgt_pct + d, z_guess=mid.x[GAS]
                         ).p_im_bar for d in (-step_pct, step_pct)]
        rows.append({"fuel_mm3": f, "p_im_bar": mid.p_im_bar,
                     "turbo_speed_rad_s": float(mid.y[OUT["turbo_speed_rad_s"]]),
                     GAIN_COLUMN: (p[1] - p[0]) / (2.0 * step_pct)})
    return pd.DataFrame(rows)
