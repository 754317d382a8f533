"""Configuration of the rate-based LPV MPC: horizon, bounds, slack, OSQP settings and weights.

Units at this edge: x = (p_im [bar], x_egr [-]), u = (EGR [% open], VGT [% closed]).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from airpath.bounds import ControlBounds, pair
from airpath.errors import InputError

# Real-time defaults, chosen with benchmarks/mpc_step.py (its weight sweep and closed loops).
# Tolerances apply to the internally scaled problem (qp.py: states and inputs scaled to their
# bound ranges, model rows 300 times tighter, cost scaled per step). Each step starts OSQP at
# the saturated LQR plan: when no bound is active this is the optimum with its exact duals and
# OSQP is not called (docs/mpc-exact-step.md). Otherwise one polish on the guessed active
# set makes the first move exact, with one refinement step (OSQP's default three cost 0.03 ms
# more on the benchmark's median and changed no move); alpha 1.6; the residual-only test (no
# duality-gap test) every 5 iterations; adaptive rho every 50. OSQP's own Ruiz scaling is off:
# the problem is scaled already, and OSQP would redo the equilibration on every matrix update.
# The cap (400 iterations, about 3 ms) bounds the worst case well inside the 20 ms period (the
# benchmark's sweep of 792,000 QPs needs at most 325); a capped solve falls back safely. No
# time limit: a wall-clock cap would make results depend on the machine's load.
DEFAULT_OSQP: dict[str, Any] = {
    "eps_abs": 1e-3,
    "eps_rel": 1e-3,
    "max_iter": 400,
    "check_termination": 5,
    "check_dualgap": False,
    "polishing": True,
    "warm_starting": True,
    "adaptive_rho": True,
    "adaptive_rho_interval": 50,
    "verbose": False,
    "scaling": 0,
    "rho": 0.1,
    "alpha": 1.6,
    "polish_refine_iter": 1,
}
_OSQP_KEYS = set(DEFAULT_OSQP) | {
    "sigma", "eps_prim_inf", "eps_dual_inf", "scaled_termination", "adaptive_rho_fraction",
    "adaptive_rho_tolerance", "delta", "polish_refine_iter", "rho_is_vec", "time_limit",
}
WARM_START_MODES = ("lqr", "shift", "previous", "none")
STRUCTURES = ("delayed", "first_order")
SOURCE = "config mpc"


def _pair(value, name: str, allow_none: bool = False, sign: float = 0.0) -> tuple[float, float]:
    """A length-2 tuple of floats; None entries become +/-inf when allowed (sign picks which)."""
    return pair(value, name, SOURCE, allow_none, sign)


@dataclass(frozen=True)
class MPCWeights:
    """Diagonal weights of the study's cost (its Q_e and R; the dx block of Q_ext is 0).

    q_p_im [1/bar^2], q_x_egr [1/(-)^2] weight the tracking error e = x - r; r_egr, r_vgt
    [1/%^2] weight the input moves du.
    """

    q_p_im: float = 1.0
    q_x_egr: float = 10.0
    r_egr: float = 1e-4
    r_vgt: float = 1e-4

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            try:
                v = float(v)
            except (TypeError, ValueError):
                raise InputError("MPC weights", f.name, "a number", v) from None
            ok = v > 0 if f.name.startswith("r_") else v >= 0
            if not ok or not math.isfinite(v):
                rel = "> 0" if f.name.startswith("r_") else ">= 0"
                raise InputError("MPC weights", f.name, f"a finite number {rel}", v)
            object.__setattr__(self, f.name, v)

    @property
    def Q_e(self) -> np.ndarray:
        """(2, 2) diagonal error weight."""
        return np.diag([self.q_p_im, self.q_x_egr])

    @property
    def R(self) -> np.ndarray:
        """(2, 2) diagonal move weight."""
        return np.diag([self.r_egr, self.r_vgt])

    def as_array(self) -> np.ndarray:
        """[q_p_im, q_x_egr, r_egr, r_vgt]."""
        return np.array([self.q_p_im, self.q_x_egr, self.r_egr, self.r_vgt])

    @classmethod
    def from_dict(cls, d: dict, source: str = "MPC weights") -> MPCWeights:
        if not isinstance(d, dict):
            raise InputError(source, "weights", "a mapping", d)
        known = {f.name for f in fields(cls)}
        for k in d:
            if k not in known:
                raise InputError(source, k, f"one of {sorted(known)}", "unknown key")
        return cls(**d)


@dataclass(frozen=True)
class MPCConfig:
    """Everything the controller needs besides the model and the weights.

    horizon: N steps of dt_s [s] (the LPV model's sample time). x_min/x_max (2,) soft state
    bounds [bar, -] (None = unbounded); u_min/u_max (2,) hard input bounds [%]. slack_weight:
    mu of the quadratic slack cost mu * eps' eps (scalar or per state); slack_linear_weight: an
    optional exact-penalty term on sum(eps) (0 in the study). osqp: OSQP settings merged over
    DEFAULT_OSQP. model_refresh_tol: refresh A, B and the terminal cost only when rho has moved
    by more than this fraction of a grid cell on either axis since the last refresh (0 = every
    step). warm_start: "shift" (previous solution moved one stage), "previous" (OSQP's own) or
    "none". accept_inaccurate: treat OSQP's "solved inaccurate" as solved. active_tol: a bound
    counts as active within this fraction of its range. structure: the LPV structure the
    controllers predict with (airpath.structure; "first_order" is the study's). fuel_disturbance:
    Model C's fuel change enters the prediction as a measured disturbance. estimator: the state
    estimate (airpath.mpc.estimator.EstimatorConfig or its mapping). authority_pct: (2,) the
    feedback's authority [%]: every planned input stays within u_ff +- authority_pct (and the
    hard bounds); None = the hard bounds only (the study). preview_s: reference preview [s]
    (MATLAB's look-ahead): with P = round(preview_s / dt_s) > 0 each step takes the targets
    r_k..r_{k+P} and uses them as the reference of the prediction stages; 0 = the reference
    held over the horizon (the study). At most the horizon; not with prestabilise.
    feedforward: the feed-forward the feedback builds on (airpath.mpc.feedforward.
    FeedforwardConfig or its mapping; "static" is the study's look-up table).
    active_set_iterations: where the LQR warm start clips an input, up to this many
    active-set solves (airpath.mpc.active_set) before OSQP is called; 0 = OSQP on every
    constrained step.
    """

    horizon: int = 50
    dt_s: float = 0.02
    x_min: tuple[float, float] = (0.9, 0.0)
    x_max: tuple[float, float] = (3.5, 0.5)
    u_min: tuple[float, float] = (0.0, 0.0)
    u_max: tuple[float, float] = (100.0, 100.0)
    slack_weight: float | tuple[float, float] = 1e4
    slack_linear_weight: float = 0.0
    osqp: dict = field(default_factory=dict)
    model_refresh_tol: float = 0.1
    warm_start: str = "lqr"
    accept_inaccurate: bool = False
    active_tol: float = 1e-3
    structure: str = "delayed"
    fuel_disturbance: bool = True
    estimator: Any = None
    prestabilise: bool = False
    authority_pct: tuple[float, float] | None = None
    preview_s: float = 0.0
    feedforward: Any = None
    active_set_iterations: int = 8

    def __post_init__(self):
        try:
            n = self.horizon
            if isinstance(n, bool) or int(n) != n:
                raise ValueError
            n = int(n)
        except (TypeError, ValueError):
            raise InputError(SOURCE, "horizon", "an integer >= 2", self.horizon) from None
        if n < 2:
            raise InputError(SOURCE, "horizon", "an integer >= 2", self.horizon)
        object.__setattr__(self, "horizon", n)
        dt = _num(self.dt_s, "dt_s")
        if not dt > 0:
            raise InputError(SOURCE, "dt_s", "a number > 0", self.dt_s)
        object.__setattr__(self, "dt_s", dt)
        bounds = ControlBounds(self.u_min, self.u_max, _pair(self.x_min, "x_min", True, -1.0),
                               _pair(self.x_max, "x_max", True, 1.0))
        for name in ("x_min", "x_max", "u_min", "u_max"):
            object.__setattr__(self, name, getattr(bounds, name))
        sw = self.slack_weight
        sw = _pair(sw, "slack_weight") if np.ndim(sw) else (_num(sw, "slack_weight"),) * 2
        if min(sw) <= 0:
            raise InputError(SOURCE, "slack_weight", "numbers > 0", self.slack_weight)
        object.__setattr__(self, "slack_weight", sw)
        lin = _num(self.slack_linear_weight, "slack_linear_weight")
        if lin < 0:
            raise InputError(SOURCE, "slack_linear_weight", "a number >= 0", lin)
        object.__setattr__(self, "slack_linear_weight", lin)
        tol = _num(self.model_refresh_tol, "model_refresh_tol")
        if tol < 0:
            raise InputError(SOURCE, "model_refresh_tol", "a number >= 0", tol)
        object.__setattr__(self, "model_refresh_tol", tol)
        at = _num(self.active_tol, "active_tol")
        if not 0 < at < 1:
            raise InputError(SOURCE, "active_tol", "a number in (0, 1)", at)
        object.__setattr__(self, "active_tol", at)
        ai = self.active_set_iterations
        if isinstance(ai, bool) or not isinstance(ai, int | np.integer) or ai < 0:
            raise InputError(SOURCE, "active_set_iterations", "an integer >= 0", ai)
        object.__setattr__(self, "active_set_iterations", int(ai))
        if self.warm_start not in WARM_START_MODES:
            raise InputError(SOURCE, "warm_start", f"one of {WARM_START_MODES}", self.warm_start)
        if not isinstance(self.accept_inaccurate, bool):
            raise InputError(SOURCE, "accept_inaccurate", "true or false", self.accept_inaccurate)
        object.__setattr__(self, "osqp", _osqp_settings(self.osqp))
        if self.structure not in STRUCTURES:
            raise InputError(SOURCE, "structure", f"one of {STRUCTURES}", self.structure)
        if not isinstance(self.prestabilise, bool):
            raise InputError(SOURCE, "prestabilise", "true or false", self.prestabilise)
        if self.authority_pct is not None:
            auth = _pair(self.authority_pct, "authority_pct")
            if min(auth) <= 0:
                raise InputError(SOURCE, "authority_pct", "two numbers > 0 [%] or null",
                                 self.authority_pct)
            object.__setattr__(self, "authority_pct", auth)
        pv = _num(self.preview_s, "preview_s")
        steps = round(pv / dt)
        if pv < 0 or (pv > 0 and steps < 1):
            raise InputError(SOURCE, "preview_s", f"0 or a preview of >= 1 step of {dt:g} s",
                             self.preview_s)
        if steps > n:
            raise InputError(SOURCE, "preview_s", f"at most the horizon ({n} x {dt:g} s)",
                             self.preview_s)
        if steps > 0 and self.prestabilise:
            raise InputError(SOURCE, "preview_s", "0 with prestabilise (its completed square "
                             "holds for a constant reference only)", self.preview_s)
        object.__setattr__(self, "preview_s", pv)
        if not isinstance(self.fuel_disturbance, bool):
            raise InputError(SOURCE, "fuel_disturbance", "true or false", self.fuel_disturbance)
        from airpath.mpc.estimator import EstimatorConfig

        object.__setattr__(self, "estimator", EstimatorConfig.from_config(self.estimator))
        from airpath.mpc.feedforward import FeedforwardConfig

        object.__setattr__(self, "feedforward", FeedforwardConfig.from_config(self.feedforward))

    @property
    def bounds(self) -> ControlBounds:
        """The loop's input and state bounds (airpath.bounds)."""
        return ControlBounds(self.u_min, self.u_max, self.x_min, self.x_max)

    @property
    def preview_steps(self) -> int:
        """P = round(preview_s / dt_s): the future targets each step takes (0: none)."""
        return round(self.preview_s / self.dt_s)

    @property
    def osqp_settings(self) -> dict[str, Any]:
        """DEFAULT_OSQP updated with the user's settings."""
        return {**DEFAULT_OSQP, **self.osqp}

    def with_osqp(self, **settings) -> MPCConfig:
        """A copy with some OSQP settings changed."""
        return replace(self, osqp={**self.osqp, **settings})

    @classmethod
    def from_config(cls, d: dict, source: str = SOURCE) -> MPCConfig:
        """From a plain config mapping (the workflow's section `mpc`); unknown keys are errors.

        A nested `weights` mapping is not part of MPCConfig: read it with MPCWeights.from_dict.
        """
        if not isinstance(d, dict):
            raise InputError(source, "mpc", "a mapping", type(d).__name__)
        known = {f.name for f in fields(cls)}
        for k in d:
            if k not in known and k != "weights":
                raise InputError(source, k, f"one of {sorted(known)}", "unknown key")
        return cls(**{k: v for k, v in d.items() if k != "weights"})


def _num(v, name: str) -> float:
    if isinstance(v, bool):
        raise InputError(SOURCE, name, "a number", v)
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise InputError(SOURCE, name, "a number", v) from None
    if not math.isfinite(f):
        raise InputError(SOURCE, name, "a finite number", v)
    return f


def _osqp_settings(d) -> dict[str, Any]:
    if d is None:
        return {}
    if not isinstance(d, dict):
        raise InputError(SOURCE, "osqp", "a mapping of OSQP settings", d)
    out = dict(d)
    for k, v in out.items():
        if k not in _OSQP_KEYS:
            raise InputError(SOURCE, f"osqp.{k}", f"one of {sorted(_OSQP_KEYS)}", "unknown key")
        if k in ("max_iter", "check_termination", "adaptive_rho_interval", "scaling",
                 "polish_refine_iter"):
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0 or (
                    k == "max_iter" and v < 1):
                raise InputError(SOURCE, f"osqp.{k}", "a non-negative integer (max_iter >= 1)", v)
        elif k in ("polishing", "warm_starting", "adaptive_rho", "verbose", "rho_is_vec",
                   "scaled_termination", "check_dualgap"):
            if not isinstance(v, bool | int | np.integer):
                raise InputError(SOURCE, f"osqp.{k}", "true or false", v)
        else:
            f = _num(v, f"osqp.{k}")
            if f <= 0:
                raise InputError(SOURCE, f"osqp.{k}", "a number > 0", v)
    return out
