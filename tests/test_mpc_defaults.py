"""The real-time default settings on models with the engine's magnitudes.

The identified engine models have small input gains (1e-5..1e-3 bar per % per step) and A close
to 1; this is where ADMM at loose tolerances goes wrong (the first move several % off), so the
defaults are checked there against the dense analytic solution of the same problem.
"""

import numpy as np
import pytest

from airpath.lpv import LPVModel
from airpath.mpc import MPCConfig, MPCWeights, RateBasedMPC

A_ENGINE = np.array([[0.972, -0.0185], [-0.0988, 0.811]])
B_ENGINE = np.array([[1.29e-5, 1.20e-4], [3.07e-4, 5.64e-4]])


@pytest.fixture(scope="module")
def engine_like():
    s, f = np.array([1000.0, 2000.0, 3000.0]), np.array([10.0, 50.0, 90.0])
    A = np.broadcast_to(A_ENGINE, (3, 3, 2, 2)).copy()
    B = np.broadcast_to(B_ENGINE, (3, 3, 2, 2)).copy()
    x_ss = np.broadcast_to([1.144, 0.167], (3, 3, 2)).copy()
    u_ss = np.broadcast_to([41.2, 62.25], (3, 3, 2)).copy()
    return LPVModel(s, f, A, B, x_ss, u_ss, name="engine-like")


@pytest.mark.parametrize("w", [MPCWeights(1.0, 1.0, 1.0, 1.0), MPCWeights(10.0, 100.0, 0.1, 0.1),
                               MPCWeights(100.0, 1000.0, 0.1, 0.1)])
def test_zero_error_at_steady_state_gives_no_moves(engine_like, w):
    mpc = RateBasedMPC(engine_like, MPCConfig(), w)
    x = np.array([1.144, 0.167])
    u = np.array([41.2, 62.25])
    mpc.reset(x, u, u)
    for _ in range(20):
        u_k, d = mpc.step(x, x, u, 2000.0, 50.0)
        assert d.solved
        assert np.max(np.abs(u_k - u)) < 1e-3  # % of travel


def _closed_loop(lpv, cfg, w, n=800):
    """A linear plant with B 20 % off the model, a set-point step at k = 20; returns u (n, 2)."""
    x_ss, u_ss = np.array([1.144, 0.167]), np.array([41.2, 62.25])
    mpc = RateBasedMPC(lpv, cfg, w)
    mpc.reset(x_ss, u_ss, u_ss)
    x_prev = x = x_ss.copy()
    u = u_ss.copy()
    out = []
    for k in range(n):
        r = x_ss + (np.array([0.05, -0.02]) if k >= 20 else 0.0)
        u, d = mpc.step(x, r, u_ss, 2000.0, 50.0)
        x_next = x + A_ENGINE @ (x - x_prev) + 1.2 * B_ENGINE @ (u - (out[-1] if out else u_ss))
        x_prev, x = x, x_next
        out.append(u)
    return np.array(out), x, r


def test_default_settings_track_like_tight_settings(engine_like):
    """Warm-started and polished, the real-time defaults give the same closed loop as a
    solve to 1e-9 (loose ADMM alone leaves the moves several % off on such models)."""
    w = MPCWeights(10.0, 100.0, 0.1, 0.1)
    tight = MPCConfig(osqp=dict(eps_abs=1e-9, eps_rel=1e-9, max_iter=100000, time_limit=10.0))
    u_tight, x_tight, r = _closed_loop(engine_like, tight, w)
    u_def, x_def, _ = _closed_loop(engine_like, MPCConfig(), w)
    assert np.mean(np.abs(u_def - u_tight)) < 0.05  # % of travel
    np.testing.assert_allclose(x_def, r, atol=2e-4)  # offset-free despite the 20 % gain error
    np.testing.assert_allclose(x_tight, r, atol=2e-4)
