"""Tests of the study report: each finding's verdict follows the numbers of small synthetic
artefacts written to tmp_path (and flips when they flip), missing inputs give "not tested",
the HTML holds every table, figure, the config and versions, and run times sum per stage."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from airpath.report import findings as fd
from airpath.report.html import build_report, write_text_atomic

PNG = b"\x89PNG\r\n\x1a\n" + b"not really an image"


# ---------------------------------------------------------------------------------------------
# synthetic artefacts
# ---------------------------------------------------------------------------------------------


def step_frame(tau_i: float, tau_ii: float) -> pd.DataFrame:
    """Fuel step at 10 s (first-order p_im responses, time constants tau_i / tau_ii), then an
    EGR step at 40 s that ends the segment; both cases share the steady states."""
    t = np.round(np.arange(0, 50, 0.02), 10)
    frames = []
    for case, tau in (("I", tau_i), ("II", tau_ii)):
        p = 1.2 + 0.3 * np.where(t >= 10, 1 - np.exp(-(t - 10) / tau), 0.0)
        frames.append(pd.DataFrame({
            "t_s": t, "case": case, "fuel_mm3": np.where(t >= 10, 60.0, 40.0),
            "speed_rpm": 2000.0, "u_egr_pct": np.where(t >= 40, 20.0, 10.0),
            "u_vgt_pct": 60.0, "p_im_bar": p, "x_egr": 0.1}))
    return pd.concat(frames, ignore_index=True)


def validation_table(cycle="whtc", p=(0.04, 0.03, 0.03), x=(0.02, 0.019, 0.018)):
    return pd.DataFrame({"cycle": cycle, "model": ["A", "B", "C"], "mean_abs_err_p_im_bar": p,
                         "mean_abs_err_x_egr": x, "std_abs_err_p_im_bar": 0.1,
                         "std_abs_err_x_egr": 0.02})


def closed_loop_table(cycle="whtc", p=(0.08, 0.07, 0.06, 0.12), x=(0.012, 0.013, 0.010, 0.05),
                      solve_max=(5.0, 6.0, 7.0, 0.01), failures=(0, 0, 0, 0),
                      controllers=("mpc_A", "mpc_B", "mpc_C", "ff_only")):
    n = len(controllers)
    return pd.DataFrame({
        "cycle": cycle, "controller": list(controllers), "mean_abs_err_p_im_bar": p[:n],
        "mean_abs_err_x_egr": x[:n], "std_abs_err_p_im_bar": 0.1, "std_abs_err_x_egr": 0.02,
        "n_samples": 3000, "solve_time_median_ms": 0.2, "solve_time_p99_ms": 0.5,
        "solve_time_max_ms": solve_max[:n], "qp_failures": failures[:n]})


def tip_table(t90=1.5, overshoot=2.0, sse=0.5):
    rows = []
    for ctl in ("mpc_A", "mpc_B", "mpc_C"):
        for direction in ("tip_in", "tip_out"):
            rows.append({"controller": ctl, "direction": direction,
                         "response_time_p_im_s": t90, "overshoot_p_im_pct": overshoot,
                         "steady_state_error_p_im_pct": sse, "step_p_im": 0.4,
                         "response_time_x_egr_s": 1.0, "overshoot_x_egr_pct": 1.0,
                         "steady_state_error_x_egr_pct": 0.1, "step_x_egr": -0.06})
    return pd.DataFrame(rows)


def write_run(root, step=None, validation=None, closed=None, tip=None, figures=("a_b",),
              extra_tables=None):
    """A results folder with the given artefacts (None: not written); returns build kwargs."""
    (root / "tables").mkdir(parents=True, exist_ok=True)
    (root / "figures").mkdir(parents=True, exist_ok=True)
    (root / "plant").mkdir(parents=True, exist_ok=True)
    if step is not None:
        step.to_parquet(root / "plant" / "step_thermal_comparison.parquet")
    if validation is not None:
        validation.to_csv(root / "tables" / "model_validation_whtc.csv", index=False)
    if closed is not None:
        closed.to_csv(root / "tables" / "closed_loop_whtc.csv", index=False)
    if tip is not None:
        tip.to_csv(root / "tables" / "tip_in_out.csv", index=False)
    for name, df in (extra_tables or {}).items():
        df.to_csv(root / "tables" / f"{name}.csv", index=False)
    for name in figures:
        (root / "figures" / f"{name}.png").write_bytes(PNG)
    return dict(step_comparison=root / "plant" / "step_thermal_comparison.parquet",
                validation={"whtc": root / "tables" / "model_validation_whtc.csv"},
                closed_loop={"whtc": root / "tables" / "closed_loop_whtc.csv"},
                tip_in_out=root / "tables" / "tip_in_out.csv",
                tables=sorted((root / "tables").glob("*.csv")),
                figures=sorted((root / "figures").glob("*.png")), benchmarks=[],
                benchmarks_dir=root / "benchmarks", results_dir=root,
                config={"cycles": {"whtc": {"file": "x.csv"}}}, period_ms=20.0)


def verdicts(findings, fid, contains=""):
    return [f.holds for f in findings if f.id == fid and contains in f.claim]


def validation_findings(tables, **criteria):
    """The findings with only validation tables (the others not tested)."""
    return fd.study_findings(None, tables, None, {}, **criteria)


def closed_loop_findings(tables, **criteria):
    """The findings with only closed-loop tables (the others not tested)."""
    return fd.study_findings(None, {}, None, tables, **criteria)


# ---------------------------------------------------------------------------------------------
# verdicts follow the numbers
# ---------------------------------------------------------------------------------------------


def test_thermal_step_verdict_flips(tmp_path):
    slow = build_report(**write_run(tmp_path / "a", step=step_frame(1.0, 5.0)))[1]
    fast = build_report(**write_run(tmp_path / "b", step=step_frame(5.0, 1.0)))[1]
    close = build_report(**write_run(tmp_path / "c", step=step_frame(1.0, 1.2)))[1]
    (f1,) = [f for f in slow if f.id == "1"]
    assert f1.holds is True and "fuel +20 mm3 at t = 10 s" in f1.claim
    # t90 of a first-order lag is tau ln 10, rounded up to the next 20 ms sample
    t90 = {tau: np.ceil(tau * np.log(10) / 0.02) * 0.02 for tau in (1.0, 5.0)}
    assert f1.this_run.startswith(f"Case I {t90[1.0]:.3g} s, Case II {t90[5.0]:.3g} s")
    assert verdicts(fast, "1") == [False]
    assert verdicts(close, "1") == [False]


def test_model_validation_verdicts_flip(tmp_path):
    good = build_report(**write_run(tmp_path / "a", validation=validation_table()))[1]
    bad = build_report(**write_run(tmp_path / "b", validation=validation_table(
        p=(0.03, 0.04, 0.03), x=(0.018, 0.019, 0.02))))[1]
    assert verdicts(good, "2", "WHTC") == [True] and verdicts(good, "3", "WHTC") == [True]
    assert verdicts(bad, "2", "WHTC") == [False] and verdicts(bad, "3", "WHTC") == [False]
    # the study's Table I is over the FTP, which this project cannot run
    assert verdicts(good, "2", "FTP") == [None] and verdicts(good, "3", "FTP") == [None]
    (ftp,) = [f for f in good if f.id == "2" and "FTP" in f.claim]
    assert ftp.note.startswith("not tested:") and "FTP" in ftp.note
    assert "-30.0 %" in ftp.study and "-29.1 %" in ftp.study


def test_margin_defines_better():
    # 0.5 % lower is within the 1 % margin: not "better"
    t = validation_table(p=(0.04, 0.0398, 0.0398))
    assert verdicts(validation_findings({"whtc": t}), "2", "WHTC") == [False]
    assert verdicts(validation_findings({"whtc": t}, margin_pct=0.1), "2",
                    "WHTC") == [True]


def test_closed_loop_verdicts_flip(tmp_path):
    good = build_report(**write_run(tmp_path / "a", closed=closed_loop_table()))[1]
    bad = build_report(**write_run(tmp_path / "b", closed=closed_loop_table(
        p=(0.06, 0.07, 0.08, 0.065), x=(0.010, 0.013, 0.012, 0.011),
        solve_max=(25.0, 6.0, 7.0, 0.01), failures=(0, 3, 0, 0))))[1]
    for fid in ("5", "6", "7", "C1", "C2"):
        assert verdicts(good, fid, "WHTC") == [True], fid
        assert verdicts(bad, fid, "WHTC") == [False], fid
    for fid in ("5", "7"):
        assert verdicts(good, fid, "FTP") == [None]


def test_ff_only_needs_both_errors_much_worse():
    # p_im +50 %, x_egr +10 %: not "much worse" (both must be >= 20 %)
    t = closed_loop_table(p=(0.08, 0.07, 0.06, 0.12), x=(0.010, 0.013, 0.009, 0.011))
    assert verdicts(closed_loop_findings({"whtc": t}), "7", "WHTC") == [False]
    assert verdicts(closed_loop_findings({"whtc": t}, much_worse_pct=5.0), "7",
                    "WHTC") == [True]


def test_pi_baseline(tmp_path):
    ctl = ("mpc_A", "mpc_B", "mpc_C", "ff_only", "pi")
    worse_pi = closed_loop_table(p=(0.08, 0.07, 0.06, 0.12, 0.1), x=(0.012, 0.013, 0.01, 0.05,
                                 0.02), solve_max=(1, 1, 1, 0, 0), failures=(0,) * 5,
                                 controllers=ctl)
    better_pi = closed_loop_table(p=(0.08, 0.07, 0.06, 0.12, 0.05), x=(0.012, 0.013, 0.01,
                                  0.05, 0.02), solve_max=(1, 1, 1, 0, 0), failures=(0,) * 5,
                                  controllers=ctl)
    assert verdicts(closed_loop_findings({"whtc": worse_pi}), "PI") == [True]
    assert verdicts(closed_loop_findings({"whtc": better_pi}), "PI") == [False]
    assert verdicts(closed_loop_findings({"whtc": closed_loop_table()}), "PI") == [None]


@pytest.mark.parametrize("kw, fails4, fails8", [
    ({}, False, False),
    ({"t90": 2.5}, True, False),
    ({"t90": float("inf")}, True, False),
    ({"overshoot": 6.0}, True, False),
    ({"sse": -3.0}, False, True),
])
def test_tip_in_out_verdicts(tmp_path, kw, fails4, fails8):
    found = build_report(**write_run(tmp_path, tip=tip_table(**kw)))[1]
    assert verdicts(found, "4") == [not fails4] * 3
    assert verdicts(found, "8") == [not fails8] * 3


def test_missing_inputs_are_not_tested(tmp_path):
    found = build_report(**write_run(tmp_path))[1]
    assert found and all(f.holds is None for f in found)
    assert all(f.note.startswith("not tested: ") for f in found)
    assert any("step comparison" in f.note for f in found if f.id == "1")
    assert any("missing" in f.note for f in found if f.id == "5")


def test_order_is_the_studys():
    found = fd.study_findings(step_frame(1.0, 5.0), {"whtc": validation_table()}, tip_table(),
                              {"whtc": closed_loop_table()})
    ids = [f.id for f in found]
    first = [ids.index(i) for i in ("1", "2", "3", "4", "5", "6", "7", "8", "C1", "PI")]
    assert first == sorted(first)


# ---------------------------------------------------------------------------------------------
# the HTML
# ---------------------------------------------------------------------------------------------


def test_html_has_every_table_figure_config_and_versions(tmp_path):
    kw = write_run(tmp_path, step=step_frame(1.0, 5.0), validation=validation_table(),
                   closed=closed_loop_table(), tip=tip_table(),
                   figures=("closed_loop_whtc", "solve_times", "zz_new"),
                   extra_tables={"robustness_whtc": pd.DataFrame({"case": ["nominal"],
                                                                  "marker_value": [0.98765]})})
    kw["config"]["closed_loop"] = {"window_s": [0, 600], "unique_key_xyz": 1}
    text, found = build_report(**kw)
    for stem in ("closed_loop_whtc", "model_validation_whtc", "tip_in_out", "robustness_whtc"):
        assert f"tables/{stem}.csv" in text
    assert "0.9877" in text and "nominal" in text
    imgs = re.findall(r'<img alt="([^"]+)" src="data:image/png;base64,([^"]+)"', text)
    assert [a for a, _ in imgs] == ["closed_loop_whtc", "solve_times", "zz_new"]
    assert "Solve times" in text and "Zz new" in text        # captions from the file names
    assert 'id=config' in text and "unique_key_xyz: 1" in text
    assert 'id=versions' in text
    for pkg in ("snakemake", "numpy", "scipy", "pandas", "pyarrow", "osqp", "sysidentpy",
                "matplotlib", "numba", "python"):
        assert f"<td>{pkg}</td>" in text
    # the answer first, pictures before tables
    order = ["id=summary", "id=key-figures", "id=study-tables", "id=findings", "id=figures",
             "id=tables", "id=config", "id=versions", "id=run-times"]
    assert [text.index(a) for a in order] == sorted(text.index(a) for a in order)
    for f in found:
        assert f.verdict in text


def test_atomic_write(tmp_path):
    out = tmp_path / "sub" / "report.html"
    write_text_atomic("<html>é</html>", out)
    assert out.read_text(encoding="utf-8") == "<html>é</html>"
    assert [p.name for p in out.parent.iterdir()] == ["report.html"]


def test_ecu_note_scales_the_measured_step_times():
    import pandas as pd

    from airpath.report.html import ecu_note

    table = pd.DataFrame({"controller": ["mpc_A", "ff_only"], "solve_time_median_ms": [0.2, 0.0],
                          "solve_time_p99_ms": [0.4, 0.0], "solve_time_max_ms": [1.0, 0.0],
                          "qp_failures": [3, 0], "n_samples": [30000, 30000]})
    note = ecu_note({"closed_loop_whtc": table}, period_ms=20.0)
    # 0.2 ms x 10..50 = 2..10 ms = 10..50 % of 20 ms; p99 0.4 ms -> 20..100 %.
    assert "median of 10-50 %" in note and "p99 of 20-100 %" in note
    assert "ff_only" not in note and "3 QP fallbacks" in note
    assert ecu_note({"closed_loop_whtc": table[table.controller == "ff_only"]}) == ""


def _validation_rows(delayed_h50_p_im, x_egr_max):
    rows = []
    for st, h50 in (("delayed", delayed_h50_p_im), ("first_order", 0.010)):
        for m in ("A", "B", "C"):
            rows.append({"structure": st, "cycle": "whtc", "model": m,
                         "mean_abs_err_p_im_bar": 0.03, "mean_abs_err_x_egr": 0.01,
                         "mean_abs_err_p_im_bar_h50": h50,
                         "mean_abs_err_x_egr_h50": 0.004 if st == "delayed" else 0.005,
                         "freerun_min_p_im_bar": 1.0, "freerun_max_p_im_bar": 2.5,
                         "freerun_min_x_egr": 0.0, "freerun_max_x_egr": x_egr_max,
                         "time_constant_p_im_s": 0.6, "time_constant_x_egr_s": 0.09})
    return pd.DataFrame(rows)


def test_structure_and_range_findings_follow_the_table():
    def by_id(t):
        return {f.id: f for f in validation_findings({"whtc": t})}

    good = by_id(_validation_rows(0.008, 0.5))
    assert good["S"].holds and good["R"].holds
    bad = by_id(_validation_rows(0.012, 1.3))
    assert bad["S"].holds is False and "time constant" in bad["S"].note
    assert bad["R"].holds is False and "1.3" in bad["R"].note
    # findings 2/3 are evaluated per structure
    assert sum(f.id == "2" and "delayed structure" in f.claim for f in
               validation_findings({"whtc": _validation_rows(0.008, 0.5)})) == 1


def test_deviations_follow_the_config():
    """The report's deviations say what this run does: a setting back at the study's choice
    reads "as the study", and the cycles listed are the configured ones."""
    from airpath.report.deviations import deviations

    cfg = {"mpc": {"structure": "delayed", "fuel_disturbance": True,
                   "estimator": {"kind": "kalman"}, "model_refresh_tol": 0.1,
                   "feedforward": {"kind": "model", "reference": ["p_im"]}},
           "cycles": {"whtc": {}}, "engine": {"displacement_l": 4.5}}
    d = deviations(cfg).set_index("topic")["this run"]
    assert d["validation cycles (Table I)"] == "WHTC"
    assert "delays" in d["prediction model structure"]
    assert "Kalman" in d["state fed to the QP"]
    assert "model loop" in d["feed-forward"] and "p_im" in d["feed-forward"]
    study = {"mpc": {"structure": "first_order", "fuel_disturbance": False,
                     "estimator": {"kind": "difference"}, "model_refresh_tol": 0.0,
                     "feedforward": {"kind": "static"}},
             "cycles": {"ftp": {}, "whtc": {}}}
    s = deviations(study).set_index("topic")["this run"]
    for topic in ("prediction model structure", "Model C's fuel input", "state fed to the QP",
                  "model refresh", "feed-forward"):
        assert s[topic] == "as the study", topic
    assert s["validation cycles (Table I)"] == "FTP, WHTC"


def test_limit_comparison_halfway_and_travel():
    """Halfway means both errors at or below the mean of feed-forward only's and the limit's;
    below feed-forward only and the PI means both errors below both; travel is held against
    1.25 x the larger causal limit's. Hand-made numbers, each case on its boundary side."""
    from airpath.report.limits import halfway_thresholds, limit_comparison

    cl = pd.DataFrame([
        # controller, e_p, e_x, travel EGR, VGT
        ("ff_only", 0.030, 0.015, 4.0, 2.0),
        ("pi", 0.029, 0.012, 7.0, 3.0),
        ("mpc_A", 0.0255, 0.0084, 9.5, 8.0),    # halfway to causal, below both, travel at cap
        ("mpc_B", 0.0265, 0.0110, 10.0, 5.0),   # halfway to causal_p_im only; EGR travel over
        ("mpc_C", 0.0310, 0.0050, 5.0, 5.0),    # p_im above both thresholds: halfway to neither
    ], columns=["controller", "mean_abs_err_p_im_bar", "mean_abs_err_x_egr",
                "travel_u_egr_pct_per_s", "travel_u_vgt_pct_per_s"])
    cl.insert(0, "cycle", "whtc")
    cl["qp_failures"] = 0
    lim = pd.DataFrame([("whtc", "causal", 0.0310, 0.0020, 7.6, 6.4),
                        ("whtc", "causal_p_im", 0.0240, 0.0080, 7.2, 5.8),
                        ("whtc", "preview", 0.0180, 0.0006, 10.3, 5.7)],
                       columns=["cycle", "limit", "mean_abs_err_p_im_bar", "mean_abs_err_x_egr",
                                "travel_u_egr_pct_per_s", "travel_u_vgt_pct_per_s"])
    th = halfway_thresholds(cl, lim).set_index("limit")
    assert th.loc["causal", "mean_abs_err_p_im_bar"] == pytest.approx(0.0305)
    assert th.loc["causal_p_im", "mean_abs_err_x_egr"] == pytest.approx(0.0115)
    assert "preview" not in th.index
    c = limit_comparison(cl, lim).set_index("controller")
    assert c.loc["mpc_A", "halfway_causal"] and c.loc["mpc_A", "halfway_causal_p_im"]
    assert not c.loc["mpc_B", "halfway_causal"] and c.loc["mpc_B", "halfway_causal_p_im"]
    assert not c.loc["mpc_C", "halfway_causal"] and not c.loc["mpc_C", "halfway_causal_p_im"]
    assert c.loc["mpc_A", "below_ff_and_pi"] and not c.loc["mpc_C", "below_ff_and_pi"]
    assert c.loc["mpc_A", "travel_within_limits"] and not c.loc["mpc_B", "travel_within_limits"]
    assert c.loc["mpc_A", "change_p_im_vs_ff_pct"] == pytest.approx(-15.0)
    assert limit_comparison(cl[cl.controller != "ff_only"], lim).empty


def test_the_study_form_overlay_is_the_study_s_controller(root):
    """config/study_form.yaml on config/config.yaml (merged as Snakemake merges config files)
    reads "as the study" in every controller topic of the deviations, and is a valid config."""
    import yaml

    from airpath.config import check_config
    from airpath.report.deviations import deviations

    def merge(a, b):
        for k, v in b.items():
            a[k] = merge(dict(a[k]), v) if isinstance(v, dict) and isinstance(a.get(k),
                                                                            dict) else v
        return a

    cfg = merge(yaml.safe_load((root / "config/config.yaml").read_text()),
                yaml.safe_load((root / "config/study_form.yaml").read_text()))
    check_config(cfg, source="config/config.yaml + config/study_form.yaml")
    d = deviations(cfg).set_index("topic")["this run"]
    for topic in ("prediction model structure", "Model C's fuel input", "state fed to the QP",
                  "model refresh", "feed-forward", "reference preview"):
        assert d[topic] == "as the study", topic


# ---------------------------------------------------------------------------------------------
# the summary, the study's tables, the layout (issue 24)
# ---------------------------------------------------------------------------------------------

CYCLE_LIMITS = pd.DataFrame({"cycle": "whtc", "limit": ["causal", "causal_p_im", "preview"],
                             "mean_abs_err_p_im_bar": [0.05, 0.04, 0.02],
                             "mean_abs_err_x_egr": [0.004, 0.008, 0.001],
                             "travel_u_egr_pct_per_s": 5.0, "travel_u_vgt_pct_per_s": 5.0,
                             "preview_s": [0.0, 0.0, 6.0]})


def tip_limits(tip):
    t = tip.copy()
    for o, v in (("p_im", 1.2), ("x_egr", 0.3)):
        t[f"response_time_{o}_limit_s"] = v
    return t


def report_text(tmp_path, **kw):
    closed = closed_loop_table(controllers=("mpc_A", "mpc_B", "mpc_C", "ff_only", "pi"),
                               p=(0.08, 0.07, 0.06, 0.12, 0.1),
                               x=(0.012, 0.013, 0.010, 0.05, 0.02),
                               solve_max=(5.0, 6.0, 7.0, 0.01, 0.02), failures=(0,) * 5
                               ).assign(travel_u_egr_pct_per_s=5.0, travel_u_vgt_pct_per_s=3.0)
    extra = {"cycle_limits": CYCLE_LIMITS,
             "wide_table": pd.DataFrame({f"col_{i}": [i * 1.5] for i in range(30)}),
             "tip_in_out_baselines": tip_limits(tip_table()).assign(
                 controller=lambda d: d.controller.map({"mpc_A": "ff_only", "mpc_B": "pi",
                                                        "mpc_C": "pi"})).iloc[:4]}
    run = write_run(tmp_path, validation=validation_table(), closed=closed,
                    tip=tip_limits(tip_table()), extra_tables=extra,
                    figures=("summary", "closed_loop_whtc", "tip_in_out", "zz_other"), **kw)
    return build_report(**run)


def test_summary_table_first_with_changes_against_feedforward(tmp_path):
    from report_layout import table_columns

    text, found = report_text(tmp_path)
    # the first table of the page is the summary
    first = text.index("<table")
    assert text[first:].startswith("<table id='summary-table'")
    summary = text[first:text.index("</table>", first)]
    for name in ("MPC-A", "MPC-B", "MPC-C", "FF only", "PI", "limit: causal",
                 "limit: causal, p_im end", "limit: 6 s preview"):
        assert f">{name}<" in summary, name
    # MPC-A: p_im 0.08 vs 0.12 -> -33.3 %, x_egr 0.012 vs 0.05 -> -76.0 %; the causal limit
    # 0.05 -> -58.3 %; x_egr in % points
    row = summary[summary.index(">MPC-A<"):]
    row = row[:row.index("</tr>")]
    assert "0.0800" in row and "-33.3 %" in row and "1.20" in row and "-76.0 %" in row
    lim = summary[summary.index(">limit: causal<"):]
    assert "-58.3 %" in lim[:lim.index("</tr>")]
    # beside it: t90 against the limit, step times against the period, the findings' count
    aside = text[text.index("class=aside"):text.index("</section>")]
    assert "id=summary-tip" in aside and ">never<" not in aside
    assert "1.5" in aside and "1.2" in aside           # the MPCs' t90 and the limit's
    assert "p99 at most 0.5 ms" in aside and "2.5 % of the 20 ms period" in aside
    n_hold = sum(f.verdict == "holds" for f in found)
    assert f"{n_hold} of {len(found)} hold" in aside
    # no inline table wider than 12 columns; the 30-column table is in a collapsed block
    cols = table_columns(text)
    assert all(n <= 12 for n, inside, _ in cols if not inside)
    assert (30, True, "") in cols
    assert 'download="wide_table.csv"' in text


def test_key_figures_come_right_after_the_summary(tmp_path):
    text, _ = report_text(tmp_path)
    alts = re.findall(r'<img alt="([^"]+)"', text)
    assert alts == ["summary", "closed_loop_whtc", "tip_in_out", "zz_other"]
    assert text.index('alt="tip_in_out"') < text.index("id=study-tables") \
        < text.index('alt="zz_other"')


def test_study_tables_in_the_study_layout(tmp_path):
    from airpath.report.study_tables import study_layout, study_tables

    tabs = {t.number: t for t in study_tables()}
    assert [(t.artefact, t.cycle) for t in tabs.values()] == [
        ("validation", "ftp"), ("closed_loop", "ftp"), ("closed_loop", "whtc")]
    assert list(tabs) == ["Table I", "Table II", "Table III"]
    t3 = study_layout(tabs["Table III"], closed_loop_table(
        controllers=("mpc_A", "mpc_B", "mpc_C", "ff_only", "pi"), p=(0.08, 0.07, 0.06, 0.12, 0.1),
        x=(0.012, 0.013, 0.010, 0.05, 0.02), solve_max=(1,) * 5, failures=(0,) * 5)
    ).set_index("name")
    assert list(t3.index) == ["mpc_A", "mpc_B", "mpc_C", "ff_only", "pi"]
    assert t3.loc["mpc_B", "change_p_im_pct"] == pytest.approx(-12.5)
    assert t3.loc["mpc_B", "change_p_im_study_pct"] == -2.4
    assert t3.loc["ff_only", "change_x_egr_study_pct"] == 339.4
    assert t3.loc["mpc_A", "change_x_egr_study_pct"] == 0.0
    assert not t3.loc["pi", "in_study"] and np.isnan(t3.loc["pi", "change_p_im_study_pct"])
    # Table I: Model B's x_egr change is not among the quoted numbers
    t1 = study_layout(tabs["Table I"], validation_table()).set_index("name")
    assert t1.loc["B", "change_p_im_study_pct"] == -30.0
    assert np.isnan(t1.loc["B", "change_x_egr_study_pct"])
    assert t1.loc["C", "change_p_im_pct"] == pytest.approx(-25.0)
    # in the report: Table II (FTP) has the study's numbers only, Table III both
    text, _ = report_text(tmp_path)
    sec = text[text.index("id=study-tables"):text.index("id=findings")]
    assert "Table II: closed loop over the FTP (the study's numbers only" in sec
    assert "Table III: closed-loop tracking over the WHTC" in sec
    assert "+339.4 %" in sec and "+77.3 %" in sec and "-12.5 %" in sec


def test_worst_window_is_where_the_error_is():
    from airpath.report.summary import worst_window

    t = np.round(np.arange(0, 600, 0.02), 10)
    err = np.where((t >= 300) & (t < 310), 1.0, 0.01)
    a, b = worst_window(t, err, 20.0)
    assert b - a == pytest.approx(20.0) and a <= 300 and b >= 310
    assert worst_window(t[:100], err[:100], 20.0) == (0.0, pytest.approx(1.98))


def test_tip_summary_rows_and_limit():
    from airpath.report.summary import fmt_seconds, tip_summary

    tip = tip_limits(tip_table(t90=float("inf")))
    base = tip_limits(tip_table()).iloc[:2].assign(controller="ff_only")
    s = tip_summary(tip, base).set_index("name")
    assert list(s.index) == ["mpc_A", "mpc_B", "mpc_C", "ff_only", "limit"]
    assert np.isinf(s.loc["mpc_A", "t90_tip_in_p_im_s"])
    assert s.loc["ff_only", "t90_tip_out_p_im_s"] == 1.5
    assert s.loc["limit", "t90_tip_in_x_egr_s"] == 0.3
    assert fmt_seconds(float("inf")) == "never" and fmt_seconds(float("nan")) == "—"


def test_step_time_summary_takes_the_slowest_mpc():
    from airpath.report.summary import step_time_summary

    t = closed_loop_table()
    t["solve_time_p99_ms"] = [0.5, 0.9, 0.7, 0.01]
    s = step_time_summary(t, 20.0)
    assert s["p99_ms"] == 0.9 and s["p99_of"] == "mpc_B"
    assert s["p99_share_pct"] == pytest.approx(4.5)
    assert step_time_summary(t[t.controller == "ff_only"], 20.0) is None


def test_closed_loop_zoom_is_per_output_where_the_error_is():
    from airpath.report.closed_loop_figures import worst_windows

    t = np.round(np.arange(0, 200, 0.02), 10)
    runs = {}
    for name, scale in (("mpc_A", 1.0), ("ff_only", 2.0)):
        runs[name] = pd.DataFrame({
            "t_s": t, "p_im_trg_bar": 1.2, "x_egr_trg": 0.1,
            # p_im errs at 50-60 s, x_egr at 150-160 s (both controllers, different sizes)
            "p_im_bar": 1.2 + scale * 0.1 * ((t >= 50) & (t < 60)),
            "x_egr": 0.1 - scale * 0.02 * ((t >= 150) & (t < 160))})
    w = worst_windows(runs, 20.0)
    assert w["p_im_bar"][0] <= 50 and w["p_im_bar"][1] >= 60
    assert w["x_egr"][0] <= 150 and w["x_egr"][1] >= 160
