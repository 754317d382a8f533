"""Fuel map fuel_mm3(speed, torque), set-point look-up and cycle windows, from the set-point maps.

All come from the steady-state table of the set-point maps (one row per grid point with
speed_rpm, fuel_mm3, torque_nm, p_im_bar, x_egr, u_egr_pct, u_vgt_pct):
- the fuel map inverts torque(fuel) at each grid speed (torque rises strictly with fuel) and
  interpolates linearly in speed; torques below the minimum-fuel torque (motoring, or overrun)
  get the grid's minimum fuel, since the air-path maps end there;
- set-points and feed-forward are bilinear in (speed, fuel), clamped at the grid edge, like the
  study's look-up tables.
The full-load curve built from these maps, and the cycle trajectory along them, are in
``airpath.cycles`` (which imports this module, not the other way round).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.interpolate import RegularGridInterpolator

from airpath.errors import InputError

MAP_COLUMNS = ("p_im_bar", "x_egr", "u_egr_pct", "u_vgt_pct")


class OperatingMaps:
    """Look-up tables on the (speed [rpm], fuel [mm^3/stroke]) grid of the steady-state table."""

    def __init__(self, table: pd.DataFrame, source: str = "steady-state table"):
        need = ["speed_rpm", "fuel_mm3", "torque_nm", *MAP_COLUMNS]
        missing = [c for c in need if c not in table.columns]
        if missing:
            raise InputError(source, missing[0], "column present", "missing")
        t = table.sort_values(["speed_rpm", "fuel_mm3"])
        self.speed_grid_rpm = np.unique(t["speed_rpm"].to_numpy(float))
        self.fuel_grid_mm3 = np.unique(t["fuel_mm3"].to_numpy(float))
        ns, nf = self.speed_grid_rpm.size, self.fuel_grid_mm3.size
        if len(t) != ns * nf:
            raise InputError(source, "speed_rpm/fuel_mm3", f"a full {ns} x {nf} grid", len(t))
        self.tables = {c: t[c].to_numpy(float).reshape(ns, nf) for c in need[2:]}
        self.torque_nm = self.tables["torque_nm"]
        if np.any(np.diff(self.torque_nm, axis=1) <= 0):
            raise InputError(source, "torque_nm", "torque rising strictly with fuel at every speed")
        self._interp = {
            c: RegularGridInterpolator((self.speed_grid_rpm, self.fuel_grid_mm3), self.tables[c])
            for c in MAP_COLUMNS
        }

    def _clamp(self, speed_rpm, fuel_mm3):
        s = np.clip(np.asarray(speed_rpm, float), self.speed_grid_rpm[0], self.speed_grid_rpm[-1])
        f = np.clip(np.asarray(fuel_mm3, float), self.fuel_grid_mm3[0], self.fuel_grid_mm3[-1])
        return np.stack(np.broadcast_arrays(s, f), axis=-1)

    def lookup(self, speed_rpm, fuel_mm3) -> dict[str, np.ndarray]:
        """Set-points (p_im_bar, x_egr) and feed-forward (u_egr_pct, u_vgt_pct % closed)."""
        pts = self._clamp(speed_rpm, fuel_mm3)
        return {c: self._interp[c](pts).reshape(pts.shape[:-1]) for c in MAP_COLUMNS}

    def fuel_mm3(self, speed_rpm, torque_nm) -> np.ndarray:
        """Fuel [mm^3/stroke] that gives torque [N m] at speed [rpm] at the set-point maps'
        steady state; clamped to the grid's fuel range."""
        s = np.clip(np.asarray(speed_rpm, float), self.speed_grid_rpm[0], self.speed_grid_rpm[-1])
        tq = np.asarray(torque_nm, float)
        s, tq = np.broadcast_arrays(s, tq)
        per_speed = np.stack([np.interp(tq, self.torque_nm[i], self.fuel_grid_mm3)
                              for i in range(self.speed_grid_rpm.size)], axis=-1)
        i = np.clip(np.searchsorted(self.speed_grid_rpm, s, side="right") - 1, 0,
                    self.speed_grid_rpm.size - 2)
        w = (s - self.speed_grid_rpm[i]) / (self.speed_grid_rpm[i + 1] - self.speed_grid_rpm[i])
        lo = np.take_along_axis(per_speed, i[..., None], axis=-1)[..., 0]
        hi = np.take_along_axis(per_speed, (i + 1)[..., None], axis=-1)[..., 0]
        # lo + w (hi - lo) is exact where both speeds give the same fuel (motoring: the grid's
        # minimum); clipped, as the blend of two in-range values can round a hair outside.
        return np.clip(lo + w * (hi - lo), self.fuel_grid_mm3[0], self.fuel_grid_mm3[-1])


def cycle_window(traj: pd.DataFrame, window_s) -> pd.DataFrame:
    """Rows of a cycle trajectory in [start, end) seconds from the cycle's first sample
    (the study's "first 600 s" is [0, 600]); the end is clipped to the cycle's length."""
    start, end = float(window_s[0]), float(window_s[1])
    t0 = float(traj["t_s"].iloc[0])
    sel = (traj["t_s"] >= t0 + start - 1e-9) & (traj["t_s"] < t0 + end - 1e-9)
    if not sel.any():
        raise InputError("config", "window_s", f"a window inside the cycle's "
                         f"{traj['t_s'].iloc[-1] - t0:.0f} s", window_s)
    return traj.loc[sel].reset_index(drop=True)
