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
    from airpath.engine.params import params_from_config

    return params_from_config(config["engine"], base_dir=ROOT)


@pytest.fixture(scope="session")
def maps_table(params, config):
    """The set-point maps of the default config on the full grid (about 5 s)."""
    from airpath.engine.maps import SetpointSpec, build_setpoint_maps

    g = config["grid"]
    return build_setpoint_maps(params, np.array(g["speed_rpm"], float),
                               np.array(g["fuel_mm3"], float), SetpointSpec(**config["setpoints"]))
