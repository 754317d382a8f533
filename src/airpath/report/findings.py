"""The study's findings, each checked against this run's artefacts.

Every check returns :class:`Finding` rows: the claim, the study's number (from the paper), this
run's number(s), a verdict ``holds`` (True / False / None = not tested) and a note. The criteria
are fixed here and printed next to each verdict; nothing is tuned toward the paper's numbers.
Inputs are DataFrames (``None`` when the artefact is missing, which gives "not tested").
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd

from airpath.errors import InputError
from airpath.metrics import settling_time_s

#: The study's cycles; its Table I (model validation) is over the FTP only.
STUDY_CYCLES = ("ftp", "whtc")
#: Why a cycle of the study may be missing from this project.
MISSING_CYCLE_REASON = {
    "ftp": "the US heavy-duty FTP table is not shipped with this project (no faithful copy), "
           "so no FTP results exist",
}

# The study's numbers (change of the mean absolute error against the reference, in %).
STUDY_TABLE_I = {"ftp": {"B": {"p_im": -30.0, "x_egr": -2.3}, "C": {"p_im": -29.1, "x_egr": -5.8}}}
STUDY_CLOSED_LOOP = {  # Tables II (FTP) and III (WHTC), against MPC-A
    "ftp": {"mpc_B": {"p_im": -10.6, "x_egr": 14.2}, "mpc_C": {"p_im": -15.3, "x_egr": 0.0},
            "ff_only": {"p_im": 77.31, "x_egr": 192.0}},
    "whtc": {"mpc_B": {"p_im": -2.4, "x_egr": 6.3}, "mpc_C": {"p_im": -6.6, "x_egr": -11.0},
             "ff_only": {"p_im": 24.24, "x_egr": 339.4}},
}
STUDY_TABLE_NAME = {"ftp": "Table II", "whtc": "Table III"}

#: Default criteria (the study's own thresholds where it states them).
RATIO_MIN = 1.5            # finding 1: Case II t90 at least this many times Case I's
BETTER_MARGIN_PCT = 1.0    # "better": mean error at least this many % below the reference's
MUCH_WORSE_PCT = 20.0      # finding 7: both mean errors at least this many % above MPC-A's
T90_MAX_S = 2.0            # finding 4 (the study: "response time less than 2 s")
OVERSHOOT_MAX_PCT = 5.0    # finding 4 (the study: "overshoot less than 5 %")
SSE_TOL_PCT = 2.0          # finding 8: |steady-state error| <= this % of the step
PERIOD_MS = 20.0           # the study's sampling and control period


@dataclass(frozen=True)
class Finding:
    """One claim of the study next to this run's number; ``holds`` None means not tested."""

    id: str
    claim: str
    study: str
    this_run: str
    holds: bool | None
    criterion: str = ""
    note: str = ""

    @property
    def verdict(self) -> str:
        return {True: "holds", False: "does not hold", None: "not tested"}[self.holds]


def controller_label(name: str) -> str:
    """'mpc_A' -> 'MPC-A', 'ff_only' -> 'FF only', 'pi' -> 'PI'."""
    if name.endswith("_fuel_off"):
        return f"MPC-{name[4]} (no fuel term)"
    if name.startswith("mpc_"):
        return f"MPC-{name[4:]}"
    return {"ff_only": "FF only", "pi": "PI"}.get(name, name)


def _pct(v: float) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    return f"{v:+.1f} %"


def _num(v: float, unit: str = "", digits: int = 3) -> str:
    if math.isinf(v):
        return "never (inf)"
    return f"{v:.{digits}g}{(' ' + unit) if unit else ''}"


def _change_pct(value: float, ref: float) -> float:
    return float(100.0 * (value - ref) / ref) if ref != 0 else float("nan")


def _require(df: pd.DataFrame, columns, source: str) -> None:
    for c in columns:
        if c not in df.columns:
            raise InputError(source, c, f"column present (have {list(df.columns)})", "missing")


def _not_tested(fid: str, claim: str, study: str, why: str, criterion: str = "") -> Finding:
    return Finding(fid, claim, study, "—", None, criterion, f"not tested: {why}")


def _missing_cycle_reason(cycle: str, have: Mapping) -> str:
    if cycle in MISSING_CYCLE_REASON:
        return MISSING_CYCLE_REASON[cycle]
    return f"no {cycle.upper()} cycle in this run (cycles: {', '.join(sorted(have)) or 'none'})"


# ---------------------------------------------------------------------------------------------
# 1. Case II (transient wall temperatures) slower than Case I after fuel / speed steps
# ---------------------------------------------------------------------------------------------

STEP_COLUMNS = ("t_s", "case", "fuel_mm3", "speed_rpm", "u_egr_pct", "u_vgt_pct", "p_im_bar")


def operating_point_steps(case_i: pd.DataFrame) -> list[tuple[float, float, str]]:
    """(t_step, t_end, description) of every fuel or speed step in one case's series; a segment
    ends at the next change of any input (or after the last sample)."""
    t = case_i.t_s.to_numpy()
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    inputs = ("fuel_mm3", "speed_rpm", "u_egr_pct", "u_vgt_pct")
    changed = {k: np.nonzero(np.diff(case_i[k].to_numpy()) != 0)[0] + 1 for k in inputs}
    any_change = np.unique(np.concatenate(list(changed.values())))
    steps = np.unique(np.concatenate([changed["fuel_mm3"], changed["speed_rpm"]]))
    out = []
    for i in steps:
        later = any_change[any_change > i]
        t_end = float(t[later[0]]) if later.size else float(t[-1] + dt)
        parts = []
        for k, unit, name in (("fuel_mm3", "mm3", "fuel"), ("speed_rpm", "rpm", "speed")):
            d = float(case_i[k].iloc[i] - case_i[k].iloc[i - 1])
            if d != 0:
                parts.append(f"{name} {d:+g} {unit}")
        out.append((float(t[i]), t_end, ", ".join(parts)))
    return out


def thermal_step_findings(step: pd.DataFrame | None, ratio_min: float = RATIO_MIN,
                          fraction: float = 0.9, min_change_bar: float = 1e-4) -> list[Finding]:
    """Finding 1, one row per fuel / speed step: the 90 % response time of p_im in Case II
    against Case I, both towards Case I's value at the end of the segment (the cases share
    steady states); holds if Case II's is more than ``ratio_min`` times Case I's."""
    claim = ("With transient wall temperatures (Case II), p_im reacts much slower to an "
             "operating-point change than with steady-state ones (Case I)")
    study = "qualitative: 'much slower' (Sec. II.C, Fig. 3); no number given"
    criterion = (f"t{int(fraction * 100)} of p_im (towards Case I's end-of-segment value): "
                 f"Case II > {ratio_min:g} x Case I")
    if step is None:
        return [_not_tested("1", claim, study, "the step comparison "
                            "(plant/step_thermal_comparison.parquet) is missing", criterion)]
    _require(step, STEP_COLUMNS, "step comparison")
    cases = {c: g.sort_values("t_s").reset_index(drop=True) for c, g in step.groupby("case")}
    if "I" not in cases or "II" not in cases:
        return [_not_tested("1", claim, study, f"cases present: {sorted(cases)}; need I and II",
                            criterion)]
    steps = operating_point_steps(cases["I"])
    if not steps:
        return [_not_tested("1", claim, study, "the step schedule has no fuel or speed step",
                            criterion)]
    out = []
    for k, (t0, t1, what) in enumerate(steps, start=1):
        fid = f"1.{k}" if len(steps) > 1 else "1"
        c1 = f"{claim} [{what} at t = {t0:g} s]"
        one, two = cases["I"], cases["II"]
        seg = one[(one.t_s >= t0 - 1e-9) & (one.t_s < t1)]
        y_final = float(seg.p_im_bar.iloc[-1])
        if abs(y_final - float(seg.p_im_bar.iloc[0])) < min_change_bar:
            out.append(_not_tested(fid, c1, study, "p_im does not change at this step",
                                   criterion))
            continue
        ta = settling_time_s(one.t_s.to_numpy(), one.p_im_bar.to_numpy(), t0, t1, fraction,
                             y_final)
        tb = settling_time_s(two.t_s.to_numpy(), two.p_im_bar.to_numpy(), t0, t1, fraction,
                             y_final)
        ratio = tb / ta if ta > 0 else float("inf")
        value = (f"Case I {_num(ta, 's')}, Case II {_num(tb, 's')} "
                 f"(ratio {'inf' if math.isinf(ratio) else f'{ratio:.2f}'})")
        note = f"segment {t0:g}-{t1:g} s"
        if math.isinf(tb):
            note += "; Case II did not reach 90 % within the segment"
        out.append(Finding(fid, c1, study, value, bool(ratio > ratio_min), criterion, note))
    return out


# ---------------------------------------------------------------------------------------------
# 2-3. Open-loop model validation (the study's Table I)
# ---------------------------------------------------------------------------------------------

VALIDATION_COLUMNS = ("model", "mean_abs_err_p_im_bar", "mean_abs_err_x_egr")
_ERR = {"p_im": "mean_abs_err_p_im_bar", "x_egr": "mean_abs_err_x_egr"}


def _changes(table: pd.DataFrame, key: str, ref: str, names, output: str) -> dict[str, float]:
    t = table.set_index(key)
    col = _ERR[output]
    return {n: _change_pct(float(t.loc[n, col]), float(t.loc[ref, col])) for n in names}


def _study_cycles(study: Mapping, have: Mapping) -> list[str]:
    return sorted(set(study) | set(have))


def _better(fid: str, claim: str, study: str, table: pd.DataFrame | None, cycle: str,
            key: str, ref: str, names: list[str], output: str, margin_pct: float,
            label, table_name: str) -> Finding:
    criterion = (f"mean |e_{output}| of each of {', '.join(label(n) for n in names)} at least "
                 f"{margin_pct:g} % below {label(ref)}'s")
    if table is None:
        return _not_tested(fid, claim, study, f"the {table_name} for {cycle} is missing",
                           criterion)
    _require(table, (key, *VALIDATION_COLUMNS[1:]), f"{table_name} {cycle}")
    absent = [n for n in [ref, *names] if n not in set(table[key])]
    if absent:
        return _not_tested(fid, claim, study, f"no rows for {', '.join(map(label, absent))} "
                           f"in the {table_name} for {cycle}", criterion)
    ch = _changes(table, key, ref, names, output)
    value = ", ".join(f"{label(n)} {_pct(v)}" for n, v in ch.items()) + f" vs {label(ref)}"
    ok = all(v <= -margin_pct for v in ch.values())
    failing = [label(n) for n, v in ch.items() if not v <= -margin_pct]
    note = "" if ok else f"not met by {', '.join(failing)}"
    return Finding(fid, claim, study, value, ok, criterion, note)


def _by_structure(table: pd.DataFrame | None) -> list[tuple[str, pd.DataFrame | None]]:
    """A validation table's blocks per model structure, in table order ('' if it has none)."""
    if table is None or "structure" not in table.columns:
        return [("", table)]
    return [(st, table[table.structure == st]) for st in table.structure.unique()]


def model_validation_findings(tables: Mapping[str, pd.DataFrame | None],
                              margin_pct: float = BETTER_MARGIN_PCT) -> list[Finding]:
    """Findings 2 (Models B and C predict p_im better than A) and 3 (Model C predicts x_egr
    better than A), one row per cycle (the study's cycle, FTP, and this run's cycles) and
    model structure (the structure of record first), then S (the delayed structure predicts
    both outputs 50 steps ahead better than the first-order one, for every model)."""
    def label(m):
        return f"Model {m}"

    out = []
    for fid, output, names, claim in (
            ("2", "p_im", ["B", "C"], "Models B and C predict p_im better than Model A"),
            ("3", "x_egr", ["C"], "Model C predicts x_egr better than Model A")):
        for cycle in _study_cycles(STUDY_TABLE_I, tables):
            ref_cycle = cycle if cycle in STUDY_TABLE_I else "ftp"
            s = STUDY_TABLE_I[ref_cycle]
            study = ", ".join(f"{label(n)} {_pct(s[n][output])}" for n in names)
            study += f" (Table I, {ref_cycle.upper()})"
            if cycle not in tables:
                out.append(_not_tested(fid, f"{claim} [{cycle.upper()}]", study,
                                       _missing_cycle_reason(cycle, tables)))
                continue
            for structure, block in _by_structure(tables[cycle]):
                where = cycle.upper() + (f", {structure} structure" if structure else "")
                f = _better(fid, f"{claim} [{where}]", study, block, cycle, "model", "A", names,
                            output, margin_pct, label, "model validation table")
                if ref_cycle != cycle and f.holds is not None:
                    extra = (f"study number is over the FTP; this run validates over "
                             f"{cycle.upper()}")
                    f = Finding(f.id, f.claim, f.study, f.this_run, f.holds, f.criterion,
                                "; ".join(x for x in (f.note, extra) if x))
                out.append(f)
    out += [_structure_finding(cycle, t) for cycle, t in sorted(tables.items())]
    out += [_range_finding(cycle, t) for cycle, t in sorted(tables.items())]
    return out


#: The plant's actuator transport delays [s] (tau_dvgt, tau_degr of the published set).
ACTUATOR_DELAYS_S = (0.040, 0.065)
#: Physical range an LPV model's free run over a cycle must stay in (issue 12).
FREE_RUN_RANGE = {"x_egr": (-0.05, 1.0), "p_im_bar": (0.8, 4.0)}


def _range_finding(cycle: str, table: pd.DataFrame | None) -> Finding:
    claim = (f"Every LPV model's free run stays in the physical range: x_egr in [-0.05, 1], "
             f"p_im in [0.8, 4] bar [{cycle.upper()}]")
    study = "— (not reported in the study)"
    k = "min and max of each model's (and structure's) free-run prediction over the window"
    cols = [f"freerun_{e}_{s}" for s in FREE_RUN_RANGE for e in ("min", "max")]
    if table is None or not set(cols) <= set(table.columns):
        return _not_tested("R", claim, study, "no free-run ranges in the validation table", k)
    parts, failing = [], []
    for _, r in table.iterrows():
        name = f"Model {r.model}" + (f" ({r.structure})" if "structure" in r else "")
        bad = [f"{s} {_num(r[f'freerun_min_{s}'])}..{_num(r[f'freerun_max_{s}'])}"
               for s, (lo, hi) in FREE_RUN_RANGE.items()
               if not (r[f"freerun_min_{s}"] >= lo and r[f"freerun_max_{s}"] <= hi)]
        parts.append(f"{name} x_egr {_num(r.freerun_min_x_egr)}..{_num(r.freerun_max_x_egr)}")
        if bad:
            failing.append(f"{name}: {', '.join(bad)}")
    return Finding("R", claim, study, "; ".join(parts), not failing, k,
                   ("outside: " + "; ".join(failing)) if failing else "")


def _structure_finding(cycle: str, table: pd.DataFrame | None) -> Finding:
    claim = (f"The delayed structure predicts p_im and x_egr 1 s ahead better than the study's "
             f"first-order one, for every model [{cycle.upper()}]")
    study = "— (the study identifies first-order models only)"
    cols = {"p_im": "mean_abs_err_p_im_bar_h50", "x_egr": "mean_abs_err_x_egr_h50"}
    k = "mean 50-step-ahead |error| of each model's delayed structure below its first order's"
    need = {"structure", *cols.values()}
    if table is None or not need <= set(table.columns):
        return _not_tested("S", claim, study, "no per-structure 50-step-ahead errors", k)
    t = table.set_index(["structure", "model"])
    parts, failing = [], []
    for m in sorted(table.model.unique()):
        if ("delayed", m) not in t.index or ("first_order", m) not in t.index:
            return _not_tested("S", claim, study, f"Model {m} lacks a structure", k)
        ch = {o: _change_pct(float(t.loc[("delayed", m), c]), float(t.loc[("first_order", m), c]))
              for o, c in cols.items()}
        parts.append(f"Model {m} p_im {_pct(ch['p_im'])}, x_egr {_pct(ch['x_egr'])}")
        if not all(v < 0 for v in ch.values()):
            failing.append(f"Model {m}")
    note = f"not met by {', '.join(failing)}" if failing else ""
    if failing and {"time_constant_p_im_s", "time_constant_x_egr_s"} <= set(table.columns):
        fo = table[table.structure == "first_order"]
        tp, tx = fo.time_constant_p_im_s.median(), fo.time_constant_x_egr_s.median()
        lo, hi = ACTUATOR_DELAYS_S
        note += (f". Why: the plant's actuator delays ({1e3 * lo:.0f}-{1e3 * hi:.0f} ms) are "
                 f"up to {100 * hi / tx:.0f} % of x_egr's own time constant ({_num(tx)} s, "
                 f"median over the nodes) but {100 * hi / tp:.0f} % of p_im's ({_num(tp)} s): "
                 "the delays decide x_egr's "
                 "1 s-ahead prediction, while p_im's is set by the turbocharger's lag and the "
                 "operating point moving within the second, which neither structure has")
    return Finding("S", claim, study, "; ".join(parts) + " vs first order", not failing, k, note)


# ---------------------------------------------------------------------------------------------
# 4, 8. Tip-in / tip-out (the study's Fig. 9)
# ---------------------------------------------------------------------------------------------

TIP_COLUMNS = ("controller", "direction", "response_time_p_im_s", "overshoot_p_im_pct",
               "response_time_x_egr_s", "overshoot_x_egr_pct", "steady_state_error_p_im_pct",
               "steady_state_error_x_egr_pct")
MPCS = ("mpc_A", "mpc_B", "mpc_C")


def tip_in_out_findings(table: pd.DataFrame | None, t90_max_s: float = T90_MAX_S,
                        overshoot_max_pct: float = OVERSHOOT_MAX_PCT,
                        sse_tol_pct: float = SSE_TOL_PCT, controllers=MPCS) -> list[Finding]:
    """Finding 4 (every MPC reaches the set-points within ``t90_max_s`` with less than
    ``overshoot_max_pct`` overshoot, both outputs, tip-in and tip-out) and finding 8 (no
    steady-state error: |sse| <= ``sse_tol_pct`` % of the step), one row per MPC."""
    c4 = f"reaches the set-points within {t90_max_s:g} s with < {overshoot_max_pct:g} % overshoot"
    s4 = (f"all MPCs: response time < {t90_max_s:g} s, overshoot < {overshoot_max_pct:g} % "
          "(Sec. V.A, Fig. 9)")
    k4 = (f"t90 <= {t90_max_s:g} s and overshoot < {overshoot_max_pct:g} % for p_im and x_egr, "
          "tip-in and tip-out")
    c8 = "tracks the set-points with no steady-state error"
    s8 = "no steady-state errors (Sec. V.B)"
    k8 = f"|steady-state error| <= {sse_tol_pct:g} % of the step, p_im and x_egr, tip-in and -out"
    out4, out8 = [], []
    for ctl in controllers:
        lab = controller_label(ctl)
        if table is None:
            why = "the tip-in/out table (tables/tip_in_out.csv) is missing"
            out4.append(_not_tested("4", f"{lab} {c4}", s4, why, k4))
            out8.append(_not_tested("8", f"{lab} {c8}", s8, why, k8))
            continue
        _require(table, TIP_COLUMNS, "tip-in/out table")
        rows = table[table.controller == ctl]
        if rows.empty:
            why = f"no {lab} rows in the tip-in/out table"
            out4.append(_not_tested("4", f"{lab} {c4}", s4, why, k4))
            out8.append(_not_tested("8", f"{lab} {c8}", s8, why, k8))
            continue
        parts4, fail4, parts8, fail8 = [], [], [], []
        for r in rows.itertuples(index=False):
            for o in ("p_im", "x_egr"):
                t90 = float(getattr(r, f"response_time_{o}_s"))
                ov = float(getattr(r, f"overshoot_{o}_pct"))
                sse = float(getattr(r, f"steady_state_error_{o}_pct"))
                tag = f"{r.direction} {o}"
                parts4.append(f"{tag}: {_num(t90, 's')} / {ov:.1f} %")
                parts8.append(f"{tag}: {sse:+.1f} %")
                if not (t90 <= t90_max_s and ov < overshoot_max_pct):
                    fail4.append(tag)
                if not abs(sse) <= sse_tol_pct:
                    fail8.append(tag)
        out4.append(Finding("4", f"{lab} {c4}", s4, "; ".join(parts4), not fail4, k4,
                            f"not met at {', '.join(fail4)}" if fail4 else ""))
        out8.append(Finding("8", f"{lab} {c8}", s8, "; ".join(parts8), not fail8, k8,
                            f"not met at {', '.join(fail8)}" if fail8 else ""))
    return out4 + out8


# ---------------------------------------------------------------------------------------------
# 5-7, computational evidence, PI baseline. Closed loop over the cycles (Tables II, III)
# ---------------------------------------------------------------------------------------------

CLOSED_LOOP_COLUMNS = ("controller", "mean_abs_err_p_im_bar", "mean_abs_err_x_egr")
SOLVE_COLUMNS = ("solve_time_median_ms", "solve_time_p99_ms", "solve_time_max_ms", "qp_failures")


def _study_change(cycle: str, names, output: str) -> str:
    if cycle not in STUDY_CLOSED_LOOP:
        return f"not in the study ({cycle.upper()})"
    s = STUDY_CLOSED_LOOP[cycle]
    return (", ".join(f"{controller_label(n)} {_pct(s[n][output])}" for n in names)
            + f" vs MPC-A ({STUDY_TABLE_NAME[cycle]}, {cycle.upper()})")


def closed_loop_findings(tables: Mapping[str, pd.DataFrame | None],
                         margin_pct: float = BETTER_MARGIN_PCT,
                         much_worse_pct: float = MUCH_WORSE_PCT,
                         period_ms: float = PERIOD_MS) -> list[Finding]:
    """Findings 5 (MPC-B, MPC-C track p_im better than MPC-A), 6 (MPC-C tracks x_egr best on
    the WHTC), 7 (feed-forward only is much worse), then the computational evidence (solve
    times against ``period_ms``, QP failures) and the PI baseline, one row per cycle."""
    out: list[Finding] = []
    cycles = _study_cycles(STUDY_CLOSED_LOOP, tables)

    def missing(cycle):
        return _missing_cycle_reason(cycle, tables)

    # 5
    claim5 = "MPC-B and MPC-C track p_im better than MPC-A"
    for cycle in cycles:
        c = f"{claim5} [{cycle.upper()}]"
        study = _study_change(cycle, ["mpc_B", "mpc_C"], "p_im")
        if cycle not in tables:
            out.append(_not_tested("5", c, study, missing(cycle)))
            continue
        out.append(_better("5", c, study, tables[cycle], cycle, "controller", "mpc_A",
                           ["mpc_B", "mpc_C"], "p_im", margin_pct, controller_label,
                           "closed-loop table"))
    # 6 (the study claims it for the WHTC only; over the FTP MPC-C equals MPC-A: 0 %)
    cycle = "whtc"
    c6 = "MPC-C tracks x_egr best of the three MPCs [WHTC]"
    s6 = "MPC-C -11.0 %, MPC-B +6.3 % vs MPC-A (Table III, WHTC)"
    k6 = "MPC-C has the lowest mean |e_x_egr| of MPC-A, -B, -C"
    table = tables.get(cycle)
    if cycle not in tables:
        out.append(_not_tested("6", c6, s6, missing(cycle), k6))
    elif table is None:
        out.append(_not_tested("6", c6, s6, "the closed-loop table for whtc is missing", k6))
    else:
        _require(table, CLOSED_LOOP_COLUMNS, "closed-loop table whtc")
        absent = [m for m in MPCS if m not in set(table.controller)]
        if absent:
            out.append(_not_tested("6", c6, s6, "no rows for "
                                   f"{', '.join(map(controller_label, absent))}", k6))
        else:
            t = table.set_index("controller")
            err = {m: float(t.loc[m, "mean_abs_err_x_egr"]) for m in MPCS}
            ch = _changes(table, "controller", "mpc_A", ["mpc_B", "mpc_C"], "x_egr")
            value = (", ".join(f"{controller_label(m)} {err[m]:.4g}" for m in MPCS)
                     + f" (MPC-B {_pct(ch['mpc_B'])}, MPC-C {_pct(ch['mpc_C'])} vs MPC-A)")
            best = min(err, key=err.get)
            out.append(Finding("6", c6, s6, value, best == "mpc_C", k6,
                               "" if best == "mpc_C" else f"best is {controller_label(best)}"))
    # 7
    claim7 = "Feed-forward only tracks much worse than MPC-A"
    k7 = f"FF only: both mean |e_p_im| and mean |e_x_egr| >= {much_worse_pct:g} % above MPC-A's"
    for cycle in cycles:
        c = f"{claim7} [{cycle.upper()}]"
        study = f"not in the study ({cycle.upper()})"
        if cycle in STUDY_CLOSED_LOOP:
            s = STUDY_CLOSED_LOOP[cycle]["ff_only"]
            study = (f"p_im {_pct(s['p_im'])}, x_egr {_pct(s['x_egr'])} vs MPC-A "
                     f"({STUDY_TABLE_NAME[cycle]}, {cycle.upper()})")
        if cycle not in tables:
            out.append(_not_tested("7", c, study, missing(cycle), k7))
            continue
        table = tables[cycle]
        if table is None:
            out.append(_not_tested("7", c, study, f"the closed-loop table for {cycle} is missing",
                                   k7))
            continue
        _require(table, CLOSED_LOOP_COLUMNS, f"closed-loop table {cycle}")
        absent = [m for m in ("mpc_A", "ff_only") if m not in set(table.controller)]
        if absent:
            out.append(_not_tested("7", c, study, "no rows for "
                                   f"{', '.join(map(controller_label, absent))}", k7))
            continue
        ch = {o: _changes(table, "controller", "mpc_A", ["ff_only"], o)["ff_only"]
              for o in ("p_im", "x_egr")}
        ok = all(v >= much_worse_pct for v in ch.values())
        value = f"p_im {_pct(ch['p_im'])}, x_egr {_pct(ch['x_egr'])} vs MPC-A"
        failing = [o for o, v in ch.items() if not v >= much_worse_pct]
        out.append(Finding("7", c, study, value, ok, k7,
                           "" if ok else f"not met for {', '.join(failing)}"))
    for cycle in sorted(tables):
        out.append(_fuel_term(cycle, tables[cycle]))
    # computational evidence and PI baseline: this run's cycles only
    for cycle in sorted(tables):
        out.extend(_computation(cycle, tables[cycle], period_ms))
    for cycle in sorted(tables):
        out.append(_pi_baseline(cycle, tables[cycle]))
    return out


FUEL_TERM_NOTE = (
    "In the study's LPV form the models act on deviations from the steady state at the "
    "current rho = (speed, fuel): scheduled on the fuel it measures, u_fuel - u_ss,fuel(rho) "
    "is 0 at every step, so Model C's fuel column never enters the prediction and MPC-C "
    "differs from MPC-B only by its identification data. Here the measured fuel change "
    "df_k = fuel_k - fuel_{k-1} enters the rate-based prediction at the first step (and is "
    "held afterwards: df_j = 0 for j >= 1).")


def _fuel_term(cycle: str, table: pd.DataFrame | None) -> Finding:
    """Finding F: Model C with the measured fuel change against Model C without it."""
    claim = f"Model C's fuel term (measured fuel change) improves MPC-C [{cycle.upper()}]"
    study = "not in the study (its LPV form leaves the fuel column inert)"
    crit = "MPC-C's mean |e_p_im| and mean |e_x_egr| below MPC-C (no fuel term)'s"
    if table is None:
        return _not_tested("F", claim, study, f"the closed-loop table for {cycle} is missing",
                           crit)
    names = set(table.controller.astype(str))
    if not {"mpc_C", "mpc_C_fuel_off"} <= names:
        return _not_tested("F", claim, study, "MPC-C with and without the fuel term not both "
                           "in the closed-loop table", crit)
    ch = {o: _changes(table, "controller", "mpc_C_fuel_off", ["mpc_C"], o)["mpc_C"]
          for o in ("p_im", "x_egr")}
    ok = all(v < 0 for v in ch.values())
    value = (f"MPC-C vs MPC-C (no fuel term): p_im {_pct(ch['p_im'])}, "
             f"x_egr {_pct(ch['x_egr'])}")
    return Finding("F", claim, study, value, ok, crit, FUEL_TERM_NOTE)


def _computation(cycle: str, table: pd.DataFrame | None, period_ms: float) -> list[Finding]:
    study = (f"{period_ms:g} ms sampling and control period (Sec. V); the study reports no "
             "solve times (MPCTools, offline)")
    c1 = f"Every MPC step fits in the {period_ms:g} ms control period [{cycle.upper()}]"
    k1 = f"max controller step time < {period_ms:g} ms for every MPC"
    c2 = f"No QP failures (fallback steps) [{cycle.upper()}]"
    k2 = "qp_failures == 0 for every MPC"
    if table is None:
        why = f"the closed-loop table for {cycle} is missing"
        return [_not_tested("C1", c1, study, why, k1), _not_tested("C2", c2, "—", why, k2)]
    mpcs = table[table.controller.astype(str).str.startswith("mpc_")]
    if mpcs.empty or any(c not in table.columns for c in SOLVE_COLUMNS):
        why = "no MPC rows with solve times in the closed-loop table"
        return [_not_tested("C1", c1, study, why, k1), _not_tested("C2", c2, "—", why, k2)]
    times = "; ".join(f"{controller_label(r.controller)}: median {r.solve_time_median_ms:.3g}, "
                      f"p99 {r.solve_time_p99_ms:.3g}, max {r.solve_time_max_ms:.3g} ms"
                      for r in mpcs.itertuples(index=False))
    worst = float(mpcs.solve_time_max_ms.max())
    fails = "; ".join(f"{controller_label(r.controller)}: {int(r.qp_failures)}"
                      + (f" of {int(r.n_samples)} steps" if "n_samples" in mpcs.columns else "")
                      for r in mpcs.itertuples(index=False))
    n_fail = int(mpcs.qp_failures.sum())
    return [
        Finding("C1", c1, study, times, bool(worst < period_ms), k1,
                f"worst step {worst:.3g} ms = {100 * worst / period_ms:.0f} % of the period; "
                "times measured on this machine"),
        Finding("C2", c2, "— (not reported in the study)", fails, n_fail == 0, k2,
                "" if n_fail == 0 else f"{n_fail} fallback steps in total"),
    ]


def _pi_baseline(cycle: str, table: pd.DataFrame | None) -> Finding:
    claim = f"Every MPC tracks p_im and x_egr better than the production-style PI [{cycle.upper()}]"
    study = "— (the study has no PI baseline)"
    k = "mean |e_p_im| and mean |e_x_egr| of each MPC below the PI's"
    if table is None:
        return _not_tested("PI", claim, study, f"the closed-loop table for {cycle} is missing", k)
    if "pi" not in set(table.controller):
        return _not_tested("PI", claim, study, "no PI baseline in this run (controller 'pi' "
                           "not among closed_loop.controllers)", k)
    _require(table, CLOSED_LOOP_COLUMNS, f"closed-loop table {cycle}")
    mpcs = [m for m in MPCS if m in set(table.controller)]
    if not mpcs:
        return _not_tested("PI", claim, study, "no MPC rows in the closed-loop table", k)
    parts, failing = [], []
    for m in mpcs:
        ch = {o: _changes(table, "controller", "pi", [m], o)[m] for o in ("p_im", "x_egr")}
        parts.append(f"{controller_label(m)} p_im {_pct(ch['p_im'])}, x_egr {_pct(ch['x_egr'])}")
        if not all(v < 0 for v in ch.values()):
            failing.append(controller_label(m))
    return Finding("PI", claim, study, "; ".join(parts) + " vs PI", not failing, k,
                   f"not met by {', '.join(failing)}" if failing else "")


def study_findings(step: pd.DataFrame | None, validation: Mapping[str, pd.DataFrame | None],
                   tip_in_out: pd.DataFrame | None,
                   closed_loop: Mapping[str, pd.DataFrame | None],
                   period_ms: float = PERIOD_MS) -> list[Finding]:
    """All findings in the study's order (1-8), then computational evidence and PI baseline.

    ``validation`` and ``closed_loop`` map this run's cycle names to their tables (None when
    the file is missing); the study's cycles absent from them are reported as not tested.
    """
    tip = tip_in_out_findings(tip_in_out)
    n4 = sum(f.id == "4" for f in tip)
    closed = closed_loop_findings(closed_loop, period_ms=period_ms)
    main = [f for f in closed if f.id in {"5", "6", "7"}]
    rest = [f for f in closed if f.id not in {"5", "6", "7"}]
    return (thermal_step_findings(step) + model_validation_findings(validation) + tip[:n4]
            + main + tip[n4:] + rest)
