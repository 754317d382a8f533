"""The engine's full-load curve and the characteristic speeds the regulations derive from it.

:class:`FullLoadCurve` is the mapped maximum torque (plus an optional motoring curve);
:func:`full_load_curve_from_maps` builds the study engine's curve from its operating maps.
:func:`whtc_characteristic_speeds` (GTR 4 / R49) and :func:`ftp_max_test_speed` (40 CFR
1065.610(a), editions in :data:`FTP_EDITIONS`) follow ``resources/cycles/SOURCES.md``.

Model of the curve: torque is linear between the mapping points; power, crossings and integrals
are evaluated exactly on that model (grid bracketing + brentq), so results do not depend on a
grid step.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from airpath.cycles.table import read_only_copy
from airpath.errors import InputError
from airpath.units import RAD_S_PER_RPM

if TYPE_CHECKING:
    from airpath.engine.torque import OperatingMaps

__all__ = [
    "FTP_EDITIONS",
    "FullLoadCurve",
    "ftp_max_test_speed",
    "full_load_curve_from_maps",
    "whtc_characteristic_speeds",
]

# Fractions of P_max that define the WHTC characteristic speeds, and the n_pref torque-area share.
_WHTC_N_LO_FRAC = 0.55
_WHTC_N_HI_FRAC = 0.70
_WHTC_N_95H_FRAC = 0.95
_WHTC_N_PREF_AREA = 0.51

FTP_EDITIONS = ("current", "legacy")

# Root finding on the analytic (piecewise-linear torque) curve: grid cells bracket the roots,
# brentq refines them; 64 cells per mapped segment never miss two crossings in one segment
# (power is quadratic on a segment, so it crosses a level at most twice there).
_CELLS_PER_SEGMENT = 64
_XTOL_RPM = 1e-9


def _as_curve_array(values, source: str, name: str) -> np.ndarray:
    try:
        a = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(source, name, "a 1-D array of numbers", str(exc)) from exc
    if a.ndim != 1 or a.size < 2:
        raise InputError(source, name, "a 1-D array of at least 2 values", f"shape {a.shape}")
    bad = np.nonzero(~np.isfinite(a))[0]
    if bad.size:
        raise InputError(source, f"{name}[{bad[0]}]", "a finite value", float(a[bad[0]]))
    return a


def _check_increasing(a: np.ndarray, source: str, name: str) -> None:
    bad = np.nonzero(np.diff(a) <= 0)[0]
    if bad.size:
        i = int(bad[0]) + 1
        raise InputError(source, f"{name}[{i}]", f"strictly increasing (> {a[i - 1]})", a[i])


@dataclass(frozen=True, eq=False)
class FullLoadCurve:
    """The engine's mapped full-load curve, supplied by the engine model.

    speed_rpm: (m,) strictly increasing mapping speeds [rpm]; torque_max_nm: (m,) maximum
    torque there [N m], >= 0, linearly interpolated in between; n_idle_rpm: (warm) idle speed
    [rpm], inside the mapped range; motoring_speed_rpm / motoring_torque_nm: optional (k,)
    motoring curve [rpm] / [N m], torque <= 0 (negative = absorbed), needed only by the motoring
    rules ``motoring_curve`` and ``idle_to_n_hi``; source: label used in error messages.
    """

    speed_rpm: np.ndarray
    torque_max_nm: np.ndarray
    n_idle_rpm: float
    motoring_speed_rpm: np.ndarray | None = None
    motoring_torque_nm: np.ndarray | None = None
    source: str = "<full-load curve>"

    def __post_init__(self) -> None:
        src = self.source
        n = _as_curve_array(self.speed_rpm, src, "speed_rpm")
        t = _as_curve_array(self.torque_max_nm, src, "torque_max_nm")
        if t.shape != n.shape:
            raise InputError(src, "torque_max_nm", f"shape {n.shape} like speed_rpm", t.shape)
        _check_increasing(n, src, "speed_rpm")
        if n[0] <= 0:
            raise InputError(src, "speed_rpm[0]", "a positive speed", n[0])
        neg = np.nonzero(t < 0)[0]
        if neg.size:
            i = int(neg[0])
            raise InputError(src, f"torque_max_nm[{i}]", "a full-load torque >= 0", t[i])
        if not np.any(t > 0):
            raise InputError(src, "torque_max_nm", "some positive full-load torque", "all zero")
        idle = float(self.n_idle_rpm)
        if not (math.isfinite(idle) and n[0] <= idle < n[-1]):
            raise InputError(
                src, "n_idle_rpm", f"an idle speed in the mapped range [{n[0]}, {n[-1]}) rpm", idle
            )
        object.__setattr__(self, "speed_rpm", read_only_copy(n))
        object.__setattr__(self, "torque_max_nm", read_only_copy(t))
        object.__setattr__(self, "n_idle_rpm", idle)

        ms, mt = self.motoring_speed_rpm, self.motoring_torque_nm
        if (ms is None) != (mt is None):
            raise InputError(
                src, "motoring_torque_nm", "motoring_speed_rpm and motoring_torque_nm together",
                "only one given",
            )
        if ms is not None:
            ms = _as_curve_array(ms, src, "motoring_speed_rpm")
            mt = _as_curve_array(mt, src, "motoring_torque_nm")
            if mt.shape != ms.shape:
                raise InputError(
                    src, "motoring_torque_nm", f"shape {ms.shape} like motoring_speed_rpm",
                    mt.shape,
                )
            _check_increasing(ms, src, "motoring_speed_rpm")
            pos = np.nonzero(mt > 0)[0]
            if pos.size:
                i = int(pos[0])
                raise InputError(
                    src, f"motoring_torque_nm[{i}]", "a motoring torque <= 0 (negative)", mt[i]
                )
            object.__setattr__(self, "motoring_speed_rpm", read_only_copy(ms))
            object.__setattr__(self, "motoring_torque_nm", read_only_copy(mt))

    @property
    def has_motoring_curve(self) -> bool:
        return self.motoring_speed_rpm is not None

    def torque_max(self, n_rpm):
        """Full-load torque [N m] at speeds ``n_rpm`` [rpm] (any shape), linear between points."""
        return np.interp(n_rpm, self.speed_rpm, self.torque_max_nm)

    def power_kw(self, n_rpm):
        """Full-load power [kW] at speeds ``n_rpm`` [rpm]."""
        n = np.asarray(n_rpm, dtype=float)
        return self.torque_max(n) * n * RAD_S_PER_RPM * 1e-3

    def torque_integral(self, a_rpm: float, b_rpm: float) -> float:
        """Integral of the full-load torque over speed from a to b [N m rpm], exact for the
        piecewise-linear curve (trapezoid rule on the mapping points)."""
        s = self.speed_rpm
        x = np.concatenate(([a_rpm], s[(s > a_rpm) & (s < b_rpm)], [b_rpm]))
        return float(np.trapezoid(self.torque_max(x), x))


def _grid(curve: FullLoadCurve) -> np.ndarray:
    """Fine speed grid over the mapped range that contains every mapping point."""
    s = curve.speed_rpm
    frac = np.linspace(0.0, 1.0, _CELLS_PER_SEGMENT + 1)[:-1]
    g = (s[:-1, None] + np.diff(s)[:, None] * frac).ravel()
    return np.append(g, s[-1])


def _crossings(f: Callable, grid: np.ndarray, level: float) -> np.ndarray:
    """All speeds where f(n) == level: grid cells bracket sign changes, brentq refines."""
    g = f(grid) - level
    roots = list(grid[g == 0.0])
    for i in np.nonzero(g[:-1] * g[1:] < 0.0)[0]:
        roots.append(brentq(lambda x: float(f(x)) - level, grid[i], grid[i + 1], xtol=_XTOL_RPM))
    return np.unique(np.asarray(roots, dtype=float))


def _maximum(f: Callable, grid: np.ndarray) -> tuple[float, float]:
    """(speed, value) of the maximum of f on the mapped range: grid argmax (the lowest speed if
    it repeats), refined by a bounded scalar search on the two adjacent cells."""
    v = f(grid)
    i = int(np.argmax(v))
    best_x, best_v = float(grid[i]), float(v[i])
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    res = minimize_scalar(
        lambda x: -float(f(x)), bounds=(lo, hi), method="bounded", options={"xatol": _XTOL_RPM}
    )
    if res.success and -res.fun > best_v:
        best_x, best_v = float(res.x), float(-res.fun)
    return best_x, best_v


def _lowest_crossing(curve, f, grid, level, name, what) -> float:
    roots = _crossings(f, grid, level)
    if float(f(curve.speed_rpm[0])) > level or roots.size == 0:
        raise InputError(
            curve.source, "speed_rpm",
            f"a full-load curve that starts below {name} ({what}), so {name} lies on it",
            f"starts at {curve.speed_rpm[0]} rpm",
        )
    return float(roots[0])


def _highest_crossing(curve, f, grid, level, name, what) -> float:
    roots = _crossings(f, grid, level)
    if float(f(curve.speed_rpm[-1])) > level or roots.size == 0:
        raise InputError(
            curve.source, "speed_rpm",
            f"a full-load curve mapped beyond {name} ({what}), so {name} lies on it",
            f"ends at {curve.speed_rpm[-1]} rpm",
        )
    return float(roots[-1])


def whtc_characteristic_speeds(curve: FullLoadCurve) -> dict[str, float]:
    """WHTC characteristic speeds (GTR 4 / R49, summary in SOURCES.md) from the full-load curve.

    Returns a dict [rpm, kW]: ``n_idle_rpm``, ``n_lo_rpm`` (lowest speed with P = 55 % P_max),
    ``n_pref_rpm`` (torque integral from n_idle reaches 51 % of that from n_idle to n_95h),
    ``n_95h_rpm`` (highest speed with 95 % P_max), ``n_hi_rpm`` (highest speed with 70 % P_max),
    ``n_pmax_rpm``, ``p_max_kw``. Power is computed from the linearly interpolated torque.
    """
    grid = _grid(curve)
    n_pmax, p_max = _maximum(curve.power_kw, grid)
    n_lo = _lowest_crossing(curve, curve.power_kw, grid, _WHTC_N_LO_FRAC * p_max, "n_lo",
                            "55 % of P_max")
    n_hi = _highest_crossing(curve, curve.power_kw, grid, _WHTC_N_HI_FRAC * p_max, "n_hi",
                             "70 % of P_max")
    n_95h = _highest_crossing(curve, curve.power_kw, grid, _WHTC_N_95H_FRAC * p_max, "n_95h",
                              "95 % of P_max")
    idle = curve.n_idle_rpm
    if n_95h <= idle:
        raise InputError(curve.source, "n_idle_rpm", f"an idle speed below n_95h = {n_95h} rpm",
                         idle)
    target = _WHTC_N_PREF_AREA * curve.torque_integral(idle, n_95h)
    # The integral grows monotonically with speed (torque >= 0), so the root is bracketed.
    n_pref = brentq(lambda n: curve.torque_integral(idle, n) - target, idle, n_95h,
                    xtol=_XTOL_RPM)
    return {
        "n_idle_rpm": idle,
        "n_lo_rpm": n_lo,
        "n_pref_rpm": float(n_pref),
        "n_95h_rpm": n_95h,
        "n_hi_rpm": n_hi,
        "n_pmax_rpm": n_pmax,
        "p_max_kw": p_max,
    }


def ftp_max_test_speed(curve: FullLoadCurve, edition: str = "current") -> dict[str, float]:
    """US maximum test speed f_ntest per 40 CFR 1065.610(a) from the full-load curve.

    ``edition="current"`` (default; the current text as summarised in SOURCES.md): f_nPmax is
    the mean of the lowest and highest speeds with P = 98 % P_max (the speed at P_max if there
    is only one); with f_nnorm = n / f_nPmax and P_norm = P / P_max, f_ntest is the mean of the
    lowest and highest speeds where f_nnorm^2 + P_norm^2 equals 98 % of its maximum (the speed
    of the maximum if there is only one). ``edition="legacy"`` (earlier editions): f_nPmax is
    the (lowest) speed at P_max and f_ntest the speed of the maximum sum.

    Returns a dict: ``f_nidle_rpm`` (= the curve's idle), ``f_ntest_rpm``, ``f_npmax_rpm``,
    ``p_max_kw``.
    """
    if edition not in FTP_EDITIONS:
        raise InputError("<ftp_max_test_speed>", "edition", f"one of {list(FTP_EDITIONS)}",
                         edition)
    grid = _grid(curve)
    n_pmax, p_max = _maximum(curve.power_kw, grid)
    f_npmax = n_pmax
    if edition == "current":
        c98 = _crossings(curve.power_kw, grid, 0.98 * p_max)
        if c98.size >= 2:
            f_npmax = 0.5 * (c98[0] + c98[-1])

    def sum_sq(n):
        n = np.asarray(n, dtype=float)
        return (n / f_npmax) ** 2 + (curve.power_kw(n) / p_max) ** 2

    n_smax, s_max = _maximum(sum_sq, grid)
    f_ntest = n_smax
    if edition == "current":
        c = _crossings(sum_sq, grid, 0.98 * s_max)
        if c.size >= 2:
            f_ntest = 0.5 * (c[0] + c[-1])
    return {
        "f_nidle_rpm": curve.n_idle_rpm,
        "f_ntest_rpm": float(f_ntest),
        "f_npmax_rpm": float(f_npmax),
        "p_max_kw": p_max,
    }

def full_load_curve_from_maps(maps: OperatingMaps, idle_speed_rpm: float,
                              governor_cutoff_rpm: float) -> FullLoadCurve:
    """The study engine's full-load curve: the torque at the highest fuel of the maps' grid at
    each grid speed [rpm, N m], then a governor line to zero torque at ``governor_cutoff_rpm``;
    idle at ``idle_speed_rpm``. No motoring curve (the maps end at the grid's lowest fuel)."""
    if governor_cutoff_rpm <= maps.speed_grid_rpm[-1]:
        raise InputError("config: engine", "governor_cutoff_rpm",
                         f"a speed above the grid's highest {maps.speed_grid_rpm[-1]:g} rpm",
                         governor_cutoff_rpm)
    if not maps.speed_grid_rpm[0] <= idle_speed_rpm < maps.speed_grid_rpm[-1]:
        raise InputError("config: engine", "idle_speed_rpm",
                         f"a speed inside the grid [{maps.speed_grid_rpm[0]:g}, "
                         f"{maps.speed_grid_rpm[-1]:g}] rpm", idle_speed_rpm)
    speeds = np.append(maps.speed_grid_rpm, governor_cutoff_rpm)
    torque = np.append(maps.torque_nm[:, -1], 0.0)
    return FullLoadCurve(speed_rpm=speeds, torque_max_nm=torque, n_idle_rpm=idle_speed_rpm,
                         source="engine full-load curve")
