"""Dynamic feed-forward: the LPV model run alongside the engine in a model loop.

The study's feed-forward is the static look-up table u_ff(rho). Here a copy of the LPV model
(the study's deviation form, eq. 3, with the structure's delays)

    x_{k+1} - x_ss(rho_k) = sum_a A_a (x_{k+1-a} - x_ss) + sum_(q,l) b_ql (u_{q,k-l} - u_ss,q)

is driven by its own gain-scheduled LQR, v_k = u_k - u_ss(rho_k) = -K(rho_k) xi_k, on the
deviation state xi = [x_k - x_ss, ..., x_{k-na+1} - x_ss, u_{q,k-1..k-L_q} - u_ss,q], clipped
to the input bounds. When the operating point or the targets move, x_ss jumps and the loop
uses the actuators' full authority to bring its model back to the target; at rest v = 0, so
the dynamic feed-forward u_ff + v equals the static one. The loop never sees the engine (open
loop, so it cannot destabilise the feedback). The feedback MPC then builds on u_ff + v and
tracks the model loop's response for the outputs in ``reference`` (the rest track the target):
it corrects what the model did not predict instead of redoing the transient.
K(rho) is the DARE gain of each grid node (the compiled doubling of ``dare.py``), bilinear
between nodes, computed once per model and weights (``gain_table``).
docs/mpc-dynamic-feedforward.md has the experiments behind the defaults.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from airpath import kernel_cache  # noqa: F401  (before the first njit: docs/numba-cache-key.md)
from airpath.errors import InputError, nested_section
from airpath.mpc.dare import dare_sda
from airpath.mpc.kernels import interp_model
from airpath.mpc.layout import RateLayout

KINDS = ("static", "model")
OUTPUT_NAMES = ("p_im", "x_egr")
SOURCE = "config mpc.feedforward"
# Scales of the DARE (p_im [bar], x_egr [-], inputs [%]): the weights span 1e-2 .. 1e4, and
# the unscaled problem is too ill-conditioned for the QZ solver.
_STATE_SCALE = (0.1, 0.01)
_INPUT_SCALE = 10.0


@dataclass(frozen=True)
class FeedforwardConfig:
    """kind: "static" (the study's look-up table) or "model" (the model loop); the model loop's
    LQR weights q_p_im [1/bar^2], q_x_egr [1/(-)^2] on x - x_ss and r_egr, r_vgt [1/%^2] on
    u - u_ss; reference: the outputs whose feedback reference is the model loop's response."""

    kind: str = "static"
    q_p_im: float = 10000.0
    q_x_egr: float = 1000.0
    r_egr: float = 1.0
    r_vgt: float = 0.01
    reference: tuple[str, ...] = ()

    def __post_init__(self):
        if self.kind not in KINDS:
            raise InputError(SOURCE, "kind", f"one of {KINDS}", self.kind)
        for name in ("q_p_im", "q_x_egr", "r_egr", "r_vgt"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise InputError(SOURCE, name, "a finite number", v)
            if not (v > 0 if name.startswith("r_") else v >= 0):
                raise InputError(SOURCE, name, "> 0" if name.startswith("r_") else ">= 0", v)
            object.__setattr__(self, name, float(v))
        ref = tuple(self.reference)
        if any(o not in OUTPUT_NAMES for o in ref) or len(set(ref)) != len(ref):
            raise InputError(SOURCE, "reference", f"distinct names of {OUTPUT_NAMES}",
                             self.reference)
        object.__setattr__(self, "reference", ref)

    @classmethod
    def from_config(cls, d, source: str = SOURCE) -> FeedforwardConfig:
        return nested_section(cls, d, source, "config mpc", "feedforward")


def deviation_model(layout: RateLayout, theta, maps=None) -> tuple[np.ndarray, np.ndarray]:
    """(A (n, n), B (n, 2)) of the deviation state xi (no fuel, no tracking error): the
    leading block of the rate-based augmented model, whose algebra is the same. maps: the
    layout's ``xi_maps()`` (built here when None)."""
    (ac, ap, apar, acoef), (bc, bp, bpar, bcoef) = maps or layout.xi_maps()
    th = np.asarray(theta, float)
    A = ac.copy()
    np.add.at(A, ap, acoef * th[apar])
    B = bc.copy()
    np.add.at(B, bp, bcoef * th[bpar])
    n, m = layout.n_xi, layout.i_df
    return A.reshape(n, n)[:m, :m], B.reshape(n, 2)[:m]


def gain_table(lpv, cfg: FeedforwardConfig) -> tuple[np.ndarray, int]:
    """K of every grid node (n_speed, n_fuel, 2 n) in row-major order, and the number of nodes
    whose DARE failed (their gain is 0: the static feed-forward there)."""
    layout = RateLayout.build(lpv.structure, use_fuel=False)
    theta = layout.table(lpv)
    ns, nf = theta.shape[:2]
    n = layout.i_df
    sc = np.r_[np.tile(_STATE_SCALE, layout.na), np.full(n - 2 * layout.na, _INPUT_SCALE)]
    T, Ti = np.diag(sc), np.diag(1.0 / sc)
    su = np.eye(2) * _INPUT_SCALE
    Q = np.zeros((n, n))
    Q[0, 0] = cfg.q_p_im * _STATE_SCALE[0] ** 2
    Q[1, 1] = cfg.q_x_egr * _STATE_SCALE[1] ** 2
    R = np.diag([cfg.r_egr, cfg.r_vgt]) * _INPUT_SCALE ** 2
    out = np.zeros((ns, nf, 2 * n))
    maps = layout.xi_maps()
    failed = 0
    for i in range(ns):
        for j in range(nf):
            A, B = deviation_model(layout, theta[i, j], maps)
            As, Bs = Ti @ A @ T, Ti @ B @ su
            P, it = dare_sda(np.ascontiguousarray(As), np.ascontiguousarray(Bs), Q, R)
            K = np.full((2, n), np.nan)
            if it >= 0:
                K = su @ np.linalg.solve(R + Bs.T @ P @ Bs, Bs.T @ P @ As) @ Ti
            if not np.isfinite(K).all():
                failed += 1
                K = np.zeros((2, n))
            out[i, j] = K.ravel()
    return out, failed


@njit(cache=True)
def model_loop_step(stack, sgrid, fgrid, speed, fuel, n_theta, na, reg_q, reg_l, i_du0, i_du1,
                    L0, L1, n, xh, uh, lo, hi, coef, xi, dev_out, v_out, r_trg, u_ff, ref_mask,
                    r_out, u_out):
    """One step of the model loop, in place.

    stack (n_speed, n_fuel, n_theta + 4 + 2 n) = [theta, x_ss (2), u_ss (2), K (2 n)];
    xh (na, 2) the model's x_k, x_{k-1}, ...; uh (L+1, 2) its u_{k-1}, u_{k-2}, ...; lo, hi
    (2,) input bounds [%]; coef (n_theta + 4 + 2 n,) and xi (n,) scratch; r_trg, u_ff (2,) the
    target and the static feed-forward; ref_mask (2,) 1.0 where the feedback's reference is
    the loop's response. Writes dev_out = x_k - x_ss, v_out = u_k - u_ss (after the clip),
    r_out = r_trg + ref_mask dev_out and u_out = clip(u_ff + v_out) (2,), then advances xh and uh.
    """
    interp_model(stack, sgrid, fgrid, speed, fuel, coef)
    o = n_theta
    xs0, xs1, us0, us1 = coef[o], coef[o + 1], coef[o + 2], coef[o + 3]
    for s in range(n):
        xi[s] = 0.0
    for a in range(na):
        xi[2 * a] = xh[a, 0] - xs0
        xi[2 * a + 1] = xh[a, 1] - xs1
    for t in range(L0):
        xi[i_du0 + t] = uh[t, 0] - us0
    for t in range(L1):
        xi[i_du1 + t] = uh[t, 1] - us1
    ok = o + 4
    v0 = 0.0
    v1 = 0.0
    for s in range(n):
        v0 -= coef[ok + s] * xi[s]
        v1 -= coef[ok + n + s] * xi[s]
    u0 = min(max(us0 + v0, lo[0]), hi[0])
    u1 = min(max(us1 + v1, lo[1]), hi[1])
    dev_out[0] = xi[0]
    dev_out[1] = xi[1]
    v_out[0] = u0 - us0
    v_out[1] = u1 - us1
    # x_{k+1} - x_ss = sum_a A_a (x_{k-a} - x_ss) + sum_r b_r (u_{q, k-l} - u_ss,q)
    p = reg_q.shape[0]
    nxt0 = xs0
    nxt1 = xs1
    for a in range(na):
        for c in range(2):
            d = xi[2 * a + c]
            nxt0 += coef[4 * a + c] * d
            nxt1 += coef[4 * a + 2 + c] * d
    for r in range(p):
        q = reg_q[r]
        lag = reg_l[r]
        if lag == 0:
            du = (u0 - us0) if q == 0 else (u1 - us1)
        else:
            du = uh[lag - 1, q] - (us0 if q == 0 else us1)
        nxt0 += coef[4 * na + r] * du
        nxt1 += coef[4 * na + p + r] * du
    for a in range(na - 1, 0, -1):
        xh[a, 0] = xh[a - 1, 0]
        xh[a, 1] = xh[a - 1, 1]
    xh[0, 0] = nxt0
    xh[0, 1] = nxt1
    for t in range(uh.shape[0] - 1, 0, -1):
        uh[t, 0] = uh[t - 1, 0]
        uh[t, 1] = uh[t - 1, 1]
    uh[0, 0] = u0
    uh[0, 1] = u1
    for i in range(2):
        r_out[i] = r_trg[i] + ref_mask[i] * dev_out[i]
        u_out[i] = min(max(u_ff[i] + v_out[i], lo[i]), hi[i])


class ModelFeedforward:
    """The model loop of one LPV model (2 or 3 inputs; fuel is the scheduling variable, its
    deviation is 0 as in the study's form). Call reset() before the first step.

    step(r_k, u_ff_k, speed_rpm, fuel_mm3) -> (r_fb (2,), u_ffd (2,)): the feedback's
    reference (the model loop's response x_k - x_ss + r_k for the outputs of cfg.reference,
    the target otherwise) and the dynamic feed-forward u_ff_k + v_k, clipped to the bounds [%].
    """

    def __init__(self, lpv, cfg: FeedforwardConfig, u_min=(0.0, 0.0), u_max=(100.0, 100.0),
                 gains: np.ndarray | None = None):
        self.cfg = cfg
        self.layout = lay = RateLayout.build(lpv.structure, use_fuel=False)
        theta = lay.table(lpv)
        if gains is None:
            gains, self.failed_nodes = gain_table(lpv, cfg)
        else:
            self.failed_nodes = 0
        self._stack = np.ascontiguousarray(np.concatenate(
            [theta, lpv.x_ss, lpv.u_ss[..., :2], gains], axis=2))
        self._sgrid = np.ascontiguousarray(lpv.speed_grid_rpm, dtype=float)
        self._fgrid = np.ascontiguousarray(lpv.fuel_grid_mm3, dtype=float)
        self._n = lay.i_df
        self._reg_q = np.array([q for q, _ in lay.regressors], dtype=np.int64)
        self._reg_l = np.array([lag for _, lag in lay.regressors], dtype=np.int64)
        self._lo = np.asarray(u_min, float).copy()
        self._hi = np.asarray(u_max, float).copy()
        self._ref = np.array([float(o in cfg.reference) for o in OUTPUT_NAMES])
        self._coef = np.empty(self._stack.shape[2])
        self._xi = np.empty(self._n)
        self._dev = np.zeros(2)
        self._v = np.zeros(2)
        self._r_out = np.zeros(2)
        self._u_out = np.zeros(2)
        self._args = (lay.n_theta, lay.na, self._reg_q, self._reg_l, lay.i_du[0], lay.i_du[1],
                      lay.L[0], lay.L[1], self._n)
        self._xh = np.zeros((lay.na, 2))
        self._uh = np.zeros((max(lay.L) + 1, 2))

    def reset(self, x0, u0) -> None:
        """Start at rest: the model's past states x0 (2,) [bar, -], past inputs u0 (2,) [%]."""
        self._xh[:] = np.asarray(x0, float)[:2]
        self._uh[:] = np.asarray(u0, float)[:2]

    def step(self, r_k, u_ff_k, speed_rpm: float, fuel_mm3: float):
        model_loop_step(self._stack, self._sgrid, self._fgrid, float(speed_rpm), float(fuel_mm3),
                        *self._args, self._xh, self._uh, self._lo, self._hi, self._coef,
                        self._xi, self._dev, self._v, np.asarray(r_k, float),
                        np.asarray(u_ff_k, float), self._ref, self._r_out, self._u_out)
        return self._r_out.copy(), self._u_out.copy()

    @property
    def deviation(self) -> tuple[np.ndarray, np.ndarray]:
        """(x_k - x_ss (2,), u_k - u_ss (2,)) of the last step."""
        return self._dev.copy(), self._v.copy()
