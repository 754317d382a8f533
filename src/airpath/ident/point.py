"""Identification of the local model at one grid point, and its per-point table row.

    dx_{k+1} = sum_a A_a dx_{k+1-a} + B U_k,  dx = x - x_ss, U_k the structure's lagged du

(``airpath.structure``; first order: x_{k+1} - x_ss = A (x_k - x_ss) + B (u_k - u_ss)).
x = (p_im [bar], x_egr [-]); u = (EGR [% open], VGT [% closed]) for Models A/B, plus fuel
[mm^3/stroke] for Model C. Steps: excitation check -> ARX least squares (sysidentpy FROLS,
cross-checked against numpy.linalg.lstsq) -> stability check -> ridge toward a prior (the
neighbouring points' estimate), its weight chosen on the validation split -> optional free-run
refinement (config ``refine``: "off" | "on" | "auto") -> one-step, free-run and 50-step-ahead
errors on both splits.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field, fields

import numpy as np

from airpath.errors import InputError
from airpath.ident.arx import (
    IdentificationError,
    check_excitation,
    fit_arx_lstsq,
    fit_arx_ridge,
    fit_arx_sysidentpy,
    regressor_scales,
)
from airpath.ident.metrics import H_STEPS, point_errors
from airpath.ident.refine import refine_free_run, state_scales
from airpath.lpv import STATE_NAMES, LocalModel, coefficient_columns, steady_state_columns
from airpath.structure import STRUCTURE_NAMES, ModelStructure, spectral_radius_lags

REFINE_MODES = ("off", "on", "auto")
SCORES = {"h50": (f"h{H_STEPS}",), "freerun": ("freerun",),
          "freerun_h50": ("freerun", f"h{H_STEPS}")}
ARX_BACKENDS = ("sysidentpy", "lstsq")


@dataclass(frozen=True)
class IdentConfig:
    """Options of ``identify_point``.

    refine: "off" keeps the ARX estimate; "on" keeps the refined one (if stable); "auto"
        (default) keeps the refined one only if it lowers the validation free-run score.
    arx_backend: "sysidentpy" (FROLS, cross-checked against lstsq) or "lstsq" (numpy only).
    crosscheck_tol: max |theta_sysidentpy - theta_lstsq| allowed, relative to 1 + max|theta|.
    max_nfev: cap on free-run evaluations in the refinement.
    cond_max: largest condition number of the column-normalised regressors accepted.
    max_spectral_radius: A must have spectral radius strictly below this (1 = stable).
    min_samples: shortest accepted split.
    structure: the structure of record ("delayed" or the study's "first_order"); both are
        identified, this one is what Table I leads with and the figures show.
    max_delay_samples, max_taps, max_state_lags: the search space of the delayed structure
        (per input a delay 0..max_delay_samples and 1..max_taps taps; 1..max_state_lags).
    ridge_lambdas: candidate ridge weights (relative, see ``arx.fit_arx_ridge``); 0 first.
    ridge_margin: the strongest ridge weight whose validation score is within this fraction
        of the best candidate's is kept (a well-excited point, where any pull costs more,
        keeps its least-squares estimate).
    score: what the ridge weight and the refinement are chosen on, on the validation split:
        "h50" (the 50-step-ahead error, what the MPC predicts with; default), "freerun" (the
        free-run error, what the study's Parameter Estimation fit minimises) or
        "freerun_h50" (both).
    ridge_scales: the deviations the model is used at, per state and input: p_im [bar],
        x_egr [-], EGR [%], VGT [%], fuel [mm^3] (``arx.fit_arx_ridge``).
    """

    refine: str = "auto"
    arx_backend: str = "sysidentpy"
    crosscheck_tol: float = 1e-6
    max_nfev: int = 100
    cond_max: float = 1e8
    max_spectral_radius: float = 1.0
    min_samples: int = 50
    structure: str = "delayed"
    max_delay_samples: int = 5
    max_taps: int = 2
    max_state_lags: int = 2
    ridge_lambdas: tuple = (0.0, 1e-3, 1e-2, 1e-1, 1.0)
    ridge_margin: float = 0.01
    ridge_scales: tuple = (0.1, 0.05, 5.0, 5.0, 5.0)
    score: str = "h50"

    def __post_init__(self):
        src = "ident config"
        if self.refine not in REFINE_MODES:
            raise InputError(src, "refine", f"one of {REFINE_MODES}", self.refine)
        if self.arx_backend not in ARX_BACKENDS:
            raise InputError(src, "arx_backend", f"one of {ARX_BACKENDS}", self.arx_backend)
        for name in ("crosscheck_tol", "cond_max", "max_spectral_radius"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not v > 0:
                raise InputError(src, name, "a positive number", v)
        if self.max_spectral_radius > 1:
            raise InputError(
                src,
                "max_spectral_radius",
                "<= 1 (identified A must be stable)",
                self.max_spectral_radius,
            )
        for name in ("max_nfev", "min_samples", "max_taps", "max_state_lags"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InputError(src, name, "a positive integer", v)
        if self.structure not in STRUCTURE_NAMES:
            raise InputError(src, "structure", f"one of {STRUCTURE_NAMES}", self.structure)
        v = self.max_delay_samples
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise InputError(src, "max_delay_samples", "an integer >= 0", v)
        lams = tuple(self.ridge_lambdas)
        if not lams or lams[0] != 0 or any(not (x >= 0 and np.isfinite(x)) for x in lams):
            raise InputError(src, "ridge_lambdas", "finite values >= 0, starting with 0", lams)
        object.__setattr__(self, "ridge_lambdas", tuple(float(x) for x in lams))
        if not 0 <= self.ridge_margin < 1:
            raise InputError(src, "ridge_margin", "a fraction in [0, 1)", self.ridge_margin)
        if self.score not in SCORES:
            raise InputError(src, "score", f"one of {tuple(SCORES)}", self.score)
        sc = tuple(self.ridge_scales)
        if len(sc) != 5 or any(not (x > 0 and np.isfinite(x)) for x in sc):
            raise InputError(src, "ridge_scales", "5 positive numbers (p_im, x_egr, EGR, VGT, "
                             "fuel)", sc)
        object.__setattr__(self, "ridge_scales", tuple(float(x) for x in sc))

    @classmethod
    def from_config(cls, cfg: Mapping | None, source: str = "ident config") -> IdentConfig:
        """Build from a config mapping (e.g. the ``ident`` block of the study YAML)."""
        cfg = dict(cfg or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(cfg) - known)
        if unknown:
            raise InputError(source, unknown[0], f"one of {sorted(known)}", "unknown key")
        return cls(**cfg)


@dataclass(frozen=True)
class PointResult:
    """Identified local model at one grid point plus diagnostics.

    A_lags (na, 2, 2), B (2, p) on the structure's regressors (first order: B (2, m)),
    x_ss (2,), u_ss (m,). estimator: "arx" or "refined" (the one in A_lags, B). refinement:
    "off", "kept", "not_improved" (auto: validation score not lower), "unstable" (refined
    model had spectral radius >= max_spectral_radius, ARX kept). ridge_lambda: the ridge
    weight kept (0: plain least squares). score_*: validation free-run score sum_i MAE_i /
    scale_i (scale_i = std of the training deviation of state i) of plain least squares, the
    ARX after the ridge, and the refined estimate (NaN if not computed). errors: ``point_errors``
    keys, validation unprefixed, training prefixed ``train_``.
    """

    speed_rpm: float
    fuel_mm3: float
    structure: ModelStructure
    A_lags: np.ndarray
    B: np.ndarray
    x_ss: np.ndarray
    u_ss: np.ndarray
    estimator: str
    refinement: str
    spectral_radius: float
    A_lags_arx: np.ndarray
    B_arx: np.ndarray
    spectral_radius_arx: float
    ridge_lambda: float
    score_lstsq: float
    score_arx: float
    score_refined: float
    refine_nfev: int
    crosscheck_max_abs_diff: float
    regressor_condition: float
    n_train: int
    n_val: int
    fit_time_s: float
    errors: dict = field(default_factory=dict)

    @property
    def A(self) -> np.ndarray:
        """A_1 (2, 2), the lag-one matrix (the whole A of a first-order model)."""
        return self.A_lags[0]

    @property
    def A_arx(self) -> np.ndarray:
        """Lag-one matrix (2, 2) of the ARX estimate."""
        return self.A_lags_arx[0]

    @property
    def n_inputs(self) -> int:
        return self.u_ss.size

    def local_model(self) -> LocalModel:
        return LocalModel(A=self.A, B=self.B, x_ss=self.x_ss, u_ss=self.u_ss,
                          A_lags=self.A_lags, structure=self.structure)

    def row(self) -> dict:
        """One table row; keys in the order of ``point_row_columns(n_inputs, structure)``."""
        m, st = self.n_inputs, self.structure
        values = {"speed_rpm": float(self.speed_rpm), "fuel_mm3": float(self.fuel_mm3),
                  "structure": st.name, "structure_spec": st.spec}
        values.update(
            zip(
                coefficient_columns(m, st),
                np.concatenate([self.A_lags.ravel(), self.B.ravel()]).tolist(),
                strict=True,
            )
        )
        values.update(
            zip(
                steady_state_columns(m),
                np.concatenate([self.x_ss, self.u_ss]).tolist(),
                strict=True,
            )
        )
        values.update(self.errors)
        values.update(
            {
                "spectral_radius": self.spectral_radius,
                "spectral_radius_arx": self.spectral_radius_arx,
                "estimator": self.estimator,
                "refinement": self.refinement,
                "ridge_lambda": self.ridge_lambda,
                "score_lstsq": self.score_lstsq,
                "freerun_score_arx": self.score_arx,
                "freerun_score_refined": self.score_refined,
                "refine_nfev": self.refine_nfev,
                "arx_crosscheck_max_abs_diff": self.crosscheck_max_abs_diff,
                "regressor_condition": self.regressor_condition,
                "n_train": self.n_train,
                "n_val": self.n_val,
                "fit_time_s": self.fit_time_s,
            }
        )
        return {c: values[c] for c in point_row_columns(m, st)}


def error_columns(prefix: str = "") -> list[str]:
    kinds = ("onestep", "freerun", f"h{H_STEPS}")
    return [f"{prefix}{kind}_mae_{s}" for kind in kinds for s in STATE_NAMES]


def point_row_columns(n_inputs: int, structure: ModelStructure | None = None) -> list[str]:
    """Columns of the per-point table, in order.

    speed_rpm, fuel_mm3, structure ("first_order" | "delayed"), structure_spec (e.g.
    'na2_egrd3t2_vgtd2t2'), the coefficients (``lpv.coefficient_columns``), x_ss_*/u_ss_*,
    validation errors (onestep_mae_p_im_bar, onestep_mae_x_egr, freerun_mae_..., h50_mae_...),
    the same on the training split prefixed ``train_``, then spectral_radius (of the companion
    matrix), spectral_radius_arx, estimator ("arx" | "refined"), refinement, ridge_lambda,
    score_lstsq (validation score of plain least squares), freerun_score_arx (after the
    ridge), freerun_score_refined, refine_nfev, arx_crosscheck_max_abs_diff,
    regressor_condition (of the column-normalised regressors), n_train, n_val, fit_time_s [s].
    """
    return (
        ["speed_rpm", "fuel_mm3", "structure", "structure_spec"]
        + coefficient_columns(n_inputs, structure)
        + steady_state_columns(n_inputs)
        + error_columns()
        + error_columns("train_")
        + [
            "spectral_radius",
            "spectral_radius_arx",
            "estimator",
            "refinement",
            "ridge_lambda",
            "score_lstsq",
            "freerun_score_arx",
            "freerun_score_refined",
            "refine_nfev",
            "arx_crosscheck_max_abs_diff",
            "regressor_condition",
            "n_train",
            "n_val",
            "fit_time_s",
        ]
    )


def spectral_radius(A) -> float:
    """Spectral radius of A (2, 2), or of the companion matrix of A_lags (na, 2, 2)."""
    A = np.asarray(A, dtype=float)
    return spectral_radius_lags(A if A.ndim == 3 else A[None])


def _split(x, u, m: int, src: str, name: str, min_samples: int):
    x = np.ascontiguousarray(x, dtype=float)
    u = np.ascontiguousarray(u, dtype=float)
    if x.ndim != 2 or x.shape[1] != 2:
        raise InputError(src, f"x_{name}", "shape (n, 2): p_im [bar], x_egr [-]", x.shape)
    if u.ndim != 2 or u.shape != (x.shape[0], m):
        raise InputError(src, f"u_{name}", f"shape ({x.shape[0]}, {m}) like x and u_ss", u.shape)
    if x.shape[0] < min_samples:
        raise InputError(src, f"x_{name}", f">= {min_samples} samples", x.shape[0])
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(u))):
        raise InputError(src, name, "finite x and u", "NaN/inf")
    return x, u


def validation_score(errors: dict, scale: np.ndarray, kinds=("freerun",)) -> float:
    """sum over kinds and states of MAE_i / scale_i (default: the free-run error, what the
    study's Parameter Estimation fit minimises)."""
    return float(sum(errors[f"{kind}_mae_{s}"] / sc for kind in kinds
                     for s, sc in zip(STATE_NAMES, scale, strict=True)))


def _theta_rows(A_lags, B) -> np.ndarray:
    """(A_lags, B) -> rows per state [A_1[i], ..., A_na[i], B[i]] (nx, 2 na + p)."""
    return np.hstack(list(np.asarray(A_lags)) + [np.asarray(B)])


def identify_point(
    x_train,
    u_train,
    x_val,
    u_val,
    x_ss,
    u_ss,
    *,
    speed_rpm: float,
    fuel_mm3: float,
    config: IdentConfig | None = None,
    label: str = "",
    structure: ModelStructure | None = None,
    prior: np.ndarray | None = None,
) -> PointResult:
    """Identify the local model at one grid point from a training and a validation split.

    x_* (n, 2) measured [p_im bar, x_egr -], u_* (n, m) applied inputs in the model's units,
    x_ss (2,), u_ss (m,) the steady state the experiment started from, speed_rpm, fuel_mm3 the
    grid point (for the row and error messages), label e.g. the model name ("B"); structure
    (default the first-order model); prior (2, 2 na + p) coefficient rows (``_theta_rows``
    layout) the ridge pulls toward (None: no ridge).
    Raises IdentificationError (an InputError) if an input is not excited, sysidentpy and
    lstsq disagree, or the ARX model has spectral radius >= config.max_spectral_radius.
    """
    t0 = time.perf_counter()
    cfg = config or IdentConfig()
    src = f"ident point {label + ' ' if label else ''}{speed_rpm:g} rpm / {fuel_mm3:g} mm3"
    x_ss = np.asarray(x_ss, dtype=float).reshape(-1)
    u_ss = np.asarray(u_ss, dtype=float).reshape(-1)
    if x_ss.shape != (2,) or u_ss.size not in (2, 3):
        raise InputError(src, "x_ss/u_ss", "shapes (2,) and (2,) or (3,)", (x_ss, u_ss))
    m = u_ss.size
    st = structure or ModelStructure.first_order(m)
    if st.n_inputs != m:
        raise InputError(src, "structure", f"{m} inputs like u_ss", st.spec)
    x_tr, u_tr = _split(x_train, u_train, m, src, "train", cfg.min_samples)
    x_va, u_va = _split(x_val, u_val, m, src, "val", cfg.min_samples)
    dx, du = x_tr - x_ss, u_tr - u_ss

    cond = check_excitation(dx, du, src, cfg.cond_max, st)
    A_ls, B_ls = fit_arx_lstsq(dx, du, st)
    diff = float("nan")
    if cfg.arx_backend == "sysidentpy":
        A_sy, B_sy = fit_arx_sysidentpy(dx, du, st)
        t_sy, t_ls = _theta_rows(A_sy, B_sy), _theta_rows(A_ls, B_ls)
        diff = float(np.max(np.abs(t_sy - t_ls)))
        if not diff <= cfg.crosscheck_tol * (1.0 + np.max(np.abs(t_ls))):
            raise IdentificationError(
                src, "ARX coefficients", f"sysidentpy == lstsq within {cfg.crosscheck_tol:g}", diff
            )
        A_ls, B_ls = A_sy, B_sy
    rho_ls = spectral_radius_lags(A_ls)
    if not rho_ls < cfg.max_spectral_radius:
        raise IdentificationError(
            src, "A (ARX)", f"spectral radius < {cfg.max_spectral_radius:g}", rho_ls
        )

    scale = state_scales(dx)

    def score(A, B):
        return validation_score(point_errors(A, B, x_ss, u_ss, x_va, u_va, structure=st), scale,
                                SCORES[cfg.score])

    # Ridge toward the prior: the strongest weight whose validation score is within
    # ridge_margin of the best weight's. Where the data pin a coefficient down, pulling it
    # costs validation error and the weight stays small; where they do not, the score does
    # not care and the prior is taken (what the point's data cannot tell, its validation
    # data cannot either, but a cycle far from the point can).
    A_arx, B_arx, lam_kept = A_ls, B_ls, 0.0
    score_ls = score_arx = score(A_ls, B_ls)
    sy, su = np.array(cfg.ridge_scales[:2]), np.array(cfg.ridge_scales[2:2 + m])
    if prior is not None:
        fits = [(0.0, A_ls, B_ls, score_ls)]
        for lam in cfg.ridge_lambdas[1:]:
            A_r, B_r = fit_arx_ridge(dx, du, st, prior, lam, sy, su)
            if spectral_radius_lags(A_r) < cfg.max_spectral_radius:
                fits.append((lam, A_r, B_r, score(A_r, B_r)))
        best = min(f[3] for f in fits)
        lam_kept, A_arx, B_arx, score_arx = max(
            (f for f in fits if f[3] <= (1.0 + cfg.ridge_margin) * best), key=lambda f: f[0])
    rho_arx = spectral_radius_lags(A_arx)

    A, B, estimator, refinement = A_arx, B_arx, "arx", "off"
    score_ref, nfev = float("nan"), 0
    if cfg.refine != "off":
        U = st.lagged_inputs(du)
        pen = None
        if lam_kept > 0:
            # the ridge's penalty in the free-run residual's units (state i over scale_i)
            sc = regressor_scales(st, sy, su)
            n_rows = dx.shape[0] - st.history
            w_rows = np.sqrt(lam_kept * n_rows) * sc[None, :] / scale[:, None]
            # rows per state -> the refinement's parameter order [A_lags, B]
            pen = tuple(np.concatenate([a.ravel() for a in st.split_theta(rows)])
                        for rows in (prior, w_rows))
        res = refine_free_run(A_arx, B_arx, dx, U, scale=scale, max_nfev=cfg.max_nfev,
                              n_init=st.history, prior=pen)
        nfev = res.nfev
        if not spectral_radius(res.A) < cfg.max_spectral_radius:
            refinement = "unstable"
        else:
            score_ref = score(res.A, res.B)
            if cfg.refine == "on" or score_ref < score_arx:
                A = np.asarray(res.A).reshape(A_arx.shape)
                B, estimator, refinement = res.B, "refined", "kept"
            else:
                refinement = "not_improved"

    errors = point_errors(A, B, x_ss, u_ss, x_va, u_va, structure=st)
    errors.update(point_errors(A, B, x_ss, u_ss, x_tr, u_tr, prefix="train_", structure=st))
    return PointResult(
        speed_rpm=float(speed_rpm), fuel_mm3=float(fuel_mm3), structure=st,
        A_lags=A, B=B, x_ss=x_ss, u_ss=u_ss, estimator=estimator, refinement=refinement,
        spectral_radius=spectral_radius(A),
        A_lags_arx=A_arx, B_arx=B_arx, spectral_radius_arx=rho_arx,
        ridge_lambda=lam_kept, score_lstsq=score_ls, score_arx=score_arx,
        score_refined=score_ref, refine_nfev=nfev, crosscheck_max_abs_diff=diff,
        regressor_condition=cond, n_train=x_tr.shape[0], n_val=x_va.shape[0],
        fit_time_s=time.perf_counter() - t0, errors=errors,
    )
