"""Set-point maps p_im_trg, x_egr_trg and the feed-forward map, on the (speed, fuel) grid.

The maps are built the way a base calibration is built on a test bed:
1. the VGT position follows a smooth schedule (bilinear in speed and fuel between four corner
   values: closed further at low speed for boost, opening towards rated power);
2. the EGR valve is set for an EGR-rate target that falls with load (NOx at part load, smoke
   and power at full load), bilinear between four corner values; lower at low speed, where the
   small exhaust-to-intake pressure difference limits the EGR flow;
3. wherever lambda would fall below ``lambda_min`` the EGR valve closes until lambda is at the
   floor; actuator positions stay inside a margin box, so a feedback controller keeps
   authority in both directions;
4. the set-points are the resulting equilibria (feasible by construction) and the feed-forward
   map is the inverse steady state of the set-points (which returns the schedule; a test checks it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.optimize import brentq

from airpath.engine.model import OUT
from airpath.engine.params import EngineParams
from airpath.engine.steady_state import (
    GAS,
    SteadyState,
    actuators_for_targets,
    equilibrium,
    settle_batch,
)
from airpath.errors import InputError
from airpath.units import PA_PER_BAR

# The grid's corners in _corners' order (low/high speed x low/high fuel), as the spec names them.
CORNERS = ("low_speed_low_fuel", "low_speed_high_fuel", "high_speed_low_fuel",
           "high_speed_high_fuel")


@dataclass(frozen=True)
class SetpointSpec:
    """Calibration rules for the set-point maps (config section ``setpoints``)."""

    x_egr_low_speed_low_fuel: float = 0.15  # EGR-rate targets at the grid's corners [-]
    x_egr_low_speed_high_fuel: float = 0.02
    x_egr_high_speed_low_fuel: float = 0.25
    x_egr_high_speed_high_fuel: float = 0.05
    lambda_min: float = 1.3  # smoke floor on the oxygen-based lambda [-]
    vgt_closed_low_speed_low_fuel_pct: float = 70.0
    vgt_closed_low_speed_high_fuel_pct: float = 90.0
    vgt_closed_high_speed_low_fuel_pct: float = 50.0
    vgt_closed_high_speed_high_fuel_pct: float = 65.0
    egr_min_pct: float = 2.0  # margin box for the feed-forward EGR position [% open]
    egr_max_pct: float = 50.0  # the valve area is nearly saturated above 50 %
    vgt_min_pct: float = 5.0  # margin box for the feed-forward VGT position [% closed]
    vgt_max_pct: float = 92.0

    @classmethod
    def from_config(cls, section: dict) -> SetpointSpec:
        """From its config section (the keys are the fields)."""
        return cls(**section)

    def __post_init__(self):
        src = "config: setpoints"
        for speed in ("low", "high"):
            lo = getattr(self, f"x_egr_{speed}_speed_high_fuel")
            hi = getattr(self, f"x_egr_{speed}_speed_low_fuel")
            if not 0.0 <= lo <= hi < 0.9:
                raise InputError(
                    src,
                    f"x_egr_{speed}_speed_high_fuel/x_egr_{speed}_speed_low_fuel",
                    "0 <= target at high fuel <= target at low fuel < 0.9 "
                    "(the EGR rate falls with load)",
                )
        if not 0.0 <= self.egr_min_pct < self.egr_max_pct <= 100.0:
            raise InputError(
                src, "egr_min_pct/egr_max_pct", "0 <= egr_min_pct < egr_max_pct <= 100"
            )
        if not 0.0 <= self.vgt_min_pct < self.vgt_max_pct <= 100.0:
            raise InputError(
                src, "vgt_min_pct/vgt_max_pct", "0 <= vgt_min_pct < vgt_max_pct <= 100"
            )
        for name in (f"vgt_closed_{c}_pct" for c in CORNERS):
            v = getattr(self, name)
            if not self.vgt_min_pct <= v <= self.vgt_max_pct:
                raise InputError(
                    src,
                    name,
                    f"a value inside [vgt_min_pct, vgt_max_pct] = "
                    f"[{self.vgt_min_pct}, {self.vgt_max_pct}]",
                    v,
                )
        if not 1.0 < self.lambda_min < 3.0:
            raise InputError(src, "lambda_min", "a value in (1, 3)", self.lambda_min)


def _corners(speed_rpm, fuel_mm3, speed_grid, fuel_grid, ll, lh, hl, hh) -> np.ndarray:
    """Bilinear blend of four corner values (low/high speed x low/high fuel) over the grid."""
    s = (np.asarray(speed_rpm, float) - speed_grid[0]) / (speed_grid[-1] - speed_grid[0])
    f = (np.asarray(fuel_mm3, float) - fuel_grid[0]) / (fuel_grid[-1] - fuel_grid[0])
    return (1 - s) * (1 - f) * ll + (1 - s) * f * lh + s * (1 - f) * hl + s * f * hh


def _spec_corners(spec: SetpointSpec, name: str) -> list[float]:
    """The spec's four corner values of ``name`` ("vgt_closed_{}_pct": {} the corner)."""
    return [getattr(spec, name.format(c)) for c in CORNERS]


def vgt_schedule(spec: SetpointSpec, speed_rpm, fuel_mm3, speed_grid, fuel_grid) -> np.ndarray:
    """VGT position [% closed] of the base calibration."""
    return _corners(speed_rpm, fuel_mm3, speed_grid, fuel_grid,
                    *_spec_corners(spec, "vgt_closed_{}_pct"))


def egr_rate_target(spec: SetpointSpec, speed_rpm, fuel_mm3, speed_grid, fuel_grid) -> np.ndarray:
    """Desired EGR rate [-] before the lambda floor and the EGR valve's margin apply."""
    return _corners(speed_rpm, fuel_mm3, speed_grid, fuel_grid, *_spec_corners(spec, "x_egr_{}"))


def _egr_for(params, speed, fuel, vgt, target_fn, lo, hi, cache, starts):
    """EGR position in [lo, hi] where target_fn(equilibrium) crosses zero (target_fn decreasing
    in EGR opening is not required: brentq only needs a sign change). Returns (egr, ss).

    ``cache`` (EGR position -> SteadyState, shared between calls at one point) holds the
    equilibria solved so far, ``starts`` (EGR position -> gas state) the settled states; each
    new equilibrium is polished from the nearest of both in EGR position, so Newton always
    starts next to the answer."""

    def eq(u):
        if u not in cache:
            guesses = {**starts, **{v: ss.x[GAS] for v, ss in cache.items()}}
            near = min(guesses, key=lambda v: abs(v - u))
            cache[u] = equilibrium(params, speed, fuel, u, vgt, z_guess=guesses[near])
        return cache[u]

    f_lo, f_hi = target_fn(eq(lo)), target_fn(eq(hi))
    if f_lo <= 0:
        return lo, eq(lo)
    if f_hi >= 0:
        return hi, eq(hi)
    u = brentq(lambda v: target_fn(eq(v)), lo, hi, xtol=1e-6, rtol=1e-10)
    return u, eq(u)


def build_setpoint_maps(
    params: EngineParams, speed_grid_rpm, fuel_grid_mm3, spec: SetpointSpec, progress=None
) -> pd.DataFrame:
    """Set-point and feed-forward maps on the grid; one row per point (speed-major order).

    Columns: speed_rpm, fuel_mm3, p_im_bar, x_egr (the set-points), u_egr_pct, u_vgt_pct (the
    feed-forward, VGT in % closed), lambda, torque_nm, maf_kg_s, p_em_bar, turbo_speed_rad_s,
    t_em_k, t_we_k, t_wc_k, limited_by ('egr_target' | 'lambda_floor' | 'egr_max' | 'egr_min'),
    solver_residual (max scaled residual of the set-point equilibrium, <= RESIDUAL_TOL).

    The plant is settled (as one batch) at the EGR margin box's two ends; every equilibrium is
    then a Newton polish from a neighbouring one (no long settling anywhere).
    """
    speed_grid = np.asarray(speed_grid_rpm, float)
    fuel_grid = np.asarray(fuel_grid_mm3, float)
    S, F = np.meshgrid(speed_grid, fuel_grid, indexing="ij")
    S, F = S.ravel(), F.ravel()
    vgt = vgt_schedule(spec, S, F, speed_grid, fuel_grid)
    x_des = egr_rate_target(spec, S, F, speed_grid, fuel_grid)
    z_lo = settle_batch(params, S, F, spec.egr_min_pct, vgt)
    z_hi = settle_batch(params, S, F, spec.egr_max_pct, vgt)
    rows = []
    for i in range(S.size):
        speed, fuel = float(S[i]), float(F[i])
        cache: dict[float, SteadyState] = {}
        starts = {spec.egr_min_pct: z_lo[i], spec.egr_max_pct: z_hi[i]}
        egr, ss = _egr_for(
            params,
            speed,
            fuel,
            float(vgt[i]),
            lambda e, xd=x_des[i]: xd - e.x_egr,
            spec.egr_min_pct,
            spec.egr_max_pct,
            cache,
            starts,
        )
        limited = "egr_target"
        if np.isclose(egr, spec.egr_max_pct):
            limited = "egr_max"
        elif np.isclose(egr, spec.egr_min_pct):
            limited = "egr_min"
        if ss.y[OUT["lambda"]] < spec.lambda_min:
            egr, ss = _egr_for(
                params,
                speed,
                fuel,
                float(vgt[i]),
                lambda e: e.y[OUT["lambda"]] - spec.lambda_min,
                spec.egr_min_pct,
                egr,
                cache,
                starts,
            )
            limited = "lambda_floor"
            if ss.y[OUT["lambda"]] < spec.lambda_min - 1e-6:
                raise InputError(
                    "config: setpoints",
                    "lambda_min",
                    f"a floor reachable at {speed:g} rpm, {fuel:g} mm^3 with VGT {vgt[i]:.1f} % "
                    f"closed (lambda is {ss.y[OUT['lambda']]:.3f} with EGR at its minimum); lower "
                    "lambda_min or close the VGT further at this corner",
                    spec.lambda_min,
                )
        y = ss.y
        rows.append(
            {
                "speed_rpm": speed,
                "fuel_mm3": fuel,
                "p_im_bar": y[OUT["p_im_pa"]] / PA_PER_BAR,
                "x_egr": y[OUT["x_egr"]],
                "u_egr_pct": ss.u_egr_pct,
                "u_vgt_pct": ss.u_vgt_pct,
                "lambda": y[OUT["lambda"]],
                "torque_nm": y[OUT["torque_nm"]],
                "maf_kg_s": y[OUT["w_c_kg_s"]],
                "p_em_bar": y[OUT["p_em_pa"]] / PA_PER_BAR,
                "turbo_speed_rad_s": y[OUT["turbo_speed_rad_s"]],
                "t_em_k": y[OUT["t_em_k"]],
                "t_we_k": y[OUT["t_we_k"]],
                "t_wc_k": y[OUT["t_wc_k"]],
                "x_egr_desired": float(x_des[i]),
                "limited_by": limited,
                "solver_residual": ss.residual,
            }
        )
        if progress is not None:
            progress(i + 1, S.size)
    return pd.DataFrame(rows)


def feedforward_from_setpoints(params: EngineParams, table: pd.DataFrame) -> pd.DataFrame:
    """Inverse steady state at every row: the EGR and VGT positions that hold the row's
    (p_im_bar, x_egr) at its (speed_rpm, fuel_mm3). Starts from a neighbouring equilibrium
    (10 % off the row's own actuators) so the inverse is actually solved, not read back.
    A black-box plant (FMU) has no residuals to invert: its feed-forward is the row's own
    actuators (the set-points are their equilibria by construction; airpath.engines)."""
    if getattr(params, "black_box", False):
        return table[["speed_rpm", "fuel_mm3", "u_egr_pct", "u_vgt_pct"]].reset_index(drop=True)
    out = []
    for r in table.itertuples(index=False):
        guess = equilibrium(
            params, r.speed_rpm, r.fuel_mm3, r.u_egr_pct * 0.9 + 1.0, r.u_vgt_pct * 0.9 + 1.0
        )
        ss = actuators_for_targets(params, r.speed_rpm, r.fuel_mm3, r.p_im_bar, r.x_egr, guess)
        out.append(
            {
                "speed_rpm": r.speed_rpm,
                "fuel_mm3": r.fuel_mm3,
                "u_egr_pct": ss.u_egr_pct,
                "u_vgt_pct": ss.u_vgt_pct,
            }
        )
    return pd.DataFrame(out)
