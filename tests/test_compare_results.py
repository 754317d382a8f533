"""workflow/profiles/slurm/local/compare_results.py: two results folders are identical but for
the wall-clock columns, and any other difference is found and named."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location(
    "compare_results", ROOT / "workflow" / "profiles" / "slurm" / "local" / "compare_results.py")
cmp = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(cmp)


def _study(folder: Path, solve_ms: float, p_im: float, fit_s: float = 1.0) -> Path:
    (folder / "tables").mkdir(parents=True)
    (folder / "ident").mkdir()
    pd.DataFrame({"controller": ["mpc_A"], "rmse_p_im_bar": [p_im],
                  "solve_time_median_ms": [solve_ms], "response_time_p_im_s": [0.8]}
                 ).to_csv(folder / "tables" / "closed_loop_whtc.csv", index=False)
    pd.DataFrame({"speed_rpm": [800.0], "a11": [0.9], "fit_time_s": [fit_s]}
                 ).to_parquet(folder / "ident" / "model_A.parquet")
    return folder


def test_wall_clock_columns():
    assert cmp.wall_clock_columns(["solve_time_ms", "solve_time_p99_ms", "fit_time_s",
                                   "response_time_p_im_s", "time_s", "rmse"]) == [
        "solve_time_ms", "solve_time_p99_ms", "fit_time_s"]


def test_identical_but_for_wall_clock(tmp_path):
    a = _study(tmp_path / "a", solve_ms=0.2, p_im=0.01, fit_s=1.0)
    b = _study(tmp_path / "b", solve_ms=0.9, p_im=0.01, fit_s=7.0)
    lines, problems = cmp.compare_folders(a, b)
    assert problems == [] and len(lines) == 2
    assert cmp.main([str(a), str(b)]) == 0


def test_a_difference_is_named(tmp_path):
    a = _study(tmp_path / "a", solve_ms=0.2, p_im=0.01)
    b = _study(tmp_path / "b", solve_ms=0.2, p_im=0.02)
    _, problems = cmp.compare_folders(a, b)
    assert len(problems) == 1 and "tables/closed_loop_whtc.csv" in problems[0]
    assert "rmse_p_im_bar" in problems[0]
    assert cmp.main([str(a), str(b)]) == 1


def test_a_missing_file_is_a_difference(tmp_path):
    a = _study(tmp_path / "a", solve_ms=0.2, p_im=0.01)
    b = _study(tmp_path / "b", solve_ms=0.2, p_im=0.01)
    (b / "ident" / "model_A.parquet").unlink()
    _, problems = cmp.compare_folders(a, b)
    assert problems == [f"ident/model_A.parquet: only in {a}"]
