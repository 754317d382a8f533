"""Excitation signals for identification: random steps around the steady state.

The study perturbs the inputs "by random steps of about 10 % of steady-state magnitudes". Here,
per input channel i (independently, so the channels are uncorrelated and each B column is
identifiable):

* amplitude a_i = max(step_fraction_i * |u_ss_i|, min_abs_step_i)  [input units]. The floor
  keeps an input whose steady state is near 0 (EGR valve almost closed: 10 % of 0.5 % open is
  0.05 %) excited; pick it in the input's own units, e.g. 2 % open for EGR;
* levels: the first hold is at u_ss_i, every later hold at u_ss_i + a_i * s with s drawn
  uniformly in [-1, 1] (``distribution="uniform"``, multi-level, default) or s = +-1 with
  equal probability (``"sign"``, two-level; equal consecutive signs merge into a longer hold);
* hold lengths: integers uniform in [ceil(hold_min_s / dt_s), floor(hold_max_s / dt_s)]
  samples; the last hold is cut at n_samples;
* finally clipped to [lower_i, upper_i] (actuator range), so clipped levels can repeat.

Channels are drawn one after the other from the one ``rng``: same seed -> same signal.
"""

from __future__ import annotations

import math

import numpy as np

from airpath.errors import InputError

_SRC = "random_step_inputs"


def _vector(value, m: int, field: str, default: float | None = None) -> np.ndarray:
    if value is None:
        value = default
    v = np.broadcast_to(np.asarray(value, dtype=float), (m,)).astype(float)
    if not np.all(np.isfinite(v)):
        raise InputError(_SRC, field, "finite numbers", value)
    return v


def hold_bounds_samples(dt_s: float, hold_min_s: float, hold_max_s: float) -> tuple[int, int]:
    """Shortest and longest hold in samples: ceil(hold_min_s/dt_s), floor(hold_max_s/dt_s)."""
    if not dt_s > 0:
        raise InputError(_SRC, "dt_s", "a positive sample period [s]", dt_s)
    # The 1e-9 guards against 0.1 / 0.02 = 4.999999... turning a 5-sample bound into 4.
    lo = max(1, math.ceil(hold_min_s / dt_s - 1e-9))
    hi = math.floor(hold_max_s / dt_s + 1e-9)
    if not (hold_min_s > 0 and hi >= lo):
        raise InputError(
            _SRC,
            "hold_min_s/hold_max_s",
            f"0 < hold_min_s <= hold_max_s with at least one sample of {dt_s} s between them",
            (hold_min_s, hold_max_s),
        )
    return lo, hi


def random_step_inputs(
    n_samples: int,
    dt_s: float,
    u_ss,
    step_fraction,
    hold_min_s: float,
    hold_max_s: float,
    rng: np.random.Generator | int,
    lower=None,
    upper=None,
    min_abs_step=None,
    distribution: str = "uniform",
) -> np.ndarray:
    """Piecewise-constant random steps around u_ss (see the module docstring). Returns (n, m).

    n_samples, dt_s [s] the sample period (the controller period, 0.02 s), u_ss (m,) the
    steady-state inputs (EGR [% open], VGT [% closed], fuel [mm^3/stroke]), step_fraction
    scalar or (m,) (0.1 = 10 % of |u_ss|), hold_min_s / hold_max_s [s], rng a
    numpy Generator or an int seed (required: randomness only through explicit seeds),
    lower / upper (m,) actuator bounds (default unbounded), min_abs_step (m,) amplitude
    floor in input units (default 0).
    """
    if rng is None:
        raise InputError(_SRC, "rng", "a numpy Generator or an integer seed", None)
    if not isinstance(rng, np.random.Generator):
        rng = np.random.default_rng(rng)
    n = int(n_samples)
    if n < 1:
        raise InputError(_SRC, "n_samples", "a positive integer", n_samples)
    if distribution not in ("uniform", "sign"):
        raise InputError(_SRC, "distribution", "'uniform' or 'sign'", distribution)
    u_ss = np.atleast_1d(np.asarray(u_ss, dtype=float))
    if u_ss.ndim != 1 or not np.all(np.isfinite(u_ss)):
        raise InputError(_SRC, "u_ss", "a finite vector (m,)", u_ss)
    m = u_ss.size
    frac = _vector(step_fraction, m, "step_fraction")
    floor = _vector(min_abs_step, m, "min_abs_step", 0.0)
    lo = np.broadcast_to(np.asarray(-np.inf if lower is None else lower, float), (m,))
    hi = np.broadcast_to(np.asarray(np.inf if upper is None else upper, float), (m,))
    if np.any(frac < 0) or np.any(floor < 0):
        raise InputError(_SRC, "step_fraction/min_abs_step", "non-negative", (frac, floor))
    if np.any(lo > u_ss) or np.any(hi < u_ss):
        raise InputError(_SRC, "u_ss", f"inside [lower, upper] = [{lo}, {hi}]", u_ss)
    hmin, hmax = hold_bounds_samples(dt_s, hold_min_s, hold_max_s)
    amp = np.maximum(frac * np.abs(u_ss), floor)

    out = np.empty((n, m))
    for i in range(m):
        pos, level = 0, u_ss[i]
        while pos < n:
            length = int(rng.integers(hmin, hmax + 1))
            out[pos : pos + length, i] = level
            pos += length
            s = rng.uniform(-1.0, 1.0) if distribution == "uniform" else rng.choice((-1.0, 1.0))
            level = u_ss[i] + amp[i] * s
    return np.clip(out, lo, hi)
