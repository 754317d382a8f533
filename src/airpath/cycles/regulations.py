"""Regulations: WHTC and US FTP denormalisation (cycle in % to engine speed and torque).

Pipeline (rules in ``resources/cycles/SOURCES.md``)::

    cycle = load_cycle(path, "whtc")            # validated 1 Hz normalised table
    den = denormalise(cycle, curve)             # rpm / N m at 1 Hz, den.speeds: characteristic

The built-in regulations are a fixed, read-only mapping (:data:`REGULATIONS`); the config
schema offers the same names. Time convention: ``t_s`` is the cycle's own time (the table's
``time_s``, first row at 1 s); each 1 Hz record covers [t, t + 1). Sign convention: motoring
torque is negative (torque the dynamometer puts into the engine).

US FTP edition: the maximum test speed follows the *current* 40 CFR 1065.610(a) text as
summarised in SOURCES.md; ``edition="legacy"`` gives the earlier rule (see
:func:`airpath.cycles.full_load.ftp_max_test_speed`). The regulation text itself was not
available to this project, so the amendment date of the current rule is not recorded here. No
FTP table ships with the project (none faithful was found; none is invented).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
import pandas as pd

from airpath.cycles.full_load import FullLoadCurve, ftp_max_test_speed, whtc_characteristic_speeds
from airpath.cycles.table import (
    SPEED_PCT_RANGE,
    TORQUE_PCT_RANGE,
    NormalisedCycle,
    read_cycle_table,
)
from airpath.errors import InputError

__all__ = [
    "DEFAULT_MOTORING",
    "MOTORING_RULES",
    "REGULATIONS",
    "WHTC_SPEED_FACTOR",
    "DenormalisedCycle",
    "Regulation",
    "denormalise",
    "denormalise_ftp",
    "denormalise_whtc",
    "ftp_speed_rpm",
    "get_regulation",
    "load_cycle",
    "motoring_torque_nm",
    "whtc_speed_rpm",
]

# GTR 4 / R49: n_ref = n_norm/100 * (0.45 n_lo + 0.45 n_pref + 0.10 n_hi - n_idle) * 2.0327 + n_idle
WHTC_SPEED_FACTOR = 2.0327
# Motoring option (1): reference torque = -40 % of the full-load torque at that speed.
_MOTORING_FULL_LOAD_FRACTION = -0.40

MOTORING_RULES = ("minus_40pct", "motoring_curve", "idle_to_n_hi")
DEFAULT_MOTORING = "minus_40pct"

# Tolerance when checking that a denormalised speed lies on the mapped curve (float rounding).
_SPEED_TOL_RPM = 1e-6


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

@dataclass(frozen=True)
class Regulation:
    """A cycle regulation: its ``name``, expected ``n_rows`` at 1 Hz, a ``title``, its
    ``denormalise(cycle, curve, **options)`` function and the allowed normalised ranges [%]."""

    name: str
    n_rows: int
    title: str
    denormalise: Callable[..., DenormalisedCycle]
    speed_pct_range: tuple[float, float] = SPEED_PCT_RANGE
    torque_pct_range: tuple[float, float] = TORQUE_PCT_RANGE


# Read-only: the two regulations are the only ones the study (and its config schema) knows.
REGULATIONS: Mapping[str, Regulation] = MappingProxyType({
    "whtc": Regulation(
        "whtc", 1800, "World Harmonized Transient Cycle (UN GTR No. 4 / UN R49 Annex 1)",
        denormalise_whtc,
    ),
    "ftp": Regulation(
        "ftp", 1200,
        "US heavy-duty engine FTP, compression ignition (40 CFR 86 App. I / 1036 App. B)",
        denormalise_ftp,
    ),
})


def get_regulation(name: str, source: str = "<regulations>") -> Regulation:
    """The regulation called ``name`` (case-insensitive); InputError on field ``regulation``
    (from ``source``) naming the known ones otherwise."""
    key = str(name).strip().lower()
    if key not in REGULATIONS:
        raise InputError(source, "regulation", f"one of {sorted(REGULATIONS)}", name)
    return REGULATIONS[key]


def load_cycle(path: str | os.PathLike, regulation: str) -> NormalisedCycle:
    """Read and validate a normalised cycle file for ``regulation`` ('whtc' or 'ftp'): expected
    length and value ranges come from :data:`REGULATIONS`."""
    reg = get_regulation(regulation, source=str(path))
    return read_cycle_table(path, regulation=reg.name, n_rows=reg.n_rows,
                            speed_pct_range=reg.speed_pct_range,
                            torque_pct_range=reg.torque_pct_range)


def denormalise(cycle: NormalisedCycle, curve: FullLoadCurve, **options) -> DenormalisedCycle:
    """Denormalise with the function of ``cycle.regulation``; ``options`` (e.g.
    ``motoring="motoring_curve"``, FTP ``edition``/``f_ntest_rpm``) are passed on."""
    reg = get_regulation(cycle.regulation, source=cycle.source)
    return reg.denormalise(cycle, curve, **options)
