"""The findings' specs against the data they read: every number of the paper's reference table
is read by some finding (and only declared rows are read), the study column follows that table,
and every column a spec names exists in the artefact the pipeline's own builders write."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from airpath.report import findings as fd
from airpath.report import verdicts
from airpath.report.paper_reference import PAPER, change_key, paper_cycles

SPECS = [spec for group in fd.finding_specs() for spec in group]


class _Recorder(dict):
    """A dict that remembers which keys were read."""

    def __init__(self, *a):
        super().__init__(*a)
        self.read = set()

    def __getitem__(self, key):
        self.read.add(key)
        return super().__getitem__(key)


def test_every_paper_number_is_read_by_the_finding_that_declares_it():
    # the study's cycles present (tables missing), so every study text is rendered
    art = {"step": None, "tip_in_out": None, "validation": {"ftp": None, "whtc": None},
           "closed_loop": {"ftp": None, "whtc": None}}
    read = {}
    for spec in SPECS:
        got = set()
        if not isinstance(spec.study, str):
            for case in verdicts.cases(spec, art[spec.artefact]):
                rows = _Recorder({k: PAPER[k] for k in spec.paper})
                spec.study(case, rows)
                got |= rows.read
        assert got == set(spec.paper), spec.id
        read[spec.id] = got
    assert set().union(*read.values()) == set(PAPER)
    assert paper_cycles("validation") == ("ftp",)
    assert paper_cycles("closed_loop") == ("ftp", "whtc")


def test_study_column_follows_the_reference_table(monkeypatch):
    key = change_key("closed_loop", "whtc", "mpc_C", "p_im")
    monkeypatch.setitem(PAPER, key, replace(PAPER[key], value=-42.0))
    found = fd.study_findings(None, {}, None, {"whtc": None})
    (f5,) = [f for f in found if f.id == "5" and "WHTC" in f.claim]
    assert f5.study == "MPC-B -2.4 %, MPC-C -42.0 % vs MPC-A (Table III, WHTC)"
    (f4, *_) = [f for f in found if f.id == "4"]
    assert f4.study.endswith("(Sec. V.A, Fig. 10)")


# ---------------------------------------------------------------------------------------------
# the artefacts as the pipeline's builders write them (small synthetic inputs)
# ---------------------------------------------------------------------------------------------


def _step(params) -> pd.DataFrame:
    from airpath.engine.step_test import thermal_step_comparison

    return thermal_step_comparison(params, 2000.0, 40.0, 30.0, 60.0,
                                   [{"t_s": 0.2, "delta_fuel_mm3": 5.0}], 0.4)


def _validation() -> pd.DataFrame:
    from airpath.ident.validation import model_key, validation_table
    from airpath.mpc.synthetic import synthetic_lpv

    n = 120
    rng = np.random.default_rng(0)
    res = pd.DataFrame({"p_im_bar": 1.5 + 0.01 * rng.standard_normal(n),
                        "x_egr": 0.2 + 0.01 * rng.standard_normal(n), "u_egr_pct": 30.0,
                        "u_vgt_pct": 60.0, "fuel_mm3": 50.0, "speed_rpm": 2000.0})
    models = {}
    for m in "ABC":
        for st in ("delayed", "first_order"):
            models[(m, st)] = synthetic_lpv(3, 3, n_inputs=3 if m == "C" else 2, name=m)
            res[f"p_im_bar_{model_key(m, st)}"] = res.p_im_bar + 0.01
            res[f"x_egr_{model_key(m, st)}"] = res.x_egr + 0.001
    return validation_table("whtc", res, models, ["delayed", "first_order"])


def _closed_loop() -> pd.DataFrame:
    from airpath.bounds import ControlBounds
    from airpath.report.tables import closed_loop_table

    n = 50
    t = 0.02 * np.arange(n)
    run = pd.DataFrame({"t_s": t, "p_im_bar": 1.5 + 0.01 * np.sin(t), "p_im_trg_bar": 1.5,
                        "x_egr": 0.2, "x_egr_trg": 0.21, "solve_time_ms": 0.3, "iterations": 3,
                        "fallback": False, "slack": 0.0, "u_egr_pct": 30.0 + t,
                        "u_vgt_pct": 60.0})
    names = ("mpc_A", "mpc_B", "mpc_C", "mpc_C_fuel_off", "ff_only", "pi")
    bounds = ControlBounds((0.0, 0.0), (100.0, 100.0), (0.8, 0.0), (4.0, 0.5))
    return closed_loop_table("whtc", {k: run for k in names}, bounds)


def _tip_in_out() -> pd.DataFrame:
    from airpath.report.tables import tip_in_out_table

    m = SimpleNamespace(t90_s=1.0, overshoot_pct=1.0, steady_state_error_pct=0.5, step_size=0.3)
    return tip_in_out_table({(c, d): {"p_im": m, "x_egr": m} for c in fd.MPCS
                             for d in ("tip_in", "tip_out")})


@pytest.fixture(scope="module")
def artefacts(params):
    return {"step": _step(params), "validation": {"whtc": _validation()},
            "tip_in_out": _tip_in_out(), "closed_loop": {"whtc": _closed_loop()}}


@pytest.mark.parametrize("spec", SPECS, ids=[s.id for s in SPECS])
def test_spec_columns_exist_in_the_artefact(spec, artefacts):
    art = artefacts[spec.artefact]
    table = art["whtc"] if isinstance(art, dict) else art
    assert set(spec.columns) | set(spec.optional) <= set(table.columns)


def test_built_artefacts_test_every_finding(artefacts):
    """On complete artefacts no finding of this run's cycle is untested for want of data."""
    found = verdicts.evaluate(fd.finding_specs(), artefacts)
    untested = [(f.id, f.note) for f in found if f.holds is None and "FTP" not in f.claim]
    assert untested == []
    assert {f.id for f in found} >= {"1", "2", "3", "S", "R", "4", "5", "6", "7", "8", "F",
                                     "C1", "C2", "PI"}


def test_a_preview_row_changes_no_finding(artefacts):
    """MPC-A with preview in the closed-loop table (here slow, failing and perfect) leaves
    every finding as it is: it is no part of the study's comparison."""
    table = artefacts["closed_loop"]["whtc"]
    row = table[table.controller == "mpc_A"].copy()
    row["controller"] = "mpc_A_preview"
    row[["solve_time_median_ms", "solve_time_p99_ms", "solve_time_max_ms"]] = 1e3
    row["qp_failures"] = 7
    row[["mean_abs_err_p_im_bar", "mean_abs_err_x_egr"]] = 0.0
    with_row = {**artefacts, "closed_loop": {"whtc": pd.concat([table, row], ignore_index=True)}}
    before = verdicts.evaluate(fd.finding_specs(), artefacts)
    after = verdicts.evaluate(fd.finding_specs(), with_row)
    assert after == before
    assert all("preview" not in f.this_run for f in after)
