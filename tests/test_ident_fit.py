"""ARX (sysidentpy / lstsq), free-run refinement and identify_point on known linear systems."""

import numpy as np
import pandas as pd
import pytest

import airpath.ident.point as point_mod
from airpath.errors import InputError
from airpath.ident import (
    IdentConfig,
    IdentificationError,
    RefineResult,
    fit_arx_lstsq,
    fit_arx_sysidentpy,
    free_run,
    identify_point,
    point_errors,
    point_row_columns,
    random_step_inputs,
    refine_free_run,
    spectral_radius,
    state_scales,
)
from airpath.ident.arx import _frols_without_constant
from airpath.lpv import LPVModel, coefficient_columns

DT = 0.02
# A plausible air-path point: p_im [bar] and x_egr [-] responses to EGR [%], VGT [%], fuel.
A_TRUE = np.array([[0.93, 0.02], [-0.15, 0.88]])
B_TRUE = np.array([[-0.0010, 0.0040, 0.0020], [0.0012, -0.0006, 0.0004]])
X_SS = np.array([1.6, 0.25])
U_SS = np.array([20.0, 60.0, 60.0])


def simulate(m, seed, n=4000, A=A_TRUE, process_noise=0.0, meas_noise=0.0):
    """Excite the true system from its steady state; returns x (n, 2), u (n, m)."""
    rng = np.random.default_rng(seed)
    B = B_TRUE[:, :m]
    u_ss = U_SS[:m]
    u = random_step_inputs(n, DT, u_ss, 0.1, 0.3, 2.0, rng, min_abs_step=[2.0, 2.0, 1.0][:m])
    w = rng.standard_normal((n, 2)) * process_noise
    # process noise as two extra inputs with unit gain: dx+ = A dx + B du + w
    dx = free_run(A, np.hstack([B, np.eye(2)]), np.zeros(2), np.hstack([u - u_ss, w]))
    return X_SS + dx + rng.standard_normal((n, 2)) * meas_noise, u


def ident(m, xt, ut, xv, uv, **cfg):
    return identify_point(
        xt,
        ut,
        xv,
        uv,
        X_SS,
        U_SS[:m],
        speed_rpm=2000,
        fuel_mm3=60,
        config=IdentConfig(**cfg),
        label="B",
    )


@pytest.mark.parametrize("m", [2, 3])
@pytest.mark.parametrize("backend", ["sysidentpy", "lstsq"])
def test_noise_free_recovers_system_exactly(m, backend):
    xt, ut = simulate(m, 1)
    xv, uv = simulate(m, 2)
    res = ident(m, xt, ut, xv, uv, refine="off", arx_backend=backend)
    np.testing.assert_allclose(res.A, A_TRUE, atol=1e-8, rtol=0)
    np.testing.assert_allclose(res.B, B_TRUE[:, :m], atol=1e-8, rtol=0)
    assert res.estimator == "arx" and res.refinement == "off"
    assert res.errors["freerun_mae_p_im_bar"] < 1e-9 and res.errors["onestep_mae_x_egr"] < 1e-9


@pytest.mark.parametrize("m", [2, 3])
def test_sysidentpy_and_lstsq_agree_on_noisy_biased_data(m):
    xt, ut = simulate(m, 3, process_noise=np.array([1e-3, 3e-4]), meas_noise=1e-3)
    # an offset the model has no constant for: a constant term must not sneak in
    dx, du = xt - X_SS + np.array([0.05, -0.01]), ut - U_SS[:m]
    A_s, B_s = fit_arx_sysidentpy(dx, du)
    A_l, B_l = fit_arx_lstsq(dx, du)
    np.testing.assert_allclose(A_s, A_l, atol=1e-8, rtol=0)
    np.testing.assert_allclose(B_s, B_l, atol=1e-8, rtol=0)


def test_sysidentpy_term_order_differs_from_candidate_order():
    """FROLS orders terms by error-reduction ratio; mapping must use the codes."""
    from sysidentpy.basis_function import Polynomial
    from sysidentpy.parameter_estimation import LeastSquares

    xt, ut = simulate(3, 4)
    dx, du = xt - X_SS, ut - U_SS
    X = np.hstack([dx[:, [1]], du])
    model = _frols_without_constant()(
        order_selection=False,
        n_terms=5,
        ylag=1,
        xlag=[[1]] * 4,
        basis_function=Polynomial(degree=1),
        estimator=LeastSquares(),
    )
    model.fit(X=X, y=dx[:, [0]])
    codes = np.asarray(model.final_model).ravel()
    assert sorted(codes) == [1001, 2001, 3001, 4001, 5001]  # no constant (code 0)
    assert list(codes) != sorted(codes)


def test_process_noise_estimate_within_standard_errors():
    m = 2
    sigma = np.array([1e-3, 3e-4])
    xt, ut = simulate(m, 5, process_noise=sigma)
    dx, du = xt - X_SS, ut - U_SS[:m]
    A, B = fit_arx_sysidentpy(dx, du)
    # Equation error = white process noise, so LS is unbiased with covariance
    # sigma_i^2 (Phi' Phi)^-1: every coefficient within 5 standard errors.
    phi = np.hstack([dx[:-1], du[:-1]])
    se = np.sqrt(np.outer(sigma**2, np.diag(np.linalg.inv(phi.T @ phi))))
    err = np.abs(np.hstack([A, B]) - np.hstack([A_TRUE, B_TRUE[:, :m]]))
    assert np.all(err < 5 * se)
    assert err[:, :2].max() < 5e-3 and err[:, 2:].max() < 1e-4


@pytest.mark.parametrize("m", [2, 3])
def test_refinement_removes_measurement_noise_bias(m):
    noise = np.array([3e-3, 1e-3])
    xt, ut = simulate(m, 6, meas_noise=noise)
    xv, uv = simulate(m, 7, meas_noise=noise)
    # scored on the free run alone: with 3 mbar of sensor noise a 50-step prediction from the
    # measured (noisy) state is noise-dominated for any estimate
    res = ident(m, xt, ut, xv, uv, refine="auto", score="freerun")
    err_arx = np.abs(res.A_arx - A_TRUE).max()
    err_ref = np.abs(res.A - A_TRUE).max()
    # equation error with noisy regressors biases ARX; output error does not
    assert err_arx > 5e-3
    assert res.estimator == "refined" and res.refinement == "kept"
    assert err_ref < 2e-3 and err_ref < err_arx / 5
    assert np.abs(res.B - B_TRUE[:, :m]).max() < 5e-5
    assert res.score_refined < res.score_arx


def test_refinement_does_not_increase_training_free_run_error():
    m = 3
    xt, ut = simulate(m, 8, process_noise=np.array([1e-3, 3e-4]), meas_noise=2e-3)
    dx, du = xt - X_SS, ut - U_SS[:m]
    A0, B0 = fit_arx_lstsq(dx, du)
    res = refine_free_run(A0, B0, dx, du)
    assert res.cost_final <= res.cost_initial
    scale = state_scales(dx)
    before = point_errors(A0, B0, X_SS, U_SS, xt, ut)
    after = point_errors(res.A, res.B, X_SS, U_SS, xt, ut)
    names = ("p_im_bar", "x_egr")
    score = [
        sum(e[f"freerun_mae_{s}"] / c for s, c in zip(names, scale, strict=True))
        for e in (before, after)
    ]
    assert score[1] <= score[0]


def test_refinement_recovers_system_from_a_wrong_start():
    m = 3
    xt, ut = simulate(m, 9)
    dx, du = xt - X_SS, ut - U_SS
    A0 = A_TRUE + np.array([[0.03, -0.01], [0.05, -0.04]])
    B0 = B_TRUE * 1.3
    res = refine_free_run(A0, B0, dx, du)
    np.testing.assert_allclose(res.A, A_TRUE, atol=1e-6, rtol=0)
    np.testing.assert_allclose(res.B, B_TRUE, atol=1e-7, rtol=0)
    assert res.cost_final < 1e-12 * res.cost_initial


def test_refinement_survives_an_almost_unstable_start():
    xt, ut = simulate(2, 10)
    dx, du = xt - X_SS, ut - U_SS[:2]
    A0 = np.array([[0.9995, 0.0], [0.0, 0.9995]])
    res = refine_free_run(A0, B_TRUE[:, :2] * 3, dx, du)
    assert np.isfinite(res.cost_final) and res.cost_final <= res.cost_initial
    assert np.all(np.isfinite(res.A))


def test_unstable_fit_raises_naming_the_point():
    A_unstable = np.array([[1.01, 0.0], [0.05, 0.9]])
    xt, ut = simulate(2, 11, n=300, A=A_unstable)
    xv, uv = simulate(2, 12, n=300, A=A_unstable)
    with pytest.raises(IdentificationError, match=r"2000 rpm / 60 mm3.*spectral radius") as e:
        ident(2, xt, ut, xv, uv, refine="off")
    assert isinstance(e.value, InputError)
    assert e.value.got == pytest.approx(1.01, abs=1e-8)


def _fake_refine(A, B):
    def fake(A0, B0, dx, du, scale=None, max_nfev=100, **kw):
        return RefineResult(
            A=A, B=B, cost_initial=1.0, cost_final=0.5, nfev=3, success=True, message="fake"
        )

    return fake


def test_unstable_refinement_keeps_arx(monkeypatch):
    xt, ut = simulate(2, 13, meas_noise=1e-3)
    xv, uv = simulate(2, 14, meas_noise=1e-3)
    monkeypatch.setattr(
        point_mod,
        "refine_free_run",
        _fake_refine(np.array([[1.02, 0.0], [0.0, 0.5]]), B_TRUE[:, :2]),
    )
    for mode in ("on", "auto"):
        res = ident(2, xt, ut, xv, uv, refine=mode)
        assert res.estimator == "arx" and res.refinement == "unstable"
        np.testing.assert_array_equal(res.A, res.A_arx)
        assert res.spectral_radius < 1


def test_auto_keeps_arx_unless_validation_improves(monkeypatch):
    xt, ut = simulate(2, 15)
    xv, uv = simulate(2, 16)
    worse = _fake_refine(A_TRUE * 0.95, B_TRUE[:, :2])
    monkeypatch.setattr(point_mod, "refine_free_run", worse)
    auto = ident(2, xt, ut, xv, uv, refine="auto")
    assert auto.estimator == "arx" and auto.refinement == "not_improved"
    assert auto.score_refined > auto.score_arx
    forced = ident(2, xt, ut, xv, uv, refine="on")
    assert forced.estimator == "refined"
    np.testing.assert_array_equal(forced.A, A_TRUE * 0.95)


def test_unexcited_input_raises():
    xt, ut = simulate(2, 17)
    xv, uv = simulate(2, 18)
    ut = ut.copy()
    ut[:, 0] = U_SS[0]  # EGR never moves (e.g. clipped shut for the whole run)
    with pytest.raises(IdentificationError, match="du_0"):
        ident(2, xt, ut, xv, uv)


def test_bad_shapes_and_config_raise():
    xt, ut = simulate(2, 19, n=200)
    with pytest.raises(InputError):
        ident(2, xt, ut[:, :1], xt, ut)
    with pytest.raises(InputError):
        ident(2, xt[:20], ut[:20], xt, ut)
    with pytest.raises(InputError):
        IdentConfig(refine="maybe")
    with pytest.raises(InputError):
        IdentConfig(max_spectral_radius=1.05)
    with pytest.raises(InputError):
        IdentConfig(cond_max="big")
    with pytest.raises(InputError, match="refine_mode"):
        IdentConfig.from_config({"refine_mode": "on"})
    assert IdentConfig.from_config({"refine": "off"}).refine == "off"


@pytest.mark.parametrize("m", [2, 3])
def test_rows_feed_lpv_from_table(m):
    rows = []
    results = {}
    for i, speed in enumerate((1000.0, 2000.0)):
        for j, fuel in enumerate((20.0, 60.0)):
            A = A_TRUE * (1 - 0.02 * (i + j))
            xt, ut = simulate(m, 20 + 2 * i + j, n=1500, A=A)
            xv, uv = simulate(m, 40 + 2 * i + j, n=1500, A=A)
            res = identify_point(xt, ut, xv, uv, X_SS, U_SS[:m], speed_rpm=speed, fuel_mm3=fuel)
            row = res.row()
            assert list(row) == point_row_columns(m)
            assert row["spectral_radius"] == pytest.approx(spectral_radius(res.A))
            assert row["fit_time_s"] > 0 and row["estimator"] in ("arx", "refined")
            rows.append(row)
            results[(speed, fuel)] = res
    df = pd.DataFrame(rows)
    assert not df[coefficient_columns(m)].isna().any().any()
    lpv = LPVModel.from_table(df)
    for (speed, fuel), res in results.items():
        loc = lpv.at(speed, fuel)
        np.testing.assert_allclose(loc.A, res.A, rtol=0, atol=1e-15)
        np.testing.assert_allclose(loc.B, res.B, rtol=0, atol=1e-15)
        np.testing.assert_allclose(loc.u_ss, U_SS[:m])
