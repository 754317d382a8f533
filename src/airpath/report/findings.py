"""The study's findings, each checked against this run's artefacts.

Each finding is a :class:`FindingSpec` (data): the artefact it reads and the columns it needs,
what it is evaluated over (once, per cycle, per MPC), the claim, the study's number (from
:mod:`airpath.report.paper_reference`), the criterion, and the short function that derives
this run's number and the verdict. :func:`airpath.report.verdicts.evaluate` is the one loop
over the specs; it gives :class:`Finding` rows: the claim, the study's number, this run's
number(s), a verdict ``holds`` (True / False / None = not tested) and a note. The criteria are
fixed here (:class:`Criteria`) and printed next to each verdict; nothing is tuned toward the
paper's numbers. Inputs are DataFrames (``None`` when the artefact is missing, which gives
"not tested").
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import partial

import numpy as np
import pandas as pd

from airpath.metrics import change_pct, settling_time_s
from airpath.report.paper_reference import (
    PaperNumber,
    change_key,
    paper_cycles,
    paper_value,
)
from airpath.report.verdicts import (
    Case,
    Finding,
    FindingSpec,
    Outcome,
    controller_label,
    evaluate,
    untested,
)
from airpath.study import MODELS, MPC_CONTROLLERS, PREVIEW_CONTROLLERS, STUDY_MPCS

PERIOD_MS = paper_value("control_period_ms")   # the study's sampling and control period
MPCS = STUDY_MPCS

# Columns each artefact must have for the findings that read it.
STEP_COLUMNS = ("t_s", "case", "fuel_mm3", "speed_rpm", "u_egr_pct", "u_vgt_pct", "p_im_bar")
VALIDATION_COLUMNS = ("model", "mean_abs_err_p_im_bar", "mean_abs_err_x_egr")
TIP_COLUMNS = ("controller", "direction", "response_time_p_im_s", "overshoot_p_im_pct",
               "response_time_x_egr_s", "overshoot_x_egr_pct", "steady_state_error_p_im_pct",
               "steady_state_error_x_egr_pct")
CLOSED_LOOP_COLUMNS = ("controller", "mean_abs_err_p_im_bar", "mean_abs_err_x_egr")
SOLVE_COLUMNS = ("solve_time_median_ms", "solve_time_p99_ms", "solve_time_max_ms", "qp_failures")
H50_COLUMNS = {"p_im": "mean_abs_err_p_im_bar_h50", "x_egr": "mean_abs_err_x_egr_h50"}
#: Physical range an LPV model's free run over a cycle must stay in (issue 12).
FREE_RUN_RANGE = {"x_egr": (-0.05, 1.0), "p_im_bar": (0.8, 4.0)}
FREE_RUN_COLUMNS = tuple(f"freerun_{e}_{s}" for s in FREE_RUN_RANGE for e in ("min", "max"))
#: The plant's actuator transport delays [s] (tau_dvgt, tau_degr of the published set).
ACTUATOR_DELAYS_S = (0.040, 0.065)
_ERR = {"p_im": "mean_abs_err_p_im_bar", "x_egr": "mean_abs_err_x_egr"}


@dataclass(frozen=True)
class Criteria:
    """The thresholds of the verdicts (the study's own where it states them)."""

    ratio_min: float = 1.5          # 1: Case II t90 at least this many times Case I's
    fraction: float = 0.9           # 1: the response time is to this fraction of the change
    min_change_bar: float = 1e-4    # 1: a step that moves p_im less is not tested
    margin_pct: float = 1.0         # "better": mean error at least this many % below the ref's
    much_worse_pct: float = 20.0    # 7: both mean errors at least this many % above MPC-A's
    t90_max_s: float = paper_value("tip_in_out.response_time_max_s")          # 4
    overshoot_max_pct: float = paper_value("tip_in_out.overshoot_max_pct")    # 4
    sse_tol_pct: float = 2.0        # 8: |steady-state error| <= this % of the step
    period_ms: float = PERIOD_MS    # C1: the control period a step must fit in


# ---------------------------------------------------------------------------------------------
# formatting and helpers
# ---------------------------------------------------------------------------------------------


def _model_label(name: str) -> str:
    return MODELS[name].label if name in MODELS else f"Model {name}"


def _pct(v: float) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    return f"{v:+.1f} %"


def _num(v: float, unit: str = "", digits: int = 3) -> str:
    if math.isinf(v):
        return "never (inf)"
    return f"{v:.{digits}g}{(' ' + unit) if unit else ''}"


def _changes(table: pd.DataFrame, key: str, ref: str, names, output: str) -> dict[str, float]:
    """Change [%] of each name's mean |e_output| against ``ref``'s (rows by column ``key``)."""
    t = table.set_index(key)
    col = _ERR[output]
    return {n: change_pct(float(t.loc[n, col]), float(t.loc[ref, col])) for n in names}


def _absent(table: pd.DataFrame, key: str, names) -> list[str]:
    return [n for n in names if n not in set(table[key])]


# ---------------------------------------------------------------------------------------------
# 1. Case II (transient wall temperatures) slower than Case I after fuel / speed steps
# ---------------------------------------------------------------------------------------------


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


def _thermal_steps(step: pd.DataFrame, case: Case, c: Criteria) -> list[Outcome]:
    """Per fuel / speed step: t90 of p_im in Case II against Case I [s], both towards Case I's
    value at the end of the segment (the cases share steady states)."""
    cases = {k: g.sort_values("t_s").reset_index(drop=True) for k, g in step.groupby("case")}
    if "I" not in cases or "II" not in cases:
        return [untested(f"cases present: {sorted(cases)}; need I and II")]
    steps = operating_point_steps(cases["I"])
    if not steps:
        return [untested("the step schedule has no fuel or speed step")]
    one, two = cases["I"], cases["II"]
    out = []
    for k, (t0, t1, what) in enumerate(steps, start=1):
        tag = dict(id=f"1.{k}" if len(steps) > 1 else "1", detail=f"{what} at t = {t0:g} s")
        seg = one[(one.t_s >= t0 - 1e-9) & (one.t_s < t1)]
        y_final = float(seg.p_im_bar.iloc[-1])
        if abs(y_final - float(seg.p_im_bar.iloc[0])) < c.min_change_bar:
            out.append(untested("p_im does not change at this step", **tag))
            continue
        ta, tb = (settling_time_s(s.t_s.to_numpy(), s.p_im_bar.to_numpy(), t0, t1, c.fraction,
                                  y_final) for s in (one, two))
        ratio = tb / ta if ta > 0 else float("inf")
        value = (f"Case I {_num(ta, 's')}, Case II {_num(tb, 's')} "
                 f"(ratio {'inf' if math.isinf(ratio) else f'{ratio:.2f}'})")
        note = f"segment {t0:g}-{t1:g} s"
        if math.isinf(tb):
            note += "; Case II did not reach 90 % within the segment"
        out.append(Outcome(value, bool(ratio > c.ratio_min), note, **tag))
    return out


# ---------------------------------------------------------------------------------------------
# "better than the reference" (2, 3 on the validation tables; 5 on the closed-loop tables)
# ---------------------------------------------------------------------------------------------


def _better(table: pd.DataFrame, case: Case, *, key: str, ref: str, names: Sequence[str],
            output: str, margin_pct: float, label: Callable[[str], str], what: str) -> Outcome:
    """Each name's mean |e_output| at least ``margin_pct`` % below ``ref``'s."""
    absent = _absent(table, key, [ref, *names])
    if absent:
        return untested(f"no rows for {', '.join(map(label, absent))} in the {what} for "
                         f"{case.cycle}")
    ch = _changes(table, key, ref, names, output)
    value = ", ".join(f"{label(n)} {_pct(v)}" for n, v in ch.items()) + f" vs {label(ref)}"
    failing = [label(n) for n, v in ch.items() if not v <= -margin_pct]
    return Outcome(value, not failing, f"not met by {', '.join(failing)}" if failing else "")


def _better_criterion(output: str, names: Sequence[str], ref: str, margin_pct: float,
                      label: Callable[[str], str]) -> str:
    return (f"mean |e_{output}| of each of {', '.join(label(n) for n in names)} at least "
            f"{margin_pct:g} % below {label(ref)}'s")


def _validation_better(table: pd.DataFrame, case: Case, **kw) -> Outcome:
    """_better over a validation table; says so when the study's number is over another
    cycle."""
    o = _better(table, case, key="model", ref="A", label=_model_label,
                what="model validation table", **kw)
    if case.cycle in paper_cycles("validation") or o.holds is None:
        return o
    extra = f"study number is over the FTP; this run validates over {case.cycle.upper()}"
    return replace(o, note="; ".join(x for x in (o.note, extra) if x))


def _validation_study(case: Case, ref: Mapping[str, PaperNumber], names, output) -> str:
    """The study's Table I changes (over the FTP when this cycle is not the study's)."""
    cycle = case.cycle if case.cycle in paper_cycles("validation") else "ftp"
    rows = {n: ref[change_key("validation", cycle, n, output)] for n in names}
    return (", ".join(f"{_model_label(n)} {_pct(r.value)}" for n, r in rows.items())
            + f" ({rows[names[0]].where}, {cycle.upper()})")


def _closed_loop_study(case: Case, ref: Mapping[str, PaperNumber], names, output) -> str:
    """The study's Table II / III changes against MPC-A."""
    if case.cycle not in paper_cycles("closed_loop"):
        return f"not in the study ({case.cycle.upper()})"
    rows = {n: ref[change_key("closed_loop", case.cycle, n, output)] for n in names}
    return (", ".join(f"{controller_label(n)} {_pct(r.value)}" for n, r in rows.items())
            + f" vs MPC-A ({rows[names[0]].where}, {case.cycle.upper()})")


def _keys(artefact: str, cycles, names, outputs) -> tuple[str, ...]:
    return tuple(change_key(artefact, c, n, o) for c in cycles for n in names for o in outputs)


# ---------------------------------------------------------------------------------------------
# S, R. Beyond the study: the delayed structure and the free-run range
# ---------------------------------------------------------------------------------------------


def _structure_gain(table: pd.DataFrame, case: Case) -> Outcome:
    """Change [%] of each model's 50-step-ahead errors, delayed against first order."""
    t = table.set_index(["structure", "model"])
    parts, failing = [], []
    for m in sorted(table.model.unique()):
        if ("delayed", m) not in t.index or ("first_order", m) not in t.index:
            return untested(f"Model {m} lacks a structure")
        ch = {o: change_pct(float(t.loc[("delayed", m), c]), float(t.loc[("first_order", m), c]))
              for o, c in H50_COLUMNS.items()}
        parts.append(f"Model {m} p_im {_pct(ch['p_im'])}, x_egr {_pct(ch['x_egr'])}")
        if not all(v < 0 for v in ch.values()):
            failing.append(f"Model {m}")
    note = f"not met by {', '.join(failing)}" if failing else ""
    if failing and {"time_constant_p_im_s", "time_constant_x_egr_s"} <= set(table.columns):
        note += _why_delays_matter(table[table.structure == "first_order"])
    return Outcome("; ".join(parts) + " vs first order", not failing, note)


def _why_delays_matter(first_order: pd.DataFrame) -> str:
    """The actuator delays as a share of each state's own time constant (median over nodes)."""
    tp = first_order.time_constant_p_im_s.median()
    tx = first_order.time_constant_x_egr_s.median()
    lo, hi = ACTUATOR_DELAYS_S
    return (f". Why: the plant's actuator delays ({1e3 * lo:.0f}-{1e3 * hi:.0f} ms) are "
            f"up to {100 * hi / tx:.0f} % of x_egr's own time constant ({_num(tx)} s, "
            f"median over the nodes) but {100 * hi / tp:.0f} % of p_im's ({_num(tp)} s): "
            "the delays decide x_egr's "
            "1 s-ahead prediction, while p_im's is set by the turbocharger's lag and the "
            "operating point moving within the second, which neither structure has")


def _free_run_range(table: pd.DataFrame, case: Case) -> Outcome:
    """Each model's free-run min..max against FREE_RUN_RANGE."""
    parts, failing = [], []
    for _, r in table.iterrows():
        name = f"Model {r.model}" + (f" ({r.structure})" if "structure" in r else "")
        bad = [f"{s} {_num(r[f'freerun_min_{s}'])}..{_num(r[f'freerun_max_{s}'])}"
               for s, (lo, hi) in FREE_RUN_RANGE.items()
               if not (r[f"freerun_min_{s}"] >= lo and r[f"freerun_max_{s}"] <= hi)]
        linear = r.get("freerun_min_x_egr_linear", float("nan"))
        parts.append(f"{name} x_egr {_num(r.freerun_min_x_egr)}..{_num(r.freerun_max_x_egr)}"
                     + (f" (the linear model alone: min {_num(linear)})"
                        if np.isfinite(linear) and linear < r.freerun_min_x_egr else ""))
        if bad:
            failing.append(f"{name}: {', '.join(bad)}")
    return Outcome("; ".join(parts), not failing,
                   ("outside: " + "; ".join(failing)) if failing else "")


# ---------------------------------------------------------------------------------------------
# 4, 8. Tip-in / tip-out (the study's Fig. 10)
# ---------------------------------------------------------------------------------------------


def _tip_rows(table: pd.DataFrame, case: Case):
    """(tag, row, output) of one MPC's tip-in/out rows, or None when it has none."""
    rows = table[table.controller == case.controller]
    if rows.empty:
        return None
    return [(f"{r.direction} {o}", r, o) for r in rows.itertuples(index=False)
            for o in ("p_im", "x_egr")]


def _no_tip_rows(case: Case) -> Outcome:
    return untested(f"no {controller_label(case.controller)} rows in the tip-in/out table")


def _per_tip_row(table: pd.DataFrame, case: Case, row: Callable) -> Outcome:
    """Every (direction, output) row of the case's MPC through ``row(r, output)`` -> (text,
    met); the outcome lists the texts and holds when every row is met."""
    rows = _tip_rows(table, case)
    if rows is None:
        return _no_tip_rows(case)
    parts, failing = [], []
    for tag, r, o in rows:
        text, met = row(r, o)
        parts.append(f"{tag}: {text}")
        if not met:
            failing.append(tag)
    return Outcome("; ".join(parts), not failing,
                   f"not met at {', '.join(failing)}" if failing else "")


def _tip_speed(table: pd.DataFrame, case: Case, c: Criteria) -> Outcome:
    """t90 [s] and overshoot [%] of p_im and x_egr, tip-in and tip-out."""
    def row(r, o):
        t90 = float(getattr(r, f"response_time_{o}_s"))
        ov = float(getattr(r, f"overshoot_{o}_pct"))
        return f"{_num(t90, 's')} / {ov:.1f} %", t90 <= c.t90_max_s and ov < c.overshoot_max_pct
    return _per_tip_row(table, case, row)


def _tip_steady_state(table: pd.DataFrame, case: Case, c: Criteria) -> Outcome:
    """Steady-state error [% of the step] of p_im and x_egr, tip-in and tip-out."""
    def row(r, o):
        sse = float(getattr(r, f"steady_state_error_{o}_pct"))
        return f"{sse:+.1f} %", abs(sse) <= c.sse_tol_pct
    return _per_tip_row(table, case, row)


def _tip_speed_study(case: Case, ref: Mapping[str, PaperNumber]) -> str:
    t90 = ref["tip_in_out.response_time_max_s"]
    ov = ref["tip_in_out.overshoot_max_pct"]
    return (f"all MPCs: response time < {t90.value:g} s, overshoot < {ov.value:g} % "
            f"({t90.where})")


# ---------------------------------------------------------------------------------------------
# 6, 7, F, C1, C2, PI. Closed loop over the cycles (Tables II, III) and beyond the study
# ---------------------------------------------------------------------------------------------


def _no_rows(table: pd.DataFrame, names) -> Outcome | None:
    absent = _absent(table, "controller", names)
    return untested(f"no rows for {', '.join(map(controller_label, absent))}") if absent \
        else None


def _mpc_c_best_x_egr(table: pd.DataFrame, case: Case) -> Outcome:
    """Mean |e_x_egr| of the three MPCs; holds if MPC-C's is the lowest."""
    if (missing := _no_rows(table, MPCS)) is not None:
        return missing
    t = table.set_index("controller")
    err = {m: float(t.loc[m, "mean_abs_err_x_egr"]) for m in MPCS}
    ch = _changes(table, "controller", "mpc_A", ["mpc_B", "mpc_C"], "x_egr")
    value = (", ".join(f"{controller_label(m)} {err[m]:.4g}" for m in MPCS)
             + f" (MPC-B {_pct(ch['mpc_B'])}, MPC-C {_pct(ch['mpc_C'])} vs MPC-A)")
    best = min(err, key=err.get)
    return Outcome(value, best == "mpc_C",
                   "" if best == "mpc_C" else f"best is {controller_label(best)}")


def _ff_only_much_worse(table: pd.DataFrame, case: Case, much_worse_pct: float) -> Outcome:
    """Change [%] of FF only's mean errors against MPC-A's; both must be >= much_worse_pct."""
    if (missing := _no_rows(table, ("mpc_A", "ff_only"))) is not None:
        return missing
    ch = {o: _changes(table, "controller", "mpc_A", ["ff_only"], o)["ff_only"]
          for o in ("p_im", "x_egr")}
    failing = [o for o, v in ch.items() if not v >= much_worse_pct]
    return Outcome(f"p_im {_pct(ch['p_im'])}, x_egr {_pct(ch['x_egr'])} vs MPC-A", not failing,
                   f"not met for {', '.join(failing)}" if failing else "")


def _ff_only_study(case: Case, ref: Mapping[str, PaperNumber]) -> str:
    if case.cycle not in paper_cycles("closed_loop"):
        return f"not in the study ({case.cycle.upper()})"
    p, x = (ref[change_key("closed_loop", case.cycle, "ff_only", o)] for o in ("p_im", "x_egr"))
    return (f"p_im {_pct(p.value)}, x_egr {_pct(x.value)} vs MPC-A "
            f"({p.where}, {case.cycle.upper()})")


FUEL_TERM_NOTE = (
    "In the study's LPV form the models act on deviations from the steady state at the "
    "current rho = (speed, fuel): scheduled on the fuel it measures, u_fuel - u_ss,fuel(rho) "
    "is 0 at every step, so Model C's fuel column never enters the prediction and MPC-C "
    "differs from MPC-B only by its identification data. Here the measured fuel change "
    "df_k = fuel_k - fuel_{k-1} enters the rate-based prediction at the first step (and is "
    "held afterwards: df_j = 0 for j >= 1).")


def _fuel_term(table: pd.DataFrame, case: Case) -> Outcome:
    """Change [%] of MPC-C's mean errors against MPC-C without the measured fuel change."""
    if not {"mpc_C", "mpc_C_fuel_off"} <= set(table.controller.astype(str)):
        return untested("MPC-C with and without the fuel term not both in the closed-loop "
                         "table")
    ch = {o: _changes(table, "controller", "mpc_C_fuel_off", ["mpc_C"], o)["mpc_C"]
          for o in ("p_im", "x_egr")}
    value = (f"MPC-C vs MPC-C (no fuel term): p_im {_pct(ch['p_im'])}, "
             f"x_egr {_pct(ch['x_egr'])}")
    return Outcome(value, all(v < 0 for v in ch.values()), FUEL_TERM_NOTE)


def _mpc_rows(table: pd.DataFrame) -> pd.DataFrame:
    """The causal MPCs' rows (a preview MPC's row is no part of the findings)."""
    names = table.controller.astype(str)
    return table[names.isin(MPC_CONTROLLERS) & ~names.isin(PREVIEW_CONTROLLERS)]


_NO_SOLVE_TIMES = "no MPC rows with solve times in the closed-loop table"


def _step_times(table: pd.DataFrame, case: Case, period_ms: float) -> Outcome:
    """Median, p99 and max controller step time [ms] of each MPC against the period."""
    mpcs = _mpc_rows(table)
    if mpcs.empty:
        return untested(_NO_SOLVE_TIMES)
    times = "; ".join(f"{controller_label(r.controller)}: median {r.solve_time_median_ms:.3g}, "
                      f"p99 {r.solve_time_p99_ms:.3g}, max {r.solve_time_max_ms:.3g} ms"
                      for r in mpcs.itertuples(index=False))
    worst = float(mpcs.solve_time_max_ms.max())
    return Outcome(times, bool(worst < period_ms),
                   f"worst step {worst:.3g} ms = {100 * worst / period_ms:.0f} % of the period; "
                   "times measured on this machine")


def _qp_failures(table: pd.DataFrame, case: Case) -> Outcome:
    """QP failures (fallback steps) of each MPC."""
    mpcs = _mpc_rows(table)
    if mpcs.empty:
        return untested(_NO_SOLVE_TIMES)
    fails = "; ".join(f"{controller_label(r.controller)}: {int(r.qp_failures)}"
                      + (f" of {int(r.n_samples)} steps" if "n_samples" in mpcs.columns else "")
                      for r in mpcs.itertuples(index=False))
    n_fail = int(mpcs.qp_failures.sum())
    # the tested row names the study's silence; its "not tested" rows say only "—"
    return Outcome(fails, n_fail == 0, "" if n_fail == 0 else f"{n_fail} fallback steps in total",
                   study="— (not reported in the study)")


def _pi_baseline(table: pd.DataFrame, case: Case) -> Outcome:
    """Change [%] of each MPC's mean errors against the PI's."""
    if "pi" not in set(table.controller):
        return untested("no PI baseline in this run (controller 'pi' not among "
                         "closed_loop.controllers)")
    mpcs = [m for m in MPCS if m in set(table.controller)]
    if not mpcs:
        return untested("no MPC rows in the closed-loop table")
    parts, failing = [], []
    for m in mpcs:
        ch = {o: _changes(table, "controller", "pi", [m], o)[m] for o in ("p_im", "x_egr")}
        parts.append(f"{controller_label(m)} p_im {_pct(ch['p_im'])}, x_egr {_pct(ch['x_egr'])}")
        if not all(v < 0 for v in ch.values()):
            failing.append(controller_label(m))
    return Outcome("; ".join(parts) + " vs PI", not failing,
                   f"not met by {', '.join(failing)}" if failing else "")


# ---------------------------------------------------------------------------------------------
# the specs, in the study's order (1-8), then beyond the study
# ---------------------------------------------------------------------------------------------

_CL_MISSING = "the closed-loop table for {cycle} is missing"


def finding_specs(c: Criteria | None = None) -> tuple[tuple[FindingSpec, ...], ...]:
    """The findings as data, in report order, with criteria ``c`` (default Criteria()). Specs
    in one inner tuple are evaluated side by side for each case (C1 and C2 per cycle)."""
    c = c or Criteria()
    val = dict(artefact="validation", over="study and run cycles",
               study_cycles=paper_cycles("validation"), by_structure=True,
               missing="the model validation table for {cycle} is missing",
               columns=VALIDATION_COLUMNS, source="model validation table {cycle}",
               criterion_if_absent=False)
    cl = dict(artefact="closed_loop", missing=_CL_MISSING, columns=CLOSED_LOOP_COLUMNS,
              source="closed-loop table {cycle}")
    tip = dict(artefact="tip_in_out", over="mpcs", columns=TIP_COLUMNS,
               source="tip-in/out table",
               missing="the tip-in/out table (tables/tip_in_out.csv) is missing")
    cl_cycles = paper_cycles("closed_loop")
    fo_why = "no per-structure 50-step-ahead errors"
    range_why = "no free-run ranges in the validation table"
    period = c.period_ms
    f1 = FindingSpec(
        "1", "step", "once",
        "With transient wall temperatures (Case II), p_im reacts much slower to an "
        "operating-point change than with steady-state ones (Case I)",
        "qualitative: 'much slower' (Sec. II.B, Fig. 3); no number given",
        f"t{int(c.fraction * 100)} of p_im (towards Case I's end-of-segment value): "
        f"Case II > {c.ratio_min:g} x Case I",
        partial(_thermal_steps, c=c),
        "the step comparison (plant/step_thermal_comparison.parquet) is missing",
        STEP_COLUMNS, source="step comparison")
    f2 = FindingSpec(
        "2", claim="Models B and C predict p_im better than Model A "
        "[{where}]", study=partial(_validation_study, names=("B", "C"), output="p_im"),
        criterion=_better_criterion("p_im", ("B", "C"), "A", c.margin_pct, _model_label),
        measure=partial(_validation_better, names=("B", "C"), output="p_im",
                        margin_pct=c.margin_pct),
        paper=_keys("validation", ("ftp",), ("B", "C"), ("p_im",)), **val)
    f3 = replace(
        f2, id="3", claim="Model C predicts x_egr better than Model A [{where}]",
        study=partial(_validation_study, names=("C",), output="x_egr"),
        criterion=_better_criterion("x_egr", ("C",), "A", c.margin_pct, _model_label),
        measure=partial(_validation_better, names=("C",), output="x_egr",
                        margin_pct=c.margin_pct),
        paper=_keys("validation", ("ftp",), ("C",), ("x_egr",)))
    fs = FindingSpec(
        "S", "validation", "run cycles",
        "The delayed structure predicts p_im and x_egr 1 s ahead better than the study's "
        "first-order one, for every model [{where}]",
        "— (the study identifies first-order models only)",
        "mean 50-step-ahead |error| of each model's delayed structure below its first order's",
        _structure_gain, fo_why, ("structure", "model", *H50_COLUMNS.values()),
        columns_missing=fo_why, optional=("time_constant_p_im_s", "time_constant_x_egr_s"))
    fr = FindingSpec(
        "R", "validation", "run cycles",
        "Every LPV model's free run stays in the physical range: x_egr in [-0.05, 1], "
        "p_im in [0.8, 4] bar [{where}]", "— (not reported in the study)",
        "min and max of each model's (and structure's) free-run prediction over the window",
        _free_run_range, range_why, ("model", *FREE_RUN_COLUMNS), columns_missing=range_why,
        optional=("structure",))
    f4 = FindingSpec(
        "4", claim=f"{{controller}} reaches the set-points within {c.t90_max_s:g} s with "
        f"< {c.overshoot_max_pct:g} % overshoot", study=_tip_speed_study,
        criterion=f"t90 <= {c.t90_max_s:g} s and overshoot < {c.overshoot_max_pct:g} % for "
        "p_im and x_egr, tip-in and tip-out", measure=partial(_tip_speed, c=c),
        paper=("tip_in_out.response_time_max_s", "tip_in_out.overshoot_max_pct"), **tip)
    f5 = FindingSpec(
        "5", over="study and run cycles", study_cycles=cl_cycles,
        claim="MPC-B and MPC-C track p_im better than MPC-A [{where}]",
        study=partial(_closed_loop_study, names=("mpc_B", "mpc_C"), output="p_im"),
        criterion=_better_criterion("p_im", ("mpc_B", "mpc_C"), "mpc_A", c.margin_pct,
                                    controller_label),
        measure=partial(_better, key="controller", ref="mpc_A", names=("mpc_B", "mpc_C"),
                        output="p_im", margin_pct=c.margin_pct, label=controller_label,
                        what="closed-loop table"),
        paper=_keys("closed_loop", cl_cycles, ("mpc_B", "mpc_C"), ("p_im",)),
        criterion_if_absent=False, **cl)
    # the study claims 6 for the WHTC only (over the FTP MPC-C equals MPC-A: 0 %)
    f6 = FindingSpec(
        "6", over="study cycles", study_cycles=("whtc",),
        claim="MPC-C tracks x_egr best of the three MPCs [{where}]",
        study=partial(_closed_loop_study, names=("mpc_C", "mpc_B"), output="x_egr"),
        criterion="MPC-C has the lowest mean |e_x_egr| of MPC-A, -B, -C",
        measure=_mpc_c_best_x_egr,
        paper=_keys("closed_loop", ("whtc",), ("mpc_C", "mpc_B"), ("x_egr",)), **cl)
    f7 = FindingSpec(
        "7", over="study and run cycles", study_cycles=cl_cycles,
        claim="Feed-forward only tracks much worse than MPC-A [{where}]", study=_ff_only_study,
        criterion=f"FF only: both mean |e_p_im| and mean |e_x_egr| >= {c.much_worse_pct:g} % "
        "above MPC-A's", measure=partial(_ff_only_much_worse, much_worse_pct=c.much_worse_pct),
        paper=_keys("closed_loop", cl_cycles, ("ff_only",), ("p_im", "x_egr")), **cl)
    f8 = FindingSpec(
        "8", claim="{controller} tracks the set-points with no steady-state error",
        study="no steady-state errors (Sec. V.B)",
        criterion=f"|steady-state error| <= {c.sse_tol_pct:g} % of the step, p_im and x_egr, "
        "tip-in and -out", measure=partial(_tip_steady_state, c=c), **tip)
    ff = FindingSpec(
        "F", over="run cycles",
        claim="Model C's fuel term (measured fuel change) improves MPC-C [{where}]",
        study="not in the study (its LPV form leaves the fuel column inert)",
        criterion="MPC-C's mean |e_p_im| and mean |e_x_egr| below MPC-C (no fuel term)'s",
        measure=_fuel_term, **cl)
    solve = dict(cl, columns=("controller", *SOLVE_COLUMNS), columns_missing=_NO_SOLVE_TIMES,
                 optional=("n_samples",))
    c1 = FindingSpec(
        "C1", over="run cycles",
        claim=f"Every MPC step fits in the {period:g} ms control period [{{where}}]",
        study=lambda case, ref: f"{period:g} ms sampling and control period "
        f"({ref['control_period_ms'].where}); the study reports no solve times (MPCTools, "
        "offline)", criterion=f"max controller step time < {period:g} ms for every MPC",
        measure=partial(_step_times, period_ms=period), paper=("control_period_ms",), **solve)
    c2 = FindingSpec(
        "C2", over="run cycles", claim="No QP failures (fallback steps) [{where}]", study="—",
        criterion="qp_failures == 0 for every MPC", measure=_qp_failures, **solve)
    pi = FindingSpec(
        "PI", over="run cycles",
        claim="Every MPC tracks p_im and x_egr better than the production-style PI [{where}]",
        study="— (the study has no PI baseline)",
        criterion="mean |e_p_im| and mean |e_x_egr| of each MPC below the PI's",
        measure=_pi_baseline, **cl)
    return ((f1,), (f2,), (f3,), (fs,), (fr,), (f4,), (f5,), (f6,), (f7,), (f8,), (ff,),
            (c1, c2), (pi,))


# ---------------------------------------------------------------------------------------------
# the loop
# ---------------------------------------------------------------------------------------------


def study_findings(step: pd.DataFrame | None, validation: Mapping[str, pd.DataFrame | None],
                   tip_in_out: pd.DataFrame | None,
                   closed_loop: Mapping[str, pd.DataFrame | None],
                   period_ms: float = PERIOD_MS, **criteria) -> list[Finding]:
    """All findings in the study's order (1-8), then the ones beyond the study.

    ``validation`` and ``closed_loop`` map this run's cycle names to their tables (None when
    the file is missing); the study's cycles absent from them are reported as not tested.
    ``criteria``: fields of :class:`Criteria` to change (``period_ms`` [ms] is the run's).
    """
    specs = finding_specs(Criteria(period_ms=period_ms, **criteria))
    return evaluate(specs, {"step": step, "validation": validation, "tip_in_out": tip_in_out,
                            "closed_loop": closed_loop})
