"""The normalised cycle CSV: parsing and validation into a :class:`NormalisedCycle`.

Format (rules in ``resources/cycles/SOURCES.md``): header ``time_s,speed_pct,torque_pct``, one
row per second from ``time_s`` 1, speed in % and torque in % of the full-load torque, ``M`` in
the torque column at motoring points. Every defect raises :class:`InputError` naming the file,
the field (column, row, line) and what was expected.
"""

from __future__ import annotations

import hashlib
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from airpath.errors import InputError

__all__ = [
    "HEADER",
    "MOTORING_FLAG",
    "SPEED_PCT_RANGE",
    "TORQUE_PCT_RANGE",
    "NormalisedCycle",
    "read_cycle_table",
    "read_only_copy",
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


@dataclass(frozen=True, eq=False)
class NormalisedCycle:
    """A validated normalised cycle, 1 Hz, all arrays of shape (n,) and read-only.

    time_s: int64 seconds 1..n; speed_pct: normalised speed [%]; torque_pct: normalised torque
    [% of the full-load torque at the reference speed], NaN at motoring points; motoring: bool
    mask of the ``M`` points; source: the file path as given; regulation: regulation name;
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


def read_only_copy(a: np.ndarray) -> np.ndarray:
    """A copy of ``a`` (any shape) that cannot be written to: the cycle objects are frozen."""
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
    finally the row count when ``n_rows`` is given. Prefer
    :func:`airpath.cycles.regulations.load_cycle`, which takes the expected length and ranges
    from the regulation.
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
        time_s=read_only_copy(time_s),
        speed_pct=read_only_copy(speed),
        torque_pct=read_only_copy(torque),
        motoring=read_only_copy(motoring),
        source=src,
        regulation=regulation,
        sha256=hashlib.sha256(raw).hexdigest(),
    )
