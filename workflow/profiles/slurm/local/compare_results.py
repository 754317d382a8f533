"""Compare two results folders of the same study: every table (tables/*.csv) and every Parquet
artefact must be identical, except the wall-clock columns, which measure the machine and not the
study.

    python workflow/profiles/slurm/local/compare_results.py results-ci results-ci-slurm

Wall-clock columns (WALL_CLOCK below): the MPC's measured solve times (`solve_time_ms` per
step in the closed-loop series, `solve_time_median_ms` / `_p99_ms` / `_max_ms` in the
closed-loop tables) and the identification's fit time (`fit_time_s`), i.e. names starting with
`solve_time_`, `fit_time_`, `wall_time_`, `elapsed_` or `run_time_`. Everything else is compared
exactly, value by value, including the simulated `response_time_*_s` of tip-in/out (a time of
the engine's response, not of the computer).

Exit 0 when identical (one line per file compared), 1 with the differing files, columns and the
first differing rows otherwise.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pandas as pd

WALL_CLOCK = re.compile(r"^(solve_time_|fit_time_|wall_time_|elapsed_|run_time_)")


def wall_clock_columns(columns) -> list[str]:
    return [str(c) for c in columns if WALL_CLOCK.match(str(c))]


def artefacts(folder: Path) -> list[str]:
    """The compared files of a results folder, relative to it: tables/*.csv and **/*.parquet."""
    files = sorted(folder.glob("tables/*.csv")) + sorted(folder.rglob("*.parquet"))
    return [str(p.relative_to(folder)) for p in files]


def read(path: Path) -> pd.DataFrame:
    return pd.read_csv(path) if path.suffix == ".csv" else pd.read_parquet(path)


def compare_frames(a: pd.DataFrame, b: pd.DataFrame) -> tuple[list[str], list[str]]:
    """(differences, ignored wall-clock columns) of two tables; no differences = identical."""
    ignored = sorted(set(wall_clock_columns(a.columns)) | set(wall_clock_columns(b.columns)))
    a = a.drop(columns=[c for c in ignored if c in a.columns])
    b = b.drop(columns=[c for c in ignored if c in b.columns])
    out = []
    if list(a.columns) != list(b.columns):
        out.append(f"columns differ: {list(a.columns)} vs {list(b.columns)}")
        return out, ignored
    if a.shape != b.shape:
        out.append(f"shape {a.shape} vs {b.shape}")
        return out, ignored
    for col in a.columns:
        x, y = a[col].reset_index(drop=True), b[col].reset_index(drop=True)
        if x.equals(y):
            continue
        differ = ~((x == y) | (x.isna() & y.isna()))
        rows = list(differ[differ].index[:3])
        out.append(f"column {col!r}: {int(differ.sum())} rows differ, e.g. row {rows[0]}: "
                   f"{x[rows[0]]!r} vs {y[rows[0]]!r}" if rows else f"column {col!r}: dtype "
                   f"{x.dtype} vs {y.dtype}")
    return out, ignored


def compare_folders(a: Path, b: Path) -> tuple[list[str], list[str]]:
    """(report lines, problems) of two results folders."""
    files_a, files_b = artefacts(a), artefacts(b)
    problems, lines = [], []
    for rel in sorted(set(files_a) ^ set(files_b)):
        problems.append(f"{rel}: only in {a if rel in files_a else b}")
    for rel in sorted(set(files_a) & set(files_b)):
        diffs, ignored = compare_frames(read(a / rel), read(b / rel))
        note = f" (wall-clock columns not compared: {', '.join(ignored)})" if ignored else ""
        if diffs:
            problems += [f"{rel}: {d}" for d in diffs]
        else:
            lines.append(f"identical: {rel}{note}")
    if not files_a:
        problems.append(f"no tables or Parquet files under {a}")
    return lines, problems


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__.strip().splitlines()[0], file=sys.stderr)
        print("usage: compare_results.py RESULTS_A RESULTS_B", file=sys.stderr)
        return 2
    a, b = Path(argv[0]), Path(argv[1])
    lines, problems = compare_folders(a, b)
    print("\n".join(lines))
    if problems:
        print(f"\n{len(problems)} difference(s) between {a} and {b}:", file=sys.stderr)
        print("\n".join(problems), file=sys.stderr)
        return 1
    print(f"\n{len(lines)} files identical between {a} and {b} (wall-clock columns aside)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
