"""The active-set step (airpath.mpc.active_set): its Riccati recursion against the dense
equality-constrained optimum, its answers against OSQP solved to 1e-10, the KKT check that
rejects a wrong active set, and the steps it leaves to OSQP (a crossed state bound)."""

import numpy as np
import pytest

from airpath.mpc import MPCConfig, MPCWeights, RateBasedMPC
from airpath.mpc.active_set import riccati_plan
from airpath.mpc.synthetic import synthetic_lpv

TIGHT = dict(eps_abs=1e-10, eps_rel=1e-10, max_iter=100000, time_limit=60.0,
             check_termination=10, polishing=True)
S, F = 1500.0, 40.0
BOUNDS = dict(x_min=(0.5, 0.0), x_max=(4.0, 0.6), u_min=(10.0, 20.0), u_max=(60.0, 65.0))


@pytest.fixture(scope="module")
def lpv():
    return synthetic_lpv(3, 3, n_inputs=2, seed=3)


def one_step(lpv, weights, target_offset, **cfg):
    """One step from the steady state at (S, F) towards x_ss + target_offset: (u, plan (N, 2),
    active-set steps, OSQP iterations, active input bounds)."""
    mpc = RateBasedMPC(lpv, MPCConfig(**{**BOUNDS, "estimator": {"kind": "difference"}, **cfg}),
                       weights)
    loc = lpv.at(S, F)
    x0, u0 = loc.x_ss.copy(), loc.u_ss[:2].copy()
    mpc.reset(x0 - np.array([0.01, -0.002]), u0, u0)
    u, d = mpc.step(x0, x0 + np.asarray(target_offset), u0, S, F)
    assert d.solved and not d.fallback
    return u, mpc.last_solution["u"].copy(), mpc.active_set, d.iterations, \
        d.n_active_input_bounds


def draws(n, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (MPCWeights(q_p_im=1.0, q_x_egr=10.0, r_egr=10 ** rng.uniform(-5, -1),
                          r_vgt=10 ** rng.uniform(-5, -1)),
               (rng.normal(0, 0.4), rng.normal(0, 0.05)))


def test_riccati_plan_is_the_dense_equality_constrained_optimum(lpv):
    """With inputs held at their bounds over some stages, the recursion's moves are the
    solution of the dense KKT system of the same problem (moves as unknowns)."""
    mpc = RateBasedMPC(lpv, MPCConfig(**BOUNDS), MPCWeights(q_p_im=1.0, q_x_egr=10.0,
                                                            r_egr=1e-3, r_vgt=2e-3))
    loc = lpv.at(S, F)
    mpc.reset(loc.x_ss, loc.u_ss[:2], loc.u_ss[:2])
    mpc.step(loc.x_ss, loc.x_ss, loc.u_ss[:2], S, F)   # the model and DARE at (S, F)
    A, B, K, P = mpc._A_xi, mpc._B_xi, mpc._K, mpc._P_xi
    q_e, r = mpc._qe, mpc._r
    n, N = A.shape[0], 20
    rng = np.random.default_rng(1)
    xi0 = rng.normal(0, 0.05, n)
    u_bar = np.array([35.0, 40.0])
    lo, hi = np.array([10.0, 20.0]), np.array([60.0, 65.0])
    fixed = np.zeros((N, 2), np.int8)
    fixed[0:4, 0] = -1
    fixed[2:7, 1] = 1
    fixed[11, 0] = 1
    ns = n + 2
    Vs, vs = np.zeros((N + 1, ns, ns)), np.zeros((N + 1, ns))
    Ld, ld, d = np.zeros((N, 2, ns)), np.zeros((N, 2)), np.zeros((N, 2))
    assert riccati_plan(A, B, K, P, q_e, r, xi0, u_bar, N, lo, hi, fixed, N - 1, Vs, vs, Ld,
                        ld, d) == 11
    # dense: xi_j = Phi_j xi0 + Gam_j dU; J = sum_{j<N} e_j' Qe e_j + dU' R dU + xi_N' P xi_N
    Phi = [np.eye(n)]
    Gam = [np.zeros((n, 2 * N))]
    for j in range(N):
        G = A @ Gam[-1]
        G[:, 2 * j:2 * j + 2] += B
        Gam.append(G)
        Phi.append(A @ Phi[-1])
    H = np.diag(np.tile(r, N)).astype(float)
    g = np.zeros(2 * N)
    for j in range(1, N + 1):
        W = P if j == N else np.diag(np.r_[np.zeros(n - 2), q_e])
        H += Gam[j].T @ W @ Gam[j]
        g += Gam[j].T @ W @ Phi[j] @ xi0
    rows, rhs = [], []
    for j in range(N):
        for c in range(2):
            if fixed[j, c]:
                row = np.zeros(2 * N)
                row[c:2 * j + c + 1:2] = 1.0   # u_j,c = u_bar,c + sum_{i <= j} du_i,c
                rows.append(row)
                rhs.append((lo[c] if fixed[j, c] < 0 else hi[c]) - u_bar[c])
    E = np.array(rows)
    kkt = np.block([[H, E.T], [E, np.zeros((len(rows), len(rows)))]])
    sol = np.linalg.solve(kkt, np.r_[-g, rhs])
    np.testing.assert_allclose(d.ravel(), sol[:2 * N], rtol=0, atol=1e-8)
    # the stages above a change are reused: recomputing below stage 5 only gives the same
    d2 = np.zeros((N, 2))
    riccati_plan(A, B, K, P, q_e, r, xi0, u_bar, N, lo, hi, fixed, 5, Vs, vs, Ld, ld, d2)
    np.testing.assert_array_equal(d2, d)


def test_constrained_steps_equal_osqp_solved_tightly(lpv):
    """Steps whose LQR rollout clips an input: the active-set answer (no OSQP call) is the QP's
    optimum, OSQP's at 1e-10 within 1e-7 % over the whole plan."""
    solved_by_active_set = 0
    for w, offset in draws(30):
        u, plan, n_as, iters, n_active = one_step(lpv, w, offset)
        u_ref, plan_ref, _, _, n_active_ref = one_step(lpv, w, offset, osqp=TIGHT,
                                                       active_set_iterations=0)
        np.testing.assert_allclose(plan, plan_ref, rtol=0, atol=1e-7)
        np.testing.assert_allclose(u, u_ref, rtol=0, atol=1e-7)
        if n_as:
            assert iters == 0 and n_active == n_active_ref > 0
            solved_by_active_set += 1
    assert solved_by_active_set >= 10


def test_a_wrong_active_set_goes_to_osqp_with_the_right_answer(lpv):
    """With one active-set solve allowed, a clipped rollout whose active set is not the
    optimum's fails the KKT check and OSQP answers instead, exactly as without the active-set
    step; an accepted set gives the QP's optimum."""
    accepted = rejected = 0
    for w, offset in draws(60, seed=2):
        u, plan, n_as, iters, _ = one_step(lpv, w, offset, active_set_iterations=1)
        _, plan_ref, _, _, _ = one_step(lpv, w, offset, osqp=TIGHT, active_set_iterations=0)
        _, plan_osqp, _, _, _ = one_step(lpv, w, offset, active_set_iterations=0)
        _, _, n_as8, _, _ = one_step(lpv, w, offset)
        if n_as:
            np.testing.assert_allclose(plan, plan_ref, rtol=0, atol=1e-7)
            accepted += 1
        elif n_as8:   # the guess needed more than one solve: OSQP answered
            assert iters > 0
            np.testing.assert_array_equal(plan, plan_osqp)
            rejected += 1
    assert accepted >= 5 and rejected >= 2


def test_a_crossed_state_bound_is_left_to_osqp(lpv):
    """A soft p_im bound 0.05 bar above the steady state and a target 0.3 bar above it: the
    saturated plan crosses the bound, so the step is OSQP's."""
    w = MPCWeights(q_p_im=1.0, q_x_egr=10.0, r_egr=1e-4, r_vgt=1e-4)
    loc = lpv.at(S, F)
    x_max = (float(loc.x_ss[0]) + 0.05, BOUNDS["x_max"][1])
    u, plan, n_as, iters, _ = one_step(lpv, w, (0.3, 0.0), x_max=x_max)
    assert n_as == 0 and iters > 0
    _, _, n_as_unbounded, iters_unbounded, _ = one_step(lpv, w, (0.3, 0.0))
    assert n_as_unbounded == 1 and iters_unbounded == 0   # the bound made the difference
