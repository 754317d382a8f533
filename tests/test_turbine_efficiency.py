"""The turbine efficiency's c_m after the rescaling (continuous, the published curve stretched by
s; smooth form = published fit outside its band), the piston-speed scale, the config switch and
a steady-state solver without fallback (docs/turbine-efficiency-smoothing.md)."""

from dataclasses import replace

import numpy as np
import pytest

from airpath.engine.params import build_params, read_published_parameters
from airpath.engine.smoothing import band, c_m_curve, gain_dips, vgt_gain_map, with_mode
from airpath.engine.steady_state import RESIDUAL_TOL, equilibrium
from airpath.errors import InputError


@pytest.fixture(scope="module")
def published(root):
    return read_published_parameters(root / "resources/engine/parameters.csv")


def _max_jump(params, lo, hi, h):
    """Largest |c_m(w + h) - c_m(w)| over a grid of step h on [lo, hi]."""
    w = np.arange(lo, hi, h)
    return float(np.max(np.abs(np.diff(c_m_curve(params, w)))))


def test_smooth_c_m_equals_the_published_fit_outside_the_band(params):
    lo, hi = band(params)
    assert params.turbine_efficiency == "smooth"
    w = np.concatenate([np.linspace(100.0, lo, 400), np.linspace(hi, 3.0 * params.w_tlin, 400)])
    smooth, pub = c_m_curve(params, w), c_m_curve(with_mode(params, "published"), w)
    np.testing.assert_allclose(smooth, pub, rtol=1e-12, atol=1e-12)
    assert np.all(pub[w <= params.c_m2] == 0.0) and np.all(pub[w >= hi] > 1.4)
    # ... and differs inside it (the band is where the deviation is, not elsewhere).
    inside = np.linspace(lo + 1.0, hi - 1.0, 200)
    assert np.max(np.abs(c_m_curve(params, inside)
                         - c_m_curve(with_mode(params, "published"), inside))) > 0.1


@pytest.mark.parametrize("mode", ["published", "smooth"])
def test_rescaled_c_m_is_continuous_everywhere(params, mode):
    p = with_mode(params, mode)
    lo, hi = params.c_m2 - 1.5 * params.c_m_band, params.w_tlin + 1.5 * params.c_m_band
    # Largest step between neighbours shrinks with the step (a jump would stay): Lipschitz with
    # the published ramp's slope c_mlin / (w_tlin - c_m2) as the bound.
    slope = params.c_mlin / (params.w_tlin - params.c_m2)
    for h in (1.0, 0.1, 0.01):
        assert _max_jump(p, lo, hi, h) <= 1.001 * slope * h
    # Right at the two branch points of the published fit.
    for w0 in (params.c_m2, params.w_tlin):
        left, right = c_m_curve(p, [w0 - 1e-9, w0 + 1e-9])
        assert abs(right - left) < 1e-9


def test_unscaled_c_m1_would_jump_at_w_tlin(params, published):
    """The check above can fail: c_m1 without s^(-c_m3) leaves c_m 1.40709 against 1.40215."""
    old = replace(with_mode(params, "published"), c_m1=float(published["c_mVec"][0]))
    left, right = c_m_curve(old, [params.w_tlin - 1e-9, params.w_tlin + 1e-9])
    assert right - left == pytest.approx(1.40709 - 1.40215, abs=2e-5)


def test_rescaled_c_m_is_the_published_curve_stretched_by_s(params, published):
    s = params.c_m2 / float(published["c_mVec"][1])
    assert s == pytest.approx(1.0 / np.sqrt(4.5 * 2800 / (12.74 * 2000)))
    w_pub = np.linspace(float(published["c_mVec"][1]) + 1.0, 8000.0, 300)
    x = w_pub - float(published["c_mVec"][1])
    x_lin = float(published["w_tlin"]) - float(published["c_mVec"][1])
    c1, c3, c_lin = (float(published["c_mVec"][0]), float(published["c_mVec"][2]),
                     float(published["c_mlin"]))
    expected = np.where(x >= x_lin, c1 * np.maximum(x, x_lin) ** c3, c_lin * x / x_lin)
    got = c_m_curve(with_mode(params, "published"), s * w_pub)
    np.testing.assert_allclose(got, expected, rtol=1e-9)


def test_smooth_c_m_is_nondecreasing_with_a_continuous_slope(params):
    lo, hi = band(params)
    for h in (1.0, 0.1):
        w = np.arange(lo - 50.0, hi + 50.0, h)
        c = c_m_curve(params, w)
        slope = np.diff(c) / h
        assert np.all(slope >= -1e-12)
        # the slope changes by O(h) between neighbours: no kink (the published fit has two)
        assert np.max(np.abs(np.diff(slope))) < 1e-4 * h
    pub = with_mode(params, "published")
    w = np.arange(params.c_m2 - 50.0, params.w_tlin + 50.0, 0.1)
    assert np.max(np.abs(np.diff(np.diff(c_m_curve(pub, w)) / 0.1))) > 0.03  # kink at c_m2


def test_piston_speed_scale_is_the_per_cylinder_volume_ratio(params, published):
    per_cyl = (params.V_d / params.n_cyl) / (float(published["V_d"]) / float(published["n_cyl"]))
    assert params.piston_speed_scale == pytest.approx(per_cyl ** (1.0 / 3.0), rel=1e-12)
    assert params.piston_speed_scale == pytest.approx((4.5 / 12.74 * 6 / 4) ** (1 / 3), rel=1e-3)
    # the same displacement on the published cylinder count: only the displacement scales
    six = build_params(published, n_cyl=6)
    assert six.piston_speed_scale == pytest.approx((4.5 / 12.74) ** (1 / 3), rel=1e-12)


def test_turbine_efficiency_switch(published):
    assert build_params(published).turbine_eff_smooth == 1.0
    pub = build_params(published, turbine_efficiency="published")
    assert pub.turbine_eff_smooth == 0.0 and pub.turbine_efficiency == "published"
    with pytest.raises(InputError, match="turbine_efficiency"):
        build_params(published, turbine_efficiency="spline")
    with pytest.raises(InputError, match="turbine_eff_smooth"):
        build_params(published, overrides={"turbine_eff_smooth": 0.5})


def test_params_from_config_passes_the_switch(root, config):
    from airpath.engine.params import EngineParams

    eng = dict(config["engine"], turbine_efficiency="published")
    assert EngineParams.from_config(eng, base_dir=root).turbine_eff_smooth == 0.0
    assert EngineParams.from_config(config["engine"], base_dir=root).turbine_eff_smooth == 1.0


def test_equilibrium_inside_the_band_needs_no_fallback(params, maps_table):
    """Grid points whose turbo speed is inside the band solve to RESIDUAL_TOL from a plain
    25 s settle (the solver has no other path)."""
    lo, hi = band(params)
    inside = maps_table[maps_table.turbo_speed_rad_s.between(lo, hi)]
    assert len(inside) >= 5
    for r in inside.itertuples():
        ss = equilibrium(params, r.speed_rpm, r.fuel_mm3, r.u_egr_pct, r.u_vgt_pct)
        assert ss.residual <= RESIDUAL_TOL
        assert ss.p_im_bar == pytest.approx(r.p_im_bar, abs=1e-7)


@pytest.mark.slow
def test_vgt_gain_map_has_no_dips_with_the_smooth_c_m(params, config, maps_table):
    """The VGT-to-p_im gain over the grid: isolated dips where the turbo speed sits on the
    published near-step, none with the smooth form (about 6 s)."""
    from airpath.engine.maps import SetpointSpec, build_setpoint_maps

    g = config["grid"]
    shape = (len(g["speed_rpm"]), len(g["fuel_mm3"]))
    smooth = vgt_gain_map(params, maps_table).reshape(shape)
    assert gain_dips(smooth) == 0
    assert smooth.min() > 0
    pub = with_mode(params, "published")
    table = build_setpoint_maps(pub, g["speed_rpm"], g["fuel_mm3"],
                                SetpointSpec.from_config(config["setpoints"]))
    assert gain_dips(vgt_gain_map(pub, table).reshape(shape)) >= 3
