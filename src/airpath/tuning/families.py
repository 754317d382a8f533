"""The tuned controller families of the calibration: what a (family, region) calibration
(airpath.tuning.pair) needs of each, behind one protocol, so the calibration never asks which
family it tunes.

``tuned_family(name, tuning)`` gives the family of a tuned controller (tuning: the job's
airpath.tuning.config.TuningConfig): `MPCFamily` for the study's MPCs ("mpc_A", "mpc_B",
"mpc_C"), `PIFamily` for "pi".
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict
from typing import Protocol

import numpy as np
import pandas as pd

from airpath.control.base import Controller
from airpath.control.factory import ControllerConfig, build_controller
from airpath.control.pi import PAIRING
from airpath.errors import InputError
from airpath.lpv import LPVModel
from airpath.mpc import MPCConfig, MPCWeights
from airpath.regions import RegionTable
from airpath.study import CONTROLLERS, STUDY_MPCS
from airpath.tuning.config import TuningConfig
from airpath.tuning.experiment import mpc_weights

# (speed [rpm], fuel [mm^3]) -> steady-state gain (2, 2) of (EGR, VGT) on (p_im, x_egr)
DesignGain = Callable[[float, float], np.ndarray]


class TunedFamily(Protocol):
    """A controller family the calibration tunes."""

    name: str    # the controller's name ("mpc_A", ..., "pi")
    model: str   # the row's model column ("A", ..., "pi")

    def search_space(self, tuning: TuningConfig) -> tuple[dict, dict]:
        """(start_log10, bounds_log10) of the search, from the tuning section."""

    def design_model(self, config: ControllerConfig, lpv_table: pd.DataFrame | None,
                     lpv_source: str) -> LPVModel | None:
        """The model the candidates are built on (None where the family needs none)."""

    def controller(self, values: dict[str, float], region: int, regions: RegionTable, *,
                   config: ControllerConfig, dt_s: float, lpv: LPVModel | None) -> Controller:
        """The candidate of the search values {name: linear value} for ``region``."""

    def design_gain(self, lpv: LPVModel | None) -> DesignGain:
        """The steady-state gain the family is designed on (for the certificate)."""

    def certificate_columns(self, values: dict[str, float]) -> dict:
        """The row's columns placed before the certificate's, from the search values."""


def region_mpc(family: str, region: int, weights: MPCWeights, single_region: RegionTable,
               lpv: LPVModel, mpc_cfg: MPCConfig) -> Controller:
    """The MPC ``family`` ("mpc_A", ...) with ``weights`` for ``region``, on a
    single-region table (airpath.tuning.pair.single_region_table: so at every operating
    point)."""
    row = {"model": CONTROLLERS[family].model, "region": int(region), **asdict(weights)}
    return build_controller(family, lpv=lpv, weights=pd.DataFrame([row]), regions=single_region,
                            mpc_cfg=mpc_cfg)


class MPCFamily:
    """One of the study's MPCs: searches the parameters of
    airpath.tuning.experiment.mpc_weights (tuning.search: start and bounds; the error scales
    x_egr_scale [1/(-)] and p_im_scale_bar [bar]) on its model's LPV table."""

    def __init__(self, name: str, tuning: TuningConfig):
        self.name = name
        self.model = CONTROLLERS[name].model
        self.x_egr_scale = tuning.need("x_egr_scale")
        self.p_im_scale_bar = tuning.need("p_im_scale_bar")

    def weights(self, values: dict[str, float]) -> MPCWeights:
        """The MPC weights of the search values."""
        return mpc_weights(values, self.x_egr_scale, self.p_im_scale_bar)

    def search_space(self, tuning: TuningConfig) -> tuple[dict, dict]:
        space = tuning.need("mpc_space")
        return space.start_log10, space.bounds_log10

    def design_model(self, config: ControllerConfig, lpv_table: pd.DataFrame | None,
                     lpv_source: str) -> LPVModel:
        if lpv_table is None:
            raise InputError("tune_pair", "lpv_table", f"the LPV table of {self.name}", "none")
        if config.mpc is None:
            raise InputError("tune_pair", "mpc", f"the MPC config of {self.name}", "none")
        return LPVModel.from_table(lpv_table, source=lpv_source, structure=config.mpc.structure)

    def controller(self, values: dict[str, float], region: int, regions: RegionTable, *,
                   config: ControllerConfig, dt_s: float, lpv: LPVModel | None) -> Controller:
        return region_mpc(self.name, region, self.weights(values), regions, lpv, config.mpc)

    def design_gain(self, lpv: LPVModel | None) -> DesignGain:
        """The model's steady-state gain at the operating point."""
        return lambda speed_rpm, fuel_mm3: lpv.at(speed_rpm, fuel_mm3).dc_gain()

    def certificate_columns(self, values: dict[str, float]) -> dict:
        """The weights q_p_im [1/bar^2] and q_x_egr [1/(-)^2] of the search values."""
        w = self.weights(values)
        return {"q_p_im": w.q_p_im, "q_x_egr": w.q_x_egr}


class PIFamily:
    """The PI baseline: searches the gains kp_vgt, ki_vgt, kp_egr, ki_egr (tuning.pi)
    within the loop's input bounds (its ControllerConfig's); no model."""

    name = "pi"
    model = "pi"

    def __init__(self, name: str = "pi", tuning: TuningConfig | None = None):
        """Nothing to read: the gains are the search values themselves (the signature is
        FAMILIES' common one)."""

    def search_space(self, tuning: TuningConfig) -> tuple[dict, dict]:
        space = tuning.need("pi_space")
        return space.start_log10, space.bounds_log10

    def design_model(self, config: ControllerConfig, lpv_table: pd.DataFrame | None,
                     lpv_source: str) -> None:
        return None

    def controller(self, values: dict[str, float], region: int, regions: RegionTable, *,
                   config: ControllerConfig, dt_s: float, lpv: LPVModel | None) -> Controller:
        gains = pd.DataFrame([{"region": region, **values}])
        return build_controller(self.name, pi_gains=gains, regions=regions, dt_s=dt_s,
                                bounds=config.bounds)

    def design_gain(self, lpv: LPVModel | None) -> DesignGain:
        """The PI's pairing (EGR on x_egr, VGT on p_im) everywhere."""
        return lambda speed_rpm, fuel_mm3: PAIRING

    def certificate_columns(self, values: dict[str, float]) -> dict:
        """None: the gains are the row's columns already."""
        return {}


# The tuned families by controller name: the study's three MPCs (one per model) and the PI.
FAMILIES: dict[str, Callable[[str, TuningConfig], TunedFamily]] = {
    **dict.fromkeys(STUDY_MPCS, MPCFamily), "pi": PIFamily}


def tuned_family(name: str, tuning: TuningConfig) -> TunedFamily:
    """The family of the tuned controller ``name`` (a key of FAMILIES) with the job's tuning
    config; InputError for another name."""
    if name not in FAMILIES:
        raise InputError("tune_pair", "family", f"one of {tuple(FAMILIES)}", name)
    return FAMILIES[name](name, tuning)
