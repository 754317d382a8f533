"""The objective of the automatic weight search (study Section IV, automated): J, its parts and
the constraint margins of one weight set's step and cycle responses.

The study tunes Q^ext and R^ext by hand until p_im and x_egr meet a response-time and overshoot
target on fuel steps, then checks both outputs. Here the four weights (q_p_im, q_x_egr, r_egr,
r_vgt by default) are searched in log10 space on the explicit, documented objective

    J(w) = E(w) + big_m * V(w)

    E = sum_o c_o * mean_{steps of o} min(e_norm, CAP) / sum_o c_o
        e_norm = tracking_mae / |step|: mean absolute deviation from G(z) * target, per unit
        of step (dimensionless, so p_im [bar] and x_egr [-] are comparable); c_o the spec's
        tracking_weight of output o (outputs without a valid step drop out).
    V = sum over every (output, step case, representative point) of
        v_t90 = max(0, t_eff - t90_max) / t90_max,
                t_eff = t90_s (settled 90 % time) or, if never settled beyond 90 %,
                window_s * (1 + (0.9 - clip(max_progress, 0, 0.9)) / 0.9), which keeps
                grading a response by how far it got;
        v_os  = max(0, overshoot_pct - overshoot_max_pct) / max(overshoot_max_pct, 1 pp);
        v_sse = max(0, |steady_state_error_pct| - sse_max_pct) / max(sse_max_pct, 1 pp)
                (only if the spec sets steady_state_error_max_pct);
        each capped at CAP; a non-finite response counts CAP for each of them.

V is zero exactly when every target is met (spec_met); V is an L1 (hinge) penalty, so with
big_m larger than the trade-off rate between E and V (E is O(0.01-1)) the minimiser of J meets
the targets first and then minimises tracking error. Zero-size steps (status "zero_step") carry
no spec and are skipped. The best point is chosen lexicographically: spec met first, then
evaluations that produced a response before failed ones (``on_error="penalise"``), then J.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from airpath.errors import InputError
from airpath.metrics import (
    RESPONSE_FRACTION,
    STATUS_NONFINITE,
    STATUS_OK,
    STATUS_ZERO_STEP,
    StepMetrics,
)
from airpath.tuning.response import DesiredResponse

PARAMETER_NAMES = ("q_p_im", "q_x_egr", "r_egr", "r_vgt")
OUTPUTS = ("p_im", "x_egr")
CAP = 100.0  # per-term cap on normalised violations and tracking errors


@dataclass(frozen=True)
class TuningSpec:
    """Targets per output name: t90_max_s [s], overshoot_max_pct [% of step].

    tracking_weight: c_o in E (default 1 per output); big_m: penalty factor of V;
    steady_state_error_max_pct: optional |steady-state error| bound [% of step].
    """

    t90_max_s: Mapping[str, float]
    overshoot_max_pct: Mapping[str, float]
    tracking_weight: Mapping[str, float] | None = None
    big_m: float = 100.0
    overshoot_scale_min_pct: float = 1.0
    steady_state_error_max_pct: float | None = None
    # t90 targets of single steps {(output, case, point index): t90_max [s]} that replace
    # t90_max_s[output] (e.g. where the plant's response limit shows 2 s cannot be reached).
    t90_max_by_step: Mapping[tuple[str, str, int], float] | None = None
    # With cycle data (Evaluation): None keeps the steps' margins as constraints; a number
    # makes them soft, adding this weight times their violation to E, and leaves only the
    # cycle's margins as constraints.
    step_violation_weight: float | None = None

    def __post_init__(self):
        if set(self.t90_max_s) != set(self.overshoot_max_pct):
            raise InputError("tuning spec", "outputs", "the same outputs for t90 and overshoot",
                             (sorted(self.t90_max_s), sorted(self.overshoot_max_pct)))
        for o in self.t90_max_s:
            if not (float(self.t90_max_s[o]) > 0 and math.isfinite(float(self.t90_max_s[o]))):
                raise InputError("tuning spec", f"t90_max_s.{o}", "a positive time [s]",
                                 self.t90_max_s[o])
            if not float(self.overshoot_max_pct[o]) >= 0:
                raise InputError("tuning spec", f"overshoot_max_pct.{o}", "a number >= 0",
                                 self.overshoot_max_pct[o])
        if not self.big_m > 0:
            raise InputError("tuning spec", "big_m", "a positive number", self.big_m)

    @property
    def outputs(self) -> tuple[str, ...]:
        return tuple(self.t90_max_s)

    def t90_max(self, output: str, case: str, point: int) -> float:
        """The t90 target of one step [s]: its override, else the output's."""
        if self.t90_max_by_step and (output, case, point) in self.t90_max_by_step:
            return float(self.t90_max_by_step[(output, case, point)])
        return float(self.t90_max_s[output])

    def weight(self, output: str) -> float:
        return 1.0 if self.tracking_weight is None else float(self.tracking_weight.get(output, 1.0))

    @classmethod
    def from_desired(cls, desired: Mapping[str, DesiredResponse], t90_factor: float = 1.0,
                     overshoot_margin_pct: float = 0.0, **kwargs) -> TuningSpec:
        """Targets from each output's G(z): t90_max = t90_factor * t90(G), OS_max = OS + margin.

        This is the study's reading: G(z) encodes the desired maximum 90 % response time and
        overshoot. The sampled t90 and overshoot of G(z) are used (what a loop can achieve).
        """
        return cls(
            t90_max_s={o: t90_factor * g.response_time_90_s() for o, g in desired.items()},
            overshoot_max_pct={o: g.overshoot_pct + overshoot_margin_pct
                               for o, g in desired.items()},
            **kwargs,
        )


@dataclass(frozen=True)
class ObjectiveBreakdown:
    """J and its parts; terms has one dict per (output, case, point) with its violations."""

    objective: float
    tracking_error: float
    violation: float
    spec_met: bool
    n_terms: int
    n_skipped: int
    terms: tuple = field(repr=False)
    extra_margins: tuple = ()   # signed margins of the cycle's constraints (CycleScore)
    cycle_cost: float = 0.0     # the cycle's part of tracking_error
    soft_steps: bool = False    # the steps' margins are in E, not constraints

    @property
    def worst_term(self) -> dict | None:
        """The term with the largest violation (None if the spec is met)."""
        if self.spec_met:
            return None
        return max(self.terms, key=lambda r: r["violation"])


def flatten_metrics(metrics) -> list[tuple[str, str, int, StepMetrics]]:
    """(output, case, point, StepMetrics) for each step in an evaluate() result.

    Accepted layouts: {output: {case: StepMetrics}}, {output: {case: [StepMetrics per point]}}
    or a list with one {output: {case: StepMetrics}} per representative point. Cases are free
    labels (e.g. "rise"/"fall" of the fuel step); a metric's own direction comes from its sign.
    """
    out = []
    per_point = [metrics] if isinstance(metrics, Mapping) else list(metrics)
    for p, mp in enumerate(per_point):
        if not isinstance(mp, Mapping):
            raise InputError("evaluate()", "result", "a mapping output -> case -> metrics", mp)
        for o, cases in mp.items():
            if not isinstance(cases, Mapping):
                raise InputError("evaluate()", f"{o}", "a mapping case -> metrics", cases)
            for c, m in cases.items():
                items = [m] if isinstance(m, StepMetrics) else list(m)
                for q, mi in enumerate(items):
                    if not isinstance(mi, StepMetrics):
                        raise InputError("evaluate()", f"{o}.{c}", "StepMetrics", type(mi))
                    out.append((str(o), str(c), p if len(per_point) > 1 else q, mi))
    return out


@dataclass(frozen=True)
class Evaluation:
    """An evaluate() result with cycle data: the step metrics (any layout of flatten_metrics)
    and an airpath.tuning.cycle_score.CycleScore, whose cost adds to E and whose margins are
    constraints (hinged into V, but not into spec_met, which stays the steps' verdict)."""

    steps: object
    cycle: object = None


def effective_t90_s(m: StepMetrics) -> float:
    """t90_s, or for a response that never settles beyond 90 % the record length stretched by
    how far it fell short: window_s * (1 + (0.9 - clip(max_progress, 0, 0.9)) / 0.9)."""
    if math.isfinite(m.t90_s):
        return float(m.t90_s)
    short = RESPONSE_FRACTION - min(max(m.max_progress, 0.0), RESPONSE_FRACTION)
    return float(m.window_s * (1.0 + short / RESPONSE_FRACTION))


def objective(metrics, spec: TuningSpec) -> ObjectiveBreakdown:
    """J = E + big_m * V of an evaluate() result (see the module docstring); for an
    :class:`Evaluation`, E also has the cycle's cost and V its constraint violations.

    Each entry of ``terms`` also carries the signed margins g_t90, g_overshoot,
    g_steady_state (v = min(max(g, 0), CAP); g < 0 means met with room to spare), which the
    constrained method uses; zero-size steps are kept as terms with status "zero_step".
    """
    if isinstance(metrics, Evaluation):
        bd = objective(metrics.steps, spec)
        if metrics.cycle is None:
            return bd
        extra = tuple(min(float(g), CAP) for g in metrics.cycle.margins)
        v_extra = float(sum(max(g, 0.0) for g in extra))
        E = bd.tracking_error + float(metrics.cycle.cost)
        V = bd.violation + v_extra
        soft = spec.step_violation_weight is not None
        if soft:
            E += float(spec.step_violation_weight) * bd.violation
            V = v_extra
        return replace(bd, objective=E + spec.big_m * V, tracking_error=E, violation=V,
                       extra_margins=extra, cycle_cost=float(metrics.cycle.cost),
                       soft_steps=soft)
    flat = flatten_metrics(metrics)
    outputs = {o for o, _, _, _ in flat}
    if outputs != set(spec.outputs):
        raise InputError("evaluate()", "outputs", f"exactly {sorted(spec.outputs)}",
                         sorted(outputs))
    terms, track = [], {o: [] for o in spec.outputs}
    n_skipped = 0
    s_max = spec.steady_state_error_max_pct
    for o, c, p, m in flat:
        t_max, os_max = spec.t90_max(o, c, p), float(spec.overshoot_max_pct[o])
        row = {"output": o, "case": c, "point": p, "status": m.status, "t90_s": m.t90_s,
               "overshoot_pct": m.overshoot_pct}
        if m.status == STATUS_ZERO_STEP:
            n_skipped += 1
            terms.append({**row, "tracking_mae_norm": math.nan, "g_t90": -1.0,
                          "g_overshoot": -1.0, "g_steady_state": -1.0, "violation": 0.0})
            continue
        if m.status == STATUS_NONFINITE:
            g_t = g_os = e = CAP
            g_sse = CAP if s_max is not None else -1.0
        elif m.status == STATUS_OK:
            t_eff = effective_t90_s(m)
            g_t = min((t_eff - t_max) / t_max, CAP)
            g_os = min((m.overshoot_pct - os_max) / max(os_max, spec.overshoot_scale_min_pct),
                       CAP)
            g_sse = -1.0
            if s_max is not None:
                g_sse = min((abs(m.steady_state_error_pct) - float(s_max))
                            / max(float(s_max), 1.0), CAP)
            if not math.isfinite(m.tracking_mae_norm):
                raise InputError("evaluate()", f"{o}.{c}.tracking_mae",
                                 "a finite value (pass desired= to step_metrics)",
                                 m.tracking_mae_norm)
            e = min(m.tracking_mae_norm, CAP)
        else:
            raise InputError("evaluate()", f"{o}.{c}.status", "ok, zero_step or nonfinite",
                             m.status)
        track[o].append(e)
        v_t, v_os, v_sse = (max(g, 0.0) for g in (g_t, g_os, g_sse))
        terms.append({**row, "tracking_mae_norm": e, "g_t90": g_t, "g_overshoot": g_os,
                      "g_steady_state": g_sse, "v_t90": v_t, "v_overshoot": v_os,
                      "v_steady_state": v_sse, "violation": v_t + v_os + v_sse})
    w = {o: spec.weight(o) for o in spec.outputs if track[o]}
    w_sum = sum(w.values())
    E = sum(w[o] * float(np.mean(track[o])) for o in w) / w_sum if w_sum > 0 else 0.0
    V = float(sum(t["violation"] for t in terms))
    # spec_met: every scored step meets its target (the cycle's constraints do not count).
    return ObjectiveBreakdown(objective=E + spec.big_m * V, tracking_error=E, violation=V,
                              spec_met=V <= 0.0, n_terms=len(terms) - n_skipped,
                              n_skipped=n_skipped, terms=tuple(terms))


def constraint_margins(breakdown: ObjectiveBreakdown) -> np.ndarray:
    """Signed margins (g_t90, g_overshoot, g_steady_state) of every term, flat (3 n_terms,),
    then the cycle's (extra_margins)."""
    extra = np.asarray(breakdown.extra_margins, dtype=float)
    if breakdown.soft_steps:
        return extra
    steps = np.array([[t["g_t90"], t["g_overshoot"], t["g_steady_state"]]
                      for t in breakdown.terms], dtype=float).ravel()
    return np.concatenate([steps, extra])
