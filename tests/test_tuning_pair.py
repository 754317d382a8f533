"""One (family, region) tuning run: its candidate controllers and the row of a region
without grid nodes (the search itself is tested in test_tuning_search.py)."""

import math

import numpy as np
import pytest

from airpath.bounds import ControlBounds
from airpath.control.factory import ControllerConfig
from airpath.control.mpc_controller import RegionScheduledMPC
from airpath.control.pi import GainScheduledPI, PIGains
from airpath.engine.simulate import Numerics
from airpath.errors import InputError
from airpath.mpc import MPCConfig
from airpath.mpc.synthetic import synthetic_lpv
from airpath.regions import RegionTable
from airpath.tuning.config import TuningConfig
from airpath.tuning.experiment import mpc_weights
from airpath.tuning.families import FAMILIES, MPCFamily, PIFamily, tuned_family
from airpath.tuning.pair import (
    RegionCandidates,
    certificate_columns,
    single_region_table,
    tune_pair,
)

SPEEDS, FUELS = np.array([1000.0, 2000.0, 3000.0]), np.array([10.0, 50.0, 90.0])
# Three regions on the grid: a step that leaves region 2 must keep the candidate's values.
TABLE = RegionTable(SPEEDS, FUELS, [[1, 2, 3], [1, 2, 3], [4, 5, 6]])
TUNING_SECTION = {"x_egr_scale": 10.0, "p_im_scale_bar": 0.1}
TUNING = TuningConfig.from_config(TUNING_SECTION)
NONE = TuningConfig()   # a section without the MPC scales
BOUNDS = ControllerConfig(bounds=ControlBounds((0.0, 0.0), (100.0, 100.0)))
VALUES = {"x_egr_priority": 0.5, "r_egr": 2.0, "r_vgt": 0.5}
GAINS = {"kp_vgt": 20.0, "ki_vgt": 60.0, "kp_egr": 80.0, "ki_egr": 200.0}


def test_single_region_table_puts_every_point_in_the_region():
    one = single_region_table(TABLE, 2)
    np.testing.assert_array_equal(one.speed_grid_rpm, SPEEDS)
    np.testing.assert_array_equal(one.fuel_grid_mm3, FUELS)
    assert {one.lookup(s, f) for s in (500.0, 1500.0, 2900.0, 4000.0)
            for f in (0.0, 45.0, 100.0)} == {2}


def drive(ctl, lpv, n=12):
    """Inputs of ``ctl`` over a ramp across the grid's regions (from steady state)."""
    th = lpv.at(1000.0, 50.0)
    x, u = th.x_ss.copy(), th.u_ss[:2].copy()
    ctl.reset(x, u, u)
    out = []
    for k in range(n):
        speed, fuel = 1000.0 + 200.0 * k, 50.0 + 3.0 * k
        r = lpv.at(speed, fuel).x_ss
        u_k, _ = ctl.step(x + 0.01 * np.sin(k), r, u, speed, fuel)
        out.append(u_k)
    return np.array(out)


def test_mpc_candidate_is_the_one_weight_set_everywhere():
    lpv = synthetic_lpv(3, 3, seed=3)
    cfg = MPCConfig()
    cand = RegionCandidates("mpc_B", 2, TABLE, TUNING, ControllerConfig(cfg, cfg.bounds), 0.02,
                            lpv)
    ctl = cand(VALUES)
    assert ctl.name == "mpc_B" and ctl.weights == {2: mpc_weights(VALUES, 10.0, 0.1)}
    direct = RegionScheduledMPC("mpc_B", lpv, cfg, {2: mpc_weights(VALUES, 10.0, 0.1)})
    np.testing.assert_array_equal(drive(ctl, lpv), drive(direct, lpv))


def test_pi_candidate_is_the_one_gain_set_everywhere():
    lpv = synthetic_lpv(3, 3, seed=3)
    cand = RegionCandidates("pi", 5, TABLE, NONE, BOUNDS, 0.02)   # no MPC scales needed
    direct = GainScheduledPI({5: PIGains(**GAINS)}, dt_s=0.02, u_min=BOUNDS.bounds.u_min,
                             u_max=BOUNDS.bounds.u_max)
    np.testing.assert_array_equal(drive(cand(GAINS), lpv), drive(direct, lpv))


def test_unknown_family_is_refused():
    with pytest.raises(InputError):
        RegionCandidates("lqr", 1, TABLE, TUNING, BOUNDS, 0.02)


def empty_run(family, **kw):
    # Region 3 has no node on this grid: nothing is simulated, so no plant or cycle is needed.
    table = RegionTable(SPEEDS, FUELS, [[1, 2, 2], [1, 2, 2], [4, 5, 6]])
    # As the rules pass it: both families are certified.
    tuning = {**TUNING_SECTION, "points_per_region": 2,
              "pi": {"start_log10": {k: 1.0 for k in GAINS}, "bounds_log10": {}},
              "certificate": {"slowest_mode_s": 100.0}}
    if family != "pi":
        tuning.update(search={"start_log10": {"r_vgt": 0.0, "x_egr_priority": -1.0,
                                              "r_egr": 1.0}, "bounds_log10": {}})
    return tune_pair(family, 3, params=None, maps=None, regions=table, cycle=None, limits=None,
                     tuning=TuningConfig.from_config(tuning),
                     numerics=Numerics(0.02, 4),
                     config=ControllerConfig.from_config({
                         "u_min": [0.0, 0.0], "u_max": [100.0, 100.0], "x_min": [0.5, 0.0],
                         "x_max": [4.0, 0.6], "structure": "first_order"}),
                     **kw)


def test_a_region_without_nodes_keeps_the_start_values_uncertified():
    lpv = synthetic_lpv(3, 3, seed=3)
    row = empty_run("mpc_A", lpv_table=lpv.to_table())
    assert (row["model"], row["region"], row["n_evaluations"]) == ("A", 3, 0)
    # The search's order, not the config's key order, and linear values.
    names = [k for k in row if k in ("x_egr_priority", "r_egr", "r_vgt")]
    assert names == ["x_egr_priority", "r_egr", "r_vgt"] and row["r_egr"] == 10.0
    assert row["q_p_im"] == pytest.approx(100.0) and row["q_x_egr"] == pytest.approx(1000.0)
    assert math.isnan(row["closed_loop_spectral_radius_max"]) and row["certified"] is False
    assert row["certificate_excluded"] == "none"
    assert math.isnan(row["t90_limit_p_im_rise_s"])
    pi = empty_run("pi")
    assert pi["model"] == "pi" and pi["kp_vgt"] == 10.0 and pi["certified"] is False
    assert "q_p_im" not in pi
    with pytest.raises(InputError):
        empty_run("mpc_A")   # an MPC needs its LPV table


CERTIFICATE = ["closed_loop_spectral_radius_max", "stability_margin", "certified",
               "certificate_excluded"]


def test_the_families_give_their_certificate_columns_in_order():
    lpv = synthetic_lpv(3, 3, seed=3)
    mpc = RegionCandidates("mpc_B", 2, TABLE, TUNING, ControllerConfig(MPCConfig()), 0.02, lpv)
    pi = RegionCandidates("pi", 2, TABLE, NONE, BOUNDS, 0.02)
    assert isinstance(mpc.family, MPCFamily) and isinstance(pi.family, PIFamily)
    # the order is the Parquet file's column order: the MPC's weights first
    cols = certificate_columns(mpc, VALUES, (), [(1000.0, 10.0)], 50.0)
    assert list(cols) == ["q_p_im", "q_x_egr", *CERTIFICATE]
    w = mpc_weights(VALUES, 10.0, 0.1)
    assert (cols["q_p_im"], cols["q_x_egr"]) == (w.q_p_im, w.q_x_egr)
    assert cols["certificate_excluded"] == "1000/10" and cols["certified"] is False
    assert list(certificate_columns(pi, GAINS, (), (), 50.0)) == CERTIFICATE


def test_the_family_of_each_tuned_controller():
    assert tuple(FAMILIES) == ("mpc_A", "mpc_B", "mpc_C", "pi")
    tuning = TuningConfig.from_config({
        **TUNING_SECTION,
        "search": {"start_log10": {"r_egr": 1.0}, "bounds_log10": {"r_egr": [0, 2]}},
        "pi": {"start_log10": {"kp_vgt": 1.0}, "bounds_log10": {}}})
    for name in ("mpc_A", "mpc_B", "mpc_C"):
        fam = tuned_family(name, tuning)
        assert (fam.name, fam.model) == (name, name[-1])
        assert fam.search_space(tuning) == ({"r_egr": 1.0}, {"r_egr": (0, 2)})
    pi = tuned_family("pi", NONE)   # reads no MPC scale
    assert (pi.name, pi.model) == ("pi", "pi")
    assert pi.search_space(tuning) == ({"kp_vgt": 1.0}, {})
    assert pi.design_model(BOUNDS, None, "none") is None
    with pytest.raises(InputError):
        tuned_family("mpc_A", tuning).design_model(BOUNDS, None, "none")   # needs its table
    with pytest.raises(InputError):
        tuned_family("mpc_C_fuel_off", tuning)   # runs the cycles only, never tuned


def test_the_design_gains_are_the_model_s_and_the_pairing():
    lpv = synthetic_lpv(3, 3, seed=3)
    np.testing.assert_array_equal(tuned_family("mpc_A", TUNING).design_gain(lpv)(1500.0, 40.0),
                                  lpv.at(1500.0, 40.0).dc_gain())
    # the PI: EGR on x_egr, VGT on p_im, at any operating point
    np.testing.assert_array_equal(tuned_family("pi", NONE).design_gain(None)(1500.0, 40.0),
                                  [[0.0, 1.0], [1.0, 0.0]])
