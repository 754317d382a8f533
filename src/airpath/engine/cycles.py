"""Engine test cycles: normalised WHTC / US FTP tables to engine speed and torque traces.

Pipeline (rules in ``resources/cycles/SOURCES.md``)::

    cycle = load_cycle(path, "whtc")            # validated 1 Hz normalised table
    curve = FullLoadCurve(speed_rpm, torque_max_nm, n_idle_rpm)
    den = denormalise(cycle, curve)             # rpm / N m at 1 Hz, den.speeds: characteristic
    trace = resample(den, dt_s=0.02, t_start_s=1, t_end_s=601)   # controller period, first 600 s

Time convention: ``t_s`` is the cycle's own time (the table's ``time_s``, first row at 1 s).
Each 1 Hz record covers [t, t + 1), so a cycle of N rows lasts N seconds: the full WHTC is the
window [1, 1801) and "the first 600 s" is [1, 601).

Sign convention: motoring torque is negative (torque the dynamometer puts into the engine).

US FTP edition: the maximum test speed follows the *current* 40 CFR 1065.610(a) text as
summarised in SOURCES.md (f_nPmax and f_ntest each the mean of the lowest and highest speeds at
98 %); ``edition="legacy"`` gives the earlier rule (speeds at the maxima). The regulation text
itself was not available to this project, so the amendment date of the current rule is not
recorded here. No FTP table ships with the project (none faithful was found; none is invented).

Model of the full-load curve: torque is linear between the mapping points supplied by the
engine model; power, crossings and integrals are evaluated exactly on that model (grid
bracketing + brentq), so results do not depend on a grid step.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.optimize import brentq, minimize_scalar

from airpath.errors import InputError
from airpath.units import RAD_S_PER_RPM

__all__ = [
    "DEFAULT_MOTORING",
    "FTP_EDITIONS",
    "HEADER",
    "MOTORING_RULES",
    "REGULATIONS",
    "WHTC_SPEED_FACTOR",
    "DenormalisedCycle",
    "FullLoadCurve",
    "NormalisedCycle",
    "Regulation",
    "denormalise",
    "denormalise_ftp",
    "denormalise_whtc",
    "ftp_max_test_speed",
    "ftp_speed_rpm",
    "get_regulation",
    "load_cycle",
    "motoring_torque_nm",
    "read_cycle_table",
    "register_regulation",
    "resample",
    "whtc_characteristic_speeds",
    "whtc_speed_rpm",
]

HEADER = "time_s,speed_pct,torque_pct"
_COLUMNS = ("time_s", "speed_pct", "torque_pct")
MOTORING_FLAG = "M"
# "about [0, 105]": the WHTC stays within [0, 100]; the margin admits FTP-style tables whose
# governed-engine points exceed 100 % without admitting obvious garbage.
SPEED_PCT_RANGE = (0.0, 105.0)
TORQUE_PCT_RANGE = (0.0, 100.0)

# Plain decimal numbers only: float() would also accept 'nan', 'inf', '1_0' and surrounding
# blanks, none of which belong in a regulation table.
_NUMBER = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?")
_INTEGER = re.compile(r"\d+")
_BOMS = (b"\xef\xbb\xbf", b"\xff\xfe", b"\xfe\xff")

# GTR 4 / R49: n_ref = n_norm/100 * (0.45 n_lo + 0.45 n_pref + 0.10 n_hi - n_idle) * 2.0327 + n_idle
WHTC_SPEED_FACTOR = 2.0327
# Fractions of P_max that define the WHTC characteristic speeds, and the n_pref torque-area share.
_WHTC_N_LO_FRAC = 0.55
_WHTC_N_HI_FRAC = 0.70
_WHTC_N_95H_FRAC = 0.95
_WHTC_N_PREF_AREA = 0.51
# Motoring option (1): reference torque = -40 % of the full-load torque at that speed.
_MOTORING_FULL_LOAD_FRACTION = -0.40

MOTORING_RULES = ("minus_40pct", "motoring_curve", "idle_to_n_hi")
DEFAULT_MOTORING = "minus_40pct"
FTP_EDITIONS = ("current", "legacy")

# Root finding on the analytic (piecewise-linear torque) curve: grid cells bracket the roots,
# brentq refines them; 64 cells per mapped segment never miss two crossings in one segment
# (power is quadratic on a segment, so it crosses a level at most twice there).
_CELLS_PER_SEGMENT = 64
_XTOL_RPM = 1e-9
# Tolerance when checking that a denormalised speed lies on the mapped curve (float rounding).
_SPEED_TOL_RPM = 1e-6


# --------------------------------------------------------------------------------------------
# Normalised table
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class NormalisedCycle:
    """A validated normalised cycle, 1 Hz, all arrays of shape (n,) and read-only.

    time_s: int64 seconds 1..n; speed_pct: normalised speed [%]; torque_pct: normalised torque
    [% of the full-load torque at the reference speed], NaN at motoring points; motoring: bool
    mask of the ``M`` points; source: the file path as given; regulation: registry name;
    sha256: hex digest of the file bytes (provenance for the study's metadata).
    """

    time_s: np.ndarray
    speed_pct: np.ndarray
    torque_pct: np.ndarray
    motoring: np.ndarray
    source: str
    regulation: str
    sha256: str = ""

    def __len__(self) -> int:
        return int(self.time_s.size)


def _where(col: str, row: int, time_s: int | None = None) -> str:
    """Field label for error messages: column, data row (1-based), file line and time."""
    where = f"{col} row {row} (line {row + 1}"
    if time_s is not None:
        where += f", time_s {time_s}"
    return where + ")"


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


def read_cycle_table(
    path: str | os.PathLike,
    *,
    regulation: str = "",
    n_rows: int | None = None,
    speed_pct_range: tuple[float, float] = SPEED_PCT_RANGE,
    torque_pct_range: tuple[float, float] = TORQUE_PCT_RANGE,
) -> NormalisedCycle:
    """Read and validate a normalised cycle CSV (format in ``resources/cycles/SOURCES.md``).

    Checks, in file order, and raises :class:`InputError` naming file, field and expectation:
    no BOM, UTF-8, LF line endings, header exactly ``time_s,speed_pct,torque_pct``, three
    non-empty fields per row, ``time_s`` an integer starting at 1 and increasing by exactly 1
    (gaps and duplicates reported as such), ``speed_pct`` a finite number in
    ``speed_pct_range``, ``torque_pct`` a number in ``torque_pct_range`` or ``M`` (motoring);
    finally the row count when ``n_rows`` is given. Prefer :func:`load_cycle`, which takes the
    expected length and ranges from the regulation registry.
    """
    src = str(path)
    p = Path(path)
    if not p.is_file():
        raise InputError(src, "<file>", "an existing cycle CSV file", "missing")
    raw = p.read_bytes()
    if raw.startswith(_BOMS):
        raise InputError(src, "<encoding>", "a file without byte-order mark (BOM)", "BOM")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(src, "<encoding>", "UTF-8 text", str(exc)) from exc
    if "\r" in text:
        line = text.count("\n", 0, text.index("\r")) + 1
        raise InputError(src, f"line {line}", "LF line endings", "CR (\\r) character")

    lines = text.split("\n")
    if lines[-1] == "":  # the newline that ends the last row
        lines.pop()
    if not lines:
        raise InputError(src, "header (line 1)", f"exactly '{HEADER}'", "empty file")
    if lines[0] != HEADER:
        raise InputError(src, "header (line 1)", f"exactly '{HEADER}'", lines[0])

    n = len(lines) - 1
    time_s = np.empty(n, dtype=np.int64)
    speed = np.empty(n, dtype=float)
    torque = np.empty(n, dtype=float)
    motoring = np.zeros(n, dtype=bool)
    s_lo, s_hi = speed_pct_range
    q_lo, q_hi = torque_pct_range
    for i, line in enumerate(lines[1:]):
        row = i + 1
        if line == "":
            raise InputError(src, f"row {row} (line {row + 1})", f"a data row '{HEADER}'",
                             "blank line")
        parts = line.split(",")
        if len(parts) > 3:
            raise InputError(
                src, f"column 4 row {row} (line {row + 1})",
                f"exactly 3 fields '{HEADER}' (no stray column)", line,
            )
        for k, col in enumerate(_COLUMNS):
            if k >= len(parts):
                raise InputError(src, _where(col, row), "a value", "missing field")
            if parts[k] == "":
                raise InputError(src, _where(col, row), "a value", "empty field")
        t_txt, s_txt, q_txt = parts

        if not _INTEGER.fullmatch(t_txt):
            raise InputError(src, _where("time_s", row), "an integer number of seconds", t_txt)
        t = int(t_txt)
        expected_t = 1 if i == 0 else int(time_s[i - 1]) + 1
        if t != expected_t:
            if i == 0:
                what = f"{expected_t} (cycles start at time_s 1)"
            elif t == expected_t - 1:
                what = f"{expected_t} (time_s {t} is duplicated)"
            elif t > expected_t:
                what = f"{expected_t} (1 Hz without gaps: time_s {expected_t}..{t - 1} missing)"
            else:
                what = f"{expected_t} (time_s increasing by 1 s)"
            raise InputError(src, _where("time_s", row), what, t)
        time_s[i] = t

        if not _NUMBER.fullmatch(s_txt):
            raise InputError(src, _where("speed_pct", row, t), "a number", s_txt)
        s = float(s_txt)
        if not s_lo <= s <= s_hi:
            raise InputError(src, _where("speed_pct", row, t), f"a value in [{s_lo}, {s_hi}] %", s)
        speed[i] = s

        if q_txt == MOTORING_FLAG:
            motoring[i] = True
            torque[i] = np.nan
        elif _NUMBER.fullmatch(q_txt):
            q = float(q_txt)
            if not q_lo <= q <= q_hi:
                raise InputError(
                    src, _where("torque_pct", row, t),
                    f"a value in [{q_lo}, {q_hi}] % or '{MOTORING_FLAG}' (motoring)", q,
                )
            torque[i] = q
        else:
            raise InputError(
                src, _where("torque_pct", row, t),
                f"a number or '{MOTORING_FLAG}' (motoring, upper case)", q_txt,
            )

    if n == 0:
        raise InputError(src, "rows", "at least one data row after the header", 0)
    if n_rows is not None and n != n_rows:
        label = f" for regulation '{regulation}'" if regulation else ""
        raise InputError(src, "rows", f"{n_rows} data rows{label} (time_s 1..{n_rows})", n)
    return NormalisedCycle(
        time_s=_frozen(time_s),
        speed_pct=_frozen(speed),
        torque_pct=_frozen(torque),
        motoring=_frozen(motoring),
        source=src,
        regulation=regulation,
        sha256=hashlib.sha256(raw).hexdigest(),
    )


# --------------------------------------------------------------------------------------------
# Full-load curve and characteristic speeds
# --------------------------------------------------------------------------------------------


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
        object.__setattr__(self, "speed_rpm", _frozen(n))
        object.__setattr__(self, "torque_max_nm", _frozen(t))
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
            object.__setattr__(self, "motoring_speed_rpm", _frozen(ms))
            object.__setattr__(self, "motoring_torque_nm", _frozen(mt))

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


# --------------------------------------------------------------------------------------------
# Denormalisation
# --------------------------------------------------------------------------------------------


def whtc_speed_rpm(speed_pct, n_idle_rpm: float, n_lo_rpm: float, n_pref_rpm: float,
                   n_hi_rpm: float):
    """WHTC reference speed [rpm] for normalised speeds [%] (any shape):
    n_ref = n_norm/100 * (0.45 n_lo + 0.45 n_pref + 0.10 n_hi - n_idle) * 2.0327 + n_idle."""
    span = 0.45 * n_lo_rpm + 0.45 * n_pref_rpm + 0.10 * n_hi_rpm - n_idle_rpm
    return np.asarray(speed_pct, dtype=float) / 100.0 * span * WHTC_SPEED_FACTOR + n_idle_rpm


def ftp_speed_rpm(speed_pct, f_ntest_rpm: float, f_nidle_rpm: float):
    """US FTP (diesel) reference speed [rpm] for normalised speeds [%] (any shape):
    f_nref = %speed/100 * (f_ntest - f_nidle) + f_nidle (40 CFR 1065.610(c), 86.1333)."""
    return np.asarray(speed_pct, dtype=float) / 100.0 * (f_ntest_rpm - f_nidle_rpm) + f_nidle_rpm


def motoring_torque_nm(speed_rpm, curve: FullLoadCurve, rule: str = DEFAULT_MOTORING,
                       n_hi_rpm: float | None = None):
    """Motoring reference torque [N m] (negative) at speeds ``speed_rpm`` [rpm], by ``rule``:

    - ``minus_40pct`` (default, option 1): -40 % of the full-load torque at that speed;
    - ``motoring_curve`` (option 2): the curve's motoring torque, linear between its points;
      it must cover the requested speeds (no extrapolation);
    - ``idle_to_n_hi`` (option 3): the motoring torque at n_idle and at ``n_hi_rpm``, both read
      from the motoring curve, joined linearly (held constant above n_hi).
    """
    n = np.asarray(speed_rpm, dtype=float)
    if rule not in MOTORING_RULES:
        raise InputError("<motoring>", "motoring", f"one of {list(MOTORING_RULES)}", rule)
    if rule == "minus_40pct":
        return _MOTORING_FULL_LOAD_FRACTION * curve.torque_max(n)
    if not curve.has_motoring_curve:
        raise InputError(curve.source, "motoring_torque_nm",
                         f"a motoring curve (required by motoring rule '{rule}')", "none")
    ms, mt = curve.motoring_speed_rpm, curve.motoring_torque_nm
    if rule == "motoring_curve":
        lo, hi = (float(n.min()), float(n.max())) if n.size else (ms[0], ms[-1])
        if lo < ms[0] - _SPEED_TOL_RPM or hi > ms[-1] + _SPEED_TOL_RPM:
            raise InputError(curve.source, "motoring_speed_rpm",
                             f"a motoring curve covering [{lo}, {hi}] rpm",
                             f"[{ms[0]}, {ms[-1]}] rpm")
        return np.interp(n, ms, mt)
    # idle_to_n_hi
    if n_hi_rpm is None:
        raise InputError("<motoring>", "n_hi_rpm", "n_hi for motoring rule 'idle_to_n_hi'", None)
    idle = curve.n_idle_rpm
    for name, speed in (("n_idle", idle), ("n_hi", n_hi_rpm)):
        if not ms[0] - _SPEED_TOL_RPM <= speed <= ms[-1] + _SPEED_TOL_RPM:
            raise InputError(curve.source, "motoring_speed_rpm",
                             f"a motoring curve covering {name} = {speed} rpm",
                             f"[{ms[0]}, {ms[-1]}] rpm")
    m_idle, m_hi = np.interp([idle, n_hi_rpm], ms, mt)
    return np.interp(n, [idle, n_hi_rpm], [m_idle, m_hi])


@dataclass(frozen=True, eq=False)
class DenormalisedCycle:
    """A cycle in engine units at 1 Hz.

    table: DataFrame with columns ``t_s`` [s] (float, the cycle's time), ``speed_rpm``,
    ``torque_nm`` (negative at motoring points), ``motoring`` (bool); speeds: the
    characteristic speeds used ([rpm], ``p_max_kw`` in kW); regulation, source, sha256 of the
    normalised table; motoring_rule: the rule applied at motoring points.
    """

    table: pd.DataFrame
    speeds: dict[str, float]
    regulation: str
    source: str
    motoring_rule: str
    sha256: str = ""

    def metadata(self, prefix: str = "cycle_") -> dict[str, str]:
        """str -> str entries for Parquet metadata (floats written with repr: exact round trip)."""
        meta = {
            f"{prefix}regulation": self.regulation,
            f"{prefix}source": self.source,
            f"{prefix}sha256": self.sha256,
            f"{prefix}motoring_rule": self.motoring_rule,
        }
        meta.update({f"{prefix}{k}": repr(float(v)) for k, v in self.speeds.items()})
        return meta


def _assemble(cycle: NormalisedCycle, curve: FullLoadCurve, n_ref: np.ndarray, motoring: str,
              speeds: dict[str, float], n_hi_rpm: float | None) -> DenormalisedCycle:
    # The formulas give exactly n_idle at 0 %; the clip only removes float rounding below it.
    n_ref = np.maximum(n_ref, curve.n_idle_rpm)
    top = curve.speed_rpm[-1]
    over = np.nonzero(n_ref > top + _SPEED_TOL_RPM)[0]
    if over.size:
        i = int(over[0])
        raise InputError(
            curve.source, "speed_rpm",
            f"a full-load curve mapped up to {float(n_ref.max())} rpm (needed by {cycle.source} "
            f"at time_s {int(cycle.time_s[i])})", f"ends at {top} rpm",
        )
    n_ref = np.minimum(n_ref, top)
    torque = cycle.torque_pct / 100.0 * curve.torque_max(n_ref)
    mot = np.asarray(cycle.motoring, dtype=bool)
    if mot.any():
        torque[mot] = motoring_torque_nm(n_ref[mot], curve, motoring, n_hi_rpm)
    table = pd.DataFrame({
        "t_s": cycle.time_s.astype(float),
        "speed_rpm": n_ref,
        "torque_nm": torque,
        "motoring": mot.copy(),
    })
    return DenormalisedCycle(table=table, speeds=dict(speeds), regulation=cycle.regulation,
                             source=cycle.source, motoring_rule=motoring, sha256=cycle.sha256)


def _check_motoring_rule(motoring: str) -> None:
    if motoring not in MOTORING_RULES:
        raise InputError("<motoring>", "motoring", f"one of {list(MOTORING_RULES)}", motoring)


def denormalise_whtc(cycle: NormalisedCycle, curve: FullLoadCurve, *,
                     motoring: str = DEFAULT_MOTORING) -> DenormalisedCycle:
    """WHTC to engine units: speed by the GTR 4 formula (:func:`whtc_speed_rpm`) with the
    curve's characteristic speeds, torque M_ref = M_norm/100 * M_max(n_ref), motoring points by
    ``motoring`` (see :func:`motoring_torque_nm`). Auxiliary corrections M_f, M_r are zero."""
    _check_motoring_rule(motoring)
    sp = whtc_characteristic_speeds(curve)
    n_ref = whtc_speed_rpm(cycle.speed_pct, sp["n_idle_rpm"], sp["n_lo_rpm"], sp["n_pref_rpm"],
                           sp["n_hi_rpm"])
    return _assemble(cycle, curve, n_ref, motoring, sp, sp["n_hi_rpm"])


def denormalise_ftp(cycle: NormalisedCycle, curve: FullLoadCurve, *,
                    motoring: str = DEFAULT_MOTORING, edition: str = "current",
                    f_ntest_rpm: float | None = None) -> DenormalisedCycle:
    """US heavy-duty FTP (diesel) to engine units: f_nref = %speed/100 (f_ntest - f_nidle) +
    f_nidle with f_nidle the curve's idle, T_ref = %torque/100 * T_max(f_nref).

    f_ntest from :func:`ftp_max_test_speed` (``edition``) unless a declared ``f_ntest_rpm`` is
    given (its regulatory limits are not checked here). Motoring points use the same rules as
    the WHTC (the CFR table's own motoring convention is unconfirmed, see SOURCES.md).
    """
    _check_motoring_rule(motoring)
    if f_ntest_rpm is None:
        sp = ftp_max_test_speed(curve, edition)
    else:
        f_ntest_rpm = float(f_ntest_rpm)
        if not (math.isfinite(f_ntest_rpm) and f_ntest_rpm > curve.n_idle_rpm):
            raise InputError("<denormalise_ftp>", "f_ntest_rpm",
                             f"a declared maximum test speed above idle {curve.n_idle_rpm} rpm",
                             f_ntest_rpm)
        sp = {"f_nidle_rpm": curve.n_idle_rpm, "f_ntest_rpm": f_ntest_rpm,
              "f_ntest_declared_rpm": f_ntest_rpm}
    n_hi = None
    if motoring == "idle_to_n_hi":
        n_hi = whtc_characteristic_speeds(curve)["n_hi_rpm"]
        sp["n_hi_rpm"] = n_hi
    n_ref = ftp_speed_rpm(cycle.speed_pct, sp["f_ntest_rpm"], sp["f_nidle_rpm"])
    return _assemble(cycle, curve, n_ref, motoring, sp, n_hi)


# --------------------------------------------------------------------------------------------
# Regulation registry
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Regulation:
    """A cycle regulation: registry ``name``, expected ``n_rows`` at 1 Hz, a ``title``, its
    ``denormalise(cycle, curve, **options)`` function and the allowed normalised ranges [%]."""

    name: str
    n_rows: int
    title: str
    denormalise: Callable[..., DenormalisedCycle]
    speed_pct_range: tuple[float, float] = SPEED_PCT_RANGE
    torque_pct_range: tuple[float, float] = TORQUE_PCT_RANGE


REGULATIONS: dict[str, Regulation] = {}


def register_regulation(regulation: Regulation, *, replace: bool = False) -> None:
    """Add ``regulation`` to :data:`REGULATIONS` (refuses to overwrite unless ``replace``)."""
    key = regulation.name.strip().lower()
    if key in REGULATIONS and not replace:
        raise InputError("<regulations>", "name", "a regulation name not yet registered", key)
    if regulation.n_rows < 1:
        raise InputError("<regulations>", "n_rows", "a positive row count", regulation.n_rows)
    REGULATIONS[key] = regulation


def get_regulation(name: str) -> Regulation:
    """Registered regulation by name (case-insensitive)."""
    key = str(name).strip().lower()
    if key not in REGULATIONS:
        raise InputError("<regulations>", "regulation", f"one of {sorted(REGULATIONS)}", name)
    return REGULATIONS[key]


register_regulation(Regulation(
    "whtc", 1800, "World Harmonized Transient Cycle (UN GTR No. 4 / UN R49 Annex 1)",
    denormalise_whtc,
))
register_regulation(Regulation(
    "ftp", 1200, "US heavy-duty engine FTP, compression ignition (40 CFR 86 App. I / 1036 App. B)",
    denormalise_ftp,
))


def load_cycle(path: str | os.PathLike, regulation: str) -> NormalisedCycle:
    """Read and validate a normalised cycle file for a registered ``regulation`` ('whtc',
    'ftp', ...): expected length and value ranges come from the registry."""
    reg = get_regulation(regulation)
    return read_cycle_table(path, regulation=reg.name, n_rows=reg.n_rows,
                            speed_pct_range=reg.speed_pct_range,
                            torque_pct_range=reg.torque_pct_range)


def denormalise(cycle: NormalisedCycle, curve: FullLoadCurve, **options) -> DenormalisedCycle:
    """Denormalise with the function registered for ``cycle.regulation``; ``options`` (e.g.
    ``motoring="motoring_curve"``, FTP ``edition``/``f_ntest_rpm``) are passed on."""
    return get_regulation(cycle.regulation).denormalise(cycle, curve, **options)


# --------------------------------------------------------------------------------------------
# Resampling to the controller period
# --------------------------------------------------------------------------------------------

_TRACE_COLUMNS = ("t_s", "speed_rpm", "torque_nm", "motoring")


def resample(cycle: DenormalisedCycle | pd.DataFrame, dt_s: float = 0.02,
             t_start_s: float | None = None, t_end_s: float | None = None) -> pd.DataFrame:
    """Resample a 1 Hz denormalised cycle to period ``dt_s`` [s] on the window
    [t_start_s, t_end_s) (default: the whole cycle, [t_first, t_last + 1)).

    Speed and torque are interpolated linearly between the 1 Hz points: the regulations define
    only 1 Hz reference points and test-bench controllers ramp linearly between set points;
    linear interpolation reproduces every 1 Hz point exactly and cannot overshoot (no speed
    below idle, no torque beyond its neighbours). After the last point (its second [t_last,
    t_last + 1)) the last values are held. The motoring flag is held from the previous second.
    Returns a DataFrame with ``t_s``, ``speed_rpm``, ``torque_nm``, ``motoring``; shape (k, 4).
    """
    src = "<resample>"
    df = cycle.table if isinstance(cycle, DenormalisedCycle) else cycle
    if isinstance(cycle, DenormalisedCycle):
        src = cycle.source
    missing = [c for c in _TRACE_COLUMNS if c not in df.columns]
    if missing:
        raise InputError(src, missing[0], f"columns {list(_TRACE_COLUMNS)}", "missing")
    t = df["t_s"].to_numpy(dtype=float)
    if t.size == 0 or not np.array_equal(t, t[0] + np.arange(t.size)):
        raise InputError(src, "t_s", "1 Hz times increasing by exactly 1 s", "irregular")
    dt_s = float(dt_s)
    if not (math.isfinite(dt_s) and 0.0 < dt_s <= 1.0):
        raise InputError(src, "dt_s", "a period in (0, 1] s", dt_s)
    t_lo, t_hi = float(t[0]), float(t[-1]) + 1.0
    t0 = t_lo if t_start_s is None else float(t_start_s)
    t1 = t_hi if t_end_s is None else float(t_end_s)
    if not t_lo <= t0 < t_hi:
        raise InputError(src, "t_start_s", f"a start time in [{t_lo}, {t_hi}) s", t0)
    if not t0 < t1 <= t_hi:
        raise InputError(src, "t_end_s", f"an end time in ({t0}, {t_hi}] s", t1)

    n = int(math.ceil((t1 - t0) / dt_s - 1e-9))
    k = np.arange(n)
    per_second = round(1.0 / dt_s)
    if abs(per_second * dt_s - 1.0) < 1e-12:
        # k / 50 is exact at whole seconds, so the 1 Hz points are hit bit-for-bit.
        tt = t0 + k / per_second
    else:
        tt = t0 + k * dt_s
    tt = tt[tt < t1]
    speed = np.interp(tt, t, df["speed_rpm"].to_numpy(dtype=float))
    torque = np.interp(tt, t, df["torque_nm"].to_numpy(dtype=float))
    idx = np.clip(np.floor(tt - t[0] + 1e-9).astype(np.int64), 0, t.size - 1)
    mot = df["motoring"].to_numpy(dtype=bool)[idx]
    return pd.DataFrame({"t_s": tt, "speed_rpm": speed, "torque_nm": torque, "motoring": mot})
