"""G(z): overshoot, time constant, unity DC gain, stability, ZOH exactness, response time."""

import math

import numpy as np
import pytest

from airpath.errors import InputError
from airpath.tuning.response import (
    DesiredResponse,
    continuous_response_time_90,
    continuous_step,
    damping_from_overshoot,
    overshoot_from_damping,
    time_constant_for_response_time,
)

CASES = [(0.5, 5.0), (0.3, 0.0), (1.0, 20.0), (0.8, 2.0), (0.25, 10.0)]


@pytest.mark.parametrize("tau, os_pct", CASES)
def test_step_response_has_configured_overshoot(tau, os_pct):
    g = DesiredResponse(tau, os_pct, dt_s=0.02)
    s = g.step_response(int(20 * tau / 0.02))
    overshoot = max(0.0, s.max() - 1.0) * 100.0
    assert overshoot == pytest.approx(os_pct, abs=0.1)
    assert g.overshoot_sampled_pct() == pytest.approx(os_pct, abs=0.1)


@pytest.mark.parametrize("tau, os_pct", CASES)
def test_unity_dc_gain_and_stable(tau, os_pct):
    g = DesiredResponse(tau, os_pct)
    assert g.dc_gain() == pytest.approx(1.0, abs=1e-12)
    assert g.is_stable()
    assert g.num[0] == 0.0  # one sample of delay: y_k depends on r up to k-1
    # A held target is tracked exactly (no drift) and a long step settles at 1.
    assert np.allclose(g.filter(np.full(200, 1.7)), 1.7, atol=1e-12)
    assert g.step_response(int(40 * tau / g.dt_s))[-1] == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("tau, os_pct", CASES)
def test_time_constant_is_the_envelope_decay(tau, os_pct):
    dt = 0.02
    g = DesiredResponse(tau, os_pct, dt)
    # Both poles have |z| = exp(-dt/tau): tau is the decay time constant of the envelope.
    assert np.allclose(np.abs(g.poles), math.exp(-dt / tau), rtol=1e-9)
    n = int(15 * tau / dt)
    t = np.arange(n) * dt
    s = g.step_response(n)
    if g.zeta < 1.0:
        env = np.exp(-t / tau) / math.sqrt(1.0 - g.zeta**2)
        ratio = np.abs(s - 1.0) / env
        assert ratio.max() <= 1.0 + 1e-9  # the envelope bounds the response ...
        assert ratio.max() >= 0.98  # ... and is touched (at the phase where sin = +-1)
    else:
        assert np.allclose(s, 1.0 - (1.0 + t / tau) * np.exp(-t / tau), atol=1e-9)


@pytest.mark.parametrize("tau, os_pct", CASES)
def test_zoh_samples_equal_continuous_step(tau, os_pct):
    g = DesiredResponse(tau, os_pct, 0.02)
    n = int(10 * tau / 0.02)
    t = np.arange(n) * 0.02
    assert np.allclose(g.step_response(n), continuous_step(t, tau, os_pct), atol=1e-9)


def test_damping_overshoot_round_trip_and_limits():
    assert damping_from_overshoot(0.0) == 1.0
    for os_pct in (0.5, 5.0, 20.0, 60.0):
        assert overshoot_from_damping(damping_from_overshoot(os_pct)) == pytest.approx(os_pct)
    # 5 % overshoot is the textbook zeta = 0.690.
    assert damping_from_overshoot(5.0) == pytest.approx(0.6901, abs=1e-4)
    for bad in (-1.0, 100.0, math.nan):
        with pytest.raises(InputError):
            damping_from_overshoot(bad)
    with pytest.raises(InputError):
        DesiredResponse(0.0, 5.0)
    with pytest.raises(InputError):
        DesiredResponse(0.5, 5.0, dt_s=-0.02)


@pytest.mark.parametrize("tau, os_pct", [(0.5, 5.0), (0.3, 0.0), (1.0, 2.0)])
def test_response_time_of_g(tau, os_pct):
    g = DesiredResponse(tau, os_pct)
    t90_c = continuous_response_time_90(tau, os_pct)
    assert g.response_time_90_s() == pytest.approx(t90_c, abs=1e-3)
    assert float(continuous_step(t90_c, tau, os_pct)) == pytest.approx(0.9, abs=1e-9)
    if os_pct == 0.0:
        # Critically damped: 1 - (1 + x) e^-x = 0.9 at x = 3.8897.
        assert t90_c / tau == pytest.approx(3.88972, abs=1e-4)


def test_time_constant_for_response_time_inverts():
    tau = time_constant_for_response_time(1.0, 5.0)
    assert DesiredResponse(tau, 5.0).response_time_90_s() == pytest.approx(1.0, abs=2e-3)


def test_desired_step_over_time_vector():
    g = DesiredResponse(0.4, 5.0)
    t = np.arange(0.0, 6.0, 0.02)
    y = g.step(t, 2.0, 1.5, t_step_s=1.0)  # falling step
    before = t < 1.0
    assert np.allclose(y[before], 2.0, atol=1e-12)
    expect = 2.0 - 0.5 * continuous_step(t - 1.0, 0.4, 5.0)
    assert np.allclose(y, expect, atol=1e-9)
    assert y.min() == pytest.approx(1.5 - 0.5 * 0.05, abs=0.5 * 0.001)
    with pytest.raises(InputError):
        g.step(np.arange(0.0, 1.0, 0.01), 0.0, 1.0)  # wrong sample time
