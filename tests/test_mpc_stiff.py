"""Stiff weights on the Case II plant: the QP solves every step, and the stability certificate
tells beforehand whether the tip-in settles.

The issue's weights (q_p_im 100, r 0.01) fell back on 988 of 1050 tip-in steps before the
QP's model rows were tightened and the solver started at the exact LQR plan; on the small
study's model they are also beyond what the loop tolerates at 2000 rpm / 60 mm^3 (the
certificate says unstable, the simulated tip-in keeps cycling), while the tuner's
certified weights settle (docs/mpc-stability-certificate.md).
"""

import numpy as np
import pytest

from airpath.closed_loop import run_closed_loop, step_trajectory
from airpath.control.mpc_controller import RegionScheduledMPC
from airpath.engine.steady_state import equilibrium
from airpath.metrics import actuator_travel
from airpath.mpc import DEFAULT_OSQP, MPCConfig, MPCWeights
from airpath.tuning.stability import closed_loop_radius, plant_linearizations, stability_margin

pytestmark = pytest.mark.slow
SPEED, LOW, HIGH = 2000.0, 30.0, 60.0
STIFF = MPCWeights(q_p_im=100.0, q_x_egr=1e4, r_egr=0.01, r_vgt=0.01)
CERTIFIED = MPCWeights(q_p_im=10.0, q_x_egr=1e3, r_egr=0.1, r_vgt=0.1)


def tip(params, study, weights, f0, f1):
    traj = step_trajectory(study["maps"], SPEED, f0, f1, 1.0, 20.0, 0.02)
    look = study["maps"].lookup(SPEED, f0)
    x0 = equilibrium(params, SPEED, f0, float(look["u_egr_pct"]), float(look["u_vgt_pct"])).x
    ctl = RegionScheduledMPC("mpc_B", study["lpv"], MPCConfig(), {0: weights})
    return run_closed_loop(params, traj, ctl, 0.02, 4, x0=x0), ctl


def travel_pct_per_s(df, last_s=5.0):
    t = actuator_travel(df[df.t_s >= df.t_s.max() - last_s])
    return np.array([t["travel_u_egr_pct_per_s"], t["travel_u_vgt_pct_per_s"]])


@pytest.mark.parametrize("f0, f1", [(LOW, HIGH), (HIGH, LOW)])
def test_stiff_weights_solve_every_step(params, small_study, f0, f1):
    df, _ = tip(params, small_study, STIFF, f0, f1)
    assert int(df.fallback.sum()) == 0
    assert set(df.qp_status) == {"solved"}
    assert df.iterations.max() < DEFAULT_OSQP["max_iter"]


def test_certificate_tells_which_tip_in_settles(params, small_study):
    lin = plant_linearizations(params, small_study["maps"], [(SPEED, HIGH)], 0.02, 4)
    margin = stability_margin(100.0, 0.02)
    settled = {}
    for name, w in (("stiff", STIFF), ("certified", CERTIFIED)):
        df, ctl = tip(params, small_study, w, LOW, HIGH)
        rho = closed_loop_radius(ctl, lin)
        settled[name] = bool(np.all(travel_pct_per_s(df) < 1.0))
        assert (rho < margin) == settled[name], (name, rho, travel_pct_per_s(df))
        assert int(df.fallback.sum()) == 0
    assert settled == {"stiff": False, "certified": True}
