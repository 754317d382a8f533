"""Equilibria of the plant and the inverse problem (actuators for given p_im, x_egr targets).

The equilibrium is found in two stages because Newton-type solvers started far away converge to
false equilibria through the model's min/max clamps: first the Case I plant is integrated with
the actuators held (it settles within seconds, the walls being algebraic), then the gas and turbo
states are polished with scipy's hybrid Powell method on scaled residuals. Case I and Case II
share every steady state (the wall states equal their algebraic values), so one solver serves both.
There is no long-settling fallback: the polish either converges to RESIDUAL_TOL or
SteadyStateError names the point (with the smooth turbine efficiency, c_m is continuous and
smooth, so an exact equilibrium exists where the published fit's near-step had none; see
docs/turbine-efficiency-smoothing.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares, root

from airpath.engine.model import (
    IP_EM,
    IP_IM,
    IT_WC,
    IT_WE,
    IU_EGR1,
    IU_EGR2,
    IU_VGT,
    IW_T,
    IX_OEM,
    IX_OIM,
    NX,
    NY,
    OUT,
    full_state,
    gas_residual,
    rhs,
)
from airpath.engine.params import EngineParams
from airpath.engine.simulate import Plant
from airpath.units import PA_PER_BAR, vgt_closed_to_open_pct, vgt_open_to_closed_pct

GAS = np.array([IP_IM, IP_EM, IX_OIM, IX_OEM, IW_T])
# Variable scales (Pa, Pa, -, -, rad/s) and residual time scales: residual = dx * T / scale, so
# every residual is "relative change per characteristic time" and of order one.
Z_SCALE = np.array([1e5, 1e5, 0.1, 0.1, 1e4])
T_SCALE = np.array([0.02, 0.02, 0.05, 0.05, 0.5])
SETTLE_S = 25.0
# Scaled residuals are "relative change per characteristic time": 1e-6 is a converged Newton
# solution (max |residual| over the five gas and turbo states).
RESIDUAL_TOL = 1e-6
DEFAULT_GUESS = np.array([1.3e5, 1.5e5, 0.2, 0.12, 9000.0])


@dataclass(frozen=True)
class SteadyState:
    """An equilibrium: x (NX,) full plant state (walls at their steady values), y (NY,) outputs,
    and the inputs that hold it (speed [rpm], fuel [mm^3/stroke], EGR [% open], VGT [% closed])."""

    x: np.ndarray
    y: np.ndarray
    speed_rpm: float
    fuel_mm3: float
    u_egr_pct: float
    u_vgt_pct: float
    residual: float

    @property
    def p_im_bar(self) -> float:
        return float(self.y[OUT["p_im_pa"]] / PA_PER_BAR)

    @property
    def x_egr(self) -> float:
        return float(self.y[OUT["x_egr"]])


class SteadyStateError(RuntimeError):
    pass


def _complete(params: EngineParams, z, speed, fuel_mm3, u_egr, u_vgt_open, resid) -> SteadyState:
    p = params.to_vector()
    x = np.empty(NX)
    y = np.empty(NY)
    dx = np.empty(NX)
    full_state(np.asarray(z, float), u_egr, u_vgt_open, x)
    u_delta = fuel_mm3 * params.fuel_density
    rhs(x, speed, u_delta, u_egr, u_vgt_open, p, False, dx, y)
    x[IT_WE] = y[OUT["t_we_k"]]
    x[IT_WC] = y[OUT["t_wc_k"]]
    return SteadyState(
        x=x,
        y=y,
        speed_rpm=float(speed),
        fuel_mm3=float(fuel_mm3),
        u_egr_pct=float(u_egr),
        u_vgt_pct=float(vgt_open_to_closed_pct(u_vgt_open)),
        residual=float(resid),
    )


def _scaled_residual(z, speed, u_delta, u_egr, u_vgt_open, p, y):
    """dz/dt of the gas and turbo states, each as relative change per characteristic time."""
    return gas_residual(z, speed, u_delta, u_egr, u_vgt_open, p, y) * T_SCALE / Z_SCALE


def _polish(params, z0, speed, u_delta, u_egr, u_vgt_open):
    p = params.to_vector()
    y = np.empty(NY)

    def fun(zs):
        return _scaled_residual(zs * Z_SCALE, speed, u_delta, u_egr, u_vgt_open, p, y)

    sol = root(fun, np.asarray(z0) / Z_SCALE, method="hybr", options={"xtol": 1e-12})
    z = sol.x * Z_SCALE
    return z, float(np.max(np.abs(fun(sol.x)))), sol


def settle_batch(
    params: EngineParams,
    speed_rpm,
    fuel_mm3,
    u_egr_pct,
    u_vgt_pct,
    duration_s: float = SETTLE_S,
    z0=None,
) -> np.ndarray:
    """Integrate the Case I plant with actuators held at every point of a batch; returns the
    final gas states z (n, 5). Inputs are arrays of shape (n,). A black-box plant (FMU) has
    no gas state to return: NaN (its equilibria settle by simulation each)."""
    speed = np.atleast_1d(np.asarray(speed_rpm, float))
    n = speed.size
    if getattr(params, "black_box", False):
        return np.full((n, GAS.size), np.nan)
    fuel = np.broadcast_to(np.asarray(fuel_mm3, float), (n,))
    u_egr = np.broadcast_to(np.asarray(u_egr_pct, float), (n,))
    u_vgt = np.broadcast_to(np.asarray(u_vgt_pct, float), (n,))
    plant = Plant(params, transient=False)
    x0 = np.zeros((n, NX))
    x0[:, GAS] = DEFAULT_GUESS if z0 is None else z0
    x0[:, IU_EGR1] = u_egr
    x0[:, IU_EGR2] = u_egr
    x0[:, IU_VGT] = vgt_closed_to_open_pct(u_vgt)
    state = plant.new_state(x0)
    k = int(round(duration_s / plant.dt_s))
    ones = np.ones((n, k))
    plant.simulate(
        state,
        speed[:, None] * ones,
        fuel[:, None] * ones,
        u_egr[:, None] * ones,
        u_vgt[:, None] * ones,
    )
    return state.x[:, GAS].copy()


def equilibrium(
    params: EngineParams,
    speed_rpm: float,
    fuel_mm3: float,
    u_egr_pct: float,
    u_vgt_pct: float,
    z_guess=None,
) -> SteadyState:
    """Equilibrium for fixed speed [rpm], fuel [mm^3/stroke], EGR [% open], VGT [% closed].

    Without ``z_guess`` the plant is first settled by simulation (robust); with a guess (for
    example a neighbouring equilibrium) only the Newton polish runs. Raises SteadyStateError,
    naming the point, if the polish does not reach RESIDUAL_TOL. For a black-box plant (FMU
    engine, airpath.engines) the equilibrium is the Case I model settled by simulation.
    """
    if getattr(params, "black_box", False):
        return params.equilibrium(float(speed_rpm), float(fuel_mm3), float(u_egr_pct),
                                  float(u_vgt_pct))
    settled = z_guess is None
    if settled:
        z_guess = settle_batch(params, [speed_rpm], fuel_mm3, u_egr_pct, u_vgt_pct)[0]
    u_vgt_open = float(vgt_closed_to_open_pct(u_vgt_pct))
    u_delta = fuel_mm3 * params.fuel_density
    z, resid, sol = _polish(params, z_guess, float(speed_rpm), u_delta, float(u_egr_pct),
                            u_vgt_open)
    if not (resid <= RESIDUAL_TOL and np.all(np.isfinite(z))):
        start = f"the state settled for {SETTLE_S:g} s" if settled else "the given guess"
        raise SteadyStateError(
            f"no equilibrium at {speed_rpm} rpm, {fuel_mm3} mm^3, EGR {u_egr_pct} %, "
            f"VGT {u_vgt_pct} % closed from {start} (residual {resid:.2e} > {RESIDUAL_TOL:g}: "
            f"{sol.message})"
        )
    return _complete(
        params, z, float(speed_rpm), float(fuel_mm3), float(u_egr_pct), u_vgt_open, resid
    )


def equilibria(
    params: EngineParams, speed_rpm, fuel_mm3, u_egr_pct, u_vgt_pct
) -> list[SteadyState]:
    """Equilibria of a batch of points (arrays (n,)): one settling run, then a polish each."""
    speed = np.atleast_1d(np.asarray(speed_rpm, float))
    n = speed.size
    fuel = np.broadcast_to(np.asarray(fuel_mm3, float), (n,))
    u_egr = np.broadcast_to(np.asarray(u_egr_pct, float), (n,))
    u_vgt = np.broadcast_to(np.asarray(u_vgt_pct, float), (n,))
    z = settle_batch(params, speed, fuel, u_egr, u_vgt)
    return [
        equilibrium(params, speed[i], fuel[i], u_egr[i], u_vgt[i], z_guess=z[i]) for i in range(n)
    ]


def actuators_for_targets(
    params: EngineParams,
    speed_rpm: float,
    fuel_mm3: float,
    p_im_bar: float,
    x_egr: float,
    guess: SteadyState,
) -> SteadyState:
    """Inverse steady state: EGR [% open] and VGT [% closed] that hold p_im [bar] and x_egr [-]
    at (speed, fuel). ``guess`` is an equilibrium near the answer (e.g. at a nearby actuator
    setting). Raises SteadyStateError if the targets are not reachable inside the actuators'
    ranges (EGR 0..100 % open, VGT 0..100 % closed)."""
    p = params.to_vector()
    y = np.empty(NY)
    u_delta = fuel_mm3 * params.fuel_density
    speed = float(speed_rpm)
    u_scale = np.array([10.0, 10.0])

    def fun(v):
        z = v[:5] * Z_SCALE
        u_egr, u_vgt_open = v[5:] * u_scale
        r = _scaled_residual(z, speed, u_delta, u_egr, u_vgt_open, p, y)
        return np.concatenate(
            [r, [(y[OUT["p_im_pa"]] / PA_PER_BAR - p_im_bar) * 10.0,
                 (y[OUT["x_egr"]] - x_egr) * 10.0]]
        )

    v0 = np.concatenate(
        [
            guess.x[GAS] / Z_SCALE,
            [guess.u_egr_pct / 10.0, vgt_closed_to_open_pct(guess.u_vgt_pct) / 10.0],
        ]
    )
    # Bounded least squares rather than Newton: where the boost authority is weak (low speed,
    # turbo speed near c_m2) the map from actuators to (p_im, x_egr) is nearly singular and an
    # unbounded step leaves the valve range.
    lower = np.array([0.5, 0.5, 0.0, 0.0, 0.01, 0.0, 2.0])
    upper = np.array([10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0])
    sol = least_squares(
        fun,
        np.clip(v0, lower + 1e-9, upper - 1e-9),
        bounds=(lower, upper),
        method="trf",
        xtol=1e-14,
        ftol=1e-14,
        gtol=1e-14,
        max_nfev=2000,
    )
    resid = float(np.max(np.abs(fun(sol.x))))
    u_egr, u_vgt_open = sol.x[5:] * u_scale
    if resid > 1e-6 or not (0.0 <= u_egr <= 100.0 and 20.0 <= u_vgt_open <= 100.0):
        raise SteadyStateError(
            f"targets p_im {p_im_bar:.4f} bar, x_egr {x_egr:.4f} not reachable at {speed_rpm} rpm, "
            f"{fuel_mm3} mm^3 (residual {resid:.1e}, EGR {u_egr:.1f} %, "
            f"VGT open {u_vgt_open:.1f} %)"
        )
    return _complete(
        params, sol.x[:5] * Z_SCALE, speed, float(fuel_mm3), float(u_egr), float(u_vgt_open), resid
    )
