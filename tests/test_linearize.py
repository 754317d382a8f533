"""The plant's discrete-time linearization (delay line included) and the closed-loop spectral
radius certificate: a known delayed loop against its own simulation, the plant's linearization
against small-step nonlinear simulations, the fixed point, and the slow wall modes."""

import math
from collections import deque

import numpy as np
import pytest

from airpath.control.certificate import (
    closed_loop_matrix,
    closed_loop_spectral_radius,
    open_loop_spectral_radius,
)
from airpath.engine.linearize import discrete_linearization, input_lags
from airpath.engine.model import OUT
from airpath.engine.simulate import Plant
from airpath.engine.steady_state import equilibrium
from airpath.errors import InputError

# --- the certificate on a first-order plant with an input delay ------------------------------
A_PLANT, B_PLANT = 0.9, 0.5  # x+ = a x + b u[k-d], y = x
K_STATIC = 1.5  # u = -K y: a - b K = 0.15 without the delay
KP, KI = 0.8, 0.4  # PI on e = -y: u = Kp e + I, I+ = I + Ki e


def delayed_first_order(d: int):
    """F (1+d, 1+d), G (1+d, 1), C (1, 1+d) with state [x, u[k-1], ..., u[k-d]]."""
    n = 1 + d
    F = np.zeros((n, n))
    G = np.zeros((n, 1))
    F[0, 0] = A_PLANT
    if d == 0:
        G[0, 0] = B_PLANT
    else:
        F[0, d] = B_PLANT
        G[1, 0] = 1.0
        for i in range(2, n):
            F[i, i - 1] = 1.0
    C = np.zeros((1, n))
    C[0, 0] = 1.0
    return F, G, C


def static_gain():
    return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[-K_STATIC]])


def pi_gain():
    return np.array([[1.0]]), np.array([[-KI]]), np.array([[1.0]]), np.array([[-KP]])


def simulated_growth_rate(d: int, controller: str, n: int = 200, m: int = 100, w: int = 20):
    """Growth per step of the loop's envelope, simulated as a difference equation with an
    explicit command history (no matrices): (max|x| over the last w / the same m steps earlier)
    ** (1/m)."""
    x, integ = 1.0, 0.0
    history = deque([0.0] * d)  # u[k-1], ..., u[k-d]
    xs = []
    for _ in range(n):
        xs.append(abs(x))
        e = -x
        if controller == "static":
            u = K_STATIC * e
        else:
            u = KP * e + integ
            integ += KI * e
        history.appendleft(u)
        x = A_PLANT * x + B_PLANT * history.pop()
    xs = np.array(xs)
    return (xs[n - w:].max() / xs[n - w - m:n - m].max()) ** (1.0 / m)


@pytest.mark.parametrize("controller", ["static", "pi"])
@pytest.mark.parametrize("d", [0, 1, 2, 3])
def test_spectral_radius_matches_the_simulated_loop(d, controller):
    F, G, C = delayed_first_order(d)
    ctrl = static_gain() if controller == "static" else pi_gain()
    rho = closed_loop_spectral_radius(F, G, C, *ctrl)
    rate = simulated_growth_rate(d, controller)
    assert rho == pytest.approx(rate, abs=0.01)
    assert (rho < 1.0) == (rate < 1.0)
    assert open_loop_spectral_radius(F) == pytest.approx(A_PLANT)


@pytest.mark.parametrize("controller", ["static", "pi"])
def test_the_delay_destabilizes_a_gain_that_is_stable_without_it(controller):
    ctrl = static_gain() if controller == "static" else pi_gain()
    rho = {d: closed_loop_spectral_radius(*delayed_first_order(d), *ctrl) for d in (0, 2)}
    assert rho[0] < 1.0 <= rho[2]
    # The simulated loop says the same: it decays without the delay and grows with it.
    assert simulated_growth_rate(0, controller) < 1.0 < simulated_growth_rate(2, controller)
    if controller == "static":
        # Analytic: z = a - b K without the delay; with d = 1, z^2 - a z + b K = 0 has complex
        # roots of modulus sqrt(b K).
        assert rho[0] == pytest.approx(abs(A_PLANT - B_PLANT * K_STATIC), abs=1e-12)
        rho1 = closed_loop_spectral_radius(*delayed_first_order(1), *ctrl)
        assert rho1 == pytest.approx(math.sqrt(B_PLANT * K_STATIC), abs=1e-12)


def test_closed_loop_matrix_blocks_and_shapes():
    F, G, C = delayed_first_order(2)
    Ac, Bc, Cc, Dc = pi_gain()
    A = closed_loop_matrix(F, G, C, Ac, Bc, Cc, Dc)
    assert A.shape == (4, 4)
    np.testing.assert_array_equal(A[:3, :3], F + G @ Dc @ C)
    np.testing.assert_array_equal(A[:3, 3:], G @ Cc)
    np.testing.assert_array_equal(A[3:, :3], Bc @ C)
    with pytest.raises(InputError, match="Dc"):
        closed_loop_matrix(F, G, C, Ac, Bc, Cc, np.zeros((2, 1)))
    with pytest.raises(InputError, match="G"):
        closed_loop_matrix(F, np.zeros((2, 1)), C, Ac, Bc, Cc, Dc)


# --- the plant's linearization ---------------------------------------------------------------
SPEED, FUEL, EGR, VGT = 2000.0, 40.0, 30.0, 64.0  # a feed-forward-like point of test_engine


@pytest.fixture(scope="module")
def point(params):
    return equilibrium(params, SPEED, FUEL, EGR, VGT)


@pytest.fixture(scope="module", params=[True, False], ids=["case_II", "case_I"])
def plant_and_lin(request, params, point):
    plant = Plant(params, transient=request.param)
    return plant, discrete_linearization(plant, point.x, SPEED, FUEL, EGR, VGT)


def test_state_layout_follows_the_delays(params, plant_and_lin):
    plant, lin = plant_and_lin
    h = plant.dt_s / plant.substeps
    l_egr = math.ceil(round(params.tau_degr / h) / plant.substeps)
    l_vgt = math.ceil(round(params.tau_dvgt / h) / plant.substeps)
    assert (lin.n_lag_egr, lin.n_lag_vgt) == (l_egr, l_vgt) == input_lags(plant)
    n_plant = 10 if plant.transient else 8  # Case I's walls are not states
    assert lin.F.shape == (n_plant + l_egr + l_vgt,) * 2
    assert lin.G.shape == (lin.n_states, 2) and lin.C.shape == (2, lin.n_states)
    assert len(lin.state_names) == lin.n_states
    assert ("t_we_k" in lin.state_names) == plant.transient
    # p_im [bar] is state 0 [Pa] / 1e5; the delayed commands do not enter the outputs.
    assert lin.y_ss[0] == pytest.approx(lin.s_ss[0] / 1e5, rel=1e-12)
    np.testing.assert_allclose(lin.C[0], np.eye(lin.n_states)[0] / 1e5, rtol=1e-8, atol=1e-15)
    assert np.all(lin.C[:, n_plant:] == 0.0)


def test_the_equilibrium_is_a_fixed_point_of_one_period(plant_and_lin, point):
    plant, lin = plant_and_lin
    assert lin.fixed_point_residual < 1e-9
    # Independently, through Plant.step: one period from the equilibrium moves nothing.
    state = plant.new_state(point.x)
    plant.step(state, SPEED, FUEL, EGR, VGT)
    scale = np.array([1e5, 1e5, 0.1, 0.1, 1e4, 10, 10, 10, 1e3, 1e3])
    assert np.max(np.abs(state.x[0] - point.x) / scale) < 1e-9
    np.testing.assert_allclose(lin.y_ss, [point.p_im_bar, point.x_egr], rtol=1e-12)


def test_a_state_that_is_not_held_by_the_inputs_is_rejected(params, point):
    plant = Plant(params, transient=True)
    with pytest.raises(InputError, match="equilibrium"):
        discrete_linearization(plant, point.x, SPEED, FUEL, EGR + 1.0, VGT)
    x = point.x.copy()
    x[0] *= 1.01  # p_im off its equilibrium
    with pytest.raises(InputError, match="p_im_pa"):
        discrete_linearization(plant, x, SPEED, FUEL, EGR, VGT)


def _responses(plant, lin, point, inp: int, du: float, n: int = 50, k0: int = 5):
    """Deviations (n, 2) of [p_im bar, x_egr] after a step du on input inp at sample k0: the
    nonlinear plant (Plant.simulate) and the linear model."""
    u = np.tile(lin.u_ss[:, None], (1, n))
    u[inp, k0:] += du
    out = plant.simulate(plant.new_state(point.x), np.full(n, SPEED), FUEL, u[0], u[1])[0]
    y_nl = np.c_[out[:, OUT["p_im_pa"]] / 1e5, out[:, OUT["x_egr"]]] - lin.y_ss
    s = np.zeros(lin.n_states)
    y_lin = np.empty((n, 2))
    for k in range(n):
        y_lin[k] = lin.C @ s
        s = lin.F @ s + lin.G @ (u[:, k] - lin.u_ss)
    return y_nl, y_lin


@pytest.mark.parametrize("inp,tau_name", [(0, "tau_degr"), (1, "tau_dvgt")], ids=["egr", "vgt"])
def test_linear_model_predicts_small_steps_of_the_plant(params, plant_and_lin, point, inp,
                                                        tau_name):
    plant, lin = plant_and_lin
    k0 = 5
    y_nl, y_lin = _responses(plant, lin, point, inp, 0.5, k0=k0)
    size = np.max(np.abs(y_nl), axis=0)
    assert np.all(size > 0)
    # A 0.5 % step: the linear model within 3 % of the response (the rest is the curvature).
    assert np.all(np.max(np.abs(y_nl - y_lin), axis=0) < 0.03 * size)
    # The odd part of +-0.5 % steps cancels the curvature: the Jacobian itself is checked.
    y_neg, _ = _responses(plant, lin, point, inp, -0.5, k0=k0)
    odd = 0.5 * (y_nl - y_neg)
    assert np.all(np.max(np.abs(odd - y_lin), axis=0) < 1e-3 * size)
    # The transport delay: the command of period k0 is first read in sub-step n_sub k0 + d,
    # i.e. in period k0 + floor(d / n_sub); the outputs move one sample later, not before.
    d = round(getattr(params, tau_name) / (plant.dt_s / plant.substeps))
    k_first = k0 + d // plant.substeps + 1
    for y in (y_nl, y_lin):
        assert np.all(np.abs(y[:k_first]) < 1e-12 * size)
        assert np.all(np.abs(y[k_first]) > 1e-3 * size)


def test_open_loop_is_stable_with_the_wall_modes_slowest(params, plant_and_lin):
    plant, lin = plant_and_lin
    rho = open_loop_spectral_radius(lin.F)
    tau_s = -lin.dt_s / math.log(rho)
    print(f"\nCase {'II' if plant.transient else 'I'} at {SPEED:g} rpm, {FUEL:g} mm^3: "
          f"n = {lin.n_states}, rho = {rho:.6f}, slowest time constant {tau_s:.2f} s")
    assert rho < 1.0
    eig = np.linalg.eigvals(lin.F)
    if plant.transient:
        # The cylinder wall relaxes to a state that depends on fuel only: its mode is exactly
        # exp(-dt / tau_cyl); the exhaust wall, between its conductances, is slower still.
        assert np.min(np.abs(eig - math.exp(-lin.dt_s / params.tau_cyl))) < 1e-8
        assert params.tau_cyl < tau_s < params.C_e / params.UA_o
    else:
        assert tau_s < params.tau_cyl / 2
