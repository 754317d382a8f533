"""Monte Carlo robustness study: plant perturbations and sensor errors, reproducible from seeds.

Each sample draws, independently and uniformly,
- plant factors (1 + d), |d| <= the group's fraction, on: turbine efficiency (eta_tmmax) and
  flow area (A_vgtmax); compressor efficiency (eta_cmax) and flow (the Phi-ellipse coefficients
  c_wphi1..3 scaled by 1/(1 + d)^2, which scales the compressor's flow capacity by (1 + d));
  volumetric efficiency (c_vol1..3, i.e. eta_vol scaled); wall heat transfer (UA_e, UA_o);
- sensor errors: a MAP offset in [-max, max] bar and white MAP noise of the configured std; an
  x_egr estimate delayed by 0..max samples and scaled by (1 + b), |b| <= the bias fraction.
The controllers (their LPV models, weights, gains) stay those of the nominal engine.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields, replace

import numpy as np

from airpath.closed_loop import Sensors
from airpath.engine.params import EngineParams
from airpath.errors import InputError

GROUPS = {
    "turbine_efficiency": ("eta_tmmax",),
    "turbine_flow": ("A_vgtmax",),
    "compressor_efficiency": ("eta_cmax",),
    "compressor_flow": ("c_wphi1", "c_wphi2", "c_wphi3"),
    "volumetric_efficiency": ("c_vol1", "c_vol2", "c_vol3"),
    "wall_heat_transfer": ("UA_e", "UA_o"),
}


@dataclass(frozen=True)
class RobustnessSpec:
    """Config section ``robustness``: relative ranges per group and sensor error bounds."""

    turbine_efficiency: float = 0.1
    turbine_flow: float = 0.1
    compressor_efficiency: float = 0.1
    compressor_flow: float = 0.1
    volumetric_efficiency: float = 0.1
    wall_heat_transfer: float = 0.1
    map_offset_max_bar: float = 0.02
    map_noise_std_bar: float = 0.005
    x_egr_delay_max_samples: int = 5
    x_egr_bias_max_fraction: float = 0.1

    @classmethod
    def from_config(cls, section: Mapping) -> RobustnessSpec:
        """The perturbation ranges of config section ``robustness`` (its other keys, how many
        samples of which cycles with which seed, are the workflow's)."""
        return cls(**{f.name: section[f.name] for f in fields(cls) if f.name in section})

    def __post_init__(self):
        for g in GROUPS:
            if not 0.0 <= getattr(self, g) < 0.5:
                raise InputError("config: robustness", g, "a fraction in [0, 0.5)",
                                 getattr(self, g))


def sample_draw(spec: RobustnessSpec, seed: int, sample: int) -> dict[str, float]:
    """The random draws of one sample: d per group, sensor errors. Seeded by (seed, sample), so
    every sample is reproducible on its own and independent of how many samples run."""
    rng = np.random.default_rng([int(seed), int(sample)])
    draw = {g: float(rng.uniform(-1.0, 1.0) * getattr(spec, g)) for g in GROUPS}
    draw["map_offset_bar"] = float(rng.uniform(-1.0, 1.0) * spec.map_offset_max_bar)
    draw["x_egr_delay_samples"] = int(rng.integers(0, spec.x_egr_delay_max_samples + 1))
    draw["x_egr_bias_fraction"] = float(rng.uniform(-1.0, 1.0) * spec.x_egr_bias_max_fraction)
    draw["sensor_seed"] = int(rng.integers(0, 2**31 - 1))
    return draw


def perturbed_params(params: EngineParams, draw: dict[str, float]) -> EngineParams:
    """The engine with the draw's factors applied; every other parameter unchanged."""
    changes = {}
    for group, names in GROUPS.items():
        d = draw.get(group, 0.0)
        factor = 1.0 / (1.0 + d) ** 2 if group == "compressor_flow" else 1.0 + d
        for n in names:
            changes[n] = getattr(params, n) * factor
    return replace(params, **changes).validated("perturbed engine")


def sensors_for(spec: RobustnessSpec, draw: dict[str, float]) -> Sensors:
    return Sensors(p_im_offset_bar=draw["map_offset_bar"],
                   p_im_noise_std_bar=spec.map_noise_std_bar,
                   x_egr_delay_samples=draw["x_egr_delay_samples"],
                   x_egr_bias_fraction=draw["x_egr_bias_fraction"], seed=draw["sensor_seed"])
