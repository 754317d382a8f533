"""The dynamic feed-forward (airpath.mpc.feedforward): the model loop's model is the LPV model,
its gain is the DARE's, it rests at the static feed-forward and returns there, and the MPC on
the static feed-forward is the study's controller unchanged. Synthetic models; no file read."""

import numpy as np
import pytest
import scipy.linalg

from airpath.control.mpc_controller import RegionScheduledMPC
from airpath.errors import InputError
from airpath.lpv import LPVModel
from airpath.mpc import MPCConfig, MPCWeights, RateBasedMPC, RateLayout
from airpath.mpc.feedforward import (
    FeedforwardConfig,
    ModelFeedforward,
    deviation_model,
    gain_table,
)
from airpath.mpc.synthetic import synthetic_lpv
from airpath.structure import ModelStructure

FF = FeedforwardConfig(kind="model", q_p_im=3000.0, q_x_egr=1000.0, r_egr=0.01, r_vgt=0.01,
                       reference=("p_im",))


def delayed_lpv() -> LPVModel:
    """The synthetic model with transport delays: EGR 2 samples, VGT 1 (one tap each)."""
    base = synthetic_lpv(3, 3, seed=5)
    st = ModelStructure("delayed", 1, (2, 1), (1, 1))
    return LPVModel(base.speed_grid_rpm, base.fuel_grid_mm3, base.A, base.B, base.x_ss,
                    base.u_ss, A_lags=base.A[:, :, None], structure=st)


@pytest.fixture(params=["first_order", "delayed"])
def lpv(request):
    return synthetic_lpv(3, 3, seed=5) if request.param == "first_order" else delayed_lpv()


def test_gain_is_the_dare_gain_of_the_deviation_model(lpv):
    """At every node K is scipy's LQR gain for (A_dev, B_dev, diag(q), diag(r)), unscaled."""
    K, failed = gain_table(lpv, FF)
    assert failed == 0
    lay = RateLayout.build(lpv.structure)
    theta = lay.table(lpv)
    n = lay.i_df
    Q = np.zeros((n, n))
    Q[0, 0], Q[1, 1] = FF.q_p_im, FF.q_x_egr
    R = np.diag([FF.r_egr, FF.r_vgt])
    for i, j in [(0, 0), (1, 2), (2, 1)]:
        A, B = deviation_model(lay, theta[i, j])
        P = scipy.linalg.solve_discrete_are(A, B, Q, R)
        K_ref = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        np.testing.assert_allclose(K[i, j].reshape(2, n), K_ref, rtol=1e-6, atol=1e-9)


def test_model_loop_runs_the_lpv_model(lpv):
    """With zero gain the model loop is the LPV model's free run (eq. 3) at the static
    feed-forward, rho moving along a path; its deviation output is x_k - x_ss(rho_k)."""
    ns, nf = lpv.A.shape[:2]
    ff = ModelFeedforward(lpv, FF, gains=np.zeros((ns, nf, 2 * RateLayout.build(
        lpv.structure).i_df)))
    n = 120
    speed = np.linspace(1200.0, 2700.0, n)
    fuel = 30.0 + 40.0 * np.sin(np.linspace(0.0, 3.0, n)) ** 2
    u_ss = lpv.interpolate_along(speed, fuel)[:, -2:]
    x0 = lpv.at(speed[0], fuel[0]).x_ss
    ff.reset(x0, u_ss[0])
    x_ref = lpv.simulate(x0, u_ss, speed, fuel, x_range=None)
    for k in range(n):
        r_fb, u = ff.step(x0, u_ss[k], speed[k], fuel[k])
        dev, v = ff.deviation
        np.testing.assert_allclose(dev + lpv.at(speed[k], fuel[k]).x_ss, x_ref[k], atol=1e-12)
        np.testing.assert_allclose(v, 0.0, atol=1e-12)
        np.testing.assert_allclose(u, u_ss[k], atol=1e-12)


def test_at_rest_the_dynamic_feedforward_is_the_static_one(lpv):
    """Started at a node's steady state with its targets, the loop never moves: u = u_ff and
    the reference is the target, step after step."""
    m = lpv.at(2000.0, 50.0)
    ff = ModelFeedforward(lpv, FF)
    ff.reset(m.x_ss, m.u_ss)
    for _ in range(50):
        r_fb, u = ff.step(m.x_ss, m.u_ss, 2000.0, 50.0)
        np.testing.assert_allclose(u, m.u_ss, atol=1e-9)
        np.testing.assert_allclose(r_fb, m.x_ss, atol=1e-12)


def test_a_fuel_step_moves_the_actuators_beyond_the_static_feedforward_and_returns(lpv):
    """After a fuel step the loop acts with more than the static jump (VGT further closed
    than u_ss at the new point), keeps the bounds, and returns to the static feed-forward
    with its model at the new steady state."""
    a, b = lpv.at(2000.0, 30.0), lpv.at(2000.0, 70.0)
    ff = ModelFeedforward(lpv, FF, u_min=(0.0, 0.0), u_max=(100.0, 100.0))
    ff.reset(a.x_ss, a.u_ss)
    us, refs = [], []
    for _ in range(600):
        r_fb, u = ff.step(b.x_ss, b.u_ss, 2000.0, 70.0)
        us.append(u)
        refs.append(r_fb)
    us, refs = np.array(us), np.array(refs)
    assert np.all(us >= 0.0) and np.all(us <= 100.0)
    assert us[:10, 1].max() > b.u_ss[1] + 1.0          # VGT closes beyond its new static value
    np.testing.assert_allclose(us[-1], b.u_ss, atol=1e-6)
    np.testing.assert_allclose(refs[-1], b.x_ss, atol=1e-8)
    assert abs(refs[0, 0] - a.x_ss[0]) < 1e-9          # p_im's reference starts at the old
    np.testing.assert_allclose(refs[:, 1], b.x_ss[1])  # x_egr's is the target


def test_static_feedforward_leaves_the_study_controller_unchanged(lpv):
    """kind "static": the controller's moves are the RateBasedMPC's, bit for bit."""
    cfg = MPCConfig(horizon=20, model_refresh_tol=0.0, structure=lpv.structure.name)
    w = MPCWeights(q_p_im=100.0, q_x_egr=1000.0, r_egr=1.0, r_vgt=3.0)
    ctl = RegionScheduledMPC("m", lpv, cfg, {1: w})
    ref = RateBasedMPC(lpv, cfg, w)
    m0, m1 = lpv.at(1800.0, 40.0), lpv.at(1800.0, 60.0)
    for c in (ctl, ref):
        c.reset(m0.x_ss, m0.u_ss, m0.u_ss)
    x = m0.x_ss.copy()
    for k in range(30):
        a, _ = ctl.step(x, m1.x_ss, m1.u_ss, 1800.0, 60.0)
        b, _ = ref.step(x, m1.x_ss, m1.u_ss, 1800.0, 60.0)
        assert np.array_equal(a, b), k
        x = x + 0.01 * np.array([0.3, -0.02])


def test_the_model_loop_cannot_change_the_feedback_certificate(lpv):
    """The model loop is open loop: the feedback's linear equivalent (what the stability
    certificate closes around the plant) is the same with either feed-forward."""
    cfg = MPCConfig(horizon=20, structure=lpv.structure.name)
    w = MPCWeights(q_p_im=100.0, q_x_egr=1000.0, r_egr=1.0, r_vgt=3.0)
    static = RegionScheduledMPC("m", lpv, cfg, {1: w})
    model = RegionScheduledMPC("m", lpv, MPCConfig(horizon=20, structure=lpv.structure.name,
                                                   feedforward=FF), {1: w})
    assert model.feedforward is not None and static.feedforward is None
    for a, b in zip(static.mpc.linear_feedback(2000.0, 50.0),
                    model.mpc.linear_feedback(2000.0, 50.0), strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("field,value", [("kind", "dynamic"), ("q_p_im", -1.0),
                                         ("r_egr", 0.0), ("reference", ["boost"]),
                                         ("r_vgt", float("nan"))])
def test_bad_settings_name_the_field(field, value):
    with pytest.raises(InputError) as err:
        FeedforwardConfig.from_config({"kind": "model", field: value})
    assert field in str(err.value)


def test_unknown_key_is_rejected():
    with pytest.raises(InputError, match="gain"):
        MPCConfig(feedforward={"kind": "model", "gain": 1.0})
