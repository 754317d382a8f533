"""The engine a study runs on: the built-in mean-value model or a user's FMU.

An engine is either ``EngineParams`` (the built-in model: batched, compiled, exact steady states
and linearisations) or an ``FmuEngine`` (a black box: steady states by simulation to a settled
state, no state vector). Every stage builds its plant with airpath.engine.plant.make_plant and
starts it at an operating point with ``plant.start(speed, fuel, u_egr, u_vgt)``; the stages a
black box cannot serve check the engine's ``black_box`` and say so (:data:`BLACK_BOX_SKIPS`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from airpath.engine.model import NX
from airpath.engine.params import EngineParams
from airpath.errors import InputError

# Stage -> why a black-box plant cannot run it (the report lists these for an FMU study).
BLACK_BOX_SKIPS = {
    "turbine_efficiency_comparison": "compares the built-in model's two turbine-efficiency fits",
    "cycle_limits": "the causal limit linearises the plant's own state equations along the "
                    "horizon; an FMU exposes no state",
    "tuning_cycle_limit": "as cycle_limits (the calibration's travel reference falls back to "
                          "feed-forward only's)",
    "response_limits": "the optimal open-loop response takes about 10^6 FMU steps per step "
                       "case by finite differences; the calibration scores the fuel steps "
                       "against the spec alone",
    "certificate": "the loop certificate linearises the plant's state equations; the "
                   "calibration keeps its other constraints",
    "robustness": "the Monte Carlo perturbs the built-in model's parameters",
    "feedforward_inverse": "the inverse steady state needs the plant's residuals; the "
                           "feed-forward is the set-point schedule's actuators by construction",
}


class FmuEngine:
    """A user's engine model: an FmuSpec (airpath.fmu.spec) run by FMPy."""

    black_box = True

    def __init__(self, spec):
        self.spec = spec
        self._plants: dict[tuple, object] = {}

    def __repr__(self) -> str:
        return f"FmuEngine({', '.join(f'{c}: {p}' for c, p in self.spec.files.items())})"

    def plant(self, transient: bool, dt_s: float = 0.02, substeps: int = 4):
        from airpath.fmu.plant import FmuPlant

        key = (bool(transient), float(dt_s))
        if key not in self._plants:
            self._plants[key] = FmuPlant(self.spec, transient, dt_s, substeps)
        return self._plants[key]

    def equilibrium(self, speed_rpm: float, fuel_mm3: float, u_egr_pct: float,
                    u_vgt_pct: float):
        """The Case I FMU held at the inputs until settled (FmuSpec.settle): a SteadyState
        with y the outputs (NaN where unmapped), x NaN (no state vector) and residual 0 (the
        settle criterion held)."""
        from airpath.engine.steady_state import SteadyState

        plant = self.plant(False, self.spec.step_size_s * max(1, round(0.02 /
                                                                       self.spec.step_size_s)))
        state = plant.start(speed_rpm, fuel_mm3, u_egr_pct, u_vgt_pct)
        y = plant.outputs(state, speed_rpm, fuel_mm3)
        plant.release(state)
        return SteadyState(x=np.full(NX, np.nan), y=y, speed_rpm=float(speed_rpm),
                           fuel_mm3=float(fuel_mm3), u_egr_pct=float(u_egr_pct),
                           u_vgt_pct=float(u_vgt_pct), residual=0.0)


Engine = EngineParams | FmuEngine


def engine_from_config(engine_cfg: dict, plant_cfg: dict | None = None,
                       base_dir: str | Path = ".") -> Engine:
    """The engine of config sections ``engine`` and ``plant`` (kind builtin | fmu)."""
    kind = (plant_cfg or {}).get("kind", "builtin")
    if kind == "builtin":
        return EngineParams.from_config(engine_cfg, base_dir)
    if kind == "fmu":
        from airpath.fmu.spec import check_fmu_spec, spec_from_config

        spec = spec_from_config((plant_cfg or {}).get("fmu") or {}, base_dir)
        check_fmu_spec(spec)
        return FmuEngine(spec)
    raise InputError("config: plant", "kind", "builtin or fmu", kind)
