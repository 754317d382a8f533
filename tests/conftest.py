"""Shared fixtures: the repository root, the default config and the engine built from it."""

from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def config() -> dict:
    return yaml.safe_load((ROOT / "config" / "config.yaml").read_text())


@pytest.fixture(scope="session")
def params(config):
    from airpath.engine.params import EngineParams

    return EngineParams.from_config(config["engine"], base_dir=ROOT)


@pytest.fixture(scope="session")
def make_maps(params, config):
    """make_maps(speeds_rpm, fuels_mm3): the OperatingMaps of the default set-points on that
    small grid (a few seconds)."""
    from airpath.engine.maps import SetpointSpec, build_setpoint_maps
    from airpath.engine.torque import OperatingMaps

    def make(speeds_rpm, fuels_mm3):
        return OperatingMaps(build_setpoint_maps(params, np.array(speeds_rpm, float),
                                                 np.array(fuels_mm3, float),
                                                 SetpointSpec.from_config(config["setpoints"])))
    return make


@pytest.fixture(scope="session")
def maps_table(params, config):
    """The set-point maps of the default config on the full grid (about 5 s)."""
    from airpath.engine.maps import SetpointSpec, build_setpoint_maps

    g = config["grid"]
    return build_setpoint_maps(params, np.array(g["speed_rpm"], float),
                               np.array(g["fuel_mm3"], float),
                               SetpointSpec.from_config(config["setpoints"]))


@pytest.fixture(scope="session")
def small_study(params):
    """A 3 x 3 grid study built in-process: maps, Case II excitation, LPV Model B (about 10 s).

    Returns dict(maps=OperatingMaps, lpv=LPVModel, steady=DataFrame)."""
    from airpath.engine.maps import SetpointSpec, build_setpoint_maps
    from airpath.engine.torque import OperatingMaps
    from airpath.ident.experiments import ExcitationSpec, identify_grid, run_excitation
    from airpath.ident.point import IdentConfig
    from airpath.lpv import LPVModel
    from airpath.mpc import MPCConfig

    steady = build_setpoint_maps(params, np.array([800.0, 1600.0, 2400.0]),
                                 np.array([10.0, 50.0, 90.0]), SetpointSpec())
    data = run_excitation(params, steady, ExcitationSpec(duration_s=20.0), transient=True,
                          experiments=("egr_vgt",), dt_s=0.02, substeps=4)
    rows = identify_grid(data, steady, "B", IdentConfig())
    return {"maps": OperatingMaps(steady), "steady": steady,
            "lpv": LPVModel.from_table(rows, name="B", structure=MPCConfig().structure)}
