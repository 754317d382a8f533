"""Delayed model structures: recovery of a known delayed system with its delay, the structure
search, the ridge toward a prior, and the LPV model in that structure."""

import numpy as np
import pytest

from airpath.ident import identify_point, random_step_inputs
from airpath.ident.arx import fit_arx_lstsq, fit_arx_ridge, fit_arx_sysidentpy
from airpath.ident.metrics import point_errors
from airpath.ident.point import IdentConfig
from airpath.ident.select import PointData, neighbour_prior, select_structure
from airpath.lpv import LPVModel
from airpath.lti import free_run, rate_predict
from airpath.structure import ModelStructure

DT = 0.02
# A plausible air-path point with the plant's actuator delays: EGR 3 samples (60 ms) plus a
# second tap (the actuator's lag), VGT 2 samples plus a second tap.
TRUE = ModelStructure("delayed", 1, (3, 2), (2, 2))
A_TRUE = np.array([[[0.93, 0.02], [-0.15, 0.88]]])
B_TRUE = np.array([[-0.0004, -0.0006, 0.0015, 0.0025],
                   [0.0005, 0.0007, -0.0002, -0.0004]])
X_SS = np.array([1.6, 0.25])
U_SS = np.array([20.0, 60.0])


def simulate(seed, n=3000, structure=TRUE, A=A_TRUE, B=B_TRUE, meas_noise=0.0):
    """Excite the true delayed system from its steady state: x (n, 2), u (n, 2)."""
    rng = np.random.default_rng(seed)
    u = random_step_inputs(n, DT, U_SS, 0.1, 0.3, 2.0, rng, min_abs_step=[2.0, 2.0])
    U = structure.lagged_inputs(u - U_SS, before=np.zeros(2))
    dx = free_run(A, B, np.zeros((structure.history, 2)), U)
    return X_SS + dx + rng.standard_normal((n, 2)) * meas_noise, u


def point_data(seed):
    xt, ut = simulate(seed)
    xv, uv = simulate(seed + 100)
    return PointData(xt - X_SS, ut - U_SS, xv - X_SS, uv - U_SS)


def test_structure_spec_round_trip_and_regressor_layout():
    st = ModelStructure("delayed", 2, (3, 2, 0), (2, 2, 1))
    assert st.spec == "na2_egrd3t2_vgtd2t2_fueld0t1"
    assert ModelStructure.from_spec("delayed", st.spec) == st
    assert st.input_lags == [(0, 3), (0, 4), (1, 2), (1, 3), (2, 0)]
    assert st.history == 5
    du = np.arange(10.0)[:, None] * np.array([1.0, 10.0, 100.0])
    U = st.lagged_inputs(du, before=np.zeros(3))
    assert U[6].tolist() == [3.0, 2.0, 40.0, 30.0, 600.0]  # du_{q, 6 - lag}
    assert U[1].tolist() == [0.0, 0.0, 0.0, 0.0, 100.0]     # before the start: 0


@pytest.mark.parametrize("backend", [fit_arx_lstsq, fit_arx_sysidentpy])
def test_known_delayed_system_is_recovered_exactly(backend):
    x, u = simulate(1)
    A, B = backend(x - X_SS, u - U_SS, TRUE)
    np.testing.assert_allclose(A, A_TRUE, atol=1e-9)
    np.testing.assert_allclose(B, B_TRUE, atol=1e-11)


def test_first_order_fit_of_the_delayed_system_misses_what_the_delays_do():
    x, u = simulate(1)
    xv, uv = simulate(2)
    first = ModelStructure.first_order(2)
    A, B = fit_arx_lstsq(x - X_SS, u - U_SS, first)
    e_first = point_errors(A, B, X_SS, U_SS, xv, uv, structure=first)
    e_true = point_errors(A_TRUE, B_TRUE, X_SS, U_SS, xv, uv, structure=TRUE)
    assert e_true["h50_mae_p_im_bar"] < 1e-12
    assert e_first["h50_mae_p_im_bar"] > 1e-4


def test_structure_search_finds_the_delays():
    points = [point_data(s) for s in (3, 4, 5)]
    best, scores = select_structure(points, 2, max_delay=5, max_taps=2, max_state_lags=2)
    assert (best.na, best.delays, best.taps) == (TRUE.na, TRUE.delays, TRUE.taps)
    first = ModelStructure("delayed", 1, (0, 0), (1, 1))
    assert scores[best.spec] < 1e-6 < scores[first.spec]


def test_identify_point_recovers_the_delayed_system_with_sysidentpy_and_refinement():
    xt, ut = simulate(6)
    xv, uv = simulate(7)
    res = identify_point(xt, ut, xv, uv, X_SS, U_SS, speed_rpm=2000, fuel_mm3=60,
                         config=IdentConfig(refine="auto"), structure=TRUE, label="B")
    np.testing.assert_allclose(res.A_lags, A_TRUE, atol=1e-8)
    np.testing.assert_allclose(res.B, B_TRUE, atol=1e-10)
    assert res.row()["structure_spec"] == TRUE.spec
    assert res.row()["B_11_lag3"] == pytest.approx(B_TRUE[0, 0])


def test_ridge_leaves_a_well_excited_point_unchanged():
    # noisy data, so least squares is not exact, but the point is well excited
    xt, ut = simulate(8, meas_noise=1e-4)
    xv, uv = simulate(9, meas_noise=1e-4)
    prior = np.hstack([np.zeros((2, 2)), np.zeros_like(B_TRUE)])  # a prior far from the truth
    plain = identify_point(xt, ut, xv, uv, X_SS, U_SS, speed_rpm=2000, fuel_mm3=60,
                           config=IdentConfig(refine="off"), structure=TRUE)
    ridge = identify_point(xt, ut, xv, uv, X_SS, U_SS, speed_rpm=2000, fuel_mm3=60,
                           config=IdentConfig(refine="off"), structure=TRUE, prior=prior)
    assert ridge.ridge_lambda == 0.0
    np.testing.assert_array_equal(ridge.A_lags, plain.A_lags)
    np.testing.assert_array_equal(ridge.B, plain.B)


def test_ridge_pulls_an_undetermined_coefficient_to_the_prior():
    # x_egr's response to VGT is never excited (VGT held): its coefficients are not
    # determined; with collinear noise-free data least squares gives a minimum-norm answer,
    # the ridge the prior's value.
    rng = np.random.default_rng(10)
    n = 2000
    u = np.column_stack([random_step_inputs(n, DT, U_SS[:1], 0.1, 0.3, 2.0, rng,
                                            min_abs_step=[2.0])[:, 0], np.full(n, U_SS[1])])
    st = ModelStructure.first_order(2)
    dx = free_run(A_TRUE[0], B_TRUE[:, [0, 2]], np.zeros(2), u - U_SS)
    # a prior that is right for A, wrong (zero) for the excited EGR column
    prior = np.hstack([A_TRUE[0], np.array([[0.0, 0.002], [0.0, -0.0003]])])
    A, B = fit_arx_ridge(dx, u - U_SS, st, prior, 1e-3, [0.1, 0.05], [5.0, 5.0])
    assert B[0, 1] == pytest.approx(0.002, rel=1e-6)
    assert B[1, 1] == pytest.approx(-0.0003, rel=1e-6)
    # the determined ones stay near the truth, not at the prior's zero
    np.testing.assert_allclose(B[:, 0], B_TRUE[:, 0], rtol=0.1)
    np.testing.assert_allclose(A, A_TRUE, atol=0.01)


def test_neighbour_prior_is_the_median_of_the_neighbours():
    rows = {(i, j): np.full((2, 3), 10.0 * i + j) for i in range(3) for j in range(3)}
    rows[(1, 1)] = np.full((2, 3), 1e6)  # an outlier does not move its neighbours' prior
    prior = neighbour_prior(rows)
    assert prior[(1, 1)][0, 0] == pytest.approx(np.median([0, 1, 2, 10, 12, 20, 21, 22]))
    assert prior[(0, 0)][0, 0] == pytest.approx(np.median([1, 10, 1e6]))


def _delayed_lpv(B_scale=1.0):
    speeds, fuels = np.array([1000.0, 2000.0]), np.array([20.0, 60.0])
    A_lags = np.broadcast_to(A_TRUE, (2, 2, 1, 2, 2)).copy()
    B = np.broadcast_to(B_TRUE * B_scale, (2, 2, 2, 4)).copy()
    x_ss = np.broadcast_to(X_SS, (2, 2, 2)).copy()
    u_ss = np.broadcast_to(U_SS, (2, 2, 2)).copy()
    return LPVModel(speeds, fuels, A_lags[:, :, 0], B, x_ss, u_ss, name="D", A_lags=A_lags,
                    structure=TRUE)


def test_delayed_lpv_table_round_trip_and_simulation_equal_the_point_model():
    lpv = _delayed_lpv()
    back = LPVModel.from_table(lpv.to_table().sample(frac=1.0, random_state=0), name="D")
    assert back.structure == TRUE
    np.testing.assert_array_equal(back.B, lpv.B)
    x, u = simulate(11, n=400)
    n = x.shape[0]
    speed, fuel = np.full(n, 1500.0), np.full(n, 40.0)
    sim = back.simulate(x[0], u, speed, fuel)
    # before the start the plant sat at u_ss: the same as holding u[0] = u_ss
    ref = X_SS + free_run(A_TRUE, B_TRUE, np.zeros((1, 2)), TRUE.lagged_inputs(u - U_SS))
    np.testing.assert_allclose(sim, ref, atol=1e-12)
    starts, pred = back.rate_predictions(x, u, speed, fuel, 50)
    direct = rate_predict(A_TRUE, B_TRUE, x, TRUE.lagged_inputs(u), starts, 50)
    np.testing.assert_allclose(pred, direct, atol=1e-12)
    np.testing.assert_allclose(pred, x[starts + 50], atol=1e-10)  # exact model: exact


def test_a_table_of_two_structures_needs_the_structure_named():
    import pandas as pd

    from airpath.errors import InputError
    from airpath.lpv import fill_absent_coefficients

    first = LPVModel(np.array([1000.0, 2000.0]), np.array([20.0, 60.0]),
                     np.broadcast_to(A_TRUE[0], (2, 2, 2, 2)), np.full((2, 2, 2, 2), 0.001),
                     np.broadcast_to(X_SS, (2, 2, 2)), np.broadcast_to(U_SS, (2, 2, 2)))
    both = fill_absent_coefficients(pd.concat([first.to_table(), _delayed_lpv().to_table()]))
    assert not both.isna().any().any()
    with pytest.raises(InputError, match="structure"):
        LPVModel.from_table(both)
    assert LPVModel.from_table(both, structure="delayed").structure == TRUE
    assert LPVModel.from_table(both, structure="first_order").structure.spec == \
        "na1_egrd0t1_vgtd0t1"


def _rate_predict_one_start(A, B, x, dU, k, horizon):
    """The rate-based recursion from one start, one addition at a time in the kernel's order."""
    na, nx = A.shape[0], A.shape[1]
    hist = [list(x[k - a]) for a in range(na + 1)]
    for j in range(horizon):
        new = []
        for i in range(nx):
            acc = hist[0][i]
            for c in range(B.shape[1]):
                acc += B[i, c] * dU[k + j, c]
            for a in range(na):
                for jj in range(nx):
                    acc += A[a, i, jj] * (hist[a][jj] - hist[a + 1][jj])
            new.append(acc)
        hist = [new] + hist[:-1]
    return hist[0]


@pytest.mark.parametrize("per_start", [False, True])
def test_rate_predictions_of_interleaved_starts_equal_each_start_alone_bit_for_bit(per_start):
    rng = np.random.default_rng(3)
    na, n, horizon = 2, 400, 30
    x = rng.normal(size=(n, 2))
    U = rng.normal(size=(n, 3))
    starts = np.r_[np.arange(na, 40), np.arange(41, n - horizon, 7)]   # not a multiple of lanes
    shape = (starts.size,) if per_start else ()
    A = 0.3 * rng.normal(size=(*shape, na, 2, 2))
    B = rng.normal(size=(*shape, 2, 3))
    pred = rate_predict(A, B, x, U, starts, horizon)
    dU = np.diff(U, axis=0, prepend=np.nan)
    for s, k in enumerate(starts):
        A_k, B_k = (A[s], B[s]) if per_start else (A, B)
        assert list(pred[s]) == _rate_predict_one_start(A_k, B_k, x, dU, k, horizon)
