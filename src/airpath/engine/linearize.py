"""The plant's own discrete-time linearization over one controller period, delays included.

Around an equilibrium (x_ss, u_ss) at fixed speed and fuel, the nonlinear one-period map of
``Plant`` (RK4 sub-steps, transport delays as a ring of sub-step commands, inputs held over the
period) is expanded to first order:

    s_{k+1} = F s_k + G u_k,    y_k = C s_k          (deviations from the equilibrium)

u_k = [EGR % open, VGT % CLOSED] (the controller's units), y_k = [p_im bar, x_egr -] with the
sampling convention of ``simulate.py``: y_k is read from the state at t_k, then u_k acts over
[t_k, t_k + dt_s). The augmented state s is

    [plant states (NX in Case II; Case I without the two wall states),
     u_egr[k-1], ..., u_egr[k-L_egr], u_vgt[k-1], ..., u_vgt[k-L_vgt]]

Because the command is held for a whole period, the ring of sub-step commands only ever holds
per-period values, so the past commands at period resolution are an exact (and minimal) state
of the delay line: in period k, sub-step j reads the command of period k - ceil((d - j) / n_sub)
for a delay of d sub-steps, so L = ceil(d / n_sub) past commands still act (EGR 65 ms = 13
sub-steps -> L_egr = 4; VGT 40 ms = 8 sub-steps -> L_vgt = 2 at 4 x 5 ms). Their update is an
exact shift; only the plant rows are differentiated numerically (central differences through
the compiled ``step_one`` kernel, steps scaled to each state's magnitude).

Case I's wall states are dropped: there they are inert (never integrated, never read), and
keeping them would add two spurious eigenvalues at exactly 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from airpath.engine.model import (
    IT_WC,
    IT_WE,
    NX,
    NY,
    outputs_one,
    step_one,
)
from airpath.engine.simulate import Plant, p_im_bar_x_egr
from airpath.errors import InputError
from airpath.units import vgt_closed_to_open_pct

PLANT_STATE_NAMES = (
    "p_im_pa",
    "p_em_pa",
    "x_o_im",
    "x_o_em",
    "w_t_rad_s",
    "u_egr1_pct",
    "u_egr2_pct",
    "u_vgt_open_pct",
    "t_we_k",
    "t_wc_k",
)
INPUT_NAMES = ("u_egr_pct", "u_vgt_pct")
OUTPUT_NAMES = ("p_im_bar", "x_egr")
# Magnitude floors of the plant states (Pa, Pa, -, -, rad/s, %, %, %, K, K): the difference step
# of a state is rel_step * max(|value|, floor), and the fixed-point residual is measured in them.
STATE_SCALE = np.array([1e5, 1e5, 0.1, 0.1, 1e4, 10.0, 10.0, 10.0, 1e3, 1e3])
INPUT_SCALE_PCT = 10.0
# Central differences: truncation ~ rel_step^2, round-off ~ 1e-16 / rel_step; 1e-5 balances them
# for a smooth map whose states are O(1) in their scales.
REL_STEP = 1e-5
# One period from the equilibrium may move each plant state by this fraction of its scale (an
# equilibrium polished to steady_state.RESIDUAL_TOL moves by 1e-9 or less).
FIXED_POINT_TOL = 1e-6


@dataclass(frozen=True)
class PlantLinearization:
    """s_{k+1} = F s_k + G u_k, y_k = C s_k in deviations from the equilibrium.

    F (n, n), G (n, 2), C (2, n); state_names (n,); s_ss (n,) the equilibrium of the augmented
    state, u_ss (2,) [EGR % open, VGT % closed], y_ss (2,) [p_im bar, x_egr]; the operating
    point (speed_rpm, fuel_mm3), the period dt_s, the case (transient) and the lag counts
    (n_lag_egr, n_lag_vgt). fixed_point_residual: max over plant states of |x_1 - x_0| / scale
    over one period from the equilibrium.
    """

    F: np.ndarray
    G: np.ndarray
    C: np.ndarray
    state_names: tuple[str, ...]
    s_ss: np.ndarray
    u_ss: np.ndarray
    y_ss: np.ndarray
    speed_rpm: float
    fuel_mm3: float
    dt_s: float
    transient: bool
    n_lag_egr: int
    n_lag_vgt: int
    fixed_point_residual: float

    @property
    def n_states(self) -> int:
        return self.F.shape[0]


def input_lags(plant: Plant) -> tuple[int, int]:
    """Past commands (EGR, VGT) that still act in a period: ceil(delay in sub-steps / substeps)."""
    return (math.ceil(plant.d_egr / plant.substeps), math.ceil(plant.d_vgt / plant.substeps))


class _PeriodMap:
    """The nonlinear one-period map of the plant's states given the past commands and u_k."""

    def __init__(self, plant: Plant, speed_rpm: float, fuel_mm3: float):
        self.plant = plant
        self.speed = float(speed_rpm)
        self.fuel_mg = float(fuel_mm3) * plant.params.fuel_density
        self.n_lag = input_lags(plant)
        ring, n_sub = plant.ring, plant.substeps
        # Ring slot (pos - m) for m = 1..ring holds the command of period k - ceil(m / n_sub);
        # slots older than the longest lag are never read, they repeat the oldest one.
        self.pos = ring * n_sub  # any pos >= ring keeps the indices (pos - d) non-negative
        self.slot = np.array([(self.pos - m) % ring for m in range(1, ring + 1)])
        self.lag_of_slot = np.array([math.ceil(m / n_sub) for m in range(1, ring + 1)])
        self.buf = np.empty((2, ring))
        self.x = np.empty(NX)
        self.y = np.empty(NY)

    def __call__(self, x, lag_egr, lag_vgt_closed, u_egr, u_vgt_closed) -> np.ndarray:
        """x (NX,) at t_k, lag_* (L,) commands of periods k-1..k-L (VGT % closed) -> x at t_k+1."""
        for row, lags in ((0, lag_egr), (1, vgt_closed_to_open_pct(lag_vgt_closed))):
            lags = np.atleast_1d(lags)
            if lags.size == 0:  # no delay: the ring is only read after this period's write
                self.buf[row, :] = 0.0
            else:
                self.buf[row, self.slot] = lags[np.minimum(self.lag_of_slot, lags.size) - 1]
        self.x[:] = x
        p = self.plant
        step_one(self.x, self.buf, self.pos, p.substeps, p.h, self.speed, self.fuel_mg,
                 float(u_egr), float(vgt_closed_to_open_pct(u_vgt_closed)), p.p, p.transient,
                 p.d_egr, p.d_vgt, self.y)
        return self.x.copy()

    def outputs(self, x) -> np.ndarray:
        """[p_im bar, x_egr] of the state x (NX,)."""
        outputs_one(np.ascontiguousarray(x, dtype=np.float64), self.speed, self.fuel_mg,
                    self.plant.p, self.plant.transient, self.y)
        return np.array(p_im_bar_x_egr(self.y))


def discrete_linearization(
    plant: Plant,
    x_ss,
    speed_rpm: float,
    fuel_mm3: float,
    u_egr_pct: float,
    u_vgt_pct: float,
    rel_step: float = REL_STEP,
    fixed_point_tol: float = FIXED_POINT_TOL,
) -> PlantLinearization:
    """Jacobian of the plant's one-period map at the equilibrium x_ss (NX,) held by speed [rpm],
    fuel [mm^3/stroke], EGR [% open] and VGT [% CLOSED] (e.g. ``steady_state.equilibrium(...).x``).

    Raises InputError if x_ss is not a fixed point of the period map with these inputs (one
    period moves a state by more than fixed_point_tol of its scale), e.g. when the actuators
    given are not the ones that hold x_ss.
    """
    src = "discrete_linearization"
    x0 = np.array(x_ss, dtype=np.float64)
    if x0.shape != (NX,) or not np.all(np.isfinite(x0)):
        raise InputError(src, "x_ss", f"a finite plant state of shape ({NX},)", x0.shape)
    u_ss = np.array([u_egr_pct, u_vgt_pct], dtype=np.float64)
    if not (np.all(np.isfinite(u_ss)) and np.isfinite(speed_rpm) and np.isfinite(fuel_mm3)):
        raise InputError(src, "inputs", "finite speed, fuel and actuator positions")
    if not 0.0 < rel_step < 0.1:
        raise InputError(src, "rel_step", "a relative difference step in (0, 0.1)", rel_step)

    fmap = _PeriodMap(plant, speed_rpm, fuel_mm3)
    l_egr, l_vgt = fmap.n_lag
    lag_egr0 = np.full(l_egr, u_ss[0])
    lag_vgt0 = np.full(l_vgt, u_ss[1])

    # The expansion is only a linearization at a fixed point: check it is one.
    x1 = fmap(x0, lag_egr0, lag_vgt0, u_ss[0], u_ss[1])
    moved = np.abs(x1 - x0) / STATE_SCALE
    resid = float(np.max(moved))
    if not resid <= fixed_point_tol:
        worst = PLANT_STATE_NAMES[int(np.argmax(moved))]
        raise InputError(
            src,
            "x_ss",
            f"an equilibrium at {speed_rpm:g} rpm, {fuel_mm3:g} mm^3, EGR {u_egr_pct:g} %, VGT "
            f"{u_vgt_pct:g} % closed (one period may move a state by at most "
            f"{fixed_point_tol:g} of its scale)",
            f"{resid:.3e} of the scale in {worst}",
        )

    # Plant states kept: Case I's walls are inert there (see the module docstring).
    keep = np.arange(NX) if plant.transient else np.setdiff1d(np.arange(NX), [IT_WE, IT_WC])
    nx = keep.size
    n = nx + l_egr + l_vgt
    i_egr = nx + np.arange(l_egr)  # u_egr[k-1..k-L_egr]
    i_vgt = nx + l_egr + np.arange(l_vgt)
    s0 = np.concatenate([x0[keep], lag_egr0, lag_vgt0])

    def plant_rows(s, u):
        x = x0.copy()
        x[keep] = s[:nx]
        return fmap(x, s[i_egr], s[i_vgt], u[0], u[1])[keep]

    F = np.zeros((n, n))
    G = np.zeros((n, 2))
    step_s = rel_step * np.maximum(np.abs(s0), np.concatenate(
        [STATE_SCALE[keep], np.full(l_egr + l_vgt, INPUT_SCALE_PCT)]))
    for j in range(n):
        e = np.zeros(n)
        e[j] = step_s[j]
        F[:nx, j] = (plant_rows(s0 + e, u_ss) - plant_rows(s0 - e, u_ss)) / (2.0 * step_s[j])
    step_u = rel_step * np.maximum(np.abs(u_ss), INPUT_SCALE_PCT)
    for j in range(2):
        e = np.zeros(2)
        e[j] = step_u[j]
        G[:nx, j] = (plant_rows(s0, u_ss + e) - plant_rows(s0, u_ss - e)) / (2.0 * step_u[j])
    # The delay line shifts exactly: u[k] enters lag 1, lag i moves to lag i + 1.
    for idx, col in ((i_egr, 0), (i_vgt, 1)):
        if idx.size:
            G[idx[0], col] = 1.0
            F[idx[1:], idx[:-1]] = 1.0

    # Outputs are algebraic in the plant state (the delayed commands do not enter them).
    C = np.zeros((2, n))
    for jj, i in enumerate(keep):
        e = np.zeros(NX)
        e[i] = step_s[jj]
        C[:, jj] = (fmap.outputs(x0 + e) - fmap.outputs(x0 - e)) / (2.0 * step_s[jj])

    names = tuple(PLANT_STATE_NAMES[i] for i in keep)
    names += tuple(f"u_egr_pct[k-{i + 1}]" for i in range(l_egr))
    names += tuple(f"u_vgt_pct[k-{i + 1}]" for i in range(l_vgt))
    return PlantLinearization(
        F=F, G=G, C=C, state_names=names, s_ss=s0, u_ss=u_ss, y_ss=fmap.outputs(x0),
        speed_rpm=float(speed_rpm), fuel_mm3=float(fuel_mm3), dt_s=plant.dt_s,
        transient=plant.transient, n_lag_egr=l_egr, n_lag_vgt=l_vgt,
        fixed_point_residual=resid,
    )

