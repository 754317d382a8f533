"""Identification of the local model at one grid point, and its per-point table row.

    x_{k+1} - x_ss = A (x_k - x_ss) + B (u_k - u_ss)

x = (p_im [bar], x_egr [-]); u = (EGR [% open], VGT [% closed]) for Models A/B, plus fuel
[mm^3/stroke] for Model C. Steps: excitation check -> ARX least squares (sysidentpy FROLS,
cross-checked against numpy.linalg.lstsq) -> stability check -> optional free-run refinement
(config ``refine``: "off" | "on" | "auto") -> one-step and free-run errors on both splits.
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
    fit_arx_sysidentpy,
)
from airpath.ident.metrics import point_errors
from airpath.ident.refine import refine_free_run, state_scales
from airpath.lpv import STATE_NAMES, LocalModel, coefficient_columns, steady_state_columns

REFINE_MODES = ("off", "on", "auto")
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
    """

    refine: str = "auto"
    arx_backend: str = "sysidentpy"
    crosscheck_tol: float = 1e-6
    max_nfev: int = 100
    cond_max: float = 1e8
    max_spectral_radius: float = 1.0
    min_samples: int = 50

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
        for name in ("max_nfev", "min_samples"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InputError(src, name, "a positive integer", v)

    @classmethod
    def from_mapping(cls, cfg: Mapping | None, source: str = "ident config") -> IdentConfig:
        """Build from a config mapping (e.g. the ``ident`` block of the study YAML)."""
        cfg = dict(cfg or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(cfg) - known)
        if unknown:
            raise InputError(source, unknown[0], f"one of {sorted(known)}", "unknown key")
        return cls(**cfg)


@dataclass(frozen=True)
class PointResult:
    """Identified local model at one grid point plus diagnostics. Shapes as in LocalModel.

    estimator: "arx" or "refined" (the one in A, B). refinement: "off", "kept",
    "not_improved" (auto: validation score not lower), "unstable" (refined A had spectral
    radius >= max_spectral_radius, ARX kept). score_*: validation free-run score
    sum_i MAE_i / scale_i (scale_i = std of training deviation of state i) of the ARX and
    refined estimates (NaN if not computed). errors: ``point_errors`` keys, validation
    unprefixed, training prefixed ``train_``.
    """

    speed_rpm: float
    fuel_mm3: float
    A: np.ndarray
    B: np.ndarray
    x_ss: np.ndarray
    u_ss: np.ndarray
    estimator: str
    refinement: str
    spectral_radius: float
    A_arx: np.ndarray
    B_arx: np.ndarray
    spectral_radius_arx: float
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
    def n_inputs(self) -> int:
        return self.B.shape[1]

    def local_model(self) -> LocalModel:
        return LocalModel(A=self.A, B=self.B, x_ss=self.x_ss, u_ss=self.u_ss)

    def row(self) -> dict:
        """One table row; keys in the order of ``point_row_columns(n_inputs)``."""
        m = self.n_inputs
        values = {"speed_rpm": float(self.speed_rpm), "fuel_mm3": float(self.fuel_mm3)}
        values.update(
            zip(
                coefficient_columns(m),
                np.concatenate([self.A.ravel(), self.B.ravel()]).tolist(),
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
        return {c: values[c] for c in point_row_columns(m)}


def error_columns(prefix: str = "") -> list[str]:
    return [f"{prefix}{kind}_mae_{s}" for kind in ("onestep", "freerun") for s in STATE_NAMES]


def point_row_columns(n_inputs: int) -> list[str]:
    """Columns of the per-point table, in order.

    speed_rpm, fuel_mm3, A_11..B_2m, x_ss_*/u_ss_*, validation errors (onestep_mae_p_im_bar,
    onestep_mae_x_egr, freerun_mae_p_im_bar, freerun_mae_x_egr), the same on the training
    split prefixed ``train_``, then spectral_radius, spectral_radius_arx, estimator ("arx" |
    "refined"), refinement, freerun_score_arx, freerun_score_refined, refine_nfev,
    arx_crosscheck_max_abs_diff, regressor_condition, n_train, n_val, fit_time_s [s].
    """
    return (
        ["speed_rpm", "fuel_mm3"]
        + coefficient_columns(n_inputs)
        + steady_state_columns(n_inputs)
        + error_columns()
        + error_columns("train_")
        + [
            "spectral_radius",
            "spectral_radius_arx",
            "estimator",
            "refinement",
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
    return float(np.max(np.abs(np.linalg.eigvals(np.asarray(A, dtype=float)))))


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


def _score(errors: dict, scale: np.ndarray) -> float:
    mae = np.array([errors[f"freerun_mae_{s}"] for s in STATE_NAMES])
    return float(np.sum(mae / scale))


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
) -> PointResult:
    """Identify A, B at one grid point from a training and a validation split.

    x_* (n, 2) measured [p_im bar, x_egr -], u_* (n, m) applied inputs in the model's units,
    x_ss (2,), u_ss (m,) the steady state the experiment started from, speed_rpm, fuel_mm3 the
    grid point (for the row and error messages), label e.g. the model name ("B").
    Raises IdentificationError (an InputError) if an input is not excited, sysidentpy and
    lstsq disagree, or the ARX A has spectral radius >= config.max_spectral_radius.
    """
    t0 = time.perf_counter()
    cfg = config or IdentConfig()
    src = f"ident point {label + ' ' if label else ''}{speed_rpm:g} rpm / {fuel_mm3:g} mm3"
    x_ss = np.asarray(x_ss, dtype=float).reshape(-1)
    u_ss = np.asarray(u_ss, dtype=float).reshape(-1)
    if x_ss.shape != (2,) or u_ss.size not in (2, 3):
        raise InputError(src, "x_ss/u_ss", "shapes (2,) and (2,) or (3,)", (x_ss, u_ss))
    m = u_ss.size
    x_tr, u_tr = _split(x_train, u_train, m, src, "train", cfg.min_samples)
    x_va, u_va = _split(x_val, u_val, m, src, "val", cfg.min_samples)
    dx, du = x_tr - x_ss, u_tr - u_ss

    cond = check_excitation(dx, du, src, cfg.cond_max)
    A_ls, B_ls = fit_arx_lstsq(dx, du)
    diff = float("nan")
    if cfg.arx_backend == "sysidentpy":
        A_arx, B_arx = fit_arx_sysidentpy(dx, du)
        t_sy, t_ls = np.hstack([A_arx, B_arx]), np.hstack([A_ls, B_ls])
        diff = float(np.max(np.abs(t_sy - t_ls)))
        if not diff <= cfg.crosscheck_tol * (1.0 + np.max(np.abs(t_ls))):
            raise IdentificationError(
                src, "ARX coefficients", f"sysidentpy == lstsq within {cfg.crosscheck_tol:g}", diff
            )
    else:
        A_arx, B_arx = A_ls, B_ls
    rho_arx = spectral_radius(A_arx)
    if not rho_arx < cfg.max_spectral_radius:
        raise IdentificationError(
            src, "A (ARX)", f"spectral radius < {cfg.max_spectral_radius:g}", rho_arx
        )

    scale = state_scales(dx)
    err_arx = point_errors(A_arx, B_arx, x_ss, u_ss, x_va, u_va)
    score_arx = _score(err_arx, scale)
    A, B, estimator, refinement = A_arx, B_arx, "arx", "off"
    score_ref, nfev = float("nan"), 0
    if cfg.refine != "off":
        res = refine_free_run(A_arx, B_arx, dx, du, scale=scale, max_nfev=cfg.max_nfev)
        nfev = res.nfev
        if not spectral_radius(res.A) < cfg.max_spectral_radius:
            refinement = "unstable"
        else:
            score_ref = _score(point_errors(res.A, res.B, x_ss, u_ss, x_va, u_va), scale)
            if cfg.refine == "on" or score_ref < score_arx:
                A, B, estimator, refinement = res.A, res.B, "refined", "kept"
            else:
                refinement = "not_improved"

    errors = point_errors(A, B, x_ss, u_ss, x_va, u_va)
    errors.update(point_errors(A, B, x_ss, u_ss, x_tr, u_tr, prefix="train_"))
    return PointResult(
        speed_rpm=float(speed_rpm),
        fuel_mm3=float(fuel_mm3),
        A=A,
        B=B,
        x_ss=x_ss,
        u_ss=u_ss,
        estimator=estimator,
        refinement=refinement,
        spectral_radius=spectral_radius(A),
        A_arx=A_arx,
        B_arx=B_arx,
        spectral_radius_arx=rho_arx,
        score_arx=score_arx,
        score_refined=score_ref,
        refine_nfev=nfev,
        crosscheck_max_abs_diff=diff,
        regressor_condition=cond,
        n_train=x_tr.shape[0],
        n_val=x_va.shape[0],
        fit_time_s=time.perf_counter() - t0,
        errors=errors,
    )
