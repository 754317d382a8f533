"""The controller factory: one builder per controller family, each from the artefacts' tables."""

import numpy as np
import pandas as pd
import pytest

from airpath.bounds import ControlBounds
from airpath.control.base import FeedForwardOnly
from airpath.control.factory import (
    BUILDERS,
    TABLE_INPUTS,
    ControllerConfig,
    controller_from_tables,
)
from airpath.control.mpc_controller import RegionScheduledMPC
from airpath.control.pi import GainScheduledPI, PIGains
from airpath.errors import InputError
from airpath.mpc import MPCWeights
from airpath.mpc.synthetic import synthetic_lpv
from airpath.regions import RegionTable
from airpath.study import CONTROLLERS

TABLE = RegionTable(np.array([1000.0, 2000.0, 3000.0]), np.array([10.0, 50.0, 90.0]),
                    [[1, 2, 3], [1, 2, 3], [4, 5, 6]])
MPC = ControllerConfig.from_config({"u_min": [5.0, 0.0], "u_max": [95.0, 90.0],
                                    "x_min": [0.5, 0.0], "x_max": [4.0, 0.6],
                                    "structure": "first_order"})
W = {"q_p_im": 100.0, "q_x_egr": 1000.0, "r_egr": 0.5, "r_vgt": 2.0}
GAINS = {"kp_vgt": 20.0, "ki_vgt": 60.0, "kp_egr": 80.0, "ki_egr": 200.0}


def tables(model="B"):
    """Every table a controller of the study may read, as the rules pass them."""
    return {"regions": TABLE.to_frame(), "lpv": synthetic_lpv(3, 3, seed=3).to_table(),
            "weights": pd.DataFrame([{"model": model, "region": r, **W} for r in range(1, 7)]),
            "pi_gains": pd.DataFrame([{"region": r, **GAINS} for r in range(1, 7)])}


def test_every_family_has_a_builder_and_its_tables():
    families = {c.family for c in CONTROLLERS.values()}
    assert set(BUILDERS) == families and set(TABLE_INPUTS) == families


def test_each_controller_reads_only_what_its_family_needs():
    # feed-forward only with every table beside it (tip_in_out_baselines passes them all)
    assert isinstance(controller_from_tables("ff_only", config=MPC, dt_s=0.02, **tables()),
                      FeedForwardOnly)
    assert isinstance(controller_from_tables("ff_only", config=MPC, dt_s=0.02), FeedForwardOnly)
    pi = controller_from_tables("pi", config=MPC, dt_s=0.04, **tables())
    assert isinstance(pi, GainScheduledPI) and pi.gains == {r: PIGains(**GAINS)
                                                            for r in range(1, 7)}
    assert pi.dt == 0.04 and pi.u_min.tolist() == [5.0, 0.0] and pi.u_max.tolist() == [95.0, 90.0]
    mpc = controller_from_tables("mpc_B", config=MPC, dt_s=0.02, **tables())
    assert isinstance(mpc, RegionScheduledMPC) and mpc.name == "mpc_B"
    assert mpc.weights == {r: MPCWeights(**W) for r in range(1, 7)}
    assert list(mpc.mpc.cfg.u_min) == [5.0, 0.0]   # the config section reached the MPC


def test_missing_inputs_are_refused():
    t = tables()
    with pytest.raises(InputError):
        controller_from_tables("pi", config=MPC, dt_s=0.02, regions=t["regions"])
    with pytest.raises(InputError):
        controller_from_tables("mpc_B", config=MPC, dt_s=0.02, regions=t["regions"],
                               lpv=t["lpv"])
    with pytest.raises(InputError):   # the preview MPC without a preview
        controller_from_tables("mpc_A_preview", config=MPC, dt_s=0.02, **tables("A"))


def test_the_controller_config_is_what_the_rule_passes():
    section = {"u_min": [5.0, 0.0], "u_max": [95.0, 90.0], "x_min": [0.5, None],
               "x_max": [4.0, 0.6], "structure": "first_order", "dt_s": 0.02}
    full = ControllerConfig.from_config(section)
    assert full.mpc.structure == "first_order" and full.bounds == full.mpc.bounds
    # the soft bound left open is unbounded, as the MPC holds it
    assert full.bounds.x_min == (0.5, -np.inf) and full.bounds.u_max == (95.0, 90.0)
    inputs = ControllerConfig.from_config({"u_min": [5, 0], "u_max": [95, 90]})
    assert inputs.mpc is None and inputs.bounds == ControlBounds((5.0, 0.0), (95.0, 90.0))
    assert ControllerConfig.from_config({}) == ControllerConfig()


@pytest.mark.parametrize("section, field", [
    ({"u_min": [0.0, 0.0]}, "u_max"),                                      # missing
    ({"u_min": [0.0, 0.0], "u_max": [100.0, 100.0], "u_mid": 1}, "u_mid"),  # unknown
    ({"u_min": [50.0, 0.0], "u_max": [40.0, 100.0]}, "u_max"),             # not above u_min
    ({"u_min": [0.0, 0.0], "u_max": [100.0]}, "u_max"),                    # not a pair
    ({"u_min": [0.0, 0.0], "u_max": [100.0, 100.0], "x_min": [5.0, 0.0],
      "x_max": [4.0, 0.5]}, "x_max"),                                      # x_max below x_min
])
def test_bad_bounds_name_the_file_and_the_field(section, field):
    with pytest.raises(InputError) as exc:
        ControlBounds.from_config(section, source="cfg.yaml: mpc")
    assert exc.value.source == "cfg.yaml: mpc" and exc.value.field == field


def test_an_mpc_config_brings_its_own_bounds():
    from airpath.mpc import MPCConfig
    from airpath.report.tables import constraint_violations

    cfg = MPCConfig(u_max=(90.0, 95.0))
    assert ControllerConfig(cfg).bounds == cfg.bounds
    with pytest.raises(InputError):   # bounds other than the MPC's own
        ControllerConfig(cfg, ControlBounds((0.0, 0.0), (100.0, 100.0)))
    with pytest.raises(InputError):   # not a config section
        ControllerConfig.from_config(["u_min", "u_max"])
    run = pd.DataFrame({"p_im_bar": [1.0], "x_egr": [0.1], "u_egr_pct": [50.0],
                        "u_vgt_pct": [50.0]})
    assert constraint_violations(run, cfg.bounds)["max_violation_u_pct"] == 0.0
    with pytest.raises(InputError):   # violations need the state bounds
        constraint_violations(run, ControlBounds((0.0, 0.0), (100.0, 100.0)))
