"""The plant's response limit (airpath.tuning.limits): on the real Case II plant with a short
window and coarse blocks, the optimised inputs track better than the feed-forward, stay within
the bounds, and give a faster p_im than the feed-forward alone."""

from __future__ import annotations

import math

import numpy as np
import pytest

from airpath.errors import InputError
from airpath.regions import OperatingPoint
from airpath.tuning.experiment import StepExperiment, desired_responses, step_response_metrics
from airpath.tuning.limits import (
    SERIES_COLUMNS,
    TABLE_COLUMNS,
    LimitSettings,
    block_layout,
    calibration_limit_cases,
    response_limit,
    response_limits,
    tip_limit_cases,
)

DT = 0.02
COARSE = dict(block_s=0.2, fine_s=1.0, growth=2.0, max_block_s=1.0, max_iterations=8)


@pytest.fixture(scope="module")
def maps(make_maps):
    """Set-point maps on a 2 x 3 grid around 2400 rpm / 40 mm^3 (a few seconds)."""
    return make_maps([2000.0, 2400.0], [30.0, 40.0, 50.0])


@pytest.fixture(scope="module")
def rise(params, maps):
    """The 2400 rpm 40 -> 50 mm^3 fuel step, 2 s after the step."""
    pt = OperatingPoint(5, 1, 1, 2400.0, 40.0, "centroid")
    cases = calibration_limit_cases(params, maps, [pt], StepExperiment(10.0, 0.2, 2.0), DT)
    return next(c for c in cases if c.case == "rise")


@pytest.fixture(scope="module")
def limit(params, rise):
    return response_limit(params, rise.traj, rise.x0, DT, 4, [0.0, 0.0], [100.0, 100.0],
                          **COARSE)


def test_blocks_are_fine_first_then_grow_to_the_cap_and_cover_every_sample():
    b = block_layout(250, DT, block_s=0.1, fine_s=2.0, growth=1.5, max_block_s=2.0)
    assert b.size == 250 and b[0] == 0 and np.all(np.diff(b) >= 0)
    lengths = np.bincount(b) * DT
    assert np.allclose(lengths[:20], 0.1)
    assert lengths[20] > 0.1 and np.all(lengths <= 2.0 + 1e-12)
    assert np.all(np.diff(lengths[20:-1]) >= -1e-12)   # growing (the last one is what is left)
    assert np.allclose(np.bincount(block_layout(40, DT, 0.2, 10.0)) * DT, 0.2)


def test_the_optimum_tracks_better_than_the_feed_forward(limit):
    df, info = limit
    assert info["objective_s"] < 0.85 * info["objective_ff_s"]   # the error at the step stays
    assert info["evaluations"] >= 1 and info["n_blocks"] == 7   # 5 x 0.2 s, 0.4 s, the 0.6 s left


def test_inputs_are_feed_forward_before_the_step_and_piecewise_constant_after(limit, rise):
    df, info = limit
    assert list(df.columns) == list(SERIES_COLUMNS)
    before = df.t_s < 0
    assert np.allclose(df.loc[before, ["u_egr_pct", "u_vgt_pct"]].to_numpy(),
                       rise.traj.loc[before.to_numpy(), ["u_egr_ff_pct", "u_vgt_ff_pct"]])
    after = df[~before]
    for col in ("u_egr_pct", "u_vgt_pct"):
        assert 1 + np.count_nonzero(np.diff(after[col].to_numpy())) <= info["n_blocks"]
    assert after.u_egr_pct.between(0.0, 100.0).all() and after.u_vgt_pct.between(0, 100).all()


def test_tighter_bounds_hold(params, rise):
    df, _ = response_limit(params, rise.traj, rise.x0, DT, 4, [5.0, 10.0], [40.0, 80.0],
                           **{**COARSE, "max_iterations": 3})
    after = df[df.t_s >= 0]
    assert after.u_egr_pct.between(5.0, 40.0).all()
    assert after.u_vgt_pct.between(10.0, 80.0).all()


def test_the_limit_is_faster_in_p_im_than_the_feed_forward_alone(params, rise, limit, config):
    from airpath.closed_loop import run_closed_loop
    from airpath.control.base import FeedForwardOnly

    desired = desired_responses(config["tuning"]["desired"], DT)
    min_step = config["tuning"]["min_step"]
    ff = run_closed_loop(params, rise.traj, FeedForwardOnly(), DT, 4, x0=rise.x0)
    t90_ff = step_response_metrics(ff, desired, min_step)["p_im"].t90_s
    t90_lim = step_response_metrics(limit[0], desired, min_step)["p_im"].t90_s
    assert math.isfinite(t90_lim) and t90_lim < 1.5
    assert t90_lim < t90_ff


def test_l_bfgs_b_improves_on_the_feed_forward_too(params, rise):
    _, info = response_limit(params, rise.traj, rise.x0, DT, 4, [0.0, 0.0], [100.0, 100.0],
                             **{**COARSE, "max_iterations": 3, "solver": "l-bfgs-b"})
    assert info["objective_s"] < info["objective_ff_s"]


def test_the_table_has_a_row_per_case_and_output(params, maps, rise, config):
    tips = tip_limit_cases(params, maps, 2000.0, 30.0, 50.0, 0.2, 1.0, DT)
    assert [c.case for c in tips] == ["tip_in", "tip_out"] and tips[1].fuel_mm3 == 50.0
    s = LimitSettings(**{**COARSE, "max_iterations": 2})
    table, series = response_limits(params, [rise, tips[0]], DT, 4, [0, 0], [100, 100],
                                    desired_responses(config["tuning"]["desired"], DT),
                                    config["tuning"]["min_step"], s)
    assert list(table.columns) == list(TABLE_COLUMNS) and len(table) == 4
    assert list(table.region) == [5, 5, 0, 0]
    assert list(table.case) == ["rise", "rise", "tip_in", "tip_in"]
    assert list(table.output) == ["p_im", "x_egr"] * 2
    assert set(table.point) == {"2400/40", "2000/30"}
    assert set(series.case) == {"rise", "tip_in"}
    assert (table.objective_s <= table.objective_ff_s).all()


def test_bad_settings_raise():
    with pytest.raises(InputError):
        LimitSettings(solver="newton")
    with pytest.raises(InputError):
        LimitSettings(growth=0.5)
    with pytest.raises(InputError):
        LimitSettings.from_config({"block_length": 0.1})
