"""The study report: one self-contained HTML file (PNG figures embedded as base64).

The answer first: a summary per cycle window (each controller's mean |e| of p_im and x_egr with
the change against feed-forward only, beside the plant's cycle limits; the tip-in/out t90
against the response limit; the MPC step times against the control period; how many findings
hold, :mod:`airpath.report.summary`), then the figures that answer the question, the study's
Tables I-III beside this run's (:mod:`airpath.report.study_tables`), the findings (each claim
of the study next to this run's number and a verdict, :mod:`airpath.report.findings`), the
limits, the deviations, the other figures, every table whole in a collapsed block (no inline
table wider than MAX_INLINE_COLUMNS), the config, package versions and run times per stage.
Knows nothing of Snakemake: the caller passes paths, the config and the control period.
"""

from __future__ import annotations

import base64
import html
import json
import numbers
import os
import platform
import re
from collections.abc import Iterable, Mapping, Sequence
from importlib import metadata
from pathlib import Path

import pandas as pd
import yaml

from airpath.io import read_parquet
from airpath.report.deviations import deviations
from airpath.report.findings import STEP_COLUMNS, Finding, study_findings
from airpath.report.limits import TRAVEL_FACTOR, halfway_thresholds, limit_comparison
from airpath.report.plant_note import plant_section
from airpath.report.study_tables import REFERENCE, study_layout, study_tables
from airpath.report.study_time import (
    critical_path,
    read_jobs,
    read_records,
    stage_times,
    summary_lines,
)
from airpath.report.summary import (
    cycle_summary,
    finding_counts,
    fmt_seconds,
    label,
    step_time_summary,
    tip_summary,
)
from airpath.study import CONTROLLERS, MPC_CONTROLLERS

PACKAGES = ("airpath", "snakemake", "numpy", "scipy", "pandas", "pyarrow", "osqp", "sysidentpy",
            "matplotlib", "numba")


# Captions of the known artefacts (regex on the file stem -> caption; {0} = the cycle).
TABLE_CAPTIONS = (
    (r"model_validation_(\w+)", "Open-loop validation of LPV Models A, B, C over the {0} in "
                                "both structures (the study's Table I, there over the FTP, "
                                "first order only), with the 50-step-ahead (1 s) errors the "
                                "MPC depends on and the range of each free run"),
    (r"closed_loop_(\w+)", "Closed-loop tracking, solve times and constraint violations over "
                           "the {0} (the study's Tables II/III)"),
    (r"tip_in_out", "Fuel tip-in / tip-out at constant speed (the study's Fig. 10), with the "
                    "plant's response limit beside each controller"),
    (r"tip_in_out_baselines", "Fuel tip-in / tip-out of feed-forward only and the PI (beyond "
                              "the study), with the plant's response limit"),
    (r"cycle_limits", "The plant's cycle limits: the best tracking a controller with perfect "
                      "knowledge of the plant reaches over the closed-loop window, without "
                      "and with preview (beyond the study)"),
    (r"response_limits", "The plant's response limit: the best response any controller could "
                         "give with perfect knowledge, per calibration step and tip-in/out "
                         "(beyond the study)"),
    (r"tuning_weights", "Tuned MPC weights per (model, region): spec_met, meets_spec_or_limit, "
                        "each t90 beside the limit's, cycle-window statistics"),
    (r"tuning_pi_gains", "Tuned PI gains per region, same procedure and objective"),
    (r"robustness_(\w+)", "Robustness to plant and sensor error over the {0} (beyond the "
                          "study)"),
)
FIGURE_CAPTIONS = (
    (r"step_thermal_comparison", "Case I (steady-state walls) vs Case II (transient walls) step "
                                 "response (the study's Figs. 2-3)"),
    (r"setpoint_maps", "Set-point and feed-forward maps over the operating grid"),
    (r"plant_smoothing", "Turbine efficiency near c_m2, published fit vs smooth: c_m, turbo "
                         "speed, p_im and the VGT-to-p_im gain over the grid"),
    (r"ident_validation_point", "Per-point identification validation, Models A and C "
                                "(the study's Figs. 4-5)"),
    (r"ident_ahead_prediction", "Measured response to the validation inputs against the "
                                "first-order and the delayed structure's 1 s-ahead predictions "
                                "(the MPC's horizon), at a low-load and a high-load point"),
    (r"model_validation_(\w+)", "Open-loop validation of the LPV models over the {0} "
                                "(the study's Fig. 6, there over the FTP)"),
    (r"tuning_regions", "Calibration regions (the study's Fig. 9)"),
    (r"tuning_example", "Automatic tuning example (the study's Fig. 8)"),
    (r"summary", "Each controller's mean |e| over the closed-loop window against feed-forward "
                 "only and the plant's cycle limits (bars: controllers; lines: limits)"),
    (r"tip_in_out", "Fuel tip-in / tip-out (the study's Fig. 10): the MPCs, feed-forward only, "
                    "the PI and the plant's response limit (its best response with perfect "
                    "knowledge) against the target"),
    (r"response_limits", "The plant's response limit: optimal open-loop responses with perfect "
                         "knowledge against the target"),
    (r"closed_loop_(\w+)", "Closed-loop tracking over the {0} (the study's Figs. 11-12): the "
                           "whole window (left) and, per output, the 20 s where the "
                           "controllers' mean |e| is largest (right), with the causal limit"),
    (r"solve_times_(\w+)", "Controller step times over the {0} against the control period"),
    (r"robustness_(\w+)", "Robustness to plant and sensor error over the {0}"),
)

CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;max-width:1200px;
margin:.6em auto;padding:0 1em;color:#222;line-height:1.35}
h1{font-size:1.45em;margin:.2em 0}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;
margin-top:1.8em}p.lead{margin:.2em 0 .7em}
table{border-collapse:collapse;font-size:.85em;margin:.4em 0 1.2em}
th,td{border:1px solid #ddd;padding:.2em .45em;text-align:left;vertical-align:top}
th{background:#f4f4f4}td.num{text-align:right;font-variant-numeric:tabular-nums;
white-space:nowrap}td.better{color:#17641a}td.worse{color:#a3191b}
tbody th{font-weight:600;white-space:nowrap}
caption{caption-side:top;text-align:left;font-size:.92em;color:#444;padding-bottom:.3em}
tr.limit th,tr.limit td{background:#eef3fa;font-style:italic}
.row{display:flex;flex-wrap:wrap;gap:1.2em;align-items:flex-start}
.row>div{min-width:0;max-width:100%}.aside{flex:1 1 340px}
ul.facts{font-size:.88em;padding-left:1.2em;margin:.2em 0}
.wrap td{overflow-wrap:anywhere}.wrap td:first-child{white-space:nowrap}
.scroll{overflow-x:auto;max-width:100%}
details{margin:.3em 0}summary{cursor:pointer}nav{margin:.6em 0 1em}
.holds{background:#e3f5e1}.fails{background:#fbe3e1}.untested{background:#eee;color:#555}
figure{margin:1em 0 2em}figure img{max-width:100%;height:auto;border:1px solid #eee}
figcaption{font-size:.9em;color:#444}pre{background:#f7f7f7;padding:1em;overflow-x:auto;
font-size:.8em}.caption{font-weight:600;margin-bottom:.2em}.small{font-size:.85em;color:#555}
"""


# ---------------------------------------------------------------------------------------------
# inputs: run times, versions, captions, collections
# ---------------------------------------------------------------------------------------------


def package_versions(names: Sequence[str] = PACKAGES) -> dict[str, str]:
    """Installed versions of ``names`` ('not installed' when absent) and of Python."""
    out = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    out["python"] = platform.python_version()
    return out


def _caption(stem: str, patterns) -> str:
    for pattern, text in patterns:
        m = re.fullmatch(pattern, stem)
        if m:
            return text.format(*(g.upper() for g in m.groups()))
    return stem.replace("_", " ").capitalize()


def table_caption(stem: str) -> str:
    """A caption for a table from its file stem (known artefacts get the study's reference)."""
    return _caption(stem, TABLE_CAPTIONS)


def figure_caption(stem: str) -> str:
    """A caption for a figure from its file stem."""
    return _caption(stem, FIGURE_CAPTIONS)


def by_stem(paths: Iterable[str | os.PathLike]) -> dict[str, Path]:
    """The declared artefacts keyed by file stem, sorted by it (the report's order)."""
    return {Path(p).stem: Path(p) for p in sorted(paths, key=lambda p: Path(p).stem)}


def read_optional_csv(path: str | os.PathLike | None) -> pd.DataFrame | None:
    """The table at ``path``, or None when there is none (its finding is then not tested)."""
    return pd.read_csv(path) if path is not None and Path(path).exists() else None


def cycle_tables(paths: Mapping[str, str | os.PathLike]) -> dict[str, pd.DataFrame | None]:
    """{cycle: table or None} from {cycle: path}."""
    return {cycle: read_optional_csv(p) for cycle, p in paths.items()}


# ---------------------------------------------------------------------------------------------
# rendering
# ---------------------------------------------------------------------------------------------


def _esc(x) -> str:
    return html.escape(str(x))


def _fmt(v) -> str:
    if isinstance(v, numbers.Real) and not isinstance(v, numbers.Integral | bool):
        v = float(v)
        if v != v:
            return "—"
        return f"{v:.1f}" if 1e3 <= abs(v) < 1e9 else f"{v:.4g}"
    return str(v)


def html_table(df: pd.DataFrame, caption: str = "", cls: str = "") -> str:
    """A DataFrame as an HTML table (numbers right-aligned, 4 significant digits)."""
    # a column name may break after each underscore (a long name never widens the page)
    head = "".join(f"<th>{_esc(c).replace('_', '_<wbr>')}</th>" for c in df.columns)
    body = []
    for row in df.itertuples(index=False):
        cells = []
        for v in row:
            num = isinstance(v, numbers.Real) and not isinstance(v, bool)
            cells.append(f"<td{' class=num' if num else ''}>{_esc(_fmt(v))}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    cap = f"<div class=caption>{_esc(caption)}</div>" if caption else ""
    attr = f" class={cls}" if cls else ""
    return (f"{cap}<table{attr}><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody>"
            "</table>")


#: The widest table shown inline (the full CSVs are one click away, in a collapsed block).
MAX_INLINE_COLUMNS = 12


def inline_table(df: pd.DataFrame, caption: str = "", cls: str = "") -> str:
    """``html_table`` when it has at most MAX_INLINE_COLUMNS columns, else the table in a
    collapsed block that scrolls on its own (a wide table never widens the page)."""
    if len(df.columns) <= MAX_INLINE_COLUMNS:
        return html_table(df, caption, cls)
    return (f"<details><summary>{_esc(caption)} ({len(df)} rows x {len(df.columns)} columns)"
            f"</summary><div class=scroll>{html_table(df, cls=cls)}</div></details>")


def findings_table(findings: Sequence[Finding]) -> str:
    """The findings as an HTML table, one coloured verdict per row."""
    cls = {True: "holds", False: "fails", None: "untested"}
    rows = []
    for f in findings:
        rows.append(
            f"<tr class={cls[f.holds]}><td>{_esc(f.id)}</td><td>{_esc(f.claim)}</td>"
            f"<td>{_esc(f.study)}</td><td>{_esc(f.this_run)}</td>"
            f"<td><b>{_esc(f.verdict)}</b></td><td>{_esc(f.criterion)}</td>"
            f"<td>{_esc(f.note)}</td></tr>")
    head = "".join(f"<th>{h}</th>" for h in ("#", "Claim", "Study", "This run", "Verdict",
                                             "Criterion", "Note"))
    return (f"<table class=wrap><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody>"
            "</table>")


def _img(path: Path) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return f'<img alt="{_esc(path.stem)}" src="data:image/png;base64,{data}">'


def _config_text(config: Mapping) -> str:
    try:
        return yaml.safe_dump(json.loads(json.dumps(config, default=str)), sort_keys=False)
    except (TypeError, ValueError, yaml.YAMLError):
        return json.dumps(config, default=str, indent=2)


ECU_SLOWDOWN = (10.0, 50.0)  # an automotive ECU against this machine (issue's estimate)


def ecu_note(tables: Mapping[str, pd.DataFrame], period_ms: float = 20.0) -> str:
    """What the measured MPC step times imply for an automotive ECU, 10-50x slower than this
    machine: the median and p99 step as a share of the control period, scaled."""
    rows = []
    for stem, df in tables.items():
        if not stem.startswith("closed_loop_") or "solve_time_median_ms" not in df.columns:
            continue
        for r in df[df.controller.astype(str).isin(MPC_CONTROLLERS)].itertuples():
            lo, hi = ECU_SLOWDOWN
            rows.append(
                f"<li>{_esc(stem.removeprefix('closed_loop_').upper())} {_esc(r.controller)}: "
                f"median {r.solve_time_median_ms:.3g} ms, p99 {r.solve_time_p99_ms:.3g} ms, max "
                f"{r.solve_time_max_ms:.3g} ms here, i.e. a median of "
                f"{100 * lo * r.solve_time_median_ms / period_ms:.0f}-"
                f"{100 * hi * r.solve_time_median_ms / period_ms:.0f} % and a p99 of "
                f"{100 * lo * r.solve_time_p99_ms / period_ms:.0f}-"
                f"{100 * hi * r.solve_time_p99_ms / period_ms:.0f} % of the {period_ms:g} ms "
                f"period on an ECU {lo:g}-{hi:g}x slower; {int(r.qp_failures)} QP fallbacks in "
                f"{int(r.n_samples)} steps.</li>")
    if not rows:
        return ""
    return ("<h3 id=ecu>Real-time evidence: what it implies for an automotive ECU</h3>"
            "<p>Step times are the whole controller step (LPV interpolation, terminal DARE, QP "
            "update and OSQP solve with polishing) measured in the closed loop on this machine, "
            "with other jobs running in parallel, so the maxima include scheduling noise. An "
            "ECU is 10 to 50 times slower; a share of the period above 100 % means the step does "
            "not fit without a faster solver, a shorter horizon, or a lighter formulation (e.g. "
            "fewer ADMM iterations with a move-blocked horizon). The iteration cap bounds the "
            "worst case; a capped or failed solve falls back to the shifted previous plan.</p>"
            f"<ul>{''.join(rows)}</ul>")


def limits_section(tables: Mapping[str, pd.DataFrame]) -> str:
    """Each cycle's closed loop against the plant's causal limits (airpath.report.limits), from
    the closed_loop_<cycle> and cycle_limits tables; empty without the latter."""
    limits = tables.get("cycle_limits")
    if limits is None:
        return ""
    parts = []
    for stem, df in tables.items():
        if not stem.startswith("closed_loop_") or df.empty:
            continue
        cmp = limit_comparison(df, limits)
        if cmp.empty:
            continue
        cyc = stem.removeprefix("closed_loop_").upper()
        parts.append(inline_table(halfway_thresholds(df, limits),
                                  f"{cyc}: the errors at or below which a controller is halfway "
                                  "from feed-forward only to a causal limit"))
        parts.append(inline_table(cmp.drop(columns=["cycle"]),
                                  f"{cyc}: each controller against them (travel against "
                                  f"{TRAVEL_FACTOR:g} x the causal limits')"))
    if not parts:
        return ""
    return ("<h2 id=limits>Against what the engine allows</h2><p class=small>The causal "
            "limits are the best a controller with perfect knowledge of the plant and no "
            "preview reaches over the same window (tables/cycle_limits.csv, "
            "docs/cycle-limits.md).</p>" + "".join(parts))


# ---------------------------------------------------------------------------------------------
# the summary, the study's tables, the collapsed full tables
# ---------------------------------------------------------------------------------------------

#: Figures that answer the question, shown right after the summary (in this order; {c}: cycle).
KEY_FIGURES = ("summary", "closed_loop_{c}", "tip_in_out", "solve_times_{c}")


def _na(v) -> bool:
    return v is None or (isinstance(v, float) and v != v)


def _bar(v) -> str:
    return "—" if _na(v) else f"{float(v):.4f}"


def _pts(v) -> str:
    """An x_egr (a fraction) in % points."""
    return "—" if _na(v) else f"{100.0 * float(v):.2f}"


def _chg(v) -> str:
    return "—" if _na(v) else f"{float(v):+.1f} %"


def _ms(v) -> str:
    if _na(v):
        return "—"
    return f"{float(v):.0f}" if abs(float(v)) >= 100 else f"{float(v):.3g}"


def _chg_cell(v, reference: bool = False) -> str:
    """A change [%] coloured by its sign; 'ref.' in the reference's own row."""
    if reference:
        return "<td class=num>ref.</td>"
    cls = "num" if _na(v) or float(v) == 0 else ("num better" if float(v) < 0 else "num worse")
    return f"<td class='{cls}'>{_esc(_chg(v))}</td>"


def _num_cell(text: str) -> str:
    return f"<td class=num>{_esc(text)}</td>"


def _window(config: Mapping) -> str:
    w = config.get("closed_loop", {}).get("window_s")
    return f"{float(w[0]):g}-{float(w[1]):g} s" if w else "the closed-loop window"


def _cycles_of(tables: Mapping[str, pd.DataFrame], prefix: str) -> list[str]:
    return sorted(s.removeprefix(prefix) for s in tables if s.startswith(prefix))


def summary_table(closed_loop: pd.DataFrame, limits: pd.DataFrame | None, cycle: str,
                  window: str, table_id: str) -> str:
    """One cycle's summary: each controller's two mean |e| with the change against
    feed-forward only and its step times, then the cycle limits (airpath.report.summary)."""
    s = cycle_summary(closed_loop, limits)
    head = ("<thead><tr><th rowspan=2></th><th colspan=2>p<sub>im</sub></th>"
            "<th colspan=2>x<sub>egr</sub></th><th colspan=2>step time [ms]</th></tr>"
            "<tr><th>mean |e| [bar]</th><th>vs FF only</th><th>mean |e| [% pts]</th>"
            "<th>vs FF only</th><th>median</th><th>p99</th></tr></thead>")
    rows = []
    for r in s.itertuples(index=False):
        name = _esc(r.label)
        if r.kind == "controller" and r.name in CONTROLLERS and CONTROLLERS[r.name].preview:
            name += "<sup>*</sup>"
        ref = r.kind == "controller" and r.name == "ff_only"
        rows.append(
            f"<tr class='{'limit' if r.kind == 'limit' else 'ctl'}'><th scope=row>{name}</th>"
            f"{_num_cell(_bar(r.mean_abs_err_p_im_bar))}"
            f"{_chg_cell(r.change_p_im_vs_ff_pct, ref)}"
            f"{_num_cell(_pts(r.mean_abs_err_x_egr))}{_chg_cell(r.change_x_egr_vs_ff_pct, ref)}"
            f"{_num_cell(_ms(r.solve_time_median_ms))}{_num_cell(_ms(r.solve_time_p99_ms))}"
            "</tr>")
    preview = any(n in CONTROLLERS and CONTROLLERS[n].preview for n in s.name)
    cap = (f"<caption><b>{_esc(cycle.upper())} {_esc(window)}</b>, Case II plant: mean |e| of "
           "the true states against the targets, and its change against feed-forward only "
           "(negative = smaller error). Limits: the best with perfect knowledge of the plant "
           "(tables/cycle_limits.csv)."
           + (" <sup>*</sup>Sees the targets ahead: not causal." if preview else "")
           + "</caption>")
    return (f"<table id='{_esc(table_id)}' class=summary>{cap}{head}<tbody>{''.join(rows)}"
            "</tbody></table>")


def tip_table_html(tip: pd.DataFrame, baselines: pd.DataFrame | None) -> str:
    """The tip-in/out t90 of every controller beside the plant's response limit."""
    s = tip_summary(tip, baselines)
    head = ("<thead><tr><th rowspan=2>t<sub>90</sub> [s]</th><th colspan=2>tip-in</th>"
            "<th colspan=2>tip-out</th></tr><tr><th>p<sub>im</sub></th><th>x<sub>egr</sub></th>"
            "<th>p<sub>im</sub></th><th>x<sub>egr</sub></th></tr></thead>")
    rows = []
    for r in s.itertuples(index=False):
        cells = "".join(_num_cell(fmt_seconds(getattr(r, f"t90_{d}_{o}_s")))
                        for d in ("tip_in", "tip_out") for o in ("p_im", "x_egr"))
        cls = "limit" if r.name == "limit" else "ctl"
        rows.append(f"<tr class={cls}><th scope=row>{_esc(r.label)}</th>{cells}</tr>")
    return (f"<table id=summary-tip class=summary><caption>Fuel tip-in / tip-out: 90 % time of "
            "each output (never: not within 90 % of the change in the run), tables/tip_in_out"
            f".csv</caption>{head}<tbody>{''.join(rows)}</tbody></table>")


def summary_section(tables: Mapping[str, pd.DataFrame], findings: Sequence[Finding],
                    config: Mapping, period_ms: float) -> str:
    """The answer first: per cycle the summary table, beside it the tip-in/out t90 against
    the limit, the MPC step times against the period and how many findings hold."""
    window = _window(config)
    limits = tables.get("cycle_limits")
    cycles = [c for c in _cycles_of(tables, "closed_loop_") if not tables[f"closed_loop_{c}"].empty]
    side = []
    tip = tables.get("tip_in_out")
    if tip is not None and not tip.empty:
        side.append(tip_table_html(tip, tables.get("tip_in_out_baselines")))
    steps = []
    for c in cycles:
        st = step_time_summary(tables[f"closed_loop_{c}"], period_ms)
        if st is None:
            continue
        steps.append(
            f"<li>{_esc(c.upper())}: MPC step time median at most {_ms(st['median_ms'])} ms "
            f"({_esc(label(st['median_of']))}), p99 at most {_ms(st['p99_ms'])} ms "
            f"({_esc(label(st['p99_of']))}) = {st['p99_share_pct']:.1f} % of the "
            f"{st['period_ms']:g} ms period; max {_ms(st['max_ms'])} ms "
            f"({_esc(label(st['max_of']))}); {st['fallbacks']} QP fallbacks in "
            f"{st['steps']} MPC steps (<a href='#ecu'>on an ECU</a>)</li>")
    n = finding_counts([f.verdict for f in findings])
    steps.append(f"<li><a href='#findings'>Findings</a>: <b>{n['holds']} of {n['total']} "
                 f"hold</b>, {n['does not hold']} do not hold, {n['not tested']} not tested"
                 "</li>")
    side.append(f"<ul class=facts>{''.join(steps)}</ul>")
    blocks = []
    for i, c in enumerate(cycles):
        blocks.append(summary_table(tables[f"closed_loop_{c}"], limits, c, window,
                                    "summary-table" if i == 0 else f"summary-table-{c}"))
    if not blocks:
        blocks.append("<p id=summary-table>No closed-loop table in this run.</p>")
    return ("<section id=summary><div class=row><div>" + "".join(blocks) + "</div>"
            "<div class=aside>" + "".join(side) + "</div></div></section>")


def study_table_html(layout: pd.DataFrame, caption: str, with_run: bool = True) -> str:
    """One of the study's tables as the study lays it out (airpath.report.study_tables)."""
    sub = ("<th>mean |e| [{u}]</th><th>change, this run</th><th>change, study</th>"
           if with_run else "<th>change, study</th>")
    span = 3 if with_run else 1
    head = (f"<thead><tr><th rowspan=2></th><th colspan={span}>p<sub>im</sub></th>"
            f"<th colspan={span}>x<sub>egr</sub></th></tr><tr>{sub.format(u='bar')}"
            f"{sub.format(u='% pts')}</tr></thead>")
    rows = []
    for r in layout.itertuples(index=False):
        name = _esc(r.row) + ("" if r.in_study else "<span class=small> (beyond the study)"
                                                    "</span>")
        cells = []
        for o, fmt in (("p_im", _bar), ("x_egr", _pts)):
            col = "mean_abs_err_p_im_bar" if o == "p_im" else "mean_abs_err_x_egr"
            ref = r.name in REFERENCE.values()
            if with_run:
                cells += [_num_cell(fmt(getattr(r, col))),
                          _chg_cell(getattr(r, f"change_{o}_pct"), ref)]
            cells.append(_chg_cell(getattr(r, f"change_{o}_study_pct"), ref)
                         .replace(" better", "").replace(" worse", ""))
        rows.append(f"<tr><th scope=row>{name}</th>{''.join(cells)}</tr>")
    return (f"<table class=study><caption>{caption}</caption>{head}<tbody>{''.join(rows)}"
            "</tbody></table>")


def study_tables_section(tables: Mapping[str, pd.DataFrame]) -> str:
    """The study's Tables I-III with this run's numbers beside the study's."""
    parts = ["<h2 id=study-tables>The study's Tables I-III beside this run</h2>",
             "<p class=small>Changes of the mean absolute error against Model A (Table I, "
             "open-loop prediction) and MPC-A (Tables II, III, closed loop), in %; negative = "
             "smaller error. The study's numbers are the ones this project quotes "
             "(src/airpath/report/paper_reference.py; — where it quotes none). The full tables "
             "are in <a href='#tables'>All tables</a>.</p>"]
    for st in study_tables():
        if st.artefact == "validation":
            cycles = _cycles_of(tables, "model_validation_")
            if not cycles:
                parts.append(study_table_html(study_layout(st, None),
                                              f"{st.number} (study: {st.cycle.upper()}); no "
                                              "open-loop validation in this run", False))
            for c in cycles:
                v = tables[f"model_validation_{c}"]
                groups = ([(s, g) for s, g in v.groupby("structure", sort=False)]
                          if "structure" in v else [("", v)])
                for structure, g in groups:
                    what = f", {structure} structure" if structure else ""
                    parts.append(study_table_html(
                        study_layout(st, g),
                        f"{st.number}: open-loop prediction error of the LPV models. This run: "
                        f"{_esc(c.upper())}{_esc(what)}; the study: {st.cycle.upper()}, first "
                        "order"))
        else:
            run = tables.get(f"closed_loop_{st.cycle}")
            if run is None or run.empty:
                parts.append(study_table_html(
                    study_layout(st, None),
                    f"{st.number}: closed loop over the {st.cycle.upper()} (the study's numbers "
                    f"only: this run has no {st.cycle.upper()} cycle; README, 'Adding a cycle')",
                    False))
            else:
                parts.append(study_table_html(
                    study_layout(st, run),
                    f"{st.number}: closed-loop tracking over the {st.cycle.upper()}, this run "
                    "and the study"))
    return "".join(parts)


def _csv_link(df: pd.DataFrame, stem: str) -> str:
    data = base64.b64encode(df.to_csv(index=False).encode("utf-8")).decode("ascii")
    return (f'<a download="{_esc(stem)}.csv" href="data:text/csv;base64,{data}">download '
            f"{_esc(stem)}.csv</a>")


def collapsed_table(df: pd.DataFrame, stem: str, caption: str) -> str:
    """A full table one click away: a collapsed block (its rows and columns in the summary
    line) holding the table in a box that scrolls on its own, and the CSV as a download."""
    return (f'<details id="table-{_esc(stem)}"><summary><b>tables/{_esc(stem)}.csv</b> '
            f"({len(df)} rows x {len(df.columns)} columns): {_esc(caption)}</summary>"
            f"<p class=small>{_csv_link(df, stem)}</p><div class=scroll>{html_table(df)}</div>"
            "</details>")


def _figure_html(stem: str, path: Path) -> str:
    return (f'<figure id="figure-{_esc(stem)}">{_img(path)}<figcaption>'
            f"{_esc(figure_caption(stem))} — figures/{_esc(stem)}.png</figcaption></figure>")


def key_figures(figures: Mapping[str, Path], cycles: Sequence[str]) -> list[str]:
    """The stems of the figures that answer the question, in KEY_FIGURES order."""
    out = []
    for pattern in KEY_FIGURES:
        for stem in ([pattern.format(c=c) for c in cycles] if "{c}" in pattern else [pattern]):
            if stem in figures and stem not in out:
                out.append(stem)
    return out


def render_report(findings: Sequence[Finding], tables: Mapping[str, pd.DataFrame],
                  figures: Mapping[str, Path], config: Mapping, versions: Mapping[str, str],
                  run_times: pd.DataFrame, results_dir: str = "results",
                  run_time_notes: Sequence[str] = (),
                  title: str = "airpath study report") -> str:
    """The report as one HTML string: the summary first (summary_section), the figures that
    answer the question, the study's Tables I-III, the findings, the limits, the deviations,
    the other figures, every table collapsed, config, versions, run times."""
    period_ms = float(config.get("numerics", {}).get("dt_control_s", 0.02)) * 1e3
    cycles = ", ".join(c.upper() for c in sorted(config.get("cycles", {}))) or "none"
    toc = " · ".join(f'<a href="#{a}">{t}</a>' for a, t in (
        ("key-figures", "Figures"), ("study-tables", "Tables I-III"), ("findings", "Findings"),
        ("limits", "Against the engine's limits"), ("ecu", "Real time"),
        ("deviations", "Deviations"), ("figures", "Other figures"), ("tables", "All tables"),
        ("config", "Config"), ("versions", "Versions"), ("run-times", "Run times")))
    key = key_figures(figures, _cycles_of(tables, "closed_loop_"))
    parts = [
        "<!DOCTYPE html><html lang=en><head><meta charset=utf-8>",
        "<meta name=viewport content='width=device-width, initial-scale=1'>",
        f"<title>{_esc(title)}</title><style>{CSS}</style></head><body>",
        f"<h1>{_esc(title)}</h1>",
        "<p class=lead>MPC of a diesel engine's air path (EGR, VGT), re-done on an open "
        "mean-value engine after the ACC 2022 study: how well each controller tracks, against "
        "feed-forward only, the PI and what the engine allows, and how fast it is. "
        f"<span class=small>Results: <code>{_esc(results_dir)}</code>; cycles: "
        f"{_esc(cycles)}.</span></p>",
        plant_section(config),
        summary_section(tables, findings, config, period_ms),
        f"<nav class=small>{toc}</nav>",
        "<h2 id=key-figures>Figures that answer the question</h2>",
        "".join(_figure_html(s, figures[s]) for s in key) or "<p>No figures in this run.</p>",
        study_tables_section(tables),
        "<h2 id=findings>Findings</h2>",
        "<p class=small>Each finding of the study next to this run's number and a verdict, "
        "computed from this run's artefacts with the criteria printed beside it; a claim "
        "without the data to test it is <i>not tested</i> with the reason. The engine differs "
        "from the study's (GT-Power with transient wall temperatures), so a claim that does "
        "not hold here is a result, not an error. Changes are of the mean absolute tracking / "
        "prediction error, in %; response times are 90 % times (t90).</p>",
        findings_table(findings),
        limits_section(tables),
        ecu_note(tables, period_ms),
        "<h2 id=deviations>Deviations from the study</h2>",
        inline_table(deviations(config), cls="wrap"),
        "<h2 id=figures>Other figures</h2>",
    ]
    others = [s for s in figures if s not in key]
    if not figures:
        parts.append("<p>No figures in this run.</p>")
    parts += [_figure_html(s, figures[s]) for s in others]
    parts.append("<h2 id=tables>All tables</h2><p class=small>Every table of the study, whole: "
                 "click a line to open it (wide tables scroll in their box), or download the "
                 "CSV.</p>")
    if not tables:
        parts.append("<p>No tables in this run.</p>")
    parts += [collapsed_table(df, stem, table_caption(stem)) for stem, df in tables.items()]
    parts += [
        "<h2 id=config>Config</h2>",
        f"<details><summary>the config of this run</summary><pre>{_esc(_config_text(config))}"
        "</pre></details>",
        "<h2 id=versions>Package versions</h2>",
        html_table(pd.DataFrame({"package": list(versions), "version": list(versions.values())})),
        "<h2 id=run-times>Run times</h2>",
        "<p class=small>Sums of the wall and CPU times of each stage's jobs: the wall from "
        "Snakemake's benchmark files (benchmarks/&lt;stage&gt;/), the CPU as each job counted "
        "it at its end (its log's last line; Snakemake's sampled cpu_time stops at its last "
        "sample, up to 30 s early). Jobs run in parallel, so the wall time of "
        "the run is shorter than the total; critical_path_s is the stage's share of the chain "
        "of dependent jobs with the largest summed wall time (<code>python -m "
        "airpath.report.study_time</code> prints the same).</p>",
        "".join(f"<p>{_esc(line)}</p>" for line in run_time_notes),
        html_table(run_times),
        "</body></html>",
    ]
    return "\n".join(parts)


def build_report(*, step_comparison: str | os.PathLike | None,
                 validation: Mapping[str, str | os.PathLike],
                 closed_loop: Mapping[str, str | os.PathLike],
                 tip_in_out: str | os.PathLike | None, tables: Iterable[str | os.PathLike],
                 figures: Iterable[str | os.PathLike], benchmarks: Iterable[str | os.PathLike],
                 benchmarks_dir: str | os.PathLike, results_dir: str | os.PathLike,
                 config: Mapping, period_ms: float,
                 job_records: str | os.PathLike | None = None) -> tuple[str, list[Finding]]:
    """Read the artefacts, compute the findings and render the report.

    ``validation`` / ``closed_loop``: {cycle: path of model_validation_<cycle>.csv /
    closed_loop_<cycle>.csv} (missing files give "not tested"); the tables and figures sections
    show the declared CSV ``tables`` and PNG ``figures``; run times come from the jobs'
    ``benchmarks`` files below ``benchmarks_dir``, the critical path from the workflow's
    ``job_records`` folder (airpath.report.study_time; None: none). Returns (html, findings).
    """
    step = None
    if step_comparison is not None and Path(step_comparison).exists():
        step = read_parquet(step_comparison, STEP_COLUMNS)
    findings = study_findings(step, cycle_tables(validation), read_optional_csv(tip_in_out),
                              cycle_tables(closed_loop), period_ms=period_ms)
    table_frames = {stem: pd.read_csv(p) for stem, p in by_stem(tables).items()}
    jobs = read_jobs(list(benchmarks), benchmarks_dir,
                     read_records(job_records) if job_records else None)
    path = critical_path(jobs)
    text = render_report(findings, table_frames, by_stem(figures), config, package_versions(),
                         stage_times(jobs, path), results_dir=str(results_dir),
                         run_time_notes=summary_lines(jobs, path))
    return text, findings


def write_text_atomic(text: str, path: str | os.PathLike) -> None:
    """Write ``text`` to ``path`` atomically (airpath.io.write_text)."""
    from airpath.io import write_text

    write_text(text, path)
