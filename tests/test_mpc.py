"""Rate-based LPV MPC: the sparse OSQP QP against the study's augmented model in dense form,
terminal cost, bounds, slack, offset-free tracking, Model C, in-place updates and fallbacks.

Synthetic LPV models (airpath.mpc.synthetic) on small grids; no file is read.
"""

import numpy as np
import pytest
import scipy.linalg

from airpath.errors import InputError
from airpath.lpv import LPVModel
from airpath.mpc import (
    MPCConfig,
    MPCWeights,
    RateBasedMPC,
    augmented_model,
    ext_cost,
    extended_weights,
    initial_ext_state,
    lqr_gain,
    terminal_cost_reference,
    unconstrained_moves,
)
from airpath.mpc.dare import dare_sda, error_dare
from airpath.mpc.synthetic import synthetic_lpv

X_MIN, X_MAX = (0.5, 0.0), (4.0, 0.6)
U_MIN, U_MAX = (0.0, 0.0), (100.0, 100.0)
# Moderate move weights keep the unconstrained optimum away from the input bounds.
W = MPCWeights(q_p_im=1.0, q_x_egr=10.0, r_egr=1e-3, r_vgt=1e-3)
TIGHT = dict(eps_abs=1e-10, eps_rel=1e-10, max_iter=100000, time_limit=60.0,
             check_termination=10, polishing=True)


STUDY = {"kind": "difference"}   # the study's estimate: dx_0 = x_k - x_{k-1}


def tight_cfg(**kw):
    base = dict(x_min=X_MIN, x_max=X_MAX, u_min=U_MIN, u_max=U_MAX, osqp=TIGHT,
                estimator=STUDY)
    base.update(kw)
    return MPCConfig(**base)


def study_cfg(**kw):
    return MPCConfig(**{"x_min": X_MIN, "x_max": X_MAX, "estimator": STUDY, **kw})


def model_at(mpc, s, f):
    """(A (2, 2), B (2, 2)) of a first-order model as the controller interpolates it."""
    th = mpc.theta_at(s, f)
    return th[:4].reshape(2, 2), th[4:].reshape(2, -1)[:, :2]


@pytest.fixture(scope="module")
def lpv():
    return synthetic_lpv(3, 3, n_inputs=2, seed=3)


@pytest.fixture(scope="module")
def lpv_c():
    return synthetic_lpv(3, 3, n_inputs=3, seed=4)


def start(mpc, lpv, speed, fuel, dx=(0.01, -0.002)):
    """reset at the operating point's steady state with a small previous move."""
    loc = lpv.at(speed, fuel)
    x0 = loc.x_ss.copy()
    u0 = loc.u_ss[:2].copy()
    mpc.reset(x0 - np.asarray(dx), u0, u0)
    return loc, x0, u0


# -- dense model pieces ------------------------------------------------------------------------
def test_augmented_model_reproduces_the_rate_based_recursion(lpv):
    rng = np.random.default_rng(0)
    A, B = lpv.A[1, 2], lpv.B[1, 2]
    A_ext, B_ext = augmented_model(A, B)
    x_prev, x = rng.normal(size=2), rng.normal(size=2)
    r, u_prev = rng.normal(size=2), rng.normal(size=2)
    xe = initial_ext_state(x, x_prev, r, u_prev)
    for _ in range(20):
        du = rng.normal(size=2)
        xe = A_ext @ xe + B_ext @ du
        x_next = x + A @ (x - x_prev) + B @ du
        x_prev, x, u_prev = x, x_next, u_prev + du
        np.testing.assert_allclose(xe[0:2], x - x_prev, atol=1e-12)
        np.testing.assert_allclose(xe[2:4], x - r, atol=1e-12)
        np.testing.assert_allclose(xe[4:6], x_prev, atol=1e-12)
        np.testing.assert_allclose(xe[6:8], u_prev, atol=1e-12)
    Q_ext, R_ext = extended_weights(W.Q_e, W.R)
    assert np.array_equal(Q_ext[2:4, 2:4], W.Q_e) and np.count_nonzero(Q_ext) == 2
    assert np.array_equal(R_ext, W.R)


@pytest.mark.parametrize("weights", [W, MPCWeights(), MPCWeights(5.0, 1.0, 1e-2, 1e-5)])
def test_compiled_dare_matches_scipy_on_every_node(weights):
    lpv = synthetic_lpv(11, 9, seed=1)
    q, r = np.array([weights.q_p_im, weights.q_x_egr]), np.array([weights.r_egr, weights.r_vgt])
    for i in range(11):
        for j in range(9):
            A, B = lpv.A[i, j], np.ascontiguousarray(lpv.B[i, j])
            P, it = error_dare(A, B, q, r)
            ref = terminal_cost_reference(A, B, weights.Q_e, weights.R)
            assert it > 0
            np.testing.assert_allclose(P, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_general_dare_solver_matches_scipy():
    rng = np.random.default_rng(5)
    A = rng.normal(size=(5, 5))
    A *= 1.3 / np.max(np.abs(np.linalg.eigvals(A)))      # unstable open loop
    B = rng.normal(size=(5, 2))
    M = rng.normal(size=(5, 5))
    Q = M @ M.T
    R = np.array([[2.0, 0.3], [0.3, 1.0]])
    X, it = dare_sda(A, B, Q, R)
    assert it > 0
    np.testing.assert_allclose(X, scipy.linalg.solve_discrete_are(A, B, Q, R), rtol=1e-8)


def test_interpolation_matches_lpv_model_and_clamps(lpv_c):
    mpc = RateBasedMPC(lpv_c, MPCConfig(), MPCWeights())
    rng = np.random.default_rng(2)
    for s, f in zip(rng.uniform(500, 3500, 30), rng.uniform(0, 100, 30), strict=True):
        th = mpc.theta_at(s, f)
        loc = lpv_c.at(s, f)
        np.testing.assert_allclose(th[:4].reshape(2, 2), loc.A, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(th[4:].reshape(2, 3), loc.B, rtol=1e-13, atol=1e-15)


# -- the QP against the dense analytic solution -------------------------------------------------
@pytest.mark.parametrize("node", [(0, 0), (1, 2), (2, 1)])
def test_unconstrained_first_move_equals_dense_analytic_solution(lpv, node):
    s, f = lpv.speed_grid_rpm[node[0]] + 100.0, lpv.fuel_grid_mm3[node[1]] - 3.0
    mpc = RateBasedMPC(lpv, tight_cfg(), W)
    loc, x0, u0 = start(mpc, lpv, s, f)
    r = x0 + np.array([0.03, -0.004])
    u_ff = u0 + np.array([0.5, -0.8])
    u, d = mpc.step(x0, r, u_ff, s, f)
    assert d.solved and not d.fallback
    A, B = model_at(mpc, s, f)
    u_bar = u0 + (u_ff - u0)
    x0e = initial_ext_state(x0, x0 - np.array([0.01, -0.002]), r, u_bar)
    dU = unconstrained_moves(A, B, W.Q_e, W.R, mpc.N, x0e)
    plan_u = u_bar + np.cumsum(dU, axis=0)
    # Precondition: the analytic optimum really is unconstrained.
    assert plan_u.min() > U_MIN[0] + 1 and plan_u.max() < U_MAX[0] - 1
    assert d.n_active_input_bounds == 0 and d.n_active_state_bounds == 0
    np.testing.assert_allclose(u, u_bar + dU[0], atol=1e-6)
    np.testing.assert_allclose(mpc.last_solution["du"], dU, atol=1e-6)
    np.testing.assert_allclose(d.slack, 0.0, atol=1e-9)


def test_exact_step_skips_the_solver_and_equals_its_solution(lpv):
    """Where the LQR rollout is feasible the step returns it without calling OSQP (0
    iterations), and that answer is the one OSQP reaches on the same QP from a cold start."""
    s, f = lpv.speed_grid_rpm[1] + 50.0, lpv.fuel_grid_mm3[1] + 2.0
    answers = {}
    for mode in ("lqr", "none"):
        mpc = RateBasedMPC(lpv, study_cfg(warm_start=mode), W)
        loc, x0, u0 = start(mpc, lpv, s, f)
        u, d = mpc.step(x0, x0 + np.array([0.02, -0.003]), u0 + np.array([0.5, -0.8]), s, f)
        assert d.solved and not d.fallback and d.n_active_input_bounds == 0
        answers[mode] = (u, mpc.last_solution["du"].copy(), d.iterations, mpc.lqr_exact)
    u_x, du_x, it_x, n_exact = answers["lqr"]
    u_o, du_o, it_o, _ = answers["none"]
    assert it_x == 0 and n_exact == 1 and it_o > 1
    scale = np.abs(du_x).max()
    np.testing.assert_allclose(u_x, u_o, atol=2e-3 * scale)
    np.testing.assert_allclose(du_x, du_o, atol=2e-3 * scale)


def test_terminal_dare_cost_is_the_cost_to_go(lpv):
    """With P_inf from the study's DARE, the finite-horizon optimum equals the infinite-horizon
    one: J* = [dx0; e0]' P_inf [dx0; e0] and du_0 = -K [dx0; e0], for any N."""
    s, f = 1800.0, 60.0
    moves = []
    for N in (5, 50):
        mpc = RateBasedMPC(lpv, tight_cfg(horizon=N), W)
        _, x0, u0 = start(mpc, lpv, s, f)
        r = x0 + np.array([0.02, -0.003])
        u, d = mpc.step(x0, r, u0, s, f)
        A, B = model_at(mpc, s, f)
        P = terminal_cost_reference(A, B, W.Q_e, W.R)
        np.testing.assert_allclose(mpc.terminal_cost, P, rtol=1e-9)
        x0e = initial_ext_state(x0, x0 - np.array([0.01, -0.002]), r, u0)
        z0 = x0e[:4]
        J = ext_cost(A, B, W.Q_e, W.R, N, x0e, mpc.last_solution["du"], P)
        assert J == pytest.approx(z0 @ P @ z0, rel=1e-7)
        np.testing.assert_allclose(u - u0, -lqr_gain(A, B, W.Q_e, W.R, P) @ z0, atol=1e-6)
        moves.append(u)
    np.testing.assert_allclose(moves[0], moves[1], atol=1e-6)


@pytest.mark.parametrize("prestabilise", [False, True])
def test_sparse_qp_is_the_studys_problem(lpv, prestabilise):
    """On any move sequence, the QP's equality rows hold for the rate-based prediction with
    v_j = du_j + K0 xi_j, and its objective equals the study's augmented-model cost up to a
    constant: directly (K0 = 0), or by completing the square with the DARE (K0 = K)."""
    from airpath.mpc.kernels import fill_rhs

    s, f = 2300.0, 70.0
    mpc = RateBasedMPC(lpv, tight_cfg(prestabilise=prestabilise), W)
    assert mpc._refresh(s, f) >= 0
    A, B = model_at(mpc, s, f)
    P_inf = terminal_cost_reference(A, B, W.Q_e, W.R)
    np.testing.assert_allclose(mpc.terminal_cost, P_inf, rtol=1e-9)
    K = mpc._K0
    assert np.array_equal(K, mpc.gain) == prestabilise
    qp, sc = mpc.qp, mpc.scaling
    P, Acon = qp.matrices(mpc._phi, mpc._psi)
    P = P.toarray()
    P = P + P.T - np.diag(P.diagonal())
    x_prev, x_k = np.array([1.9, 0.21]), np.array([1.95, 0.2])
    r, u_bar = np.array([2.1, 0.18]), np.array([35.0, 55.0])
    lay = mpc.layout
    w = np.zeros(lay.n_w)
    w[0:2], w[2:4], w[4:6], w[6:8] = x_k, r, u_bar, x_k - x_prev
    q, lo, hi = np.zeros(qp.n), qp.l_base.copy(), qp.u_base.copy()
    fill_rhs(mpc._phi, *qp.rhs_map, w, qp.n_eq, np.zeros(2), qp.ie, q, lo, hi)
    rng = np.random.default_rng(11)
    x0e = initial_ext_state(x_k, x_prev, r, u_bar)
    offsets = []
    for _ in range(3):
        dU = rng.normal(scale=2.0, size=(mpc.N, 2))
        u = u_bar + np.cumsum(dU, axis=0)
        xs = [x_prev, x_k]
        v = []
        for j in range(mpc.N):
            xi = np.r_[xs[-1] - xs[-2], xs[-1] - r]
            v.append(dU[j] + K @ xi)
            xs.append(xs[-1] + A @ (xs[-1] - xs[-2]) + B @ dU[j])
        sv = mpc._phi[qp.phi_sv:qp.phi_sv + 2]
        z = np.r_[np.ravel(np.array(xs[2:]) - r) / np.tile(sc.sx, mpc.N),
                  u.ravel() / np.tile(sc.su, mpc.N),
                  (np.array(v) / sv).ravel(), 0.0, 0.0]
        eq = Acon[:qp.n_eq] @ z
        np.testing.assert_allclose(eq, lo[:qp.n_eq], atol=1e-9)
        obj = 0.5 * z @ P @ z + q @ z
        offsets.append(obj - ext_cost(A, B, W.Q_e, W.R, mpc.N, x0e, dU, P_inf))
    np.testing.assert_allclose(offsets, offsets[0], rtol=0, atol=1e-7 * abs(offsets[0]) + 1e-8)


def test_predicted_states_obey_the_rate_based_model(lpv):
    s, f = 2200.0, 35.0
    mpc = RateBasedMPC(lpv, tight_cfg(), W)
    _, x0, u0 = start(mpc, lpv, s, f)
    mpc.step(x0, x0 + np.array([0.1, 0.01]), u0, s, f)
    A, B = model_at(mpc, s, f)
    sol = mpc.last_solution
    xs = np.vstack([x0 - np.array([0.01, -0.002]), x0, sol["x"]])
    for j in range(mpc.N):
        rhs = xs[j + 1] + A @ (xs[j + 1] - xs[j]) + B @ sol["du"][j]
        np.testing.assert_allclose(xs[j + 2], rhs, atol=1e-8)


def test_pattern_is_fixed_when_entries_are_zero_at_setup():
    """The setup model (grid centre) has zero coupling entries that are non-zero elsewhere:
    the in-place updates must still land on the right positions."""
    lpv0 = synthetic_lpv(3, 3, seed=6)
    A, B = lpv0.A.copy(), lpv0.B.copy()
    A[1, 1, 0, 1] = A[1, 1, 1, 0] = 0.0
    B[1, 1, 1, 1] = 0.0
    lpv = LPVModel(lpv0.speed_grid_rpm, lpv0.fuel_grid_mm3, A, B, lpv0.x_ss, lpv0.u_ss)
    s, f = lpv.speed_grid_rpm[2], lpv.fuel_grid_mm3[0]
    mpc = RateBasedMPC(lpv, tight_cfg(), W)
    _, x0, u0 = start(mpc, lpv, s, f)
    r = x0 + np.array([0.02, -0.004])
    u, _ = mpc.step(x0, r, u0, s, f)
    Am, Bm = model_at(mpc, s, f)
    assert Am[0, 1] != 0.0 and Bm[1, 1] != 0.0
    x0e = initial_ext_state(x0, x0 - np.array([0.01, -0.002]), r, u0)
    dU = unconstrained_moves(Am, Bm, W.Q_e, W.R, mpc.N, x0e)
    np.testing.assert_allclose(u, u0 + dU[0], atol=1e-6)


# -- bounds and slack --------------------------------------------------------------------------
def test_input_bounds_hold_exactly(lpv):
    s, f = 1500.0, 40.0
    cfg = MPCConfig(x_min=X_MIN, x_max=X_MAX, u_min=(10.0, 20.0), u_max=(60.0, 65.0))
    mpc = RateBasedMPC(lpv, cfg, MPCWeights(r_egr=1e-5, r_vgt=1e-5))
    loc, x, u0 = start(mpc, lpv, s, f)
    r = x + np.array([0.8, 0.1])          # beyond reach: VGT would need about 70 %
    active = solved = 0
    u_ff = u0
    for k in range(120):
        if k == 60:
            u_ff = np.array([75.0, 10.0])    # feed-forward jumps out of bounds
        u, d = mpc.step(x, r, u_ff, s, f)
        assert np.all(u >= cfg.u_min) and np.all(u <= cfg.u_max)
        x = loc.x_ss + loc.A @ (x - loc.x_ss) + loc.B @ (u - loc.u_ss)
        solved += d.solved
        if not d.solved:
            continue
        # The rest of the plan holds the bounds to OSQP's primal tolerance (eps_abs + eps_rel
        # times the scaled row value, about 2.5e-3 of the range here).
        plan = mpc.last_solution["u"]
        slack = 2.5e-3 * (np.array(cfg.u_max) - cfg.u_min)
        assert np.all(plan >= np.array(cfg.u_min) - slack)
        assert np.all(plan <= np.array(cfg.u_max) + slack)
        active += d.n_active_input_bounds > 0
    assert solved >= 115
    assert active > 100


def test_authority_keeps_inputs_near_the_feed_forward(lpv):
    """mpc.authority_pct: with a target beyond reach the plan saturates at u_ff +- authority
    (not at the hard bounds), also when the feed-forward moves."""
    s, f = 1500.0, 40.0
    auth = (5.0, 8.0)
    cfg = MPCConfig(x_min=X_MIN, x_max=X_MAX, authority_pct=auth)
    mpc = RateBasedMPC(lpv, cfg, MPCWeights(r_egr=1e-5, r_vgt=1e-5))
    loc, x, u0 = start(mpc, lpv, s, f)
    r = x + np.array([0.8, 0.1])
    u_ff = u0.copy()
    at_band = 0
    for k in range(100):
        if k == 50:
            u_ff = u0 + np.array([3.0, -4.0])
        u, d = mpc.step(x, r, u_ff, s, f)
        lo = np.maximum(u_ff - auth, 0.0)
        hi = np.minimum(u_ff + auth, 100.0)
        assert np.all(u >= lo - 1e-9) and np.all(u <= hi + 1e-9), (k, u, u_ff)
        at_band += bool(np.any(np.isclose(u, lo, atol=1e-3) | np.isclose(u, hi, atol=1e-3)))
        x = loc.x_ss + loc.A @ (x - loc.x_ss) + loc.B @ (u - loc.u_ss)
    assert at_band > 60   # the target is out of reach: the band is what holds the inputs
    with pytest.raises(InputError, match="authority_pct"):
        MPCConfig(authority_pct=(0.0, 5.0))


def test_state_bounds_hold_within_the_slack(lpv):
    s, f = 1500.0, 40.0
    x_ss = lpv.at(s, f).x_ss
    x_max = (x_ss[0] + 0.05, 0.6)
    mpc = RateBasedMPC(lpv, tight_cfg(x_max=x_max), W)
    _, x0, u0 = start(mpc, lpv, s, f)
    r = x0 + np.array([0.3, 0.0])         # set-point above the soft bound
    _, d = mpc.step(x0, r, u0, s, f)
    sol = mpc.last_solution
    assert d.solved and d.slack[0] > 1e-3
    assert d.n_active_state_bounds > 0
    assert np.all(sol["x"] <= np.array(x_max) + sol["eps"] + 1e-7)
    assert np.all(sol["x"] >= np.array(X_MIN) - sol["eps"] - 1e-7)
    assert sol["x"][:, 0].max() > x_max[0]          # the bound is softened, not ignored...
    assert sol["x"][:, 0].max() < r[0] - 0.1         # ...and still pulls the plan down


def test_slack_is_zero_when_state_bounds_are_feasible(lpv):
    s, f = 2000.0, 50.0
    mpc = RateBasedMPC(lpv, MPCConfig(x_min=X_MIN, x_max=X_MAX), W)
    loc, x, u0 = start(mpc, lpv, s, f)
    for k in range(100):
        r = loc.x_ss + (np.array([0.1, -0.02]) if k >= 10 else 0.0)
        u, d = mpc.step(x, r, u0, s, f)
        assert d.solved and d.n_active_state_bounds == 0
        assert np.all(d.slack <= 1e-7)
        x = loc.x_ss + loc.A @ (x - loc.x_ss) + loc.B @ (u - loc.u_ss)


# -- closed loop -------------------------------------------------------------------------------
@pytest.mark.parametrize("gain, a_scale", [(1.2, 1.0), (0.8, 1.0), (1.2, 0.9)])
def test_offset_free_tracking_with_plant_model_mismatch(lpv, gain, a_scale):
    """Linear plant with B 20 % off (and a 10 % faster A); constant feed-forward, set-point
    step: the rate-based formulation's integral action removes the offset."""
    s, f = 1700.0, 55.0
    loc = lpv.at(s, f)
    A_p = loc.A.copy()
    A_p[np.diag_indices(2)] = 1.0 - (1.0 - np.diag(loc.A)) / a_scale
    B_p = gain * loc.B
    mpc = RateBasedMPC(lpv, MPCConfig(x_min=X_MIN, x_max=X_MAX), MPCWeights())
    x, u0 = loc.x_ss.copy(), loc.u_ss.copy()
    mpc.reset(x, u0, u0)
    r = loc.x_ss + np.array([0.15, -0.03])
    for _ in range(400):
        u, d = mpc.step(x, r, u0, s, f)
        assert d.solved
        x = loc.x_ss + A_p @ (x - loc.x_ss) + B_p @ (u - loc.u_ss)
    assert abs(x[0] - r[0]) < 1e-4
    assert abs(x[1] - r[1]) < 1e-5
    assert mpc.failures == 0


def test_model_c_without_the_fuel_term_drops_the_fuel_column(lpv_c):
    s, f = 2100.0, 45.0
    B_big = lpv_c.B.copy()
    B_big[..., 2] *= 25.0
    lpv_c2 = LPVModel(lpv_c.speed_grid_rpm, lpv_c.fuel_grid_mm3, lpv_c.A, B_big, lpv_c.x_ss,
                      lpv_c.u_ss)
    outs = []
    for model in (lpv_c, lpv_c2):
        mpc = RateBasedMPC(model, tight_cfg(fuel_disturbance=False), W)
        _, x0, u0 = start(mpc, model, s, f)
        r = x0 + np.array([0.03, -0.004])
        mpc.step(x0, r, u0, s, f)
        u, d = mpc.step(x0, r, u0, s, f + 5.0)          # a fuel step changes nothing
        assert d.solved and u.shape == (2,)
        outs.append(u)
    np.testing.assert_allclose(outs[0], outs[1], atol=1e-9)


def test_model_c_fuel_change_enters_the_prediction_at_the_first_step(lpv_c):
    """With the fuel term, the predicted x_1 carries b_fuel * (fuel_k - fuel_{k-1}), and the
    fuel is held afterwards: the rest of the prediction follows the two-input model."""
    s, f, df = 2100.0, 45.0, 6.0
    mpc = RateBasedMPC(lpv_c, tight_cfg(), W)
    _, x0, u0 = start(mpc, lpv_c, s, f, dx=(0.0, 0.0))
    mpc.step(x0, x0, u0, s, f)
    u, d = mpc.step(x0, x0, u0, s, f + df)
    assert d.solved
    th = mpc.theta_at(s, f + df)
    A, B3 = th[:4].reshape(2, 2), th[4:].reshape(2, 3)
    sol = mpc.last_solution
    xs = np.vstack([x0, x0, sol["x"]])
    for j in range(mpc.N):
        fuel = df if j == 0 else 0.0
        pred = xs[j + 1] + A @ (xs[j + 1] - xs[j]) + B3[:, :2] @ sol["du"][j] + B3[:, 2] * fuel
        np.testing.assert_allclose(xs[j + 2], pred, atol=1e-8)
    # Seen coming, the fuel step is countered: the move differs from the fuel-blind one.
    blind = RateBasedMPC(lpv_c, tight_cfg(fuel_disturbance=False), W)
    start(blind, lpv_c, s, f, dx=(0.0, 0.0))
    blind.step(x0, x0, u0, s, f)
    u_blind, _ = blind.step(x0, x0, u0, s, f + df)
    assert np.max(np.abs(u - u_blind)) > 1e-3


def test_weights_switch_in_place_without_new_setup(lpv):
    s, f = 1600.0, 30.0
    mpc = RateBasedMPC(lpv, tight_cfg(), W)
    _, x0, u0 = start(mpc, lpv, s, f)
    r = x0 + np.array([0.03, -0.004])
    mpc.step(x0, r, u0, s, f)
    w2 = MPCWeights(q_p_im=3.0, q_x_egr=2.0, r_egr=5e-3, r_vgt=2e-3)
    x_prev = x0.copy()
    x1 = x0 + np.array([0.004, -0.001])
    u_prev = mpc.memory[1]
    u, d = mpc.step(x1, r, u0, s, f, weights=w2)
    assert d.model_refreshed and mpc.setups == 1 and mpc.weights == w2
    A, B = model_at(mpc, s, f)
    np.testing.assert_allclose(mpc.terminal_cost,
                               terminal_cost_reference(A, B, w2.Q_e, w2.R), rtol=1e-9)
    x0e = initial_ext_state(x1, x_prev, r, u_prev)
    dU = unconstrained_moves(A, B, w2.Q_e, w2.R, mpc.N, x0e)
    np.testing.assert_allclose(u, u_prev + dU[0], atol=1e-6)


def test_model_refresh_tolerance_skips_small_rho_moves(lpv):
    cell_s = np.mean(np.diff(lpv.speed_grid_rpm))
    mpc = RateBasedMPC(lpv, MPCConfig(model_refresh_tol=0.5), W)
    s, f = 1500.0, 40.0
    _, x0, u0 = start(mpc, lpv, s, f)
    _, d = mpc.step(x0, x0, u0, s, f)
    assert d.model_refreshed
    A_first = mpc.theta
    _, d = mpc.step(x0, x0, u0, s + 0.3 * cell_s, f)
    assert not d.model_refreshed
    np.testing.assert_array_equal(mpc.theta, A_first)
    _, d = mpc.step(x0, x0, u0, s + 0.6 * cell_s, f)
    assert d.model_refreshed
    np.testing.assert_allclose(mpc.theta, mpc.theta_at(s + 0.6 * cell_s, f))
    assert mpc.setups == 1


# -- safety ------------------------------------------------------------------------------------
def test_forced_failures_fall_back_to_the_shifted_plan(lpv):
    s, f = 1900.0, 50.0
    cfg = MPCConfig(x_min=X_MIN, x_max=X_MAX, warm_start="none")   # a cold start never
    mpc = RateBasedMPC(lpv, cfg, W)                                 # solves in 1 iteration
    loc, x, u0 = start(mpc, lpv, s, f)
    r = x + np.array([0.1, -0.02])
    for _ in range(5):
        u, d = mpc.step(x, r, u0, s, f)
        x = loc.x_ss + loc.A @ (x - loc.x_ss) + loc.B @ (u - loc.u_ss)
    assert mpc.failures == 0
    plan = mpc.last_solution["du"].copy()
    mpc.update_osqp_settings(max_iter=1)
    u_ff = u0 + np.array([2.0, -1.0])                  # feed-forward moves during the failure
    for k in (1, 2, 3):
        u_prev, ff_prev = mpc.memory[1], mpc.memory[2]
        u, d = mpc.step(x, r, u_ff, s, f)
        assert d.fallback and not d.solved and d.iterations == 1
        expect = np.clip(u_prev + u_ff - ff_prev + plan[k], U_MIN, U_MAX)
        np.testing.assert_allclose(u, expect, atol=1e-12)
        assert mpc.failures == k
        x = loc.x_ss + loc.A @ (x - loc.x_ss) + loc.B @ (u - loc.u_ss)
    mpc.update_osqp_settings(max_iter=200)
    _, d = mpc.step(x, r, u_ff, s, f)
    assert d.solved and not d.fallback and mpc.failures == 3


def test_never_nan_or_out_of_bounds_under_forced_failures(lpv):
    cfg = MPCConfig(x_min=X_MIN, x_max=X_MAX, u_min=(5.0, 10.0), u_max=(95.0, 90.0),
                    osqp={"max_iter": 1}, warm_start="none")
    mpc = RateBasedMPC(lpv, cfg, W)
    rng = np.random.default_rng(9)
    loc, x, u0 = start(mpc, lpv, 1500.0, 40.0)
    for k in range(60):
        u_ff = u0 + rng.normal(scale=40.0, size=2)     # often outside the bounds
        x_meas = x.copy()
        if k % 7 == 3:
            x_meas[0] = np.nan                         # a bad sample
        speed = np.nan if k % 11 == 5 else 1500.0 + 10 * k
        u, d = mpc.step(x_meas, x + 0.05, u_ff, speed, 40.0)
        assert d.fallback
        assert np.all(np.isfinite(u))
        assert np.all(u >= cfg.u_min) and np.all(u <= cfg.u_max)
        x = loc.x_ss + loc.A @ (x - loc.x_ss) + loc.B @ (u - loc.u_ss)
    assert mpc.failures == 60


def test_failed_terminal_dare_keeps_the_last_good_model():
    lpv0 = synthetic_lpv(3, 3, seed=8)
    B = lpv0.B.copy()
    B[2, 2] = 0.0                 # no input authority at this node: no stabilising solution
    lpv = LPVModel(lpv0.speed_grid_rpm, lpv0.fuel_grid_mm3, lpv0.A, B, lpv0.x_ss, lpv0.u_ss)
    mpc = RateBasedMPC(lpv, MPCConfig(x_min=X_MIN, x_max=X_MAX), W)
    _, x0, u0 = start(mpc, lpv, 2000.0, 50.0)
    mpc.step(x0, x0, u0, 2000.0, 50.0)
    good = mpc.theta
    u, d = mpc.step(x0, x0, u0, lpv.speed_grid_rpm[2], lpv.fuel_grid_mm3[2])
    assert mpc.dare_failures == 1 and not d.model_refreshed
    assert d.solved and np.all(np.isfinite(u))
    np.testing.assert_array_equal(mpc.theta, good)


def test_bad_sample_falls_back_and_the_next_step_solves(lpv):
    mpc = RateBasedMPC(lpv, MPCConfig(x_min=X_MIN, x_max=X_MAX), W)
    _, x0, u0 = start(mpc, lpv, 1500.0, 40.0)
    u, d = mpc.step(np.array([np.nan, 0.2]), x0, u0, 1500.0, 40.0)
    assert d.fallback and d.status == "invalid input" and np.all(np.isfinite(u))
    u, d = mpc.step(x0, x0, u0, 1500.0, 40.0)
    assert d.solved and mpc.failures == 1


def test_public_osqp_api_path_gives_the_same_moves(lpv):
    """The hot path calls OSQP's extension object directly; the public API must agree."""
    runs = []
    for raw in (True, False):
        mpc = RateBasedMPC(lpv, MPCConfig(x_min=X_MIN, x_max=X_MAX), W)
        if not raw:
            mpc._solver.raw = None
        loc, x, u0 = start(mpc, lpv, 1500.0, 40.0)
        us = []
        for k in range(30):
            u, d = mpc.step(x, loc.x_ss + np.array([0.1, -0.02]), u0, 1500.0 + 20 * k, 40.0)
            assert d.solved
            x = loc.x_ss + loc.A @ (x - loc.x_ss) + loc.B @ (u - loc.u_ss)
            us.append(u)
        runs.append(np.array(us))
    np.testing.assert_allclose(runs[0], runs[1], atol=1e-12)


def test_step_before_reset_and_bad_shapes_raise(lpv):
    mpc = RateBasedMPC(lpv, MPCConfig(), W)
    with pytest.raises(RuntimeError):
        mpc.step([1.5, 0.2], [1.5, 0.2], [40.0, 50.0], 1500.0, 40.0)
    mpc.reset([1.5, 0.2], [40.0, 50.0], [40.0, 50.0])
    from airpath.errors import InputError

    with pytest.raises(InputError):
        mpc.step([1.5, 0.2, 0.0], [1.5, 0.2], [40.0, 50.0], 1500.0, 40.0)
