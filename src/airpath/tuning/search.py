"""Automatic MPC weight search for one (model, region) pair (study Section IV, automated), on
the objective of :mod:`airpath.tuning.objective`.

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
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from airpath.errors import InputError
from airpath.tuning.objective import (
    CAP,
    PARAMETER_NAMES,
    ObjectiveBreakdown,
    TuningSpec,
    constraint_margins,
    objective,
)

METHODS = ("nelder-mead", "cobyqa", "powell", "differential_evolution")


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
        from scipy.stats import qmc  # 0.37 s to import: only for a Sobol start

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
