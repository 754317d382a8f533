"""random_step_inputs: amplitudes, hold times, clipping, determinism."""

import numpy as np
import pytest

from airpath.errors import InputError
from airpath.ident import hold_bounds_samples, random_step_inputs

DT = 0.02


def runs(col):
    """Lengths of the constant runs of a 1-D signal."""
    change = np.flatnonzero(np.diff(col) != 0) + 1
    edges = np.concatenate([[0], change, [col.size]])
    return np.diff(edges), col[edges[:-1]]


def test_first_hold_at_steady_state_and_levels_within_amplitude():
    u_ss = np.array([20.0, 60.0])
    u = random_step_inputs(6000, DT, u_ss, 0.1, 0.5, 2.0, rng=1)
    assert u.shape == (6000, 2)
    hmin, _ = hold_bounds_samples(DT, 0.5, 2.0)
    np.testing.assert_array_equal(u[:hmin], np.tile(u_ss, (hmin, 1)))
    dev = u - u_ss
    amp = 0.1 * u_ss
    assert np.all(np.abs(dev) <= amp + 1e-12)
    # uniform in [-a, a]: both sides and the outer half of the band are used
    assert np.all(dev.max(axis=0) > 0.8 * amp) and np.all(dev.min(axis=0) < -0.8 * amp)
    for i in range(2):
        _, levels = runs(u[:, i])
        assert np.unique(levels).size > 20  # multi-level, not binary


def test_step_fraction_per_input_and_amplitude_floor():
    u_ss = np.array([0.5, 60.0, 50.0])
    u = random_step_inputs(
        8000, DT, u_ss, [0.1, 0.05, 0.2], 0.3, 1.0, rng=3, min_abs_step=[2.0, 0.0, 0.0]
    )
    dev = np.abs(u - u_ss).max(axis=0)
    amp = np.array([2.0, 3.0, 10.0])  # floor wins for EGR (10 % of 0.5 is only 0.05)
    assert np.all(dev <= amp + 1e-12) and np.all(dev > 0.8 * amp)


def test_sign_distribution_levels_are_plus_minus_amplitude():
    u_ss = np.array([30.0, 70.0])
    u = random_step_inputs(3000, DT, u_ss, 0.1, 0.2, 0.6, rng=5, distribution="sign")
    for i in range(2):
        _, levels = runs(u[:, i])
        np.testing.assert_allclose(np.sort(np.unique(levels[1:])), [u_ss[i] * 0.9, u_ss[i] * 1.1])


@pytest.mark.parametrize(("hold_min_s", "hold_max_s"), [(0.5, 3.0), (0.1, 0.1), (0.3, 0.55)])
def test_hold_times_within_bounds(hold_min_s, hold_max_s):
    hmin, hmax = hold_bounds_samples(DT, hold_min_s, hold_max_s)
    assert hmin == int(np.ceil(round(hold_min_s / DT, 9)))
    assert hmax == int(np.floor(round(hold_max_s / DT, 9)))
    u = random_step_inputs(20000, DT, [20.0, 60.0], 0.1, hold_min_s, hold_max_s, rng=7)
    for i in range(2):
        lengths, _ = runs(u[:, i])
        inner = lengths[:-1]  # the last hold is cut at n_samples
        assert inner.min() >= hmin and inner.max() <= hmax
        assert lengths[-1] <= hmax
        # hold lengths are spread over the whole range, not stuck at one value
        assert inner.min() <= hmin + 0.1 * (hmax - hmin) + 1
        assert inner.max() >= hmax - 0.1 * (hmax - hmin) - 1


def test_channels_switch_independently():
    u = random_step_inputs(5000, DT, [20.0, 60.0], 0.1, 0.5, 2.0, rng=11)
    sw0 = set(np.flatnonzero(np.diff(u[:, 0])))
    sw1 = set(np.flatnonzero(np.diff(u[:, 1])))
    assert len(sw0 & sw1) < 0.2 * min(len(sw0), len(sw1))


def test_clipping_to_actuator_bounds():
    u_ss = np.array([1.0, 95.0])
    kw = dict(
        n_samples=6000,
        dt_s=DT,
        u_ss=u_ss,
        step_fraction=0.1,
        hold_min_s=0.2,
        hold_max_s=1.0,
        min_abs_step=[3.0, 0.0],
    )
    free = random_step_inputs(**kw, rng=13)
    clipped = random_step_inputs(**kw, rng=13, lower=[0.0, 0.0], upper=[100.0, 100.0])
    assert free[:, 0].min() < 0 and free[:, 1].max() > 100  # the bounds matter here
    assert clipped.min() >= 0.0 and clipped.max() <= 100.0
    assert np.any(clipped[:, 0] == 0.0) and np.any(clipped[:, 1] == 100.0)
    # clipping is the last step: same random stream, only out-of-range samples change
    np.testing.assert_array_equal(clipped, np.clip(free, [0.0, 0.0], [100.0, 100.0]))


def test_seed_determinism():
    args = (4000, DT, [20.0, 60.0, 55.0], 0.1, 0.5, 2.0)
    a = random_step_inputs(*args, rng=42)
    b = random_step_inputs(*args, rng=np.random.default_rng(42))
    c = random_step_inputs(*args, rng=43)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(hold_min_s=2.0, hold_max_s=1.0),
        dict(hold_min_s=0.005, hold_max_s=0.01),  # no whole sample in range
        dict(rng=None),
        dict(distribution="gaussian"),
        dict(u_ss=[120.0, 50.0]),  # outside [lower, upper]
        dict(step_fraction=-0.1),
        dict(dt_s=0.0),
    ],
)
def test_bad_arguments_raise_input_error(kwargs):
    base = dict(
        n_samples=100,
        dt_s=DT,
        u_ss=[20.0, 50.0],
        step_fraction=0.1,
        hold_min_s=0.1,
        hold_max_s=0.5,
        rng=0,
        lower=[0.0, 0.0],
        upper=[100.0, 100.0],
    )
    base.update(kwargs)
    with pytest.raises(InputError):
        random_step_inputs(**base)
