"""Set-point maps, feed-forward, full-load curve and fuel map."""

import numpy as np
import pandas as pd
import pytest

from airpath.cycles.full_load import full_load_curve_from_maps
from airpath.cycles.trajectory import cycle_trajectory
from airpath.engine.maps import SetpointSpec, feedforward_from_setpoints
from airpath.engine.steady_state import equilibrium
from airpath.engine.torque import OperatingMaps
from airpath.errors import InputError


def _grid(table, col):
    t = table.sort_values(["speed_rpm", "fuel_mm3"])
    return t[col].to_numpy().reshape(t.speed_rpm.nunique(), t.fuel_mm3.nunique())


def test_maps_follow_the_calibration_rules(maps_table, config):
    spec = SetpointSpec.from_config(config["setpoints"])
    assert len(maps_table) == 99
    p_im, x_egr = _grid(maps_table, "p_im_bar"), _grid(maps_table, "x_egr")
    assert np.all(np.diff(p_im, axis=1) > 0), "boost rises with load at every speed"
    assert np.all(np.diff(x_egr, axis=1) < 0), "EGR rate falls with load at every speed"
    assert maps_table["lambda"].min() >= spec.lambda_min - 1e-6
    assert maps_table.u_egr_pct.between(spec.egr_min_pct - 1e-6, spec.egr_max_pct + 1e-6).all()
    assert maps_table.u_vgt_pct.between(spec.vgt_min_pct, spec.vgt_max_pct).all()


def test_maps_are_equilibria(params, maps_table):
    for r in maps_table.sample(5, random_state=1).itertuples():
        ss = equilibrium(params, r.speed_rpm, r.fuel_mm3, r.u_egr_pct, r.u_vgt_pct)
        assert ss.p_im_bar == pytest.approx(r.p_im_bar, abs=1e-7)
        assert ss.x_egr == pytest.approx(r.x_egr, abs=1e-7)


def test_feedforward_is_the_inverse_of_the_setpoints(params, maps_table):
    sub = maps_table.iloc[[0, 13, 40, 77, 98]]
    ff = feedforward_from_setpoints(params, sub)
    np.testing.assert_allclose(ff.u_egr_pct, sub.u_egr_pct, atol=1e-5)
    np.testing.assert_allclose(ff.u_vgt_pct, sub.u_vgt_pct, atol=1e-5)


def test_unreachable_lambda_floor_is_a_config_error():
    with pytest.raises(InputError, match="lambda_min"):
        SetpointSpec(lambda_min=0.9)
    with pytest.raises(InputError, match="x_egr_low_speed"):
        SetpointSpec(x_egr_low_speed_low_fuel=0.01, x_egr_low_speed_high_fuel=0.1)


def test_lookup_is_exact_at_nodes_and_clamped(maps_table):
    maps = OperatingMaps(maps_table)
    r = maps_table.iloc[31]
    look = maps.lookup(r.speed_rpm, r.fuel_mm3)
    assert look["p_im_bar"].item() == pytest.approx(r.p_im_bar, abs=1e-12)
    low = maps.lookup(500.0, 0.0)
    corner = maps_table[(maps_table.speed_rpm == 800) & (maps_table.fuel_mm3 == 10)].iloc[0]
    assert low["x_egr"].item() == pytest.approx(corner.x_egr)


def test_fuel_map_inverts_the_torque_map(maps_table):
    maps = OperatingMaps(maps_table)
    for r in maps_table.iloc[[5, 30, 62, 97]].itertuples():
        assert float(maps.fuel_mm3(r.speed_rpm, r.torque_nm)) == pytest.approx(r.fuel_mm3)
    assert float(maps.fuel_mm3(1500.0, -200.0)) == 10.0  # overrun: the grid's lowest fuel
    assert float(maps.fuel_mm3(1500.0, 1e4)) == 90.0
    curve = full_load_curve_from_maps(maps, 800.0, 3000.0)
    assert curve.torque_max(3000.0) == 0.0
    assert curve.torque_max(2000.0) == pytest.approx(
        maps_table[(maps_table.speed_rpm == 2000) & (maps_table.fuel_mm3 == 90)].torque_nm.iloc[0])


def test_torque_must_rise_with_fuel(maps_table):
    bad = maps_table.copy()
    bad.loc[3, "torque_nm"] = bad.loc[2, "torque_nm"] - 1.0
    with pytest.raises(InputError, match="torque_nm"):
        OperatingMaps(bad)


def test_whtc_trajectory_stays_on_the_maps(root, maps_table):
    maps = OperatingMaps(maps_table)
    traj = cycle_trajectory(root / "resources/cycles/whtc.csv", "whtc", maps,
                            idle_speed_rpm=800.0, governor_cutoff_rpm=3000.0, dt_s=0.02,
                            t_start_s=1, t_end_s=601).table
    assert len(traj) == 600 * 50
    assert traj.speed_rpm.min() >= 800.0
    assert traj.fuel_mm3.between(10.0, 90.0).all()
    on_second = np.isclose(traj.t_s % 1.0, 0.0)
    assert (traj.fuel_mm3[traj.motoring & on_second] == 10.0).all()
    assert isinstance(traj, pd.DataFrame) and not traj.isna().any().any()
