"""Desired closed-loop response G(z) of the MPC calibration (study Section IV, eq. (12)).

The study models the desired response of p_im and x_egr to a target step as a discrete
second-order transfer function with a time constant tau and an overshoot OS. Definitions used
here (continuous prototype, then zero-order-hold discretisation):

    G(s) = omega_n^2 / (s^2 + 2 zeta omega_n s + omega_n^2)          (unity DC gain)

    zeta    = -ln(OS) / sqrt(pi^2 + ln(OS)^2)   with OS the overshoot as a fraction (OS_pct/100);
              OS = 0 gives the critically damped zeta = 1 (no overshoot).
    omega_n = 1 / (zeta * tau)                  so that tau is the decay time constant of the
              envelope exp(-t/tau) of the step response (the real part of both poles is -1/tau).

G(z) is the ZOH discretisation of G(s) at dt_s (``scipy.signal.cont2discrete``). ZOH is exact
for piecewise-constant inputs, so the samples of the discrete step response equal the
continuous step response at t = k dt: the overshoot of G(z) is that of G(s) up to sampling of
the peak, and the poles of G(z) are exp(s_i dt) with |z_i| = exp(-dt/tau).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import optimize

from airpath.errors import InputError
from airpath.metrics import check_time_vector, step_metrics

DEFAULT_DT_S = 0.02  # the study's sampling and control period (20 ms)


def damping_from_overshoot(overshoot_pct: float) -> float:
    """Damping ratio zeta [-] of a second-order system with step overshoot OS_pct [%], 0..100."""
    os_pct = float(overshoot_pct)
    if not (0.0 <= os_pct < 100.0) or not math.isfinite(os_pct):
        raise InputError("desired response", "overshoot_pct", "a number in [0, 100)", overshoot_pct)
    if os_pct == 0.0:
        return 1.0
    ln_os = math.log(os_pct / 100.0)
    return -ln_os / math.sqrt(math.pi**2 + ln_os**2)


def overshoot_from_damping(zeta: float) -> float:
    """Step overshoot [%] of the continuous second-order system with damping zeta in (0, 1]."""
    zeta = float(zeta)
    if not (0.0 < zeta <= 1.0):
        raise InputError("desired response", "zeta", "a damping ratio in (0, 1]", zeta)
    if zeta == 1.0:
        return 0.0
    return 100.0 * math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta**2))


def continuous_step(t_s, tau_s: float, overshoot_pct: float) -> np.ndarray:
    """Unit step response of G(s) at times t_s [s] (array, any shape); 0 for t < 0."""
    zeta = damping_from_overshoot(overshoot_pct)
    wn = 1.0 / (zeta * float(tau_s))
    t = np.asarray(t_s, dtype=float)
    tp = np.maximum(t, 0.0)
    env = np.exp(-tp / float(tau_s))
    if zeta >= 1.0:
        y = 1.0 - env * (1.0 + wn * tp)
    else:
        wd = wn * math.sqrt(1.0 - zeta**2)
        y = 1.0 - env * (np.cos(wd * tp) + zeta / math.sqrt(1.0 - zeta**2) * np.sin(wd * tp))
    return np.where(t < 0.0, 0.0, y)


def continuous_response_time_90(tau_s: float, overshoot_pct: float) -> float:
    """First time [s] the continuous unit step response of G(s) reaches 0.9 (analytic, by root
    finding; the sampled G(z)'s is :meth:`DesiredResponse.response_time_90_s`).

    For OS < 10 % (the study uses <= 5 %) the response never falls back below 0.9 after that,
    so this is also the settled 90 % response time.
    """
    zeta = damping_from_overshoot(overshoot_pct)
    wn = 1.0 / (zeta * float(tau_s))

    def f(t):
        return float(continuous_step(t, tau_s, overshoot_pct)) - 0.9

    # Below the first peak (t_p = pi/omega_d) the response rises monotonically through 0.9.
    t_hi = math.pi / (wn * math.sqrt(1.0 - zeta**2)) if zeta < 1.0 else 20.0 / wn
    return float(optimize.brentq(f, 0.0, t_hi, xtol=1e-12))


def time_constant_for_response_time(t90_s: float, overshoot_pct: float) -> float:
    """Time constant tau [s] whose G(s) reaches 90 % at t90_s [s] (t90 is proportional to tau)."""
    t90 = float(t90_s)
    if not (t90 > 0.0 and math.isfinite(t90)):
        raise InputError("desired response", "t90_s", "a positive finite time [s]", t90_s)
    return t90 / continuous_response_time_90(1.0, overshoot_pct)


class DesiredResponse:
    """Discrete second-order desired response G(z) for one output (p_im or x_egr).

    Parameters: tau_s [s] envelope time constant, overshoot_pct [%] in [0, 100), dt_s [s]
    sample time. Attributes: zeta [-], omega_n_rad_s [rad/s], num and den (3,) coefficients of
    G(z) in descending powers of z (num[0] = 0: the ZOH of a strictly proper G(s) has one
    sample of delay), normalised so that num.sum() == den.sum() (DC gain exactly 1).
    """

    def __init__(self, tau_s: float, overshoot_pct: float, dt_s: float = DEFAULT_DT_S):
        tau = float(tau_s)
        dt = float(dt_s)
        if not (tau > 0.0 and math.isfinite(tau)):
            raise InputError("desired response", "tau_s", "a positive finite time [s]", tau_s)
        if not (dt > 0.0 and math.isfinite(dt)):
            raise InputError("desired response", "dt_s", "a positive finite time [s]", dt_s)
        self.tau_s = tau
        self.overshoot_pct = float(overshoot_pct)
        self.dt_s = dt
        self.zeta = damping_from_overshoot(overshoot_pct)
        self.omega_n_rad_s = 1.0 / (self.zeta * tau)
        wn = self.omega_n_rad_s
        from scipy import signal  # 0.5 s to import (scipy.stats): only where G(z) is built

        num_d, den_d, _ = signal.cont2discrete(
            ([wn**2], [1.0, 2.0 * self.zeta * wn, wn**2]), dt, method="zoh"
        )
        num = np.atleast_1d(np.squeeze(num_d)).astype(float)
        den = np.asarray(den_d, dtype=float)
        num = np.concatenate([np.zeros(den.size - num.size), num])
        num[np.abs(num) < 1e-14 * np.abs(num).max()] = 0.0  # exact structural zero of num[0]
        # Round-off leaves the DC gain at 1 +- 1e-14; make it exact so a held target is tracked.
        num *= den.sum() / num.sum()
        self.num = num / den[0]
        self.den = den / den[0]

    def __repr__(self) -> str:
        return (f"DesiredResponse(tau_s={self.tau_s:g}, overshoot_pct={self.overshoot_pct:g}, "
                f"dt_s={self.dt_s:g})")

    @property
    def poles(self) -> np.ndarray:
        """Poles of G(z), shape (2,)."""
        return np.roots(self.den)

    def dc_gain(self) -> float:
        """G(1)."""
        return float(self.num.sum() / self.den.sum())

    def is_stable(self) -> bool:
        return bool(np.all(np.abs(self.poles) < 1.0))

    def filter(self, target, y_init: float | None = None) -> np.ndarray:
        """Desired output y = G(z) r for a sampled target r (n,) held between samples.

        G starts at steady state at y_init (default r[0]), i.e. as if r had been held there.
        """
        r = np.asarray(target, dtype=float)
        if r.ndim != 1 or r.size == 0:
            raise InputError("desired response", "target", "a non-empty 1-D array", r.shape)
        y0 = float(r[0]) if y_init is None else float(y_init)
        from scipy import signal

        zi = signal.lfilter_zi(self.num, self.den) * y0
        y, _ = signal.lfilter(self.num, self.den, r, zi=zi)
        return y

    def step(self, t_s, y0: float, y1: float, t_step_s: float = 0.0) -> np.ndarray:
        """Desired response (n,) over times t_s (n,) [s, spacing dt_s] to a target step.

        The target is y0 before t_step_s and y1 from the first sample at or after t_step_s;
        the result is G(z) applied to that target, equal to y0 + (y1 - y0) s(t - t_step) with
        s the continuous unit step response when t_step_s lies on the sample grid.
        """
        t = check_time_vector(t_s, self.dt_s, "t_s")
        r = np.where(t >= float(t_step_s) - 1e-9 * self.dt_s, float(y1), float(y0))
        return self.filter(r, y_init=float(y0))

    def step_response(self, n_samples: int) -> np.ndarray:
        """Unit step response samples s_k, k = 0..n_samples-1 (s_0 = 0), shape (n_samples,)."""
        r = np.ones(int(n_samples))
        return self.filter(r, y_init=0.0)

    def _horizon(self) -> int:
        # 20 tau: the envelope has decayed to 2e-9, so peaks and 90 % crossings are inside.
        return int(math.ceil(20.0 * self.tau_s / self.dt_s)) + 10

    def response_time_90_s(self) -> float:
        """Settled 90 % response time [s] of the sampled step response of G(z).

        Measured on samples exactly as the closed loop's t90 (:func:`airpath.metrics.step_metrics`,
        linear interpolation between samples), so it is the natural response-time target for
        the closed loop; :func:`continuous_response_time_90` is the analytic t90 of G(s).
        """
        n = self._horizon()
        t = np.arange(n) * self.dt_s
        return step_metrics(t, self.step_response(n), 1.0, y0=0.0).t90_s

    def overshoot_sampled_pct(self) -> float:
        """Overshoot [%] of the sampled step response of G(z) (<= the continuous OS)."""
        return float(max(0.0, self.step_response(self._horizon()).max() - 1.0) * 100.0)
