"""The closed loop: zero steady-state error under plant-model mismatch, input bounds, MPC better
than feed-forward alone on a transient, PI baseline, determinism."""

import numpy as np
import pandas as pd
import pytest

from airpath.closed_loop import run_closed_loop, start_state, step_trajectory
from airpath.control.base import FeedForwardOnly
from airpath.control.mpc_controller import RegionScheduledMPC
from airpath.control.pi import GainScheduledPI, PIGains
from airpath.engine.steady_state import equilibrium
from airpath.errors import InputError
from airpath.mpc import MPCConfig, MPCWeights
from airpath.robustness import perturbed_params

WEIGHTS = MPCWeights(q_p_im=10.0, q_x_egr=100.0, r_egr=0.1, r_vgt=0.1)
PI = PIGains(kp_vgt=30.0, ki_vgt=100.0, kp_egr=100.0, ki_egr=300.0)


def mismatched(params):
    """A plant 2 % off in turbine efficiency and 4 % in EGR valve area: the maps' feed-forward
    alone then leaves a steady-state offset that only feedback removes (still reachable)."""
    import dataclasses

    return dataclasses.replace(params, eta_tmmax=params.eta_tmmax * 0.98,
                               A_egrmax=params.A_egrmax * 1.04)


def constant_point(maps, speed, fuel, seconds=25.0, dt=0.02):
    return step_trajectory(maps, speed, fuel, fuel, 0.02, seconds, dt)


def controllers(small_study):
    return {
        "mpc": RegionScheduledMPC("mpc_B", small_study["lpv"], MPCConfig(), {1: WEIGHTS}),
        "pi": GainScheduledPI({1: PI}),
        "ff_only": FeedForwardOnly(),
    }


@pytest.mark.slow
@pytest.mark.parametrize("speed,fuel", [(1600.0, 50.0), (2000.0, 30.0)])
def test_feedback_removes_the_steady_state_error_that_feedforward_leaves(params, small_study,
                                                                          speed, fuel):
    plant = mismatched(params)
    traj = constant_point(small_study["maps"], speed, fuel)
    ff = traj.iloc[0]
    x0 = equilibrium(plant, speed, fuel, ff.u_egr_ff_pct, ff.u_vgt_ff_pct).x
    end = {}
    for name, ctl in controllers(small_study).items():
        df = run_closed_loop(plant, traj, ctl, x0=x0)
        tail = df[df.t_s > df.t_s.iloc[-1] - 2.0]
        end[name] = (np.abs(tail.p_im_bar - tail.p_im_trg_bar).mean(),
                     np.abs(tail.x_egr - tail.x_egr_trg).mean())
        assert df[["u_egr_pct", "u_vgt_pct"]].to_numpy().min() >= 0.0
        assert df[["u_egr_pct", "u_vgt_pct"]].to_numpy().max() <= 100.0
    # Precondition: the mismatch is visible without feedback.
    assert end["ff_only"][0] > 5e-3 or end["ff_only"][1] > 3e-3
    for name in ("mpc", "pi"):
        assert end[name][0] < 1e-3, f"{name} p_im offset {end[name][0]:.2e} bar"
        assert end[name][1] < 5e-4, f"{name} x_egr offset {end[name][1]:.2e}"


@pytest.mark.slow
def test_mpc_beats_feedforward_on_a_transient_and_respects_bounds(params, small_study):
    plant = mismatched(params)
    traj = step_trajectory(small_study["maps"], 2000.0, 40.0, 60.0, 1.0, 12.0, 0.02)
    ff0 = traj.iloc[0]
    x0 = equilibrium(plant, 2000.0, 40.0, ff0.u_egr_ff_pct, ff0.u_vgt_ff_pct).x
    iae = {}
    for name, ctl in controllers(small_study).items():
        df = run_closed_loop(plant, traj, ctl, x0=x0)
        u = df[["u_egr_pct", "u_vgt_pct"]].to_numpy()
        assert np.all(np.isfinite(u)) and u.min() >= 0.0 and u.max() <= 100.0
        iae[name] = (np.abs(df.p_im_bar - df.p_im_trg_bar).mean() / 0.05
                     + np.abs(df.x_egr - df.x_egr_trg).mean() / 0.01)
    assert iae["mpc"] < iae["ff_only"]


@pytest.mark.slow
def test_harness_is_deterministic(params, small_study):
    traj = step_trajectory(small_study["maps"], 1600.0, 50.0, 40.0, 0.5, 3.0, 0.02)
    runs = [run_closed_loop(params, traj, RegionScheduledMPC("mpc_B", small_study["lpv"],
                                                             MPCConfig(), {1: WEIGHTS}))
            for _ in range(2)]
    cols = [c for c in runs[0].columns if c != "solve_time_ms"]
    pd.testing.assert_frame_equal(runs[0][cols], runs[1][cols])


def test_a_run_from_its_start_state_is_the_run_that_starts_itself(params, small_study):
    # the calibration computes each cycle window's start once and passes it to every run
    traj = step_trajectory(small_study["maps"], 1600.0, 50.0, 40.0, 0.1, 0.5, 0.02)
    own = run_closed_loop(params, traj, FeedForwardOnly())
    x0 = start_state(params, traj)
    given = run_closed_loop(params, traj, FeedForwardOnly(), x0=x0)
    cols = [c for c in own.columns if c != "solve_time_ms"]
    pd.testing.assert_frame_equal(own[cols], given[cols], check_exact=True)
    moved = run_closed_loop(params, traj, FeedForwardOnly(), x0=x0 * (1.0 + 1e-9))
    assert not np.array_equal(own["p_im_bar"].to_numpy(), moved["p_im_bar"].to_numpy())


def test_pi_anti_windup_keeps_inputs_in_bounds_and_recovers():
    pi = GainScheduledPI({1: PIGains(kp_vgt=50.0, ki_vgt=500.0, kp_egr=50.0, ki_egr=500.0)})
    u_ff = np.array([50.0, 50.0])
    pi.reset(np.zeros(2), u_ff, u_ff)
    # A large, persistent error saturates both inputs...
    for _ in range(500):
        u, _ = pi.step(np.zeros(2), np.array([1.0, 1.0]), u_ff, 1500.0, 40.0)
        assert np.all(u <= 100.0) and np.all(u >= 0.0)
    assert np.allclose(u, 100.0)
    # ... and the integrator did not wind up: once the error reverses the input leaves the bound
    # within a few steps (no long windup delay).
    steps = 0
    while True:
        u, _ = pi.step(np.zeros(2), np.array([-0.05, -0.05]), u_ff, 1500.0, 40.0)
        steps += 1
        if np.all(u < 100.0) or steps > 100:
            break
    assert steps < 25


@pytest.mark.parametrize("form", ["error", "input"])
def test_pi_integral_action_follows_the_region_entered(form):
    """After 2 s of a constant p_im error in region 1 (ki_vgt 10), the VGT offset in region 2
    (ki_vgt 1) is ki_2 * integral in the error form, the carried ki_1 * integral otherwise."""
    from airpath.regions import RegionTable

    regions = RegionTable(np.array([1000.0, 2000.0]), np.array([10.0, 50.0]),
                          np.array([[1, 1], [2, 2]]))
    gains = {1: PIGains(kp_vgt=0.0, ki_vgt=10.0, kp_egr=0.0, ki_egr=0.0),
             2: PIGains(kp_vgt=0.0, ki_vgt=1.0, kp_egr=0.0, ki_egr=0.0)}
    pi = GainScheduledPI(gains, regions, dt_s=0.02, integrator=form)
    u_ff = np.array([40.0, 50.0])
    pi.reset(np.zeros(2), u_ff, u_ff)
    e_p = 0.1   # bar, for 100 steps of 0.02 s: integral 0.2 bar s
    for _ in range(100):
        pi.step(np.array([1.0, 0.2]), np.array([1.0 + e_p, 0.2]), u_ff, 1000.0, 30.0)
    u, _ = pi.step(np.array([1.0, 0.2]), np.array([1.0, 0.2]), u_ff, 2000.0, 30.0)
    expected = (1.0 if form == "error" else 10.0) * e_p * 2.0
    assert u[1] - u_ff[1] == pytest.approx(expected, rel=1e-9)
    assert u[0] == pytest.approx(u_ff[0])
    with pytest.raises(InputError, match="integrator"):
        GainScheduledPI(gains, regions, integrator="velocity")


def test_perturbed_plant_differs_only_in_the_perturbed_parameters(params):
    from dataclasses import fields

    from airpath.robustness import GROUPS, RobustnessSpec, sample_draw

    draw = sample_draw(RobustnessSpec(), seed=3, sample=4)
    pert = perturbed_params(params, draw)
    perturbed = {n for names in GROUPS.values() for n in names}
    for f in fields(params):
        a, b = getattr(params, f.name), getattr(pert, f.name)
        if f.name in perturbed:
            assert a != b, f.name
        else:
            assert a == b, f.name
    assert pert.eta_tmmax == pytest.approx(params.eta_tmmax * (1 + draw["turbine_efficiency"]))
    assert abs(draw["turbine_efficiency"]) <= 0.1


def test_monte_carlo_is_reproducible_from_its_seed():
    from airpath.robustness import RobustnessSpec, sample_draw

    spec = RobustnessSpec()
    assert sample_draw(spec, 7, 2) == sample_draw(spec, 7, 2)
    assert sample_draw(spec, 7, 2) != sample_draw(spec, 7, 3)
    assert sample_draw(spec, 7, 2) != sample_draw(spec, 8, 2)
    draws = [sample_draw(spec, 7, i) for i in range(200)]
    delays = {d["x_egr_delay_samples"] for d in draws}
    assert delays == set(range(spec.x_egr_delay_max_samples + 1))
    assert max(abs(d["map_offset_bar"]) for d in draws) <= spec.map_offset_max_bar
