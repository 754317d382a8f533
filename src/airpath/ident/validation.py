"""Open-loop validation of the LPV models over a test cycle (the study's Table I).

The Case II plant is driven by the feed-forward inputs along the cycle with a random +-5 %
perturbation of EGR and VGT at every controller step (to stand in for closed-loop activity);
the LPV models are simulated with the same inputs and operating points from the same initial
state, and their predictions of p_im and x_egr are compared with the plant's.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from airpath.engine.model import OUT
from airpath.engine.params import EngineParams
from airpath.engine.simulate import Plant
from airpath.engine.steady_state import equilibrium
from airpath.errors import InputError
from airpath.lpv import LPVModel


def perturbed_feedforward(traj: pd.DataFrame, fraction: float, seed: int) -> np.ndarray:
    """EGR [% open] and VGT [% closed] inputs (n, 2): feed-forward times (1 + fraction * U(-1, 1)),
    drawn independently at every step and for each actuator, clipped to [0, 100] %."""
    if not 0.0 <= fraction < 1.0:
        raise InputError("config: validation", "perturbation_fraction", "a value in [0, 1)",
                         fraction)
    rng = np.random.default_rng(seed)
    ff = traj[["u_egr_ff_pct", "u_vgt_ff_pct"]].to_numpy(float)
    return np.clip(ff * (1.0 + fraction * rng.uniform(-1.0, 1.0, ff.shape)), 0.0, 100.0)


def open_loop_validation(params: EngineParams, traj: pd.DataFrame, models: dict[str, LPVModel],
                         fraction: float, seed: int, dt_s: float, substeps: int) -> pd.DataFrame:
    """Plant (Case II) and LPV predictions along a cycle trajectory (t_s, speed_rpm, fuel_mm3,
    u_egr_ff_pct, u_vgt_ff_pct, ...). Returns t_s, speed_rpm, fuel_mm3, u_egr_pct, u_vgt_pct,
    p_im_bar, x_egr (plant) and p_im_bar_<model>, x_egr_<model> for each model."""
    u = perturbed_feedforward(traj, fraction, seed)
    speed = traj["speed_rpm"].to_numpy(float)
    fuel = traj["fuel_mm3"].to_numpy(float)
    start = equilibrium(params, speed[0], fuel[0], float(traj["u_egr_ff_pct"].iloc[0]),
                        float(traj["u_vgt_ff_pct"].iloc[0]))
    plant = Plant(params, transient=True, dt_s=dt_s, substeps=substeps)
    out = plant.simulate(plant.new_state(start.x), speed, fuel, u[:, 0], u[:, 1])[0]
    x_plant = np.column_stack([out[:, OUT["p_im_pa"]] / 1e5, out[:, OUT["x_egr"]]])
    res = pd.DataFrame({"t_s": traj["t_s"].to_numpy(float), "speed_rpm": speed, "fuel_mm3": fuel,
                        "u_egr_pct": u[:, 0], "u_vgt_pct": u[:, 1],
                        "p_im_bar": x_plant[:, 0], "x_egr": x_plant[:, 1]})
    inputs = np.column_stack([u, fuel])
    for name, lpv in models.items():
        pred = lpv.simulate(x_plant[0], inputs, speed, fuel)
        res[f"p_im_bar_{name}"] = pred[:, 0]
        res[f"x_egr_{name}"] = pred[:, 1]
    return res


def predictions(res: pd.DataFrame, names) -> dict[str, np.ndarray]:
    """The (n, 2) predictions of each model from a validation table."""
    return {n: res[[f"p_im_bar_{n}", f"x_egr_{n}"]].to_numpy() for n in names}
