"""Reference preview of the rate-based MPC (mpc.preview_s, docs/mpc-preview.md): off it is the
controller as before, bit for bit; a constant preview is the same QP; a previewed step gives the
analytic optimum of the same finite-horizon problem, built densely here; the controller moves
before a previewed step and not without preview; bounds hold; the harness hands the targets
over. Synthetic LPV models (airpath.mpc.synthetic); no file is read."""

import hashlib

import numpy as np
import pandas as pd
import pytest
import scipy.linalg

from airpath.errors import InputError
from airpath.lpv import LPVModel
from airpath.mpc import MPCConfig, MPCWeights, RateBasedMPC, terminal_cost_reference
from airpath.mpc.synthetic import synthetic_lpv
from airpath.structure import ModelStructure

W = MPCWeights(q_p_im=1.0, q_x_egr=10.0, r_egr=1e-3, r_vgt=1e-3)
X_MIN, X_MAX = (0.5, 0.0), (4.0, 0.6)
TIGHT = dict(eps_abs=1e-10, eps_rel=1e-10, max_iter=100000, check_termination=10,
             polishing=True)
STUDY = {"kind": "difference"}   # dx_0 = x_k - x_{k-1}: the dense problem's initial state
S, F = 1800.0, 55.0
STEP = np.array([0.06, -0.008])   # a p_im and x_egr target step [bar, -]


def delayed_lpv():
    """The synthetic model with two state lags, an EGR delay of one sample with two taps and a
    VGT delay of two; and the first-order model it was made from (the test plant)."""
    base = synthetic_lpv(3, 3, n_inputs=2, seed=3)
    st = ModelStructure.from_spec("delayed", "na2_egrd1t2_vgtd2t1")
    A_lags = np.stack([0.85 * base.A, 0.1 * base.A], axis=2)
    b = base.B
    B = np.stack([0.6 * b[..., 0], 0.4 * b[..., 0], b[..., 1]], axis=-1)
    return LPVModel(base.speed_grid_rpm, base.fuel_grid_mm3, base.A, B, base.x_ss, base.u_ss,
                    name="delayed", A_lags=A_lags, structure=st), base


@pytest.fixture(scope="module")
def models():
    return delayed_lpv()


def short_run(mpc, plant, n=120, steps=((30, (0.08, -0.01)), (70, (0.9, -0.15))),
              preview=True, s0=S, f0=F, drift=True, tight_last=False):
    """A closed loop on the first-order plant with target steps (the second saturates EGR);
    rho drifts; tight_last: the last QP solved to 1e-10. Returns (u (n, 2), iterations (n,),
    diagnostics)."""
    loc = plant.at(s0, f0)
    x, x_prev = loc.x_ss.copy(), loc.x_ss.copy()
    u_prev = loc.u_ss[:2].copy()
    mpc.reset(x, u_prev, u_prev)
    P = getattr(mpc, "preview_steps", 0)
    r = np.tile(x, (n + P + 1, 1))
    for k0, dr in steps:
        r[k0:] += dr
    us, its, diags = [], [], []
    for k in range(n):
        sk, fk = (s0 + 2.0 * k, f0 - 0.05 * k) if drift else (s0, f0)
        kw = {"preview": r[k:k + P + 1]} if preview and P > 0 else {}
        if tight_last and k == n - 1:
            mpc.update_osqp_settings(**TIGHT)
        u, d = mpc.step(x, r[k], loc.u_ss[:2], sk, fk, **kw)
        th = plant.at(sk, fk)
        x_next = x + th.A @ (x - x_prev) + th.B @ (u - u_prev)
        x_prev, x, u_prev = x, x_next, u
        us.append(u)
        its.append(d.iterations)
        diags.append(d)
    return np.array(us), np.array(its), diags


# -- preview off: the controller as it was -------------------------------------------------------
def test_preview_off_is_bit_identical_to_the_controller_before_preview(models):
    """The digest of the moves of this run on this machine, with OSQP on every constrained
    step (active_set_iterations 0): 70 unconstrained steps answered by the exact LQR rollout
    without OSQP, then 50 with EGR at its bound. (Against the controller of commit 8799de0,
    before preview, whose first 70 steps stopped at OSQP's first check: the moves agree within
    2e-10 %.) With the active-set step (the default) the 50 constrained steps take no OSQP
    call and their moves are OSQP's within 1e-9 %."""
    lpv, plant = models
    # the settings the digest was taken with (before MPCConfig's defaults became config.yaml's)
    then = {"x_max": (3.6, 0.5), "model_refresh_tol": 0.0}
    mpc = RateBasedMPC(lpv, MPCConfig(active_set_iterations=0, **then), W)
    assert mpc.preview_steps == 0 and mpc.layout.n_preview == 0
    u, its, _ = short_run(mpc, plant)
    assert its.tolist() == [0] * 70 + [15] * 50
    assert u[-1, 1].hex() == "0x1.c5e81e9a90d05p+5"
    assert hashlib.sha256(np.ascontiguousarray(u).tobytes()).hexdigest() == \
        "2b85f4aff1fb2d80ecedae538aeeb085da865a4f6844efba60927b23b64f041f"
    mpc = RateBasedMPC(lpv, MPCConfig(**then), W)
    u_as, its_as, diags = short_run(mpc, plant)
    assert its_as.tolist() == [0] * 120 and mpc.active_set == 50 and mpc.lqr_exact == 70
    assert all(d.n_active_input_bounds > 0 for d in diags[70:])
    np.testing.assert_allclose(u_as, u, rtol=0, atol=1e-9)


def test_constant_preview_is_the_same_qp(models):
    """Previewing a constant target (or none) solves the non-preview QP: same moves, same
    plan, same iterations."""
    lpv, plant = models
    ref, _, _ = short_run(RateBasedMPC(lpv, MPCConfig(), W), plant, steps=())
    for kw in ({"preview": True}, {"preview": False}):
        mpc = RateBasedMPC(lpv, MPCConfig(preview_s=1.0), W)
        assert mpc.preview_steps == 50 and mpc.layout.n_preview == 48   # N - na
        u, its, _ = short_run(mpc, plant, steps=(), **kw)
        np.testing.assert_array_equal(u, ref)
        assert set(its.tolist()) == {0}
    off = RateBasedMPC(lpv, MPCConfig(), W)
    on = RateBasedMPC(lpv, MPCConfig(preview_s=0.4), W)
    for m in (off, on):
        loc = plant.at(S, F)
        m.reset(loc.x_ss - 0.01, loc.u_ss[:2], loc.u_ss[:2])
    r = plant.at(S, F).x_ss + STEP
    x = plant.at(S, F).x_ss
    u_off, _ = off.step(x, r, plant.at(S, F).u_ss[:2], S, F)
    u_on, _ = on.step(x, r, plant.at(S, F).u_ss[:2], S, F, preview=np.tile(r, (21, 1)))
    np.testing.assert_array_equal(u_on, u_off)
    for key in ("x", "u", "du", "eps"):
        np.testing.assert_array_equal(on.last_solution[key], off.last_solution[key])


# -- a previewed step against the dense analytic solution ------------------------------------
def dense_optimum(A_lags, B, regressors, P_xi, N, x0, dx0, r_stages, q_e, r_w):
    """Unconstrained minimiser dU (N, 2) of sum_{j=1}^{N-1} |x_j - r_j|^2_Q + sum |du_j|^2_R
    + xi_N' P xi_N, xi_N = [dx_N..dx_{N-na+1}, du_q registers, x_N - r_N], for the rate
    model dx_{j+1} = sum_a A_a dx_{j+1-a} + sum_(q,l) b_(q,l) du_{q, j-l}, no moves before j=0
    and dx_0 = dx0, dx_{<0} = 0; built by superposition and solved by least squares."""
    na = A_lags.shape[0]
    lam, V = np.linalg.eigh(P_xi)   # P is only semi-definite: its symmetric square root
    P_half = V @ np.diag(np.sqrt(np.maximum(lam, 0.0))) @ V.T
    L = [max([lag for q, lag in regressors if q == c], default=0) for c in range(2)]

    def simulate(dU):
        x = [x0.copy()]
        dx = [np.zeros(2)] * (na - 1) + [dx0.copy()]
        for j in range(N):
            d = sum(A_lags[a] @ dx[-1 - a] for a in range(na))
            for col, (q, lag) in enumerate(regressors):
                if j - lag >= 0:
                    d = d + B[:, col] * dU[j - lag, q]
            dx.append(d)
            x.append(x[-1] + d)
        regs = [dU[N - t, q] if N - t >= 0 else 0.0 for q in range(2)
                for t in range(1, L[q] + 1)]
        xi_N = np.concatenate([np.concatenate([dx[-1 - a] for a in range(na)]), regs,
                               x[N] - r_stages[N]])
        stages = np.concatenate([np.sqrt(q_e) * (x[j] - r_stages[j]) for j in range(1, N)])
        return np.concatenate([stages, np.sqrt(np.tile(r_w, N)) * dU.ravel(),
                               P_half @ xi_N])

    base = simulate(np.zeros((N, 2)))
    M = np.column_stack([simulate(e.reshape(N, 2)) - base for e in np.eye(2 * N)])
    return np.linalg.lstsq(M, -base, rcond=None)[0].reshape(N, 2)


@pytest.mark.parametrize("structure", ["first_order", "delayed"])
def test_previewed_step_unconstrained_optimum_equals_the_dense_solution(models, structure):
    lpv = models[0] if structure == "delayed" else synthetic_lpv(3, 3, n_inputs=2, seed=3)
    N = 30
    mpc = RateBasedMPC(lpv, MPCConfig(horizon=N, preview_s=N * 0.02, x_min=X_MIN, x_max=X_MAX,
                                      osqp=TIGHT, estimator=STUDY), W)
    loc = lpv.at(S, F)
    x0, u0, dx0 = loc.x_ss.copy(), loc.u_ss[:2].copy(), np.array([0.004, -0.001])
    mpc.reset(x0 - dx0, u0, u0)
    preview = np.tile(x0, (N + 1, 1))
    preview[10:] += STEP          # the target steps 10 samples ahead
    u, d = mpc.step(x0, preview[0], u0, S, F, preview=preview)
    assert d.solved and d.n_active_input_bounds == 0 and d.n_active_state_bounds == 0
    lay = mpc.layout
    th = mpc.theta_at(S, F)
    A_lags = th[:4 * lay.na].reshape(lay.na, 2, 2)
    B = th[4 * lay.na:].reshape(2, lay.p)
    q_e, r_w = np.array([W.q_p_im, W.q_x_egr]), np.array([W.r_egr, W.r_vgt])
    if structure == "first_order":   # the study's terminal cost from scipy
        P_xi = terminal_cost_reference(A_lags[0], B, W.Q_e, W.R)
    else:
        A_xi, B_xi = lay.xi_model(th)
        P_xi = scipy.linalg.solve_discrete_are(A_xi, B_xi, lay.q_xi(q_e), W.R)
    dU = dense_optimum(A_lags, B, lay.regressors, 0.5 * (P_xi + P_xi.T), N, x0, dx0, preview,
                       q_e, r_w)
    # Preconditions: the dense optimum anticipates the step and stays inside the bounds.
    assert np.abs(dU[:10]).max() > 0.05
    plan = u0 + np.cumsum(dU, axis=0)
    assert plan.min() > 1.0 and plan.max() < 99.0
    np.testing.assert_allclose(mpc.last_solution["du"], dU, atol=1e-6)
    np.testing.assert_allclose(u, u0 + dU[0], atol=1e-6)
    np.testing.assert_allclose(mpc.last_solution["x"][-1], preview[-1], atol=2e-3)


def test_the_previewed_lqr_start_is_the_optimum(models):
    """With the default (real-time) settings, the warm start of a previewed step is the QP's
    optimum: flagged exact, and OSQP is not called (0 iterations)."""
    lpv, _ = models
    mpc = RateBasedMPC(lpv, MPCConfig(preview_s=1.0), W)
    loc = lpv.at(S, F)
    mpc.reset(loc.x_ss, loc.u_ss[:2], loc.u_ss[:2])
    preview = np.tile(loc.x_ss, (51, 1))
    preview[20:] += STEP
    u, d = mpc.step(loc.x_ss, preview[0], loc.u_ss[:2], S, F, preview=preview)
    assert d.solved and mpc.lqr_exact == 1 and d.iterations == 0
    assert np.abs(u - loc.u_ss[:2]).max() > 0.01   # it moves 0.4 s before the step


# -- closed loop: anticipation, bounds ---------------------------------------------------------
def test_preview_moves_before_a_future_step_and_causal_does_not(models):
    lpv, plant = models
    k_step = 40
    steps = ((k_step, tuple(STEP)),)
    u_off, _, _ = short_run(RateBasedMPC(lpv, MPCConfig(), W), plant, n=60, steps=steps,
                            drift=False)
    u_on, _, _ = short_run(RateBasedMPC(lpv, MPCConfig(preview_s=0.5), W), plant, n=60,
                           steps=steps, drift=False)
    u_ss = plant.at(S, F).u_ss[:2]
    # Causal: nothing moves before the step (the loop sits at its steady state).
    np.testing.assert_allclose(u_off[:k_step], np.tile(u_ss, (k_step, 1)), atol=1e-9)
    # Preview 0.5 s (25 samples): still until the step enters the preview, moving after.
    k_seen = k_step - 25
    np.testing.assert_allclose(u_on[:k_seen], np.tile(u_ss, (k_seen, 1)), atol=1e-9)
    assert np.abs(u_on[k_seen] - u_ss).max() > 1e-6
    assert np.abs(u_on[k_step - 10:k_step] - u_ss).max() > 0.1


def test_bounds_hold_with_a_large_previewed_step(models):
    """A target step beyond the soft p_im bound, previewed from the start: inputs inside their
    bounds on every step; the last plan (solved tightly) inside the soft bounds of every stage
    up to the slack, though the reference moves within the horizon."""
    lpv, plant = models
    cfg = MPCConfig(preview_s=1.0, x_min=(1.0, 0.05), x_max=(2.4, 0.35))
    mpc = RateBasedMPC(lpv, cfg, W)
    u, _, diags = short_run(mpc, plant, n=15, steps=((20, (0.9, -0.15)),), tight_last=True)
    assert all(d.solved and not d.fallback for d in diags)
    assert u.min() >= 0.0 and u.max() <= 100.0
    assert any(d.n_active_input_bounds > 0 for d in diags)   # precondition: bounds bite
    sol = mpc.last_solution
    assert sol["eps"][0] > 1e-3                               # and the soft p_im bound
    lo, hi = np.array(cfg.x_min), np.array(cfg.x_max)
    assert (sol["x"] >= lo - sol["eps"] - 1e-7).all()
    assert (sol["x"] <= hi + sol["eps"] + 1e-7).all()
    assert sol["x"][:, 0].max() > hi[0] + sol["eps"][0] - 1e-6   # the bound is active
    assert (sol["u"] >= -1e-8).all() and (sol["u"] <= 100 + 1e-8).all()


def test_bad_preview_fails_or_falls_back(models):
    lpv, _ = models
    mpc = RateBasedMPC(lpv, MPCConfig(preview_s=0.2), W)
    loc = lpv.at(S, F)
    mpc.reset(loc.x_ss, loc.u_ss[:2], loc.u_ss[:2])
    with pytest.raises(InputError, match="preview"):
        mpc.step(loc.x_ss, loc.x_ss, loc.u_ss[:2], S, F, preview=np.zeros(4))
    bad = np.tile(loc.x_ss, (11, 1))
    bad[5, 0] = np.nan
    u, d = mpc.step(loc.x_ss, loc.x_ss, loc.u_ss[:2], S, F, preview=bad)
    assert d.fallback and d.status == "invalid input" and np.isfinite(u).all()


@pytest.mark.parametrize("kw, expect", [
    ({"preview_s": -0.1}, "preview_s"),
    ({"preview_s": 0.005}, "preview_s"),                  # below half a step of 20 ms
    ({"preview_s": 1.2}, "at most the horizon"),          # N = 50 at 20 ms is 1 s
    ({"preview_s": 0.5, "prestabilise": True}, "prestabilise"),
    ({"preview_s": "long"}, "preview_s"),
])
def test_preview_config_is_validated_naming_the_field(kw, expect):
    with pytest.raises(InputError, match=expect):
        MPCConfig(**kw)
    assert MPCConfig(preview_s=0.5).preview_steps == 25
    assert MPCConfig().preview_steps == 0


# -- the harness -----------------------------------------------------------------------------
class _Recorder:
    """Feed-forward with a preview: records what the harness hands over."""

    name = "recorder"

    def __init__(self, steps):
        self.preview_steps = steps
        self.seen = []

    def reset(self, x0, u0, u_ff0):
        pass

    def step(self, x_k, r_k, u_ff_k, speed_rpm, fuel_mm3, preview=None):
        from airpath.control.base import StepInfo

        self.seen.append((np.array(r_k), None if preview is None else np.array(preview)))
        return np.asarray(u_ff_k, float), StepInfo()


def test_harness_hands_the_future_targets_to_a_preview_controller(params):
    from airpath.closed_loop import run_closed_loop
    from airpath.control.base import FeedForwardOnly

    n = 12
    traj = pd.DataFrame({"t_s": 0.02 * np.arange(n), "speed_rpm": 1600.0, "fuel_mm3": 40.0,
                         "p_im_trg_bar": 1.5 + 0.01 * np.arange(n),
                         "x_egr_trg": 0.2 - 0.001 * np.arange(n),
                         "u_egr_ff_pct": 30.0, "u_vgt_ff_pct": 60.0})
    ref = traj[["p_im_trg_bar", "x_egr_trg"]].to_numpy()
    rec = _Recorder(4)
    out = run_closed_loop(params, traj, rec)
    assert len(rec.seen) == n
    for k, (r_k, pv) in enumerate(rec.seen):
        np.testing.assert_array_equal(r_k, ref[k])
        np.testing.assert_array_equal(pv, ref[np.minimum(np.arange(k, k + 5), n - 1)])
    # a controller without preview_steps is called as before (FeedForwardOnly has no keyword)
    same = run_closed_loop(params, traj, FeedForwardOnly())
    np.testing.assert_array_equal(out.u_egr_pct, same.u_egr_pct)
