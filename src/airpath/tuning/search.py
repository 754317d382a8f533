"""Automatic MPC weight search for one (model, region) pair (study Section IV, automated).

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

Search (deterministic for a given seed; repeated points come from a cache and cost nothing;
``max_evaluations`` counts distinct calls of evaluate):

* ``method="cobyqa"`` (default): the start is evaluated, then scipy's COBYQA (a bounded,
  derivative-free trust-region SQP) solves the constrained form of the same problem,
  min E subject to every signed margin g <= 0 (g_t90 = (t_eff - t90_max)/t90_max,
  g_os = (overshoot - OS_max)/scale, ...), from the best point so far with an initial trust
  radius of ``initial_step_log10`` decades. It is restarted from the best point, with the
  radius halved when a run brought no gain, until the budget is spent or the radius is below
  ``xatol_log10``.
* ``method="nelder-mead"`` / ``"powell"``: the same loop on the penalised J (bounded scipy
  Nelder-Mead with an axis simplex of ``initial_step_log10`` decades, or Powell).
* ``method="differential_evolution"``: seeded scipy DE (Sobol init, polish off) on J.
* ``n_initial`` > 0 first evaluates that many scrambled-Sobol points over the bounds (seeded),
  and the local method starts from the best of them and the start (for DE it sets the
  population, max(n_initial, 2 d) individuals for d weights).

Defaults (cobyqa, n_initial=4, 1 decade) come from small synthetic closed loops (2x2 plants
under decentralised PI or rate-based LQ control, 1-2 points, rise and fall, 80 evaluations,
6 seeds): targets met in 18/18 runs from a sensible start (first met after 3-44 evaluations;
median J no worse than a 1500-evaluation differential evolution, worst run 1.5 x) and in 5/6
from a start with all gains at the lower bound. Without the Sobol points COBYQA was a little
better from a good start and failed from the bad one; Nelder-Mead needed Sobol points to leave
the start and was somewhat less reliable. A reasonable start matters.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import optimize
from scipy.stats import qmc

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
METHODS = ("nelder-mead", "cobyqa", "powell", "differential_evolution")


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


@dataclass
class TuningResult:
    """Outcome of :func:`tune_weights`. Weights are linear; *_log10 their log10."""

    weights: dict[str, float]
    weights_log10: dict[str, float]
    metrics: object  # evaluate()'s result at the best weights
    breakdown: ObjectiveBreakdown
    objective: float
    tracking_error: float
    violation: float
    spec_met: bool
    n_evaluations: int
    history: list[tuple[dict[str, float], float]]  # (weights, J) per distinct evaluation
    start_weights: dict[str, float]
    start_objective: float
    start_spec_met: bool
    method: str
    seed: int
    message: str

    def summary(self) -> dict:
        """Flat JSON-friendly record (one row of a tuning results table)."""
        row = {f"{k}_log10": v for k, v in self.weights_log10.items()}
        row.update({k: v for k, v in self.weights.items()})
        row.update(objective=self.objective, tracking_error=self.tracking_error,
                   violation=self.violation, spec_met=self.spec_met,
                   n_evaluations=self.n_evaluations, start_objective=self.start_objective,
                   start_spec_met=self.start_spec_met, method=self.method, seed=self.seed,
                   message=self.message)
        return row


class _BudgetExhausted(Exception):
    pass


def _as_vector(value, names, what):
    if isinstance(value, Mapping):
        missing = [n for n in names if n not in value]
        if missing:
            raise InputError("tune_weights", f"{what}.{missing[0]}", "present", "missing")
        return [value[n] for n in names]
    seq = list(value)
    if len(seq) != len(names):
        raise InputError("tune_weights", what, f"{len(names)} entries ({', '.join(names)})",
                         len(seq))
    return seq


def _logger(log) -> Callable[[str], None]:
    if log is None:
        return lambda msg: None
    if isinstance(log, logging.Logger):
        return log.info
    if callable(log):
        return log
    raise InputError("tune_weights", "log", "None, a logging.Logger or a callable(str)", log)


class _Search:
    """The state of one search in log10 space: the distinct evaluations (cache, in order in
    history), the best point so far and the budget.

    ``breakdown(x)`` evaluates once per distinct point (clipped to the bounds, keyed to 1e-9
    decades) and raises _BudgetExhausted when a new point would exceed the budget; the
    objective, tracking_error and margins methods are what the scipy methods call.
    """

    def __init__(self, evaluate: Callable[[dict[str, float]], object], spec: TuningSpec,
                 names: tuple[str, ...], lo: np.ndarray, hi: np.ndarray, x0: np.ndarray,
                 budget: int, on_error: str, say: Callable[[str], None], tag: str):
        self.evaluate = evaluate
        self.spec = spec
        self.names = names
        self.lo, self.hi = lo, hi
        self.budget = budget
        self.on_error = on_error
        self.say, self.tag = say, tag
        self.cache: dict[tuple, tuple[ObjectiveBreakdown, object]] = {}
        self.history: list[tuple[dict[str, float], float]] = []
        # Lexicographic key of the best: (spec not met, no response, J); smaller is better.
        self.best_key: tuple = (True, True, math.inf)
        self.best_x = x0
        self.best_breakdown: ObjectiveBreakdown | None = None
        self.best_metrics = None
        # A failure is penalised as every term failing: the most terms any evaluation had.
        self.n_worst_terms = 1
        self.n_margins = 0   # the constraint size, from the first successful evaluation
        self._log_every = max(1, math.ceil(budget / 10))
        self._next_log = self._log_every

    @property
    def n_evaluations(self) -> int:
        return len(self.cache)

    def weights_of(self, x) -> dict[str, float]:
        """Linear weights {name: 10^x} of a log10 vector."""
        return {n: float(10.0 ** v) for n, v in zip(self.names, x, strict=True)}

    def _failure(self, exc: Exception) -> tuple[ObjectiveBreakdown, object]:
        # Worse than any response the loop produced: every term failed twice over; a
        # rejection that says by how much (``excess`` >= 0, e.g. a spectral radius over
        # its margin) is penalised in proportion, so the search can still walk out of it.
        excess = float(getattr(exc, "excess", 0.0))
        v = 2.0 * CAP * self.n_worst_terms * (1.0 + 1e3 * max(excess, 0.0))
        bd = ObjectiveBreakdown(CAP + self.spec.big_m * v, CAP, v, False, 0, 0, ())
        return bd, {"error": repr(exc)}

    def breakdown(self, x) -> ObjectiveBreakdown:
        """J and its parts at x (log10, (d,)): from the cache, or one call of evaluate."""
        x = np.clip(np.asarray(x, dtype=float), self.lo, self.hi)
        key = tuple(np.round(x, 9))
        if key in self.cache:
            return self.cache[key][0]
        if len(self.cache) >= self.budget:
            raise _BudgetExhausted
        w = self.weights_of(x)
        try:
            metrics = self.evaluate(w)
            bd = objective(metrics, self.spec)
        except InputError:
            raise
        except Exception as exc:
            if self.on_error == "raise":
                raise
            bd, metrics = self._failure(exc)
        self.n_worst_terms = max(self.n_worst_terms, bd.n_terms)
        if self.n_margins == 0 and bd.terms:
            self.n_margins = constraint_margins(bd).size
        self.cache[key] = (bd, metrics)
        self.history.append((w, bd.objective))
        # Lexicographic: spec met, then a response at all (not a failed evaluate), then J.
        k = (not bd.spec_met, not bd.terms, bd.objective)
        if k < self.best_key:
            self.best_key, self.best_x = k, x.copy()
            self.best_breakdown, self.best_metrics = bd, metrics
        self._report_progress()
        return bd

    def _report_progress(self) -> None:
        n = len(self.cache)
        if n >= self._next_log or n == self.budget:
            self._next_log += self._log_every
            self.say(f"{self.tag}{n}/{self.budget} evaluations ({100.0 * n / self.budget:.0f} %), "
                     f"best J = {self.best_breakdown.objective:.5g}, "
                     f"spec met: {self.best_breakdown.spec_met}")

    def objective(self, x) -> float:
        """J = E + big_m * V at x."""
        return self.breakdown(x).objective

    def tracking_error(self, x) -> float:
        """E at x (COBYQA's objective; V's margins are its constraints)."""
        return self.breakdown(x).tracking_error

    def margins(self, x) -> np.ndarray:
        """The signed constraint margins at x (n_margins,); CAP each for a penalised failure."""
        bd = self.breakdown(x)
        if not bd.terms:  # a penalised failure
            return np.full(self.n_margins, CAP)
        g = constraint_margins(bd)
        if g.size != self.n_margins:
            raise InputError("evaluate()", "result", f"the same {self.n_margins} constraint "
                             "margins on every call", f"{g.size}")
        return g


def _local_run(search: _Search, method: str, x_start: np.ndarray, step: float,
               xatol_log10: float) -> None:
    """One run of the local method from x_start with initial step ``step`` [decades]."""
    lo, hi, budget = search.lo, search.hi, search.budget
    bounds = list(zip(lo, hi, strict=True))
    if method == "nelder-mead":
        simplex = [x_start]
        for i in range(len(search.names)):
            v = x_start.copy()
            # Step inwards when the bound is closer than the step.
            v[i] = x_start[i] + step if x_start[i] + step <= hi[i] else max(
                x_start[i] - step, lo[i])
            simplex.append(v)
        optimize.minimize(
            search.objective, x_start, method="Nelder-Mead", bounds=bounds,
            options={"initial_simplex": np.array(simplex), "xatol": xatol_log10,
                     "fatol": 1e-6, "maxfev": 50 * budget, "maxiter": 50 * budget})
    elif method == "cobyqa" and search.n_margins == 0:
        # Nothing evaluated successfully yet: no constraint size; use J unconstrained.
        optimize.minimize(
            search.objective, x_start, method="COBYQA", bounds=bounds,
            options={"initial_tr_radius": step, "final_tr_radius": xatol_log10,
                     "maxfev": 50 * budget, "maxiter": 50 * budget})
    elif method == "cobyqa":
        # Constrained form: min E s.t. every signed margin <= 0, inside the bounds.
        optimize.minimize(
            search.tracking_error, x_start, method="COBYQA", bounds=bounds,
            constraints=[optimize.NonlinearConstraint(search.margins, -np.inf, 0.0)],
            options={"initial_tr_radius": step, "final_tr_radius": xatol_log10,
                     "maxfev": 50 * budget, "maxiter": 50 * budget})
    else:
        optimize.minimize(
            search.objective, x_start, method="Powell", bounds=bounds,
            options={"xtol": xatol_log10, "ftol": 1e-6, "maxfev": 50 * budget,
                     "direc": np.eye(len(search.names)) * step})


def _run(search: _Search, method: str, x0: np.ndarray, seed: int, n_initial: int,
         initial_step_log10: float, xatol_log10: float) -> str:
    """The search after the start's evaluation; returns its stop message (unless the budget
    runs out, which raises _BudgetExhausted)."""
    lo, hi, d = search.lo, search.hi, len(search.names)
    if method == "differential_evolution":
        popsize = max(2, math.ceil(max(n_initial, 2 * d) / d))
        optimize.differential_evolution(
            search.objective, list(zip(lo, hi, strict=True)), seed=seed, polish=False,
            init="sobol", popsize=popsize, maxiter=10 * search.budget, x0=x0, tol=0.0, atol=0.0)
        return "differential evolution ended"
    if n_initial > 0:
        sob = qmc.Sobol(d=d, scramble=True, seed=seed)
        # random_base2 keeps Sobol's balance; only the first n_initial are used.
        pts = sob.random_base2(max(0, math.ceil(math.log2(n_initial))))[:n_initial]
        for p in qmc.scale(pts, lo, hi):
            search.objective(p)
    step = float(initial_step_log10)
    while step >= xatol_log10:
        key_before = search.best_key
        _local_run(search, method, search.best_x.copy(), step, xatol_log10)
        if not search.best_key < key_before:
            step /= 2.0  # no gain from this restart: look closer
    return "converged (step below xatol_log10)"


def tune_weights(
    evaluate: Callable[[dict[str, float]], object],
    spec: TuningSpec,
    start_log10,
    bounds_log10,
    max_evaluations: int = 80,
    seed: int = 0,
    *,
    log=None,
    label: str = "",
    names: Sequence[str] | None = None,
    method: str = "cobyqa",
    n_initial: int = 4,
    initial_step_log10: float = 1.0,
    xatol_log10: float = 0.02,
    on_error: str = "raise",
) -> TuningResult:
    """Search the weights in log10 space minimising J = E + big_m * V (module docstring).

    evaluate(weights: {name: linear weight}) -> metrics in a layout of :func:`flatten_metrics`
    (StepMetrics computed with desired= G(z), e.g. rise/fall fuel steps at each representative
    point). start_log10: {name: log10 value} or a sequence in ``names`` order (default
    PARAMETER_NAMES or the start mapping's keys); bounds_log10: {name: (lo, hi)} or a sequence
    of pairs. max_evaluations counts distinct calls of evaluate (the start included).
    method, n_initial, initial_step_log10, xatol_log10: see the module docstring.
    log: None, a logging.Logger (info) or a callable(str), told the progress every ~10 % of the
    budget. on_error: "raise" lets an exception of evaluate propagate; "penalise" records it as
    a failure worse than any response (E = CAP, V = 2 CAP per step) and goes on.
    """
    if names is None:
        names = tuple(start_log10) if isinstance(start_log10, Mapping) else PARAMETER_NAMES
    names = tuple(str(n) for n in names)
    if method not in METHODS:
        raise InputError("tune_weights", "method", f"one of {METHODS}", method)
    if on_error not in ("raise", "penalise"):
        raise InputError("tune_weights", "on_error", "'raise' or 'penalise'", on_error)
    budget = int(max_evaluations)
    if budget < 1:
        raise InputError("tune_weights", "max_evaluations", "an integer >= 1", max_evaluations)
    x0 = np.asarray(_as_vector(start_log10, names, "start_log10"), dtype=float)
    b = np.asarray(_as_vector(bounds_log10, names, "bounds_log10"), dtype=float)
    if b.shape != (len(names), 2) or not np.all(np.isfinite(b)) or np.any(b[:, 0] >= b[:, 1]):
        raise InputError("tune_weights", "bounds_log10", "finite (lo, hi) pairs with lo < hi",
                         b.tolist())
    lo, hi = b[:, 0], b[:, 1]
    if not np.all(np.isfinite(x0)) or np.any(x0 < lo) or np.any(x0 > hi):
        raise InputError("tune_weights", "start_log10", "inside bounds_log10", x0.tolist())
    search = _Search(evaluate, spec, names, lo, hi, x0, budget, on_error, _logger(log),
                     f"tuning {label}: " if label else "tuning: ")
    search.say(f"{search.tag}start, method {method}, budget {budget} evaluations, seed {seed}")
    message = "budget exhausted"
    try:
        start_bd = search.breakdown(x0)
        message = _run(search, method, x0, seed, n_initial, initial_step_log10, xatol_log10)
    except _BudgetExhausted:
        pass

    bd = search.best_breakdown
    if bd.n_terms == 0:
        message += "; no valid step in any evaluation (all zero-size or failed)"
    search.say(f"{search.tag}done after {search.n_evaluations} evaluations: "
               f"J = {bd.objective:.5g} (start {start_bd.objective:.5g}), "
               f"tracking {bd.tracking_error:.4g}, violation {bd.violation:.4g}, "
               f"spec met: {bd.spec_met}; {message}")
    x = search.best_x
    return TuningResult(
        weights=search.weights_of(x),
        weights_log10={n: float(v) for n, v in zip(names, x, strict=True)},
        metrics=search.best_metrics,
        breakdown=bd,
        objective=bd.objective,
        tracking_error=bd.tracking_error,
        violation=bd.violation,
        spec_met=bd.spec_met,
        n_evaluations=search.n_evaluations,
        history=search.history,
        start_weights=search.weights_of(x0),
        start_objective=start_bd.objective,
        start_spec_met=start_bd.spec_met,
        method=method,
        seed=int(seed),
        message=message,
    )
