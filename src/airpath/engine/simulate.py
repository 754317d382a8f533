"""Fixed-step simulation of the plant: RK4 sub-steps inside each controller period.

The controller period dt_s (20 ms) is split into ``substeps`` RK4 steps (default 4 x 5 ms, stable
up to about 14 ms for the fastest manifold eigenvalue of about 200 1/s). Actuator transport
delays are ring buffers of whole sub-steps. Inputs are held over a controller period (zero-order
hold). One engine or a batch of engines (one per operating point) step together; the batch loop
runs in parallel threads.

Sampling convention: for each controller sample k the outputs y_k are those of the state at t_k
with the speed and fuel of sample k; then the inputs u_k act over [t_k, t_k + dt_s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from airpath.engine.model import (
    IU_EGR1,
    IU_EGR2,
    IU_VGT,
    NX,
    NY,
    OUT,
    outputs_one,
    series_batch,
    series_one,
    step_one,
)
from airpath.engine.params import EngineParams
from airpath.errors import InputError, section_spec
from airpath.units import PA_PER_BAR, vgt_closed_to_open_pct, vgt_open_to_closed_pct


@dataclass(frozen=True)
class Numerics:
    """Config ``numerics``: the controller (and identification) period dt_control_s [s] and
    the RK4 sub-steps per period."""

    dt_control_s: float
    substeps: int

    def __post_init__(self):
        dt, n = self.dt_control_s, self.substeps
        if isinstance(dt, bool) or not isinstance(dt, int | float) or not 0 < dt < float("inf"):
            raise InputError("config: numerics", "dt_control_s", "a number > 0 [s]", dt)
        if (isinstance(n, bool) or not isinstance(n, int | float) or n != int(n)
                or int(n) < 1):
            raise InputError("config: numerics", "substeps", "an integer >= 1", n)
        object.__setattr__(self, "dt_control_s", float(dt))
        object.__setattr__(self, "substeps", int(n))

    @classmethod
    def from_config(cls, section: dict, source: str = "config: numerics") -> Numerics:
        """From the section (both fields; another key is an error); InputError naming the
        field."""
        return section_spec(cls, section, source)


@dataclass
class PlantState:
    """Integrator state: x (n, NX) plant states (n engines), buf (n, 2, L) delayed commands
    [% EGR open, % VGT open], pos the shared ring position."""

    x: np.ndarray
    buf: np.ndarray
    pos: int

    def copy(self) -> PlantState:
        return PlantState(self.x.copy(), self.buf.copy(), self.pos)

    @property
    def n_engines(self) -> int:
        return self.x.shape[0]


class Plant:
    """The engine model with one thermal variant, integrated at a fixed step.

    ``transient=False`` is Case I (walls at steady state), ``True`` is Case II (wall states).
    """

    def __init__(
        self, params: EngineParams, transient: bool, dt_s: float = 0.02, substeps: int = 4
    ):
        if dt_s <= 0 or substeps < 1:
            raise InputError("plant numerics", "dt_s/substeps", "dt_s > 0 and substeps >= 1")
        self.params = params
        self.p = params.to_vector()
        self.transient = bool(transient)
        self.dt_s = float(dt_s)
        self.substeps = int(substeps)
        self.h = self.dt_s / self.substeps
        self.d_egr = int(round(params.tau_degr / self.h))
        self.d_vgt = int(round(params.tau_dvgt / self.h))
        self.ring = max(self.d_egr, self.d_vgt) + 1

    # -- states -------------------------------------------------------------------------------
    def new_state(self, x0: np.ndarray) -> PlantState:
        """Integrator state from plant state(s) x0 ((NX,) or (n, NX)); the delay lines are filled
        with the commands that hold the actuators where they are (a steady history)."""
        x = np.array(x0, dtype=np.float64, ndmin=2)
        if x.shape[1] != NX:
            raise InputError("plant state", "x0", f"shape (n, {NX})", x.shape)
        buf = np.empty((x.shape[0], 2, self.ring))
        buf[:, 0, :] = x[:, [IU_EGR1]]
        buf[:, 1, :] = x[:, [IU_VGT]]
        x[:, IU_EGR2] = x[:, IU_EGR1]
        return PlantState(x=x, buf=buf, pos=self.ring)

    def _fuel_mg(self, fuel_mm3):
        return np.asarray(fuel_mm3, dtype=np.float64) * self.params.fuel_density

    # -- simulation ---------------------------------------------------------------------------
    def simulate(self, state: PlantState, speed_rpm, fuel_mm3, u_egr_pct, u_vgt_pct,
                 signals=None) -> np.ndarray:
        """Run every engine of ``state`` over a series of controller samples.

        Inputs have shape (n_samples,) for one engine or (n_engines, n_samples); u_vgt_pct is
        % CLOSED. Returns outputs (n_engines, n_samples, NY) (see model.OUTPUT_NAMES), and
        advances ``state`` in place to the end of the last period. ``signals`` (the study
        signals a caller reads) is for the FMU plant; the built-in plant computes every output.
        """
        n_eng = state.n_engines
        arrays = [
            np.atleast_2d(np.asarray(a, dtype=np.float64))
            for a in (speed_rpm, fuel_mm3, u_egr_pct, u_vgt_pct)
        ]
        n = max(a.shape[1] for a in arrays)
        arrays = [np.ascontiguousarray(np.broadcast_to(a, (n_eng, n))) for a in arrays]
        speed, fuel, u_egr, u_vgt = arrays
        fuel_mg = np.ascontiguousarray(self._fuel_mg(fuel))
        u_vgt_open = np.ascontiguousarray(vgt_closed_to_open_pct(u_vgt))
        for name, a in (
            ("speed_rpm", speed),
            ("fuel_mm3", fuel),
            ("u_egr_pct", u_egr),
            ("u_vgt_pct", u_vgt),
        ):
            if not np.all(np.isfinite(a)):
                raise InputError("plant inputs", name, "finite values")
        out = np.empty((n_eng, n, NY))
        if n_eng == 1:
            state.pos = series_one(
                state.x[0],
                state.buf[0],
                state.pos,
                self.substeps,
                self.h,
                speed[0],
                fuel_mg[0],
                u_egr[0],
                u_vgt_open[0],
                self.p,
                self.transient,
                self.d_egr,
                self.d_vgt,
                out[0],
            )
        else:
            state.pos = series_batch(
                state.x,
                state.buf,
                state.pos,
                self.substeps,
                self.h,
                speed,
                fuel_mg,
                u_egr,
                u_vgt_open,
                self.p,
                self.transient,
                self.d_egr,
                self.d_vgt,
                out,
            )
        return out

    def outputs(
        self,
        state: PlantState,
        speed_rpm: float,
        fuel_mm3: float,
        engine: int = 0,
        y: np.ndarray | None = None,
        signals=None,
    ) -> np.ndarray:
        """Outputs (NY,) of one engine at its present state (``signals``: as in simulate)."""
        y = np.empty(NY) if y is None else y
        outputs_one(
            state.x[engine],
            float(speed_rpm),
            float(fuel_mm3) * self.params.fuel_density,
            self.p,
            self.transient,
            y,
        )
        return y

    def step(
        self,
        state: PlantState,
        speed_rpm: float,
        fuel_mm3: float,
        u_egr_pct: float,
        u_vgt_pct: float,
        engine: int = 0,
    ) -> None:
        """Advance one engine by one controller period with inputs held (closed-loop use)."""
        y = np.empty(NY)
        state.pos = step_one(
            state.x[engine],
            state.buf[engine],
            state.pos,
            self.substeps,
            self.h,
            float(speed_rpm),
            float(fuel_mm3) * self.params.fuel_density,
            float(u_egr_pct),
            float(vgt_closed_to_open_pct(u_vgt_pct)),
            self.p,
            self.transient,
            self.d_egr,
            self.d_vgt,
            y,
        )


def p_im_bar_x_egr(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The controlled pair of plant outputs y (..., NY): p_im [bar] and x_egr [-], each of
    shape y.shape[:-1] (a scalar for one output vector)."""
    # [()] turns the 0-d view of one output vector into a scalar; a view stays a view
    return y[..., OUT["p_im_pa"]] / PA_PER_BAR, y[..., OUT["x_egr"]][()]


def outputs_frame(out: np.ndarray, dt_s: float, t0_s: float = 0.0):
    """One engine's outputs (n, NY) as a DataFrame in edge units (bar, %, K, kg/s)."""
    import pandas as pd

    n = out.shape[0]
    return pd.DataFrame(
        {
            "t_s": t0_s + dt_s * np.arange(n),
            "p_im_bar": out[:, OUT["p_im_pa"]] / PA_PER_BAR,
            "p_em_bar": out[:, OUT["p_em_pa"]] / PA_PER_BAR,
            "x_egr": out[:, OUT["x_egr"]],
            "maf_kg_s": out[:, OUT["w_c_kg_s"]],
            "w_egr_kg_s": out[:, OUT["w_egr_kg_s"]],
            "torque_nm": out[:, OUT["torque_nm"]],
            "lambda": out[:, OUT["lambda"]],
            "t_em_k": out[:, OUT["t_em_k"]],
            "t_we_k": out[:, OUT["t_we_k"]],
            "t_wc_k": out[:, OUT["t_wc_k"]],
            "turbo_speed_rad_s": out[:, OUT["turbo_speed_rad_s"]],
            "u_egr_act_pct": out[:, OUT["u_egr_act_pct"]],
            "u_vgt_act_pct": vgt_open_to_closed_pct(out[:, OUT["u_vgt_open_act_pct"]]),
        }
    )
