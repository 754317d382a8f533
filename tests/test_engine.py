"""Facts the plant must satisfy: balances, shared steady states, thermal contrast, monotone
actuator responses, convergence, batch = single, inverse steady state."""

from dataclasses import fields

import numpy as np
import pytest

from airpath.engine.model import (
    DERIVED_NAMES,
    N_PARAMS,
    NX,
    OUT,
    PARAM_NAMES,
    RC_POW_1GA,
    RC_POW_GA1,
    RC_POW_IG,
    evaluate,
)
from airpath.engine.params import (
    EngineParams,
    build_params,
    published_pipe_conductance,
    read_published_parameters,
)
from airpath.engine.simulate import Plant
from airpath.engine.steady_state import actuators_for_targets, equilibrium
from airpath.engine.step_test import thermal_step_comparison
from airpath.errors import InputError
from airpath.metrics import settling_time_s
from airpath.units import vgt_closed_to_open_pct

POINTS = [(800, 10, 40, 70), (1200, 50, 30, 75), (2000, 60, 25, 68), (2800, 90, 10, 65)]


def test_parameter_vector_covers_every_field(params):
    assert set(PARAM_NAMES) == {f.name for f in fields(EngineParams)}
    v = params.to_vector()
    assert v.shape == (N_PARAMS,) == (len(PARAM_NAMES) + len(DERIVED_NAMES),)
    assert v[PARAM_NAMES.index("V_d")] == params.V_d


def test_the_constant_powers_follow_the_parameters_they_are_powers_of(params):
    for p in (params, params.with_overrides({"r_c": 15.5, "gamma_a": 1.36, "gamma_c": 1.32})):
        v = p.to_vector()
        assert v[RC_POW_IG] == p.r_c ** (1.0 - p.gamma_c)
        assert v[RC_POW_GA1] == p.r_c ** (p.gamma_a - 1.0)
        assert v[RC_POW_1GA] == p.r_c ** (1.0 - p.gamma_a)
    assert params.to_vector()[RC_POW_IG] != v[RC_POW_IG]


def test_rescaling_keeps_wall_conductance_of_published_pipe(root, params):
    pub = read_published_parameters(root / "resources/engine/parameters.csv")
    k_f = 4.5 * 2800 / (12.74 * 2000)
    assert params.V_d == pytest.approx(0.01274 * 4.5 / 12.74)
    assert params.A_vgtmax == pytest.approx(float(pub["A_vgtmax"]) * k_f)
    # Series conductance of the two wall resistances equals the scaled published pipe UA.
    assert params.exhaust_wall_conductance == pytest.approx(
        published_pipe_conductance(pub, k_f), rel=0.01)


def test_out_of_range_parameter_is_rejected(root):
    pub = read_published_parameters(root / "resources/engine/parameters.csv")
    with pytest.raises(InputError, match="J_t"):
        build_params(pub, overrides={"J_t": -1.0})
    with pytest.raises(InputError, match="no_such_parameter"):
        build_params(pub, overrides={"no_such_parameter": 1.0})
    bad = dict(pub, V_im=22.0)  # litres instead of m^3
    with pytest.raises(InputError, match="V_im"):
        build_params(bad)


@pytest.mark.parametrize("speed,fuel,egr,vgt", POINTS)
def test_mass_balance_at_equilibrium(params, speed, fuel, egr, vgt):
    ss = equilibrium(params, speed, fuel, egr, vgt)
    y = ss.y
    w_c, w_egr, w_ei = y[OUT["w_c_kg_s"]], y[OUT["w_egr_kg_s"]], y[OUT["w_ei_kg_s"]]
    w_t, w_f = y[OUT["w_t_kg_s"]], y[OUT["w_f_kg_s"]]
    assert w_c + w_egr == pytest.approx(w_ei, rel=1e-8)
    assert w_t + w_egr == pytest.approx(w_ei + w_f, rel=1e-8)
    # Oxygen balance of the intake manifold: air and EGR mix to X_Oim.
    x_oim, x_oem = y[OUT["x_o_im"]], y[OUT["x_o_em"]]
    assert (w_c * params.X_Oc + w_egr * x_oem) == pytest.approx(w_ei * x_oim, rel=1e-8)
    assert y[OUT["lambda"]] > 1.0


@pytest.mark.parametrize("speed,fuel,egr,vgt", POINTS)
def test_case_I_and_case_II_share_the_steady_state(params, speed, fuel, egr, vgt):
    ss = equilibrium(params, speed, fuel, egr, vgt)
    dx, _ = evaluate(ss.x, speed, fuel * params.fuel_density, egr,
                     vgt_closed_to_open_pct(vgt), params.to_vector(), transient=True)
    # Every derivative of Case II, wall states included, vanishes at Case I's equilibrium.
    scale = np.array([1e5, 1e5, 0.1, 0.1, 1e4, 1, 1, 1, 100, 100])
    assert np.max(np.abs(dx / scale)) < 1e-6
    for transient in (False, True):
        plant = Plant(params, transient=transient)
        state = plant.new_state(ss.x)
        out = plant.simulate(state, np.full(1000, float(speed)), fuel, egr, vgt)
        assert np.max(np.abs(out[0, :, OUT["p_im_pa"]] - ss.y[OUT["p_im_pa"]])) < 1e-3  # Pa
        assert np.max(np.abs(out[0, :, OUT["x_egr"]] - ss.x_egr)) < 1e-8


def test_case_II_is_slower_after_a_fuel_step(params):
    sched = [{"t_s": 5.0, "delta_fuel_mm3": 20.0}]
    df = thermal_step_comparison(params, 2000, 40, 30.0, 64.0, sched, duration_s=200)
    final = equilibrium(params, 2000, 60, 30.0, 64.0)
    t90 = {}
    for case in ("I", "II"):
        d = df[df.case == case]
        t90[case] = settling_time_s(d.t_s.to_numpy(), d.p_im_bar.to_numpy(), 5.0, 200.0,
                                    y_final=final.p_im_bar)
        # Same final value in both cases.
        assert d.p_im_bar.iloc[-1] == pytest.approx(final.p_im_bar, abs=2e-3)
    assert t90["I"] < 5.0
    assert t90["II"] > 4 * t90["I"]


def test_closing_vgt_raises_p_im_and_opening_egr_raises_x_egr(params):
    vgts = np.linspace(30, 90, 7)
    p_im = [equilibrium(params, 2000, 60, 20.0, v).p_im_bar for v in vgts]
    assert np.all(np.diff(p_im) > 0)
    egrs = np.linspace(0, 50, 6)
    x_egr = [equilibrium(params, 2000, 60, e, 70.0).x_egr for e in egrs]
    assert np.all(np.diff(x_egr) > 0)
    assert x_egr[0] == 0.0


def test_integration_converges_with_the_step(params):
    ss = equilibrium(params, 1600, 40, 30.0, 65.0)
    n = 500
    egr = np.where(np.arange(n) > 50, 45.0, 30.0)
    fuel = np.where(np.arange(n) > 200, 60.0, 40.0)
    runs = []
    for substeps in (4, 8):
        plant = Plant(params, transient=True, substeps=substeps)
        runs.append(plant.simulate(plant.new_state(ss.x), np.full(n, 1600.0), fuel, egr, 65.0)[0])
    diff_bar = np.max(np.abs(runs[0][:, OUT["p_im_pa"]] - runs[1][:, OUT["p_im_pa"]])) / 1e5
    assert diff_bar < 1e-4
    assert np.max(np.abs(runs[0][:, OUT["p_im_pa"]] - ss.y[OUT["p_im_pa"]])) > 1e3  # it moved


def test_batch_and_single_runs_agree(params):
    pts = [equilibrium(params, s, f, e, v) for s, f, e, v in POINTS]
    x0 = np.array([p.x for p in pts])
    n = 300
    rng = np.random.default_rng(0)
    egr = np.clip(np.array([[p.u_egr_pct] for p in pts]) + rng.normal(0, 3, (4, n)), 0, 100)
    vgt = np.clip(np.array([[p.u_vgt_pct] for p in pts]) + rng.normal(0, 3, (4, n)), 0, 100)
    speed = np.array([[p.speed_rpm] for p in pts]) * np.ones((1, n))
    fuel = np.array([[p.fuel_mm3] for p in pts]) * np.ones((1, n))
    plant = Plant(params, transient=True)
    batch = plant.simulate(plant.new_state(x0), speed, fuel, egr, vgt)
    for i in range(4):
        single = plant.simulate(plant.new_state(x0[i]), speed[i], fuel[i], egr[i], vgt[i])[0]
        np.testing.assert_array_equal(single, batch[i])
    state = plant.new_state(x0[1])
    ys = []
    for k in range(n):
        ys.append(plant.outputs(state, speed[1, k], fuel[1, k]).copy())
        plant.step(state, speed[1, k], fuel[1, k], egr[1, k], vgt[1, k])
    np.testing.assert_allclose(np.array(ys), batch[1], rtol=0, atol=1e-9)


def test_transport_delays_are_whole_substeps(params):
    ss = equilibrium(params, 2000, 40, 30.0, 64.0)
    plant = Plant(params, transient=False)
    assert plant.d_egr == round(params.tau_degr / plant.h)
    out = plant.simulate(plant.new_state(ss.x), np.full(10, 2000.0), 40.0,
                         np.r_[30.0, np.full(9, 40.0)], 64.0)[0]
    act = out[:, OUT["u_egr_act_pct"]]
    # The EGR actuator does not move before the delay (65 ms = 3.25 periods) has passed.
    assert np.all(act[:4] == pytest.approx(30.0)) and act[5] > 30.5
    assert NX == 10


def test_inverse_steady_state_recovers_actuators(params):
    truth = equilibrium(params, 2200, 50, 27.0, 62.0)
    guess = equilibrium(params, 2200, 50, 20.0, 55.0)
    found = actuators_for_targets(params, 2200, 50, truth.p_im_bar, truth.x_egr, guess)
    assert found.u_egr_pct == pytest.approx(27.0, abs=1e-6)
    assert found.u_vgt_pct == pytest.approx(62.0, abs=1e-6)


@pytest.mark.parametrize("section, field", [
    ({"dt_control_s": 0.02}, "substeps"),                         # missing
    ({"dt_control_s": 0.0, "substeps": 4}, "dt_control_s"),       # not > 0
    ({"dt_control_s": 0.02, "substeps": 2.5}, "substeps"),        # not an integer
    ({"dt_control_s": 0.02, "substeps": 4, "rk": 4}, "rk"),       # unknown
])
def test_numerics_name_the_bad_field(section, field):
    from airpath.engine.simulate import Numerics

    assert Numerics.from_config({"dt_control_s": 0.02, "substeps": 4}) == Numerics(0.02, 4)
    with pytest.raises(InputError) as exc:
        Numerics.from_config(section, source="cfg.yaml: numerics")
    assert exc.value.source == "cfg.yaml: numerics" and exc.value.field == field
