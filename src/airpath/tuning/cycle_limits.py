"""The cycle limits: how well a controller with perfect knowledge of the plant could track a
cycle window (docs/cycle-limits.md).

A receding horizon on the nonlinear Case II plant itself, from the plant's true state:

* ``causal``: no preview; over the horizon (``horizon_s``) speed, fuel and both targets are held
  at their values of the re-solve instant;
* ``causal_p_im``: the same with the x_egr error weighted ``x_egr_weight_p_im`` times (0.01: the
  p_im end of the trade-off);
* ``preview``: speed, fuel and targets known ``preview_s`` ahead (the horizon is at least
  ``preview_s``; beyond the preview, and beyond the window's end, the last known values are
  held).

Every ``resolve_s`` the inputs [u_egr_pct, u_vgt_pct] over the horizon, piecewise constant over
blocks (:func:`airpath.tuning.limits.block_layout`: ``block_s`` over the first ``fine_s``, then
growing by ``growth`` up to ``max_block_s``) and within the hard bounds, minimise

    J = sum_k dt ((e_p_im,k / p_im_scale)^2 + (e_x_egr,k / x_egr_scale_bar)^2)
        + move_weight sum_b |u_b - u_b-1|^2 / (100 %)^2

with x_egr_scale_bar = p_im_scale / x_egr_scale (the calibration's: 0.1 bar and 10, so 0.01;
x_egr_scale times sqrt(x_egr_weight_p_im) for ``causal_p_im``), u_-1 the input applied before
the re-solve; the first ``resolve_s`` of the solution is applied to the plant, with the true
speed and fuel, and the horizon is solved again from the state reached. A rough lower bound of
what a controller could reach: greedy over re-solves and a local optimum in each, not a proof.

Method (``solver="gauss_newton"``): Gauss-Newton on the residuals, real-time-iteration style.
Each re-solve starts from the previous solution shifted by ``resolve_s`` (the last value held)
and takes at most ``iterations`` linearisations; where the feed-forward over the horizon has a
lower J than that optimum, it is solved from the feed-forward too and the better one kept (a
plan can sit where an input has no effect, e.g. the EGR valve above ~80 % open where its area
is flat: a stationary point that local steps never leave). One
linearisation differentiates the plant's one-period map (RK4 sub-steps, the transport delays as
past commands at period resolution, as :mod:`airpath.engine.linearize` does at an equilibrium)
at the first sample of every block along the predicted trajectory, by forward differences, all
blocks' perturbed states as ONE batched one-period simulation; the augmented state [plant
states, the commands still in the delay lines] carries the sensitivities through the horizon
(:func:`_output_sensitivities`) with the Jacobian blended linearly from one block's start to
the next's. The step is the box-constrained QP of Gauss-Newton (:func:`box_qp`) inside a box
trust region, tried on the nonlinear plant: the trust radius shrinks after a poor or failed
trial and grows after a good one. ``solver="least_squares"`` is the reference: SciPy's bounded
least_squares with batched finite-difference Jacobians on the same problem (as
benchmarks/cycle_limit.py), many times slower (docs/cycle-limits.md has both measured).
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, fields
from types import SimpleNamespace

import numba
import numpy as np
import pandas as pd
from scipy.optimize import least_squares

from airpath import kernel_cache  # noqa: F401  (before the first njit: docs/numba-cache-key.md)
from airpath.engine.linearize import INPUT_SCALE_PCT, STATE_SCALE, input_lags
from airpath.engine.model import NX, NY, OUT, series_batch, series_one
from airpath.engine.params import EngineParams
from airpath.engine.simulate import Plant, PlantState, p_im_bar_x_egr
from airpath.engine.steady_state import equilibrium
from airpath.errors import InputError
from airpath.metrics import actuator_travel, tracking_errors
from airpath.study import CYCLE_LIMITS
from airpath.tuning.limits import _replicate, block_layout
from airpath.units import PA_PER_BAR, vgt_closed_to_open_pct

SOURCE = "config: closed_loop.cycle_limits"
SERIES_COLUMNS = ("t_s", "speed_rpm", "fuel_mm3", "p_im_trg_bar", "x_egr_trg", "p_im_bar",
                  "x_egr", "u_egr_pct", "u_vgt_pct", "u_egr_ff_pct", "u_vgt_ff_pct", "lambda",
                  "iterations")
TABLE_COLUMNS = ("cycle", "limit", "mean_abs_err_p_im_bar", "mean_abs_err_x_egr",
                 "std_abs_err_p_im_bar", "std_abs_err_x_egr", "travel_u_egr_pct_per_s",
                 "travel_u_vgt_pct_per_s", "objective_s", "horizon_s", "block_s", "fine_s",
                 "growth", "max_block_s", "resolve_s", "move_weight", "p_im_scale_bar",
                 "x_egr_scale", "preview_s", "iterations", "n_solves", "iterations_mean",
                 "ff_starts", "run_time_cpu_s")
# Forward-difference step of the linearisation, relative to each state's magnitude (floors
# airpath.engine.linearize.STATE_SCALE, INPUT_SCALE_PCT): truncation ~1e-6, round-off ~1e-10.
REL_STEP = 1e-6
# A Gauss-Newton iteration stops the re-solve when it predicts less than this fraction of J.
REL_TOL = 1e-6
# The box trust region of the Gauss-Newton steps [% of travel]: start, bounds; trial steps per
# linearisation.
RADIUS_PCT, RADIUS_MIN_PCT, RADIUS_MAX_PCT = 20.0, 0.5, 100.0
MAX_TRIALS = 4


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


@dataclass(frozen=True)
class CycleLimitSettings:
    """Settings of the cycle limits (config ``closed_loop.cycle_limits``; module docstring):
    horizon, blocks, re-solve period [s], move weight [per (100 %)^2], causal_p_im's x_egr
    weight, the preview [s], and the Gauss-Newton linearisations per re-solve of the causal
    limits (``iterations``) and of the preview limit (``preview_iterations``: its problem moves
    by the new end of the preview only, so the shifted solution is nearly optimal)."""

    horizon_s: float = 3.0
    block_s: float = 0.1
    fine_s: float = 1.0
    growth: float = 1.5
    max_block_s: float = 0.5
    resolve_s: float = 0.1
    move_weight: float = 3.0
    x_egr_weight_p_im: float = 0.01
    preview_s: float = 6.0
    iterations: int = 2
    preview_iterations: int = 1

    def __post_init__(self):
        self.validate()

    def validate(self, source: str = SOURCE) -> None:
        """Raise InputError(source, field, ...) on the first bad setting."""
        for name in ("horizon_s", "block_s", "max_block_s", "resolve_s", "preview_s",
                     "x_egr_weight_p_im"):
            v = getattr(self, name)
            if not (_number(v) and v > 0):
                raise InputError(source, name, "a positive number", v)
        for name in ("fine_s", "move_weight"):
            v = getattr(self, name)
            if not (_number(v) and v >= 0):
                raise InputError(source, name, "a number >= 0", v)
        if not (_number(self.growth) and self.growth >= 1):
            raise InputError(source, "growth", "a number >= 1", self.growth)
        for name in ("iterations", "preview_iterations"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise InputError(source, name, "an integer >= 1", v)
        if self.max_block_s < self.block_s:
            raise InputError(source, "max_block_s", f"a value >= block_s ({self.block_s:g})",
                             self.max_block_s)
        if self.resolve_s > self.horizon_s:
            raise InputError(source, "resolve_s", f"a value <= horizon_s ({self.horizon_s:g})",
                             self.resolve_s)

    @classmethod
    def from_config(cls, cfg: dict | None, source: str = SOURCE) -> CycleLimitSettings:
        """From the config section (the dataclass's fields; missing ones take the defaults);
        InputError naming the field (``source``: where the section comes from)."""
        cfg = dict(cfg or {})
        names = [f.name for f in fields(cls)]
        unknown = sorted(set(cfg) - set(names))
        if unknown:
            raise InputError(source, unknown[0], f"one of {names}", "an unknown setting")
        try:
            return cls(**cfg)
        except InputError as exc:
            raise InputError(source, exc.field, exc.expected, exc.got) from None

    def check_period(self, dt_s: float, source: str = SOURCE) -> None:
        """The times must be whole controller periods of dt_s."""
        for name in ("block_s", "max_block_s", "resolve_s", "horizon_s", "preview_s"):
            v = getattr(self, name) / dt_s
            if abs(v - round(v)) > 1e-6 or round(v) < 1:
                raise InputError(source, name, f"a multiple of the period {dt_s:g} s",
                                 getattr(self, name))


@dataclass(frozen=True)
class LimitSpec:
    """One limit's problem: horizon and preview [s], output scales [bar, -] (J's e_p / p_im
    scale and e_x / x_egr scale) and the Gauss-Newton linearisations per re-solve."""

    name: str
    horizon_s: float
    preview_s: float
    p_im_scale_bar: float
    x_egr_scale_bar: float
    iterations: int

    @property
    def x_egr_scale(self) -> float:
        """The x_egr error's weight relative to p_im in bar (the calibration's x_egr_scale)."""
        return self.p_im_scale_bar / self.x_egr_scale_bar


def limit_spec(name: str, settings: CycleLimitSettings, p_im_scale_bar: float,
               x_egr_scale: float) -> LimitSpec:
    """The problem of limit ``name`` (one of study.CYCLE_LIMITS) with the calibration's
    p_im_scale_bar and x_egr_scale (config tuning)."""
    if name not in CYCLE_LIMITS:
        raise InputError("cycle limits", "limit", f"one of {CYCLE_LIMITS}", name)
    for field, v in (("p_im_scale_bar", p_im_scale_bar), ("x_egr_scale", x_egr_scale)):
        if not (math.isfinite(v) and v > 0):
            raise InputError("cycle limits", field, "a positive number", v)
    s = settings
    weight = s.x_egr_weight_p_im if name == "causal_p_im" else 1.0
    x_scale = p_im_scale_bar / (x_egr_scale * math.sqrt(weight))
    if name == "preview":
        return LimitSpec(name, max(s.horizon_s, s.preview_s), s.preview_s, p_im_scale_bar,
                         x_scale, s.preview_iterations)
    return LimitSpec(name, s.horizon_s, 0.0, p_im_scale_bar, x_scale, s.iterations)


# ---------------------------------------------------------------------------------------------
# The bounded QP of a Gauss-Newton step
# ---------------------------------------------------------------------------------------------

def box_qp(H: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray,
           max_iter: int | None = None) -> np.ndarray:
    """argmin 0.5 x'Hx + g'x subject to lo <= x <= hi (H symmetric positive definite,
    lo <= 0 <= hi): a primal active-set method from x = 0 (exact after finitely many steps)."""
    n = g.size
    x = np.zeros(n)
    work = (lo >= 0.0) | (hi <= 0.0)          # variables held at a bound
    at_hi = hi <= 0.0
    scale = max(1.0, float(np.max(np.abs(g))))
    for _ in range(max_iter or 4 * n + 10):
        free = ~work
        grad = H @ x + g
        p = np.zeros(n)
        if free.any():
            idx = np.nonzero(free)[0]
            p[idx] = np.linalg.solve(H[np.ix_(idx, idx)], -grad[idx])
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(free & (p < 0.0), (lo - x) / p,
                             np.where(free & (p > 0.0), (hi - x) / p, np.inf))
        i = int(np.argmin(ratio))
        if ratio[i] < 1.0:
            x = x + max(ratio[i], 0.0) * p
            x[i] = lo[i] if p[i] < 0.0 else hi[i]
            work[i], at_hi[i] = True, p[i] > 0.0
            continue
        x = x + p
        grad = H @ x + g
        # Multipliers of the held bounds: at a lower bound the gradient must be >= 0, at an
        # upper bound <= 0; release the most violated one.
        viol = np.where(work, np.where(at_hi, grad, -grad), -np.inf)
        j = int(np.argmax(viol))
        if viol[j] <= 1e-12 * scale:
            break
        work[j] = False
    return np.clip(x, lo, hi)


# ---------------------------------------------------------------------------------------------
# One horizon problem
# ---------------------------------------------------------------------------------------------

@numba.njit(cache=True)
def _output_sensitivities(F, G, C, seg_starts, seg_lengths, blocks, nv, interpolate):
    """d[p_im, x_egr]_k / dz (2, h, nv) along the horizon: the augmented state's sensitivity
    S_k+1 = F_k S_k + G_k E_b(k) from S_0 = 0 (E_b selects block b's two inputs), outputs
    C_k S_k; F_k, G_k, C_k those of the linearisation point of sample k's segment, or with
    ``interpolate`` blended linearly towards the next point's over the segment."""
    n_seg, ns = F.shape[0], F.shape[1]
    h = blocks.size
    jy = np.zeros((2, h, nv))
    sens = np.zeros((ns, nv))
    tmp = np.zeros((ns, nv))
    fk = np.empty((ns, ns))
    gk = np.empty((ns, 2))
    ck = np.empty((2, ns))
    for b in range(n_seg):
        k0, n = seg_starts[b], seg_lengths[b]
        b1 = min(b + 1, n_seg - 1) if interpolate else b
        c = 2 * (blocks[k0] + 1)     # only the blocks up to this one act
        for i in range(n):
            k = k0 + i
            a = i / n
            fk[:, :] = (1.0 - a) * F[b] + a * F[b1]
            gk[:, :] = (1.0 - a) * G[b] + a * G[b1]
            ck[:, :] = (1.0 - a) * C[b] + a * C[b1]
            for o in range(2):
                for j in range(c):
                    acc = 0.0
                    for q in range(ns):
                        acc += ck[o, q] * sens[q, j]
                    jy[o, k, j] = acc
            for r in range(ns):
                for j in range(c):
                    acc = 0.0
                    for q in range(ns):
                        acc += fk[r, q] * sens[q, j]
                    tmp[r, j] = acc
            for r in range(ns):
                for j in range(c):
                    sens[r, j] = tmp[r, j]
                sens[r, c - 2] += gk[r, 0]
                sens[r, c - 1] += gk[r, 1]
    return jy


@functools.lru_cache(maxsize=8)
def _horizon_layout(plant: Plant, blocks_bytes: bytes, lin_every: int, move_weight: float,
                    u_min: tuple, u_max: tuple, n_history: int) -> SimpleNamespace:
    """What a horizon problem's structure fixes (blocks, linearisation points, the delay
    lines' slots, the bounds and the moves' Jacobian), the same for every re-solve of a run:
    ``blocks`` an int64 block index per sample, as bytes, on ``plant``; the arrays read-only
    (shared by the problems of a run)."""
    lay = SimpleNamespace()
    lay.blocks = np.frombuffer(blocks_bytes, dtype=np.int64)
    lay.h = lay.blocks.size
    lay.nb = int(lay.blocks[-1]) + 1
    lay.nv = 2 * lay.nb
    lay.starts = np.r_[0, np.nonzero(np.diff(lay.blocks))[0] + 1]
    lay.lengths = np.diff(np.r_[lay.starts, lay.h])
    # linearisation points: every block's first sample, and every lin_every samples
    pts = set(lay.starts.tolist())
    if lin_every:
        pts |= set(range(0, lay.h, int(lin_every)))
    lay.seg_starts = np.array(sorted(pts))
    lay.seg_lengths = np.diff(np.r_[lay.seg_starts, lay.h])
    lay.w_m = math.sqrt(float(move_weight)) / 100.0
    lay.lo = np.tile(np.asarray(u_min, float), lay.nb)
    lay.hi = np.tile(np.asarray(u_max, float), lay.nb)
    l_e, l_v = lay.n_lag = input_lags(plant)
    # The lags (periods back, 0 = this period's command) each input's delay line reads
    # within one period: in sub-step j the command of ceil((d - j) / substeps) periods ago.
    n_sub = plant.substeps
    lay.read_lags = tuple(tuple(sorted({math.ceil((d - j) / n_sub) for j in range(n_sub)}))
                          for d in (plant.d_egr, plant.d_vgt))
    # Ring slot (pos - m) holds the command of ceil(m / substeps) periods ago (as
    # airpath.engine.linearize builds it); any pos >= ring keeps the indices non-negative.
    lay.ring_pos = plant.ring * n_sub
    lay.slot = np.array([(lay.ring_pos - j) % plant.ring for j in range(1, plant.ring + 1)])
    lay.lag_of_slot = np.array([math.ceil(j / n_sub) for j in range(1, plant.ring + 1)])
    # The commands of the periods k-1, k-2, ... at each linearisation point k: rows of
    # [history oldest first, the horizon's inputs] (n_history + h, 2).
    need = max(l_e, l_v)
    if n_history < need:
        raise InputError("cycle limits", "history", f"the commands of the last {need} periods",
                         n_history)
    lay.lag_rows = n_history + lay.seg_starts[:, None] - np.arange(1, need + 1)[None, :]
    # Perturbed directions: the plant states, the lags the period reads and u_k if it is
    # read within the period (the others' columns are exactly zero).
    lay.dirs = tuple(range(NX)) + tuple(NX + i - 1 for i in lay.read_lags[0] if i > 0) + tuple(
        NX + l_e + i - 1 for i in lay.read_lags[1] if i > 0)
    lay.dirs_u = tuple(i for i in (0, 1) if 0 in lay.read_lags[i])
    lay.floor = np.concatenate([STATE_SCALE, np.full(l_e + l_v, INPUT_SCALE_PCT)])
    # residual rows: p_im (h), x_egr (h), moves (nv); the moves' Jacobian is constant
    d = np.eye(lay.nv)
    d[np.arange(2, lay.nv), np.arange(lay.nv - 2)] = -1.0
    lay.move_jac = lay.w_m * d
    for v in lay.__dict__.values():
        if isinstance(v, np.ndarray):
            v.flags.writeable = False
    return lay


@numba.njit(cache=True)
def _series_segments(x, buf, pos, n_sub, h, speed, fuel_mg, u_e, u_v, p, transient, d_egr,
                     d_vgt, seg_starts, seg_lengths, xs, y):
    """series_one over the horizon segment by segment: xs (n_seg, NX) gets the state at each
    segment's start, y (h, NY) the outputs; returns the ring position."""
    for b in range(seg_starts.size):
        k, n = seg_starts[b], seg_lengths[b]
        xs[b, :] = x
        pos = series_one(x, buf, pos, n_sub, h, speed[k:k + n], fuel_mg[k:k + n],
                         u_e[k:k + n], u_v[k:k + n], p, transient, d_egr, d_vgt, y[k:k + n])
    return pos


class HorizonProblem:
    """The horizon problem of one re-solve: from the plant state ``state`` (not modified), with
    speed, fuel (h,) and targets (h, 2) over the horizon, the inputs of the periods before
    (``history`` (L, 2), most recent first; its first row is the u_-1 of the move penalty),
    block index (h,) per sample, scales [bar, -], move weight, bounds u_min, u_max (2,) [%].

    Decision vector z (2 n_blocks,): block b's EGR [% open] at 2b, VGT [% closed] at 2b + 1.
    """

    def __init__(self, plant: Plant, state: PlantState, speed, fuel, ref, history, blocks,
                 scale, move_weight: float, u_min, u_max, lin_every: int = 0,
                 interpolate: bool = True):
        self.plant = plant
        self.state = state
        self.speed = np.ascontiguousarray(speed, dtype=float)
        self.fuel = np.ascontiguousarray(fuel, dtype=float)
        self.fuel_mg = self.fuel * plant.params.fuel_density
        if not (np.all(np.isfinite(self.speed)) and np.all(np.isfinite(self.fuel))):
            raise InputError("cycle limits", "speed_rpm/fuel_mm3", "finite values")
        self.ref = np.asarray(ref, float)
        self.history = np.asarray(history, float)
        lay = _horizon_layout(plant, np.asarray(blocks, dtype=np.int64).tobytes(), int(lin_every),
                              float(move_weight), tuple(np.asarray(u_min, float).tolist()),
                              tuple(np.asarray(u_max, float).tolist()), self.history.shape[0])
        if lay.h != self.speed.size:
            raise InputError("cycle limits", "blocks", f"one block index per sample "
                             f"({self.speed.size})", lay.h)
        self.__dict__.update(lay.__dict__)
        self.dt = plant.dt_s
        self.w_p = math.sqrt(self.dt) / float(scale[0])
        self.w_x = math.sqrt(self.dt) / float(scale[1])
        self.interpolate = interpolate
        self.n_sims = 0     # horizon simulations (one engine each)
        self.n_lin = 0      # batched linearisations
        self.periods = 0    # engine-periods simulated in all (the cost)
        self._cache: dict = {}   # the last evaluations, by decision vector

    # -- residuals ------------------------------------------------------------------------
    def sequence(self, z: np.ndarray) -> np.ndarray:
        """Per-sample inputs (h, 2) of z (nv,)."""
        return z.reshape(self.nb, 2)[self.blocks]

    def _residuals(self, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Residuals (m, 2h + nv) of outputs y (m, h, NY) and decision vectors z (m, nv)."""
        e_p = (y[:, :, OUT["p_im_pa"]] / PA_PER_BAR - self.ref[:, 0]) * self.w_p
        e_x = (y[:, :, OUT["x_egr"]] - self.ref[:, 1]) * self.w_x
        u = z.reshape(z.shape[0], self.nb, 2)
        du = np.diff(np.concatenate([np.broadcast_to(self.history[0], (z.shape[0], 1, 2)), u],
                                    axis=1), axis=1).reshape(z.shape[0], -1) * self.w_m
        r = np.concatenate([e_p, e_x, du], axis=1)
        r[~np.isfinite(r)] = 1e3
        return r

    def residuals_batch(self, z: np.ndarray) -> np.ndarray:
        """Residuals (m, 2h + nv) of m decision vectors (m, nv), one batched simulation."""
        m = z.shape[0]
        u = z.reshape(m, self.nb, 2)[:, self.blocks]
        st = _replicate(self.state, m)
        y = self.plant.simulate(st, np.broadcast_to(self.speed, (m, self.h)),
                                np.broadcast_to(self.fuel, (m, self.h)), u[:, :, 0], u[:, :, 1])
        self.n_sims += m
        self.periods += m * self.h
        return self._residuals(y, z)

    def evaluate(self, z: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """(J, residuals, plant states at each linearisation point (n_seg, NX), outputs
        (h, NY)) of one decision vector, simulated segment by segment (the plant's compiled
        series kernel, called as Plant.simulate calls it)."""
        key = z.tobytes()
        if key in self._cache:
            return self._cache[key]
        p = self.plant
        x = self.state.x[0].copy()
        buf = self.state.buf[0].copy()
        pos = self.state.pos
        u = self.sequence(z)
        u_e = np.ascontiguousarray(u[:, 0])
        u_v = np.ascontiguousarray(vgt_closed_to_open_pct(u[:, 1]))
        xs = np.empty((self.seg_starts.size, NX))
        y = np.empty((self.h, NY))
        _series_segments(x, buf, pos, p.substeps, p.h, self.speed, self.fuel_mg, u_e, u_v, p.p,
                         p.transient, p.d_egr, p.d_vgt, self.seg_starts, self.seg_lengths, xs, y)
        self.n_sims += 1
        self.periods += self.h
        r = self._residuals(y[None], z[None])[0]
        out = (float(r @ r), r, xs, y)
        if len(self._cache) >= 4:
            self._cache.clear()
        self._cache[key] = out
        return out

    # -- linearisation ----------------------------------------------------------------------
    def jacobian(self, z: np.ndarray, xs: np.ndarray) -> np.ndarray:
        """Jacobian (2h + nv, nv) of the residuals at z, from the plant's one-period Jacobian
        at each linearisation point (states xs (n_seg, NX) there), frozen until the next."""
        p = self.plant
        l_e, l_v = self.n_lag
        ns = NX + l_e + l_v             # [plant states, EGR lags 1..l_e, VGT lags 1..l_v]
        u = self.sequence(z)
        n_seg = self.seg_starts.size
        u0 = u[self.seg_starts]
        past = np.concatenate([self.history[::-1], u])     # oldest first
        s0 = np.concatenate([xs, past[self.lag_rows[:, :l_e], 0],
                             past[self.lag_rows[:, :l_v], 1]], axis=1)
        dirs, dirs_u, floor = self.dirs, self.dirs_u, self.floor
        n_d = len(dirs) + len(dirs_u)
        m = n_d + 1
        step_s = REL_STEP * np.maximum(np.abs(s0), floor)                 # (n_seg, ns)
        step_u = REL_STEP * np.maximum(np.abs(u0), INPUT_SCALE_PCT)       # (n_seg, 2)
        S = np.repeat(s0[:, None, :], m, axis=1)                          # (n_seg, m, ns)
        U = np.repeat(u0[:, None, :], m, axis=1)
        steps = np.empty((n_seg, n_d))
        for j, i in enumerate(dirs):
            S[:, 1 + j, i] += step_s[:, i]
            steps[:, j] = step_s[:, i]
        for j, i in enumerate(dirs_u):
            U[:, 1 + len(dirs) + j, i] += step_u[:, i]
            steps[:, len(dirs) + j] = step_u[:, i]
        S = S.reshape(n_seg * m, ns)
        U = U.reshape(n_seg * m, 2)
        buf = np.empty((n_seg * m, 2, p.ring))
        for row, lags, cur in ((0, S[:, NX:NX + l_e], U[:, 0]),
                               (1, S[:, NX + l_e:], U[:, 1])):
            if lags.shape[1]:
                buf[:, row, self.slot] = lags[:, np.minimum(self.lag_of_slot, lags.shape[1]) - 1]
            else:     # no delay: the ring is only read after this period's write
                buf[:, row, :] = cur[:, None]
        buf[:, 1, :] = vgt_closed_to_open_pct(buf[:, 1, :])
        x = np.ascontiguousarray(S[:, :NX])
        n_eng = n_seg * m
        y = np.empty((n_eng, 1, NY))
        series_batch(x, buf, self.ring_pos, p.substeps, p.h,
                     np.repeat(self.speed[self.seg_starts], m)[:, None],
                     np.repeat(self.fuel_mg[self.seg_starts], m)[:, None],
                     np.ascontiguousarray(U[:, [0]]),
                     np.ascontiguousarray(vgt_closed_to_open_pct(U[:, [1]])), p.p, p.transient,
                     p.d_egr, p.d_vgt, y)
        self.n_lin += 1
        self.periods += n_eng
        x1 = x.reshape(n_seg, m, NX)
        yo = np.stack(p_im_bar_x_egr(y[:, 0]), axis=1)
        yo = yo.reshape(n_seg, m, 2)
        dx = (x1[:, 1:] - x1[:, :1]) / steps[:, :, None]                  # (n_seg, n_d, NX)
        F = np.zeros((n_seg, ns, ns))
        G = np.zeros((n_seg, ns, 2))
        F[:, :NX, dirs] = np.transpose(dx[:, :len(dirs)], (0, 2, 1))
        if dirs_u:
            G[:, :NX, dirs_u] = np.transpose(dx[:, len(dirs):], (0, 2, 1))
        i_e = NX + np.arange(l_e)
        i_v = NX + l_e + np.arange(l_v)
        for idx, col in ((i_e, 0), (i_v, 1)):     # the delay line shifts exactly
            if idx.size:
                G[:, idx[0], col] = 1.0
                F[:, idx[1:], idx[:-1]] = 1.0
        C = np.zeros((n_seg, 2, ns))    # the outputs are algebraic in the plant states
        C[:, :, :NX] = np.transpose((yo[:, 1:NX + 1] - yo[:, :1]) / step_s[:, :NX, None],
                                    (0, 2, 1))
        jy = _output_sensitivities(F, G, C, self.seg_starts, self.seg_lengths, self.blocks,
                                   self.nv, self.interpolate)
        return np.concatenate([jy[0] * self.w_p, jy[1] * self.w_x, self.move_jac], axis=0)


def solve_gauss_newton(problem: HorizonProblem, z0: np.ndarray, iterations: int,
                       radius_pct: float = RADIUS_PCT, rel_tol: float | None = None
                       ) -> tuple[np.ndarray, dict]:
    """Bounded Gauss-Newton from z0 (clipped to the bounds) in a box trust region of
    ``radius_pct`` [%] around the iterate: at most ``iterations`` linearisations, each QP's
    step tried on the nonlinear plant (the radius shrinks after a poor or failed trial, grows
    after a good one; up to MAX_TRIALS trials per linearisation). Returns (z, info): info J,
    J0 (at z0), iterations (linearisations), trials (simulated trial steps) and the final
    radius_pct (the next re-solve starts from it)."""
    rel_tol = REL_TOL if rel_tol is None else float(rel_tol)
    z = np.clip(np.asarray(z0, float), problem.lo, problem.hi)
    j, r, xs, _ = problem.evaluate(z)
    j0, done, trials, delta = j, 0, 0, float(radius_pct)
    converged = False
    while done < int(iterations) and not converged:
        jac = problem.jacobian(z, xs)
        H = jac.T @ jac
        g = jac.T @ r
        done += 1
        for _ in range(MAX_TRIALS):
            d = box_qp(H, g, np.maximum(problem.lo - z, -delta),
                       np.minimum(problem.hi - z, delta))
            predicted = -(g @ d + 0.5 * d @ H @ d)
            if not predicted > rel_tol * j:
                converged = True
                break
            zt = np.clip(z + d, problem.lo, problem.hi)
            jt, rt, xt, _ = problem.evaluate(zt)
            trials += 1
            rho = (j - jt) / predicted
            step = float(np.max(np.abs(d)))
            if rho < 0.25:
                delta = max(0.25 * step, RADIUS_MIN_PCT)
            elif rho > 0.75 and step > 0.99 * delta:
                delta = min(2.0 * delta, RADIUS_MAX_PCT)
            if jt < j:
                z, j, r, xs = zt, jt, rt, xt
                break
        else:
            break
    return z, {"J": j, "J0": j0, "iterations": done, "trials": trials, "radius_pct": delta}


def solve_least_squares(problem: HorizonProblem, z0: np.ndarray, max_nfev: int = 50,
                        fd_step_pct: float = 0.1) -> tuple[np.ndarray, dict]:
    """The reference: SciPy's bounded least_squares ("trf") with forward-difference Jacobians
    (``fd_step_pct`` of travel, away from an active bound), all perturbed vectors simulated as
    one batch. Returns (z, info) as :func:`solve_gauss_newton` (iterations = Jacobians)."""
    lo, hi = problem.lo, problem.hi
    z0 = np.clip(np.asarray(z0, float), lo, hi)
    nv = problem.nv

    def fun(z):
        return problem.residuals_batch(np.clip(z, lo, hi)[None])[0]

    def jac(z):
        z = np.clip(z, lo, hi)
        step = np.where(z + fd_step_pct <= hi, fd_step_pct, -fd_step_pct)
        zz = np.repeat(z[None], nv + 1, axis=0)
        zz[1 + np.arange(nv), np.arange(nv)] += step
        r = problem.residuals_batch(zz)
        return ((r[1:] - r[0]) / step[:, None]).T

    r0 = fun(z0)
    sol = least_squares(fun, z0, jac=jac, bounds=(lo, hi), method="trf", x_scale="jac",
                        max_nfev=int(max_nfev), ftol=1e-10, xtol=1e-10, gtol=1e-10)
    z = np.clip(sol.x, lo, hi)
    r = fun(z)
    if not r @ r <= r0 @ r0:
        z, r = z0, r0
    return z, {"J": float(r @ r), "J0": float(r0 @ r0), "iterations": int(sol.njev)}


# ---------------------------------------------------------------------------------------------
# The receding horizon over a cycle window
# ---------------------------------------------------------------------------------------------

def _samples(seconds: float, dt_s: float) -> int:
    return max(1, int(round(seconds / dt_s)))


def _block_means(u: np.ndarray, blocks: np.ndarray, nb: int) -> np.ndarray:
    """Mean of per-sample inputs u (h, 2) over each block: z (2 nb,)."""
    counts = np.bincount(blocks, minlength=nb)[:, None]
    sums = np.stack([np.bincount(blocks, weights=u[:, i], minlength=nb) for i in (0, 1)],
                    axis=1)
    return (sums / counts).reshape(-1)


def cycle_limit(params: EngineParams, traj: pd.DataFrame, spec: LimitSpec,
                settings: CycleLimitSettings, dt_s: float, substeps: int, u_min, u_max, *,
                solver: str = "gauss_newton", max_nfev: int = 50, lin_every: int = 0,
                progress: Callable[[int, int], None] | None = None,
                on_solve: Callable[[HorizonProblem, np.ndarray], None] | None = None
                ) -> tuple[pd.DataFrame, dict]:
    """The limit ``spec`` over the cycle window ``traj`` (t_s, speed_rpm, fuel_mm3,
    p_im_trg_bar, x_egr_trg, u_egr_ff_pct, u_vgt_ff_pct), from the equilibrium of the first
    sample with its feed-forward (as the closed loop starts). ``solver``: "gauss_newton" (the
    method of the module docstring) or "least_squares" (the finite-difference reference, at
    most ``max_nfev`` residual evaluations per re-solve); ``lin_every`` > 0 adds a
    linearisation point every lin_every samples (a finer setting); ``on_solve(problem, z0)``
    sees each re-solve's problem (on its own copy of the plant state) and start before the
    solve (benchmarks).

    Returns (df, info): df one row per sample with SERIES_COLUMNS (the closed loop's columns;
    iterations: the linearisations (least_squares: Jacobians) of the re-solve that set the
    sample's input, both solves' where the feed-forward start was solved too, 0 between
    re-solves); info objective_s (J of the applied trajectory over the window: its errors and
    the applied moves), n_solves, iterations_mean, the mean J before and after the re-solves
    (J0_mean, J_mean), periods (engine-periods simulated by the optimiser), ff_starts (re-solves
    where the feed-forward was solved from too, its J below the shifted plan's optimum) and
    cpu_s (process time).
    """
    t_cpu = time.process_time()
    settings.check_period(dt_s)
    for col in ("t_s", "speed_rpm", "fuel_mm3", "p_im_trg_bar", "x_egr_trg", "u_egr_ff_pct",
                "u_vgt_ff_pct"):
        if col not in traj.columns:
            raise InputError("cycle trajectory", col, "column present", "missing")
    if solver not in ("gauss_newton", "least_squares"):
        raise InputError("cycle limits", "solver", "gauss_newton or least_squares", solver)
    lo = np.asarray(u_min, float).reshape(2)
    hi = np.asarray(u_max, float).reshape(2)
    if not np.all(hi > lo):
        raise InputError("cycle limits", "u_min/u_max", "u_max > u_min per input",
                         (list(lo), list(hi)))
    speed = traj["speed_rpm"].to_numpy(float)
    fuel = traj["fuel_mm3"].to_numpy(float)
    ref = traj[["p_im_trg_bar", "x_egr_trg"]].to_numpy(float)
    ff = np.clip(traj[["u_egr_ff_pct", "u_vgt_ff_pct"]].to_numpy(float), lo, hi)
    n = speed.size
    h = _samples(spec.horizon_s, dt_s)
    n_prev = _samples(spec.preview_s, dt_s) if spec.preview_s > 0 else 0
    r_s = _samples(settings.resolve_s, dt_s)
    s = settings
    blocks = block_layout(h, dt_s, s.block_s, s.fine_s, s.growth, s.max_block_s)
    nb = int(blocks[-1]) + 1
    scale = np.array([spec.p_im_scale_bar, spec.x_egr_scale_bar])

    if getattr(params, "black_box", False):
        from airpath.engines import BLACK_BOX_SKIPS

        raise InputError("config: plant", "kind", "the built-in engine for cycle_limits: "
                         + BLACK_BOX_SKIPS["cycle_limits"], "fmu")
    plant = Plant(params, transient=True, dt_s=dt_s, substeps=substeps)
    state = plant.new_state(equilibrium(params, speed[0], fuel[0], ff[0, 0], ff[0, 1]).x)
    n_hist = max(max(input_lags(plant)), 1)
    history = np.repeat(ff[:1], n_hist, axis=0)     # most recent first
    y_rec = np.empty((n, 3))
    u_rec = np.empty((n, 2))
    it_rec = np.zeros(n, dtype=np.int64)
    u_plan = None
    n_solves, it_sum, j_sum, j0_sum, periods, ff_starts, second_solves = 0, 0, 0.0, 0.0, 0, 0, 0
    every = max(1, (n // r_s) // 20)
    trust = [RADIUS_PCT]

    def solve(prob: HorizonProblem, z0: np.ndarray) -> tuple[np.ndarray, dict]:
        if solver == "least_squares":
            return solve_least_squares(prob, z0, max_nfev)
        z, info = solve_gauss_newton(prob, z0, spec.iterations, trust[0])
        trust[0] = max(info["radius_pct"], RADIUS_PCT)
        return z, info

    k = 0
    while k < n:
        if n_prev:   # known ahead up to the preview (and the window's end), then held
            idx = k + np.minimum(np.arange(h), n_prev - 1)
            idx = np.minimum(idx, n - 1)
        else:
            idx = np.full(h, k)
        prob = HorizonProblem(plant, state.copy(), speed[idx], fuel[idx], ref[idx], history,
                              blocks, scale, s.move_weight, lo, hi, lin_every)
        # Two starts: the previous plan shifted and the feed-forward over the horizon. The
        # lower one is solved from; the other as well where it is below that optimum (a plan
        # can sit where an input has no effect, e.g. the EGR valve above ~80 % open where its
        # area is flat: a stationary point that local steps never leave).
        starts = [np.clip(_block_means(ff[idx], blocks, nb), prob.lo, prob.hi)]
        if u_plan is not None:
            starts.insert(0, np.clip(_block_means(np.concatenate(
                [u_plan[r_s:], np.repeat(u_plan[-1:], r_s, axis=0)]), blocks, nb),
                prob.lo, prob.hi))
            if prob.evaluate(starts[1])[0] < prob.evaluate(starts[0])[0]:
                starts.reverse()
                ff_starts += 1
        if on_solve is not None:
            on_solve(prob, starts[0].copy())
        z, info = solve(prob, starts[0])
        n_lin = info["iterations"]
        if len(starts) > 1 and prob.evaluate(starts[1])[0] < info["J"]:
            z2, info2 = solve(prob, starts[1])
            n_lin += info2["iterations"]
            second_solves += 1
            if info2["J"] < info["J"]:
                z, info = z2, {**info2, "J0": info["J0"]}
        u_plan = prob.sequence(z)
        c = min(r_s, n - k)
        y = plant.simulate(state, speed[k:k + c], fuel[k:k + c], u_plan[:c, 0], u_plan[:c, 1])[0]
        p_im, x_egr = p_im_bar_x_egr(y)
        y_rec[k:k + c] = np.c_[p_im, x_egr, y[:, OUT["lambda"]]]
        u_rec[k:k + c] = u_plan[:c]
        it_rec[k] = n_lin
        history = np.concatenate([u_plan[:c][::-1], history])[:n_hist]
        n_solves += 1
        it_sum += n_lin
        j_sum += info["J"]
        j0_sum += info["J0"]
        periods += prob.periods
        k += c
        if progress is not None and (n_solves % every == 0 or k >= n):
            progress(k, n)
    df = pd.DataFrame({
        "t_s": traj["t_s"].to_numpy(float), "speed_rpm": speed, "fuel_mm3": fuel,
        "p_im_trg_bar": ref[:, 0], "x_egr_trg": ref[:, 1],
        "p_im_bar": y_rec[:, 0], "x_egr": y_rec[:, 1],
        "u_egr_pct": u_rec[:, 0], "u_vgt_pct": u_rec[:, 1],
        "u_egr_ff_pct": ff[:, 0], "u_vgt_ff_pct": ff[:, 1], "lambda": y_rec[:, 2],
        "iterations": it_rec,
    })
    info = {"objective_s": applied_objective(df, spec, s.move_weight, dt_s, ff[0]),
            "n_solves": n_solves, "iterations_mean": it_sum / max(n_solves, 1),
            "J_mean": j_sum / max(n_solves, 1), "J0_mean": j0_sum / max(n_solves, 1),
            "periods": periods, "ff_starts": ff_starts, "second_solves": second_solves,
            "cpu_s": time.process_time() - t_cpu}
    return df, info


def applied_objective(df: pd.DataFrame, spec: LimitSpec, move_weight: float, dt_s: float,
                      u_start) -> float:
    """J [s] of an applied trajectory: sum_k dt ((e_p / p_im_scale)^2 + (e_x / x_egr_scale_bar)^2)
    + move_weight sum_k |u_k - u_k-1|^2 / (100 %)^2 (from u_start before the first sample)."""
    e_p = (df["p_im_bar"] - df["p_im_trg_bar"]).to_numpy(float) / spec.p_im_scale_bar
    e_x = (df["x_egr"] - df["x_egr_trg"]).to_numpy(float) / spec.x_egr_scale_bar
    u = df[["u_egr_pct", "u_vgt_pct"]].to_numpy(float)
    du = np.diff(np.vstack([np.asarray(u_start, float).reshape(1, 2), u]), axis=0) / 100.0
    return float(dt_s * np.sum(e_p ** 2 + e_x ** 2) + move_weight * np.sum(du ** 2))


def limit_row(cycle: str, spec: LimitSpec, settings: CycleLimitSettings, df: pd.DataFrame,
              info: dict) -> dict:
    """The table row (TABLE_COLUMNS) of one limit's run: the closed-loop table's tracking errors
    and actuator travel (airpath.metrics), J, the settings and the CPU time."""
    s = settings
    return {"cycle": cycle, "limit": spec.name, **tracking_errors(df), **actuator_travel(df),
            "objective_s": info["objective_s"], "horizon_s": spec.horizon_s,
            "block_s": s.block_s, "fine_s": s.fine_s, "growth": s.growth,
            "max_block_s": s.max_block_s, "resolve_s": s.resolve_s,
            "move_weight": s.move_weight, "p_im_scale_bar": spec.p_im_scale_bar,
            "x_egr_scale": spec.x_egr_scale, "preview_s": spec.preview_s,
            "iterations": spec.iterations, "n_solves": info["n_solves"],
            "iterations_mean": info["iterations_mean"], "ff_starts": info["ff_starts"],
            "run_time_cpu_s": info["cpu_s"]}


def cycle_limits_table(rows: list[dict]) -> pd.DataFrame:
    """The table of rows (limit_row), ordered by cycle and study.CYCLE_LIMITS."""
    t = pd.DataFrame(rows, columns=list(TABLE_COLUMNS))
    order = {name: i for i, name in enumerate(CYCLE_LIMITS)}
    return (t.assign(_o=t["limit"].map(order)).sort_values(["cycle", "_o"])
            .drop(columns="_o").reset_index(drop=True))
