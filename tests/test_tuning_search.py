"""Objective and weight search on a small synthetic closed loop (2x2 plant, PI gains)."""

import logging
import math

import numpy as np
import pytest

from airpath.errors import InputError
from airpath.metrics import StepMetrics, step_metrics
from airpath.tuning import (
    DesiredResponse,
    TuningSpec,
    flatten_metrics,
    objective,
    tune_weights,
)
from airpath.tuning.objective import CAP, constraint_margins

# -- objective on hand-made metrics ------------------------------------------------------------


def sm(status="ok", t90=0.5, os_pct=0.0, mae_norm=0.1, max_progress=1.0, window=3.0, sse_pct=0.0):
    return StepMetrics(status=status, y0=0.0, y1=1.0, step_size=1.0, t90_s=t90, t90_first_s=t90,
                       reached=math.isfinite(t90), max_progress=max_progress,
                       overshoot_pct=os_pct, undershoot_pct=0.0, steady_state_error=0.0,
                       steady_state_error_pct=sse_pct, tracking_mae=mae_norm,
                       tracking_mae_norm=mae_norm, window_s=window)


SPEC = TuningSpec(t90_max_s={"p_im": 1.0, "x_egr": 0.5},
                  overshoot_max_pct={"p_im": 5.0, "x_egr": 5.0}, big_m=100.0)


def test_objective_met_is_tracking_error_only():
    m = {"p_im": {"rise": sm(t90=0.9, mae_norm=0.2), "fall": sm(t90=1.0, mae_norm=0.4)},
         "x_egr": {"rise": sm(t90=0.4, os_pct=5.0, mae_norm=0.1), "fall": sm(t90=0.2)}}
    bd = objective(m, SPEC)
    assert bd.spec_met and bd.violation == 0.0 and bd.worst_term is None
    assert bd.tracking_error == pytest.approx((0.3 + 0.1) / 2)  # mean per output, then outputs
    assert bd.objective == pytest.approx(bd.tracking_error)


def test_objective_violations_are_normalised():
    m = {"p_im": {"rise": sm(t90=1.5), "fall": sm(os_pct=8.0)},
         "x_egr": {"rise": sm(t90=math.inf, max_progress=0.45, window=2.0),
                   "fall": sm(status="zero_step")}}
    bd = objective(m, SPEC)
    v_t = (1.5 - 1.0) / 1.0
    v_os = (8.0 - 5.0) / 5.0
    v_never = (2.0 * (1.0 + 0.5) - 0.5) / 0.5  # half way short of 90 %: 1.5 x window
    assert bd.violation == pytest.approx(v_t + v_os + v_never)
    assert bd.n_skipped == 1 and bd.n_terms == 3 and not bd.spec_met
    assert bd.objective == pytest.approx(bd.tracking_error + 100.0 * bd.violation)
    assert bd.worst_term["output"] == "x_egr"
    bad = objective({"p_im": {"rise": sm(status="nonfinite")}, "x_egr": {"rise": sm()}}, SPEC)
    assert bad.violation == pytest.approx(2 * CAP)


def test_objective_rejects_missing_tracking_and_wrong_outputs():
    with pytest.raises(InputError):
        objective({"p_im": {"rise": sm(mae_norm=math.nan)}, "x_egr": {"rise": sm()}}, SPEC)
    with pytest.raises(InputError):
        objective({"p_im": {"rise": sm()}}, SPEC)


def test_flatten_layouts_agree():
    a, b = sm(t90=1.2), sm(t90=0.3)
    per_point = [{"p_im": {"rise": a}, "x_egr": {"rise": b}},
                 {"p_im": {"rise": b}, "x_egr": {"rise": a}}]
    lists = {"p_im": {"rise": [a, b]}, "x_egr": {"rise": [b, a]}}
    assert len(flatten_metrics(per_point)) == len(flatten_metrics(lists)) == 4
    assert objective(per_point, SPEC).objective == pytest.approx(objective(lists, SPEC).objective)


# -- synthetic closed loop ---------------------------------------------------------------------

DT = 0.02
T = np.arange(0.0, 3.0, DT)
T_STEP = 0.2
A = np.array([[0.96, 0.0], [0.0, 0.92]])
B = np.array([[0.04, -0.01], [0.02, 0.08]])
G = {"p_im": DesiredResponse(0.2, 5.0, DT), "x_egr": DesiredResponse(0.2, 5.0, DT)}
STEPS = {"rise": ([1.0, 0.2], [1.5, 0.1]), "fall": ([1.5, 0.1], [1.0, 0.2])}
GAIN_NAMES = ("kp1", "kp2", "ki1", "ki2")


def simulate(w, r0, r1, plant_gain):
    """Decentralised PI (the 'weights' are its gains) on x+ = A x + g B u, u saturated."""
    kp = np.array([w["kp1"], w["kp2"]])
    ki = np.array([w["ki1"], w["ki2"]])
    M = np.linalg.solve(np.eye(2) - A, plant_gain * B)
    u_ff = np.linalg.solve(M, r0)  # steady-state input of the start (feedforward)
    x, xi = np.array(r0, float), np.zeros(2)
    X = np.empty((T.size, 2))
    for k in range(T.size):
        X[k] = x
        e = np.array(r1 if T[k] >= T_STEP - 1e-12 else r0) - x
        xi += ki * e * DT
        x = A @ x + plant_gain * B @ np.clip(u_ff + kp * e + xi, -50.0, 50.0)
    return X


class Harness:
    """evaluate(weights): rise/fall steps at two 'representative points' (plant gains)."""

    def __init__(self):
        self.calls = 0

    def __call__(self, w):
        self.calls += 1
        out = []
        for plant_gain in (1.0, 0.7):
            point = {"p_im": {}, "x_egr": {}}
            for case, (r0, r1) in STEPS.items():
                X = simulate(w, r0, r1, plant_gain)
                for j, o in enumerate(("p_im", "x_egr")):
                    point[o][case] = step_metrics(T, X[:, j], r1[j], t_step_s=T_STEP,
                                                  desired=G[o])
            out.append(point)
        return out


LOOP_SPEC = TuningSpec(t90_max_s={"p_im": 0.5, "x_egr": 0.5},
                       overshoot_max_pct={"p_im": 5.0, "x_egr": 5.0})
START = {n: 0.0 for n in GAIN_NAMES}  # gains 1: far too slow
BOUNDS = {n: (-2.0, 3.0) for n in GAIN_NAMES}


def test_search_meets_spec_improves_and_is_deterministic():
    messages = []
    h1 = Harness()
    r1 = tune_weights(h1, LOOP_SPEC, START, BOUNDS, max_evaluations=60, seed=3,
                      log=messages.append, label="synthetic")
    assert not r1.start_spec_met
    assert r1.spec_met and r1.violation == 0.0
    assert r1.objective < 0.01 * r1.start_objective
    assert r1.objective == pytest.approx(objective(h1(r1.weights), LOOP_SPEC).objective)
    assert r1.n_evaluations <= 60 and h1.calls - 1 == r1.n_evaluations  # cache: distinct only
    assert len(r1.history) == r1.n_evaluations
    assert r1.objective == min(j for _, j in r1.history)
    assert any("%" in m for m in messages) and "synthetic" in messages[-1]
    r2 = tune_weights(Harness(), LOOP_SPEC, START, BOUNDS, max_evaluations=60, seed=3)
    assert r2.weights == r1.weights and r2.objective == r1.objective
    assert [j for _, j in r2.history] == [j for _, j in r1.history]
    for name, value in r1.weights_log10.items():
        assert BOUNDS[name][0] <= value <= BOUNDS[name][1]
        assert r1.weights[name] == pytest.approx(10.0**value)


def test_a_larger_budget_extends_the_same_search():
    # What benchmarks/search_budget.py relies on: the budget only stops the search, so the first
    # n evaluations of a longer one are a budget-n search's and its best can only be lower.
    short = tune_weights(Harness(), LOOP_SPEC, START, BOUNDS, max_evaluations=9, seed=3)
    long = tune_weights(Harness(), LOOP_SPEC, START, BOUNDS, max_evaluations=30, seed=3)
    assert short.n_evaluations == 9 and long.n_evaluations > 9
    assert long.history[:9] == short.history
    assert short.objective == min(j for _, j in long.history[:9])
    assert long.objective < short.objective


@pytest.mark.parametrize("method", ["nelder-mead", "powell", "differential_evolution"])
def test_alternative_methods_improve(method):
    r = tune_weights(Harness(), LOOP_SPEC, START, BOUNDS, max_evaluations=40, seed=0,
                     method=method, n_initial=4)
    assert r.objective < 0.5 * r.start_objective and r.n_evaluations <= 40


def test_exploration_is_seeded():
    a = tune_weights(Harness(), LOOP_SPEC, START, BOUNDS, max_evaluations=12, n_initial=4,
                     seed=0)
    b = tune_weights(Harness(), LOOP_SPEC, START, BOUNDS, max_evaluations=12, n_initial=4,
                     seed=1)
    assert a.history[0] == b.history[0]  # the start
    assert a.history[1][0] != b.history[1][0]  # different Sobol points


def test_constraint_margins_sign():
    m = {"p_im": {"rise": sm(t90=1.5), "fall": sm(t90=0.5)},
         "x_egr": {"rise": sm(os_pct=2.5), "fall": sm(status="zero_step")}}
    g = constraint_margins(objective(m, SPEC)).reshape(-1, 3)
    assert g.shape == (4, 3)
    assert g[0, 0] == pytest.approx(0.5) and g[1, 0] == pytest.approx(-0.5)
    assert g[2, 1] == pytest.approx((2.5 - 5.0) / 5.0)
    assert np.all(g[3] < 0)  # a zero-size step constrains nothing


def test_penalised_errors_and_logger(caplog):
    h = Harness()

    def flaky(w):
        if w["kp1"] > 100.0:
            raise np.linalg.LinAlgError("singular")
        return h(w)

    with caplog.at_level(logging.INFO, logger="tuning-test"):
        r = tune_weights(flaky, LOOP_SPEC, START, BOUNDS, max_evaluations=25, seed=1,
                         on_error="penalise", log=logging.getLogger("tuning-test"))
    assert r.n_evaluations == 25 and r.objective < r.start_objective
    assert math.isfinite(r.objective)
    assert "evaluations" in caplog.text
    with pytest.raises(np.linalg.LinAlgError):
        tune_weights(flaky, LOOP_SPEC, {**START, "kp1": 2.5}, BOUNDS, max_evaluations=5)


def test_bad_arguments():
    with pytest.raises(InputError):
        tune_weights(Harness(), LOOP_SPEC, {**START, "kp1": 5.0}, BOUNDS, 10)
    with pytest.raises(InputError):
        tune_weights(Harness(), LOOP_SPEC, START, {**BOUNDS, "kp1": (1.0, 0.0)}, 10)
    with pytest.raises(InputError):
        tune_weights(Harness(), LOOP_SPEC, START, BOUNDS, 10, method="annealing")
    with pytest.raises(InputError):
        TuningSpec(t90_max_s={"p_im": 0.0}, overshoot_max_pct={"p_im": 5.0})


def test_spec_from_desired():
    spec = TuningSpec.from_desired(G, t90_factor=1.2)
    assert spec.t90_max_s["p_im"] == pytest.approx(1.2 * G["p_im"].response_time_90_s())
    assert spec.overshoot_max_pct == {"p_im": 5.0, "x_egr": 5.0}


def test_search_recovers_from_a_failing_start():
    h = Harness()

    def fails_at_low_gain(w):
        if w["kp1"] < 2.0:  # e.g. the MPC's QP failing for weak weights
            raise np.linalg.LinAlgError("singular")
        return h(w)

    r = tune_weights(fails_at_low_gain, LOOP_SPEC, START, BOUNDS, max_evaluations=40,
                     on_error="penalise")
    assert r.start_objective > 1e3 and not r.start_spec_met
    assert r.spec_met and r.weights["kp1"] >= 2.0


def test_rejections_with_an_excess_are_penalised_in_proportion():
    """A rejection saying by how much (a certificate's radius over its margin) costs more the
    further out it is, so the search walks out of a rejected start; without the excess the
    same rejections cost alike."""
    h = Harness()

    class Rejected(RuntimeError):
        def __init__(self, excess):
            super().__init__("rejected")
            self.excess = excess

    def certified_above(w):
        if w["kp1"] < 2.0:
            raise Rejected(2.0 - w["kp1"])
        return h(w)

    seen = []

    def record(w):
        try:
            return certified_above(w)
        except Rejected as exc:
            seen.append(exc.excess)
            raise

    r = tune_weights(record, LOOP_SPEC, START, BOUNDS, max_evaluations=40, on_error="penalise")
    assert seen and not r.start_spec_met
    assert r.weights["kp1"] >= 2.0 and math.isfinite(r.objective) and r.objective < 1e3
    costs = {}
    for ex in (0.1, 1.0):
        def at(w, ex=ex):
            raise Rejected(ex)
        costs[ex] = tune_weights(at, LOOP_SPEC, START, BOUNDS, max_evaluations=1,
                                 on_error="penalise").objective
    assert costs[1.0] > costs[0.1]
