"""Tests of airpath.cycles: WHTC fingerprints, characteristic speeds, denormalisation,
motoring rules, input validation, resampling.

Expected values are computed here independently of the module: by hand (closed forms on
piecewise-linear curves) or by brute force on a dense grid.
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import jsonschema
import numpy as np
import pandas as pd
import pytest
import yaml

from airpath.cycles.full_load import (
    FullLoadCurve,
    ftp_max_test_speed,
    full_load_curve_from_maps,
    whtc_characteristic_speeds,
)
from airpath.cycles.regulations import (
    MOTORING_RULES,
    REGULATIONS,
    DenormalisedCycle,
    denormalise,
    denormalise_ftp,
    denormalise_whtc,
    ftp_speed_rpm,
    get_regulation,
    load_cycle,
    motoring_torque_nm,
    whtc_speed_rpm,
)
from airpath.cycles.resample import resample
from airpath.cycles.table import HEADER, NormalisedCycle, read_cycle_table
from airpath.cycles.trajectory import cycle_trajectory
from airpath.engine.torque import OperatingMaps
from airpath.errors import InputError

ROOT = Path(__file__).parents[1]
WHTC_CSV = ROOT / "resources" / "cycles" / "whtc.csv"
WHTC_SHA256 = "2becdcd9fa52a77a976dfb357ba6aaaf1705348aba1750c95c6ad2d062e99298"
FT_LB_NM = 1.3558179483314004  # 1 ft*lbf in N m


# ---------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------


def _write(path: Path, lines: list[str], *, header: str | None = HEADER, newline: str = "\n",
           prefix: bytes = b"") -> Path:
    body = ([header] if header is not None else []) + lines
    path.write_bytes(prefix + (newline.join(body) + newline).encode())
    return path


def _rows(n: int, special: dict[int, tuple[str, str]] | None = None) -> list[str]:
    """n rows of a valid table (10 % / 20 %, motoring at t = 5), with overrides per time."""
    special = special or {}
    out = []
    for t in range(1, n + 1):
        s, q = special.get(t, ("10.0", "M" if t == 5 else "20.0"))
        out.append(f"{t},{s},{q}")
    return out


@pytest.fixture(scope="module")
def whtc() -> NormalisedCycle:
    return load_cycle(WHTC_CSV, "whtc")


def plateau_curve(n_idle: float = 600.0, **kw) -> FullLoadCurve:
    """1000 N m from 600 to 1500 rpm, then linearly down to 0 at 2500 rpm."""
    return FullLoadCurve(np.array([600.0, 1500.0, 2500.0]), np.array([1000.0, 1000.0, 0.0]),
                            n_idle, **kw)


def steep_curve() -> FullLoadCurve:
    """1000 N m from 600 to 1800 rpm, then linearly down to 0 at 2100 rpm (governor)."""
    return FullLoadCurve(np.array([600.0, 1800.0, 2100.0]), np.array([1000.0, 1000.0, 0.0]),
                            600.0)


def _upper_root(a: float, c: float) -> float:
    """Larger root of n^2 - a n + c = 0."""
    return (a + np.sqrt(a * a - 4.0 * c)) / 2.0


# ---------------------------------------------------------------------------------------------
# WHTC table: fingerprints from SOURCES.md
# ---------------------------------------------------------------------------------------------


def test_whtc_file_sha256():
    assert hashlib.sha256(WHTC_CSV.read_bytes()).hexdigest() == WHTC_SHA256


def test_whtc_shape_time_and_provenance(whtc):
    assert len(whtc) == 1800
    np.testing.assert_array_equal(whtc.time_s, np.arange(1, 1801))
    assert whtc.regulation == "whtc"
    assert whtc.sha256 == WHTC_SHA256
    assert whtc.source == str(WHTC_CSV)
    assert not whtc.speed_pct.flags.writeable


def test_whtc_motoring_points_and_segments(whtc):
    m = whtc.motoring
    assert m.sum() == 401
    rising = np.sum(np.diff(np.r_[0, m.astype(int)]) == 1)
    assert rising == 65
    # 'M' is a flag, never a number: NaN exactly at the motoring points.
    np.testing.assert_array_equal(np.isnan(whtc.torque_pct), m)
    assert whtc.time_s[np.argmax(m)] == 28 and whtc.speed_pct[27] == 57.9
    assert whtc.speed_pct[m].min() == 0.0 and whtc.speed_pct[m].max() == 100.0


def test_whtc_sums(whtc):
    assert whtc.speed_pct.sum() == pytest.approx(66745.6, abs=1e-6)
    assert whtc.torque_pct[~whtc.motoring].sum() == pytest.approx(43013.2, abs=1e-6)
    assert whtc.speed_pct[:900].sum() == pytest.approx(26231.7, abs=1e-6)
    zero = (whtc.speed_pct == 0.0) & (whtc.torque_pct == 0.0)
    assert zero.sum() == 293


def test_whtc_first_last_and_extreme_rows(whtc):
    s, q = whtc.speed_pct, whtc.torque_pct
    assert np.all(s[:6] == 0.0) and np.all(q[:6] == 0.0)
    assert (s[6], q[6]) == (1.5, 8.9)
    assert (s[7], q[7]) == (15.8, 30.9)
    assert (s[8], q[8]) == (27.4, 1.3)
    assert (s[-1], q[-1]) == (0.0, 0.0)
    np.testing.assert_array_equal(whtc.time_s[s == 100.0], [1234])
    assert whtc.motoring[1233]
    np.testing.assert_array_equal(
        whtc.time_s[q == 100.0], [476, 1314, 1315, 1316, 1342, 1351, 1394, 1405, 1406, 1440,
                                  1441, 1442])


# ---------------------------------------------------------------------------------------------
# Characteristic speeds
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("n_idle", [600.0, 700.0])
def test_whtc_speeds_piecewise_linear_by_hand(n_idle):
    # P = k n below 1500 rpm, P = k n (2500 - n)/1000 above: P_max = 1500 k at 1500 rpm.
    sp = whtc_characteristic_speeds(plateau_curve(n_idle))
    assert sp["n_pmax_rpm"] == pytest.approx(1500.0, abs=1e-6)
    assert sp["p_max_kw"] == pytest.approx(1000.0 * 1500.0 * 2 * np.pi / 60 / 1e3, rel=1e-12)
    assert sp["n_lo_rpm"] == pytest.approx(0.55 * 1500.0, abs=1e-6)  # 825 rpm, plateau side
    n_hi = _upper_root(2500.0, 0.70 * 1500.0 * 1000.0)  # 1965.89 rpm
    n_95h = _upper_root(2500.0, 0.95 * 1500.0 * 1000.0)  # 1620.81 rpm
    assert sp["n_hi_rpm"] == pytest.approx(n_hi, abs=1e-6)
    assert sp["n_95h_rpm"] == pytest.approx(n_95h, abs=1e-6)
    # Torque area from idle (in units of 1000 N m rpm): plateau + triangle part up to n_95h.
    area = (1500.0 - n_idle) + (2500.0 * (n_95h - 1500.0) - (n_95h**2 - 1500.0**2) / 2) / 1000
    assert 0.51 * area < 1500.0 - n_idle  # so n_pref lies on the plateau
    assert sp["n_pref_rpm"] == pytest.approx(n_idle + 0.51 * area, abs=1e-6)
    assert sp["n_idle_rpm"] == n_idle


def test_whtc_speeds_constant_power_curve():
    # Constant torque 600..1200 rpm, constant power 1200..2000 rpm (10 rpm mapping points),
    # governor line to 0 N m at 2400 rpm: then P/P_max = n (2400 - n) / 800000 above 2000 rpm.
    p_w = 200e3
    w = lambda n: n * 2 * np.pi / 60  # noqa: E731
    n_cp = np.arange(1200.0, 2000.0 + 1, 10.0)
    speed = np.r_[600.0, n_cp, 2400.0]
    torque = np.r_[p_w / w(1200.0), p_w / w(n_cp), 0.0]
    sp = whtc_characteristic_speeds(FullLoadCurve(speed, torque, 600.0))
    # Chords of T = P/w lie slightly above it (1/n convex): between mapping points n1, n2 the
    # power exceeds P by up to (n2 - n1)^2 / (4 n1 n2) = 1.7e-5 relative at 1200 rpm.
    assert sp["p_max_kw"] == pytest.approx(200.0, rel=2e-5)
    assert sp["n_lo_rpm"] == pytest.approx(0.55 * 1200.0, abs=0.05)
    assert sp["n_95h_rpm"] == pytest.approx(_upper_root(2400.0, 0.95 * 800000.0), abs=0.05)
    assert sp["n_hi_rpm"] == pytest.approx(_upper_root(2400.0, 0.70 * 800000.0), abs=0.05)


def _brute_force_ftp(curve_t, n_lo, n_hi, current=True):
    """f_ntest on a ~1e6-point grid of the analytic curve, crossings by linear interpolation
    (a point count that puts no grid point exactly on a round crossing speed)."""
    n = np.linspace(n_lo, n_hi, 1_000_003)
    p = curve_t(n) * n
    p_max = p.max()

    def crossings(y, level):
        d = y - level
        i = np.nonzero(d[:-1] * d[1:] < 0)[0]
        return n[i] - d[i] * (n[i + 1] - n[i]) / (d[i + 1] - d[i])

    c = crossings(p, 0.98 * p_max)
    f_npmax = 0.5 * (c[0] + c[-1]) if current else n[np.argmax(p)]
    s = (n / f_npmax) ** 2 + (p / p_max) ** 2
    c = crossings(s, 0.98 * s.max())
    f_ntest = 0.5 * (c[0] + c[-1]) if current else n[np.argmax(s)]
    return f_npmax, f_ntest


@pytest.mark.parametrize("edition", ["current", "legacy"])
def test_ftp_max_test_speed_against_brute_force(edition):
    curve = steep_curve()
    res = ftp_max_test_speed(curve, edition)
    f_npmax, f_ntest = _brute_force_ftp(curve.torque_max, 600.0, 2100.0, edition == "current")
    assert res["f_npmax_rpm"] == pytest.approx(f_npmax, abs=0.01)
    assert res["f_ntest_rpm"] == pytest.approx(f_ntest, abs=0.01)
    assert res["f_nidle_rpm"] == 600.0
    if edition == "current":
        # By hand: 98 % P_max at 0.98*1800 = 1764 rpm and on the governor line.
        assert res["f_npmax_rpm"] == pytest.approx(
            0.5 * (1764.0 + _upper_root(2100.0, 0.98 * 300.0 * 1800.0)), abs=1e-6)
    else:
        assert res["f_npmax_rpm"] == pytest.approx(1800.0, abs=1e-6)


def test_ftp_max_test_speed_single_crossing_uses_speed_of_maximum():
    # Slow torque drop: the sum of squares still rises at the end of the map (2500 rpm), so
    # 98 % of its maximum is crossed only once -> f_ntest is the speed of the maximum itself.
    res = ftp_max_test_speed(plateau_curve())
    assert res["f_ntest_rpm"] == pytest.approx(2500.0, abs=1e-6)


def test_ftp_unknown_edition():
    with pytest.raises(InputError) as e:
        ftp_max_test_speed(steep_curve(), "1999")
    assert e.value.field == "edition"


def test_curve_not_covering_characteristic_speeds():
    # Map ends at 1700 rpm where power is still ~ 80 % of P_max: n_hi lies beyond the map.
    short = FullLoadCurve([600.0, 1500.0, 1700.0], [1000.0, 1000.0, 700.0], 600.0)
    with pytest.raises(InputError, match="n_hi"):
        whtc_characteristic_speeds(short)
    # Map starts at 1000 rpm, already above 55 % of P_max: n_lo lies below the map.
    late = FullLoadCurve([1000.0, 1500.0, 2500.0], [1000.0, 1000.0, 0.0], 1000.0)
    with pytest.raises(InputError, match="n_lo"):
        whtc_characteristic_speeds(late)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(speed_rpm=[600, 1500, 1400], torque_max_nm=[1, 2, 3], n_idle_rpm=600),
         "speed_rpm[2]"),
        (dict(speed_rpm=[600, 1500], torque_max_nm=[1, 2, 3], n_idle_rpm=600), "torque_max_nm"),
        (dict(speed_rpm=[600, 1500], torque_max_nm=[1, -2], n_idle_rpm=600), "torque_max_nm[1]"),
        (dict(speed_rpm=[600, np.nan], torque_max_nm=[1, 2], n_idle_rpm=600), "speed_rpm[1]"),
        (dict(speed_rpm=[600, 1500], torque_max_nm=[1, 2], n_idle_rpm=500), "n_idle_rpm"),
        (dict(speed_rpm=[600], torque_max_nm=[1], n_idle_rpm=600), "speed_rpm"),
        (dict(speed_rpm=[600, 1500], torque_max_nm=[1, 2], n_idle_rpm=600,
              motoring_speed_rpm=[600, 1500], motoring_torque_nm=[-10, 5]),
         "motoring_torque_nm[1]"),
        (dict(speed_rpm=[600, 1500], torque_max_nm=[1, 2], n_idle_rpm=600,
              motoring_speed_rpm=[600, 1500]), "motoring_torque_nm"),
    ],
)
def test_full_load_curve_validation(kwargs, field):
    with pytest.raises(InputError) as e:
        FullLoadCurve(**kwargs)
    assert e.value.field == field


# ---------------------------------------------------------------------------------------------
# Denormalisation formulas and end to end
# ---------------------------------------------------------------------------------------------


def test_whtc_speed_formula_by_hand():
    # span = 0.45*1000 + 0.45*1300 + 0.10*2200 - 600 = 655 rpm; * 2.0327 = 1331.4185 rpm
    n = whtc_speed_rpm([0.0, 50.0, 100.0], 600.0, 1000.0, 1300.0, 2200.0)
    np.testing.assert_allclose(n, [600.0, 1265.70925, 1931.4185], rtol=0, atol=1e-9)


def test_ftp_speed_formula_regulation_examples():
    # 40 CFR 1065.610: 85 %, f_ntest 2364, f_nidle 650 -> 2107 r/min.
    assert round(float(ftp_speed_rpm(85.0, 2364.0, 650.0))) == 2107
    # 40 CFR 86.1333: f_ntest 3800, idle 600 -> 1829 rpm (SOURCES gives the result, not the
    # percentage: 38.4 % is the value that gives 1828.8 rpm).
    assert float(ftp_speed_rpm(38.4, 3800.0, 600.0)) == pytest.approx(1828.8, abs=1e-9)
    assert float(ftp_speed_rpm(0.0, 3800.0, 600.0)) == 600.0


def test_denormalise_whtc_end_to_end(whtc):
    curve = plateau_curve()
    den = denormalise(whtc, curve)
    sp = whtc_characteristic_speeds(curve)
    assert den.speeds == sp
    tab = den.table
    assert list(tab.columns) == ["t_s", "speed_rpm", "torque_nm", "motoring"]
    assert len(tab) == 1800 and tab["motoring"].dtype == bool
    np.testing.assert_array_equal(tab["t_s"], np.arange(1.0, 1801.0))
    span = (0.45 * sp["n_lo_rpm"] + 0.45 * sp["n_pref_rpm"] + 0.10 * sp["n_hi_rpm"] - 600.0)
    # t = 8: 15.8 % / 30.9 %; the speed lies on the plateau -> 1000 N m available.
    n8 = 0.158 * span * 2.0327 + 600.0
    assert tab["speed_rpm"].iloc[7] == pytest.approx(n8, abs=1e-9)
    assert tab["torque_nm"].iloc[7] == pytest.approx(309.0, abs=1e-9)
    # t = 1: idle, zero torque; nothing below idle anywhere.
    assert tab["speed_rpm"].iloc[0] == 600.0 and tab["torque_nm"].iloc[0] == 0.0
    assert tab["speed_rpm"].min() >= 600.0
    # t = 1234: 100 % speed, a motoring point: -40 % of the full-load torque there.
    n100 = span * 2.0327 + 600.0
    assert tab["speed_rpm"].iloc[1233] == pytest.approx(n100, abs=1e-9)
    assert tab["torque_nm"].iloc[1233] == pytest.approx(-0.4 * curve.torque_max(n100), abs=1e-9)
    mot = tab["motoring"].to_numpy()
    np.testing.assert_array_equal(mot, whtc.motoring)
    assert np.all(tab["torque_nm"].to_numpy()[mot] <= 0.0)
    assert np.all(tab["torque_nm"].to_numpy()[~mot] >= 0.0)
    assert np.isfinite(tab.to_numpy(dtype=float)).all()


def test_denormalised_metadata_round_trips(whtc):
    den = denormalise(whtc, plateau_curve())
    meta = den.metadata()
    assert all(isinstance(k, str) and isinstance(v, str) for k, v in meta.items())
    assert meta["cycle_regulation"] == "whtc" and meta["cycle_sha256"] == WHTC_SHA256
    assert meta["cycle_motoring_rule"] == "minus_40pct"
    assert float(meta["cycle_n_pref_rpm"]) == den.speeds["n_pref_rpm"]


def _ftp_table(tmp_path: Path) -> Path:
    """A synthetic (not the regulation's!) 1200-row FTP-format table with hand-checked points."""
    special = {10: ("85.0", "50.0"), 11: ("38.4", "82.0"), 12: ("100.0", "100.0"),
               13: ("50.0", "M"), 14: ("0.0", "M")}
    lines = []
    for t in range(1, 1201):
        s, q = special.get(t, ("0.0", "0.0"))
        lines.append(f"{t},{s},{q}")
    return _write(tmp_path / "ftp_synthetic.csv", lines)


def test_denormalise_ftp_declared_test_speed_examples(tmp_path):
    cyc = load_cycle(_ftp_table(tmp_path), "ftp")
    assert len(cyc) == 1200 and cyc.regulation == "ftp"
    # 1065.610 example: f_ntest 2364, f_nidle 650 -> 85 % gives 2107 r/min.
    flat = FullLoadCurve([650.0, 2500.0], [800.0, 800.0], 650.0)
    tab = denormalise(cyc, flat, f_ntest_rpm=2364.0).table
    assert round(tab["speed_rpm"].iloc[9]) == 2107
    assert tab["torque_nm"].iloc[9] == pytest.approx(400.0, abs=1e-9)
    # 86.1333 example: 3800 / 600 rpm, 358 ft*lb available, 82 % -> 294 ft*lb at 1829 rpm.
    t358 = 358.0 * FT_LB_NM
    flat = FullLoadCurve([600.0, 4000.0], [t358, t358], 600.0)
    den = denormalise(cyc, flat, f_ntest_rpm=3800.0)
    assert den.speeds["f_ntest_rpm"] == 3800.0 and den.speeds["f_nidle_rpm"] == 600.0
    tab = den.table
    assert round(tab["speed_rpm"].iloc[10]) == 1829
    assert round(tab["torque_nm"].iloc[10] / FT_LB_NM) == 294
    assert tab["speed_rpm"].iloc[11] == pytest.approx(3800.0, abs=1e-9)
    assert tab["speed_rpm"].iloc[0] == 600.0 and tab["torque_nm"].iloc[0] == 0.0
    # motoring (default -40 %) at 50 % and 0 % speed
    assert tab["torque_nm"].iloc[12] == pytest.approx(-0.4 * t358, abs=1e-9)
    assert tab["torque_nm"].iloc[13] == pytest.approx(-0.4 * t358, abs=1e-9)


def test_denormalise_ftp_measured_test_speed(tmp_path):
    cyc = load_cycle(_ftp_table(tmp_path), "ftp")
    curve = steep_curve()
    den = denormalise(cyc, curve)
    f_ntest = ftp_max_test_speed(curve)["f_ntest_rpm"]
    assert den.speeds["f_ntest_rpm"] == f_ntest
    tab = den.table
    assert tab["speed_rpm"].iloc[11] == pytest.approx(f_ntest, abs=1e-9)  # 100 % speed
    assert tab["torque_nm"].iloc[11] == pytest.approx(curve.torque_max(f_ntest), abs=1e-9)
    legacy = denormalise(cyc, curve, edition="legacy")
    assert legacy.speeds["f_ntest_rpm"] == ftp_max_test_speed(curve, "legacy")["f_ntest_rpm"]


def test_cycle_beyond_mapped_speed_is_refused(tmp_path):
    cyc = load_cycle(_ftp_table(tmp_path), "ftp")
    flat = FullLoadCurve([600.0, 3000.0], [500.0, 500.0], 600.0)
    with pytest.raises(InputError) as e:
        denormalise(cyc, flat, f_ntest_rpm=3800.0)  # 100 % -> 3800 rpm > 3000 rpm mapped
    assert e.value.field == "speed_rpm" and "time_s 10" in str(e.value)  # 85 % -> 3320 rpm


# ---------------------------------------------------------------------------------------------
# Motoring rules
# ---------------------------------------------------------------------------------------------


def _motoring_curve() -> FullLoadCurve:
    # Deliberately curved motoring map so that the three rules give different torques.
    return plateau_curve(motoring_speed_rpm=[600.0, 1200.0, 2500.0],
                         motoring_torque_nm=[-40.0, -100.0, -160.0])


def test_motoring_rules_values():
    curve = _motoring_curve()
    n = np.array([600.0, 900.0, 1800.0])
    np.testing.assert_allclose(motoring_torque_nm(n, curve, "minus_40pct"),
                               -0.4 * np.array([1000.0, 1000.0, 700.0]), atol=1e-12)
    np.testing.assert_allclose(motoring_torque_nm(n, curve, "motoring_curve"),
                               [-40.0, -70.0, -100.0 - 60.0 * 600.0 / 1300.0], atol=1e-12)
    n_hi = 2000.0
    m_hi = -100.0 - 60.0 * 800.0 / 1300.0
    expected = -40.0 + (m_hi + 40.0) * (n - 600.0) / (n_hi - 600.0)
    np.testing.assert_allclose(motoring_torque_nm(n, curve, "idle_to_n_hi", n_hi), expected,
                               atol=1e-12)


@pytest.mark.parametrize("rule", MOTORING_RULES)
def test_motoring_rules_in_whtc_denormalisation(whtc, rule):
    curve = _motoring_curve()
    den = denormalise(whtc, curve, motoring=rule)
    tab = den.table
    mot = tab["motoring"].to_numpy()
    n = tab["speed_rpm"].to_numpy()[mot]
    expected = motoring_torque_nm(n, curve, rule, den.speeds["n_hi_rpm"])
    np.testing.assert_array_equal(tab["torque_nm"].to_numpy()[mot], expected)
    assert den.motoring_rule == rule and np.all(expected < 0)
    # non-motoring points do not depend on the rule
    ref = denormalise(whtc, curve).table
    np.testing.assert_array_equal(tab["torque_nm"].to_numpy()[~mot],
                                  ref["torque_nm"].to_numpy()[~mot])


def test_motoring_rule_errors(whtc):
    with pytest.raises(InputError) as e:
        denormalise(whtc, plateau_curve(), motoring="zero")
    assert e.value.field == "motoring"
    for rule in ("motoring_curve", "idle_to_n_hi"):
        with pytest.raises(InputError) as e:
            denormalise(whtc, plateau_curve(), motoring=rule)
        assert e.value.field == "motoring_torque_nm"
    short = plateau_curve(motoring_speed_rpm=[600.0, 1000.0], motoring_torque_nm=[-40.0, -80.0])
    with pytest.raises(InputError) as e:
        denormalise(whtc, short, motoring="motoring_curve")
    assert e.value.field == "motoring_speed_rpm"


# ---------------------------------------------------------------------------------------------
# Bad input files
# ---------------------------------------------------------------------------------------------

_OK = _rows(1800)


def _with(t: int, line: str) -> list[str]:
    rows = list(_OK)
    rows[t - 1] = line
    return rows


BAD_FILES = {
    # name: (lines, write options, expected field substring)
    "wrong_header": (_OK, dict(header="time,speed,torque"), "header"),
    "header_case": (_OK, dict(header="Time_s,speed_pct,torque_pct"), "header"),
    "missing_header": (_OK, dict(header=None), "header"),
    "header_stray_column": (_OK, dict(header=HEADER + ",extra"), "header"),
    "bom": (_OK, dict(prefix=b"\xef\xbb\xbf"), "<encoding>"),
    "crlf": (_OK, dict(newline="\r\n"), "line 1"),
    "stray_column": (_with(17, "17,10.0,20.0,5"), {}, "column 4 row 17"),
    "trailing_comma": (_with(17, "17,10.0,20.0,"), {}, "column 4 row 17"),
    "missing_field": (_with(17, "17,10.0"), {}, "torque_pct row 17"),
    "empty_speed": (_with(17, "17,,20.0"), {}, "speed_pct row 17"),
    "empty_torque": (_with(17, "17,10.0,"), {}, "torque_pct row 17"),
    "empty_time": (_with(17, ",10.0,20.0"), {}, "time_s row 17"),
    "blank_line": (_with(17, ""), {}, "row 17"),
    "non_numeric_speed": (_with(17, "17,x,20.0"), {}, "speed_pct row 17"),
    "nan_speed": (_with(17, "17,nan,20.0"), {}, "speed_pct row 17"),
    "spaced_speed": (_with(17, "17, 10.0,20.0"), {}, "speed_pct row 17"),
    "non_numeric_torque": (_with(17, "17,10.0,abc"), {}, "torque_pct row 17"),
    "lower_case_m": (_with(17, "17,10.0,m"), {}, "torque_pct row 17"),
    "inf_torque": (_with(17, "17,10.0,inf"), {}, "torque_pct row 17"),
    "non_integer_time": (_with(17, "17.0,10.0,20.0"), {}, "time_s row 17"),
    "speed_above_range": (_with(17, "17,105.1,20.0"), {}, "speed_pct row 17"),
    "speed_negative": (_with(17, "17,-0.1,20.0"), {}, "speed_pct row 17"),
    "torque_above_range": (_with(17, "17,10.0,100.1"), {}, "torque_pct row 17"),
    "torque_negative": (_with(17, "17,10.0,-1"), {}, "torque_pct row 17"),
    "gap": (_OK[:99] + _OK[100:] + ["1801,0.0,0.0"], {}, "time_s row 100"),
    "duplicate_time": (_OK[:100] + ["100,10.0,20.0"] + _OK[100:-1], {}, "time_s row 101"),
    "decreasing_time": (_with(17, "3,10.0,20.0"), {}, "time_s row 17"),
    "not_starting_at_1": ([f"{t + 1},10.0,20.0" for t in range(1, 1801)], {}, "time_s row 1"),
    "too_short": (_OK[:-1], {}, "rows"),
    "too_long": (_OK + ["1801,0.0,0.0"], {}, "rows"),
    "ftp_length_as_whtc": (_OK[:1200], {}, "rows"),
    "empty_file": ([], dict(header=None), "header"),
    "header_only": ([], {}, "rows"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_cycle_file_raises_input_error_naming_file_and_field(tmp_path, case):
    lines, opts, field = BAD_FILES[case]
    path = tmp_path / f"{case}.csv"
    if case == "empty_file":
        path.write_bytes(b"")
    else:
        _write(path, lines, **opts)
    with pytest.raises(InputError) as e:
        load_cycle(path, "whtc")
    err = e.value
    assert err.source == str(path) and str(path) in str(err)
    assert field in err.field, (case, err.field, str(err))
    assert "expected" in str(err)


def test_bad_file_messages_are_specific(tmp_path):
    gap = _write(tmp_path / "gap.csv", BAD_FILES["gap"][0])
    with pytest.raises(InputError, match=r"time_s 100\.\.100 missing"):
        load_cycle(gap, "whtc")
    dup = _write(tmp_path / "dup.csv", BAD_FILES["duplicate_time"][0])
    with pytest.raises(InputError, match="time_s 100 is duplicated"):
        load_cycle(dup, "whtc")
    bom = _write(tmp_path / "bom.csv", _OK, prefix=b"\xef\xbb\xbf")
    with pytest.raises(InputError, match="BOM"):
        load_cycle(bom, "whtc")
    short = _write(tmp_path / "short.csv", _OK[:1799])
    with pytest.raises(InputError, match="1800 data rows for regulation 'whtc'"):
        load_cycle(short, "whtc")
    # the time of the offending row is named too
    bad = _write(tmp_path / "bad.csv", _with(17, "17,x,20.0"))
    with pytest.raises(InputError, match=r"speed_pct row 17 \(line 18, time_s 17\)"):
        load_cycle(bad, "whtc")


def test_missing_file(tmp_path):
    with pytest.raises(InputError) as e:
        load_cycle(tmp_path / "nope.csv", "whtc")
    assert e.value.field == "<file>" and "nope.csv" in str(e.value)


def test_lengths_follow_the_regulation(tmp_path):
    whtc_like = _write(tmp_path / "w.csv", _rows(1800))
    ftp_like = _write(tmp_path / "f.csv", _rows(1200))
    assert len(load_cycle(whtc_like, "WHTC")) == 1800
    assert len(load_cycle(ftp_like, "ftp")) == 1200
    with pytest.raises(InputError, match="1200 data rows for regulation 'ftp'"):
        load_cycle(whtc_like, "ftp")
    with pytest.raises(InputError, match="1800 data rows"):
        load_cycle(ftp_like, "whtc")


def test_regulations_are_the_two_built_ins_and_read_only(tmp_path):
    assert set(REGULATIONS) == {"whtc", "ftp"}
    assert get_regulation("whtc").n_rows == 1800 and get_regulation(" FTP ").n_rows == 1200
    assert get_regulation("whtc").denormalise is denormalise_whtc
    assert get_regulation("ftp").denormalise is denormalise_ftp
    with pytest.raises(TypeError):
        REGULATIONS["mini"] = get_regulation("ftp")  # no registration at run time
    with pytest.raises(dataclasses.FrozenInstanceError):
        get_regulation("whtc").n_rows = 30


def test_unknown_regulation_names_the_file_and_the_field(tmp_path):
    with pytest.raises(InputError) as e:
        load_cycle(WHTC_CSV, "nedc")
    assert e.value.field == "regulation" and e.value.source == str(WHTC_CSV)
    assert "['ftp', 'whtc']" in str(e.value) and "'nedc'" in str(e.value)
    # A table read for a regulation that does not exist cannot be denormalised either ...
    mini = _write(tmp_path / "mini.csv", _rows(30))
    with pytest.raises(InputError) as e:
        denormalise(read_cycle_table(mini, regulation="mini"), steep_curve())
    assert e.value.field == "regulation" and e.value.source == str(mini)
    # ... but the FTP denormaliser itself takes a table of any length.
    den = denormalise_ftp(read_cycle_table(mini, regulation="mini"), steep_curve(),
                          f_ntest_rpm=2000.0)
    assert den.regulation == "mini" and len(den.table) == 30
    assert den.table["speed_rpm"].iloc[0] == pytest.approx(0.1 * 1400.0 + 600.0)


# ---------------------------------------------------------------------------------------------
# Resampling
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def whtc_den(whtc) -> DenormalisedCycle:
    return denormalise(whtc, plateau_curve())


def test_resample_keeps_1hz_points_exactly(whtc_den):
    tr = resample(whtc_den, dt_s=0.02)
    assert len(tr) == 1800 * 50
    assert tr["t_s"].iloc[0] == 1.0 and tr["t_s"].iloc[-1] == pytest.approx(1800.98, abs=1e-9)
    on_grid = tr.iloc[::50].reset_index(drop=True)
    np.testing.assert_array_equal(on_grid["t_s"], whtc_den.table["t_s"])
    for col in ("speed_rpm", "torque_nm", "motoring"):
        np.testing.assert_array_equal(on_grid[col], whtc_den.table[col])
    np.testing.assert_allclose(np.diff(tr["t_s"]), 0.02, atol=1e-9)


def test_resample_interpolates_linearly_and_holds_flag(whtc_den):
    tr = resample(whtc_den, dt_s=0.02)
    tab = whtc_den.table
    # t = 27.5 lies between a driven point (27) and the first motoring point (28).
    i = int(round((27.5 - 1.0) / 0.02))
    assert tr["t_s"].iloc[i] == pytest.approx(27.5)
    for col in ("speed_rpm", "torque_nm"):
        mid = 0.5 * (tab[col].iloc[26] + tab[col].iloc[27])
        assert tr[col].iloc[i] == pytest.approx(mid, abs=1e-9)
    assert not tab["motoring"].iloc[26] and tab["motoring"].iloc[27]
    assert not tr["motoring"].iloc[i] and not tr["motoring"].iloc[i + 24]  # t = 27.98
    assert tr["motoring"].iloc[i + 25]  # t = 28.0
    # the whole flag trace is the 1 Hz flag held over each second
    np.testing.assert_array_equal(tr["motoring"], np.repeat(tab["motoring"].to_numpy(), 50))
    # last second holds the last point
    assert tr["speed_rpm"].iloc[-1] == tab["speed_rpm"].iloc[-1]


def test_resample_window(whtc_den):
    full = resample(whtc_den, dt_s=0.02)
    first = resample(whtc_den, dt_s=0.02, t_start_s=1.0, t_end_s=601.0)
    assert len(first) == 30000
    assert first["t_s"].iloc[0] == 1.0 and first["t_s"].max() < 601.0
    for col in first.columns:
        np.testing.assert_array_equal(first[col], full[col].iloc[:30000])
    mid = resample(whtc_den.table, dt_s=0.02, t_start_s=100.0, t_end_s=110.0)
    assert len(mid) == 500 and mid["t_s"].iloc[0] == 100.0 and mid["t_s"].iloc[-1] < 110.0
    np.testing.assert_array_equal(mid["speed_rpm"].iloc[::50],
                                  whtc_den.table["speed_rpm"].iloc[99:109])


@pytest.mark.parametrize(
    "kw, field",
    [
        (dict(t_start_s=0.0, t_end_s=600.0), "t_start_s"),
        (dict(t_start_s=1.0, t_end_s=1801.5), "t_end_s"),
        (dict(t_start_s=10.0, t_end_s=10.0), "t_end_s"),
        (dict(dt_s=0.0), "dt_s"),
        (dict(dt_s=2.0), "dt_s"),
    ],
)
def test_resample_bad_window(whtc_den, kw, field):
    with pytest.raises(InputError) as e:
        resample(whtc_den, **kw)
    assert e.value.field == field


def test_resample_rejects_irregular_table(whtc_den):
    tab = whtc_den.table.drop(index=5)
    with pytest.raises(InputError) as e:
        resample(tab)
    assert e.value.field == "t_s"


# ---------------------------------------------------------------------------------------------
# Trajectory (the library call of the workflow's cycle rule) and the configurable motoring rule
# ---------------------------------------------------------------------------------------------


def _toy_maps() -> OperatingMaps:
    """3 x 3 maps: torque 12 fuel - 60 N m at every speed (1020 N m at full load), set-points
    linear in speed and fuel."""
    speed, fuel = np.meshgrid([800.0, 1600.0, 2400.0], [10.0, 50.0, 90.0], indexing="ij")
    speed, fuel = speed.ravel(), fuel.ravel()
    return OperatingMaps(pd.DataFrame({
        "speed_rpm": speed, "fuel_mm3": fuel, "torque_nm": 12.0 * fuel - 60.0,
        "p_im_bar": 1.0 + fuel / 50.0, "x_egr": 0.3 - fuel / 500.0,
        "u_egr_pct": speed / 100.0, "u_vgt_pct": 40.0 + fuel / 10.0,
    }))


def test_trajectory_default_motoring_is_minus_40pct_of_full_load():
    maps = _toy_maps()
    traj = cycle_trajectory(WHTC_CSV, "whtc", maps, idle_speed_rpm=800.0,
                            governor_cutoff_rpm=3000.0, dt_s=0.02, t_start_s=1, t_end_s=601)
    tab = traj.table
    assert len(tab) == 600 * 50 and not tab.isna().any().any()
    curve = full_load_curve_from_maps(maps, 800.0, 3000.0)
    # On whole seconds the trace is the 1 Hz cycle itself (see the resampling tests).
    mot = tab[tab.motoring & np.isclose(tab.t_s % 1.0, 0.0)]
    assert len(mot) > 10
    np.testing.assert_array_equal(mot.torque_nm, -0.4 * curve.torque_max(mot.speed_rpm))
    assert (mot.fuel_mm3 == 10.0).all()  # below the lowest map torque: the grid's lowest fuel
    meta = traj.metadata()
    assert meta["cycle_motoring_rule"] == "minus_40pct" and meta["cycle_regulation"] == "whtc"
    sp = whtc_characteristic_speeds(curve)
    assert float(meta["cycle_n_hi_rpm"]) == sp["n_hi_rpm"]
    # the engine curve ends at the governor cut-off with zero torque, 1020 N m below it
    assert curve.torque_max(3000.0) == 0.0 and curve.torque_max(2400.0) == 1020.0


@pytest.mark.parametrize("rule", ["motoring_curve", "idle_to_n_hi"])
def test_engine_curve_has_no_motoring_curve_for_the_other_rules(rule):
    # Why the config offers only minus_40pct: the maps end at the grid's lowest fuel, so the
    # engine's full-load curve carries no motoring curve, which both other rules read.
    with pytest.raises(InputError) as e:
        cycle_trajectory(WHTC_CSV, "whtc", _toy_maps(), idle_speed_rpm=800.0,
                         governor_cutoff_rpm=3000.0, dt_s=0.02, motoring=rule)
    assert e.value.field == "motoring_torque_nm" and e.value.source == "engine full-load curve"
    assert rule in str(e.value)


def test_config_check_rejects_a_motoring_rule_the_engine_cannot_supply():
    """The schema the Snakefile validates against, before any job: only minus_40pct."""
    schema = yaml.safe_load((ROOT / "workflow" / "schemas" / "config.schema.yaml").read_text())
    config = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    validator = jsonschema.Draft202012Validator(schema)
    assert config["cycle_options"]["motoring"] == "minus_40pct"
    assert list(validator.iter_errors(config)) == []
    for rule in ("idle_to_n_hi", "motoring_curve"):
        config["cycle_options"]["motoring"] = rule
        errors = list(validator.iter_errors(config))
        assert [list(e.absolute_path) for e in errors] == [["cycle_options", "motoring"]]
        assert repr(rule) in errors[0].message and "'minus_40pct'" in errors[0].message
