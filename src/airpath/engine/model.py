"""Compiled right-hand side of the mean-value diesel air-path model (Wahlstrom-Eriksson),
extended with wall temperatures.

State vector x (NX,) in SI units:
    0 p_im [Pa]   1 p_em [Pa]   2 X_Oim [-]   3 X_Oem [-]   4 w_t [rad/s]
    5 u_egr1 [% open]   6 u_egr2 [% open]   7 u_vgt [% OPEN, 20..100]
    8 T_we [K] exhaust-side wall    9 T_wc [K] cylinder wall
Inputs: engine speed n_e [rpm], fuel u_delta [mg/cycle/cyl], and the (already delayed)
actuator commands u_egr [% open] and u_vgt [% open].

Case I (``transient=False``): the walls are algebraic, at the steady state of their heat
balances for the present gas conditions, and their states are not integrated. Case II
(``transient=True``): the walls are states. Both share every steady state by construction.
The parameter vector p comes from ``EngineParams.to_vector`` (PARAM_NAMES, then DERIVED_NAMES).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from airpath import kernel_cache  # noqa: F401  (before the first njit: docs/numba-cache-key.md)

# Parameter order of the vector the kernels read (EngineParams.to_vector follows it). It is
# spelled out here, not imported: params.py does not import numba, so an edit there would not
# reach the kernels' cache stamp (airpath.kernel_cache).
PARAM_NAMES = (
    "c_pa",
    "c_pe",
    "R_a",
    "R_e",
    "c_va",
    "gamma_a",
    "gamma_e",
    "gamma_c",
    "T_amb",
    "p_amb",
    "T_im",
    "V_im",
    "V_em",
    "r_c",
    "V_d",
    "q_HV",
    "AFs",
    "n_cyl",
    "X_Oc",
    "c_vol1",
    "c_vol2",
    "c_vol3",
    "eta_sc",
    "x_cv",
    "eta_igch",
    "c_fr1",
    "c_fr2",
    "c_fr3",
    "A_egrmax",
    "c_egr1",
    "c_egr2",
    "c_egr3",
    "Pi_egropt",
    "K_egr",
    "tau_egr1",
    "tau_egr2",
    "tau_degr",
    "A_vgtmax",
    "R_t",
    "BSR_opt",
    "c_m1",
    "c_m2",
    "c_m3",
    "w_tlin",
    "c_mlin",
    "turbine_eff_smooth",
    "c_m_band",
    "K_t",
    "c_f1",
    "c_f2",
    "c_vgt1",
    "c_vgt2",
    "eta_tmmax",
    "tau_vgt",
    "tau_dvgt",
    "R_c",
    "c_psi2",
    "c_phi2",
    "c_wpsi1",
    "c_wpsi2",
    "c_wpsi3",
    "c_wphi1",
    "c_wphi2",
    "c_wphi3",
    "Q_c11",
    "Q_c12",
    "Q_c22",
    "eta_cmax",
    "W_copt",
    "pi_copt",
    "c_pi",
    "J_t",
    "UA_e",
    "UA_o",
    "C_e",
    "T_cool",
    "beta_cyl",
    "R_cyl",
    "g_cyl",
    "tau_cyl",
    "fuel_density",
    "piston_speed_scale",
)
_P = {name: i for i, name in enumerate(PARAM_NAMES)}
# Powers of parameters alone, after PARAM_NAMES in the same vector: the right-hand side took
# three pow() calls for them at each evaluation (docs/plant-constant-powers.md).
DERIVED_NAMES = ("r_c^(1-gamma_c)", "r_c^(gamma_a-1)", "r_c^(1-gamma_a)")
N_PARAMS = len(PARAM_NAMES) + len(DERIVED_NAMES)
RC_POW_IG, RC_POW_GA1, RC_POW_1GA = range(len(PARAM_NAMES), N_PARAMS)


NX = 10
IP_IM, IP_EM, IX_OIM, IX_OEM, IW_T, IU_EGR1, IU_EGR2, IU_VGT, IT_WE, IT_WC = range(NX)

OUTPUT_NAMES = (
    "p_im_pa",
    "p_em_pa",
    "x_egr",
    "w_c_kg_s",
    "w_egr_kg_s",
    "w_t_kg_s",
    "w_ei_kg_s",
    "w_f_kg_s",
    "torque_nm",
    "lambda",
    "t_e_k",
    "t_em_k",
    "t_we_k",
    "t_wc_k",
    "turbo_speed_rad_s",
    "eta_c",
    "eta_t",
    "pi_c",
    "u_egr_act_pct",
    "u_vgt_open_act_pct",
    "x_r",
    "t_1_k",
    "x_o_im",
    "x_o_em",
)
NY = len(OUTPUT_NAMES)
OUT = {name: i for i, name in enumerate(OUTPUT_NAMES)}

# Fixed-point sweeps for the residual-gas fraction x_r and the charge temperature T_1: each
# sweep contracts the error by about x_r (~0.03), so five sweeps are at machine precision.
N_FIXED_POINT = 5

# Parameter indices, frozen into the compiled code.
C_PA, C_PE, R_A, R_E, C_VA = _P["c_pa"], _P["c_pe"], _P["R_a"], _P["R_e"], _P["c_va"]
GAMMA_A, GAMMA_E, GAMMA_C = _P["gamma_a"], _P["gamma_e"], _P["gamma_c"]
T_AMB, P_AMB, T_IM, V_IM, V_EM = _P["T_amb"], _P["p_amb"], _P["T_im"], _P["V_im"], _P["V_em"]
R_C_CR, V_D, Q_HV, AFS, N_CYL, X_OC = (
    _P["r_c"],
    _P["V_d"],
    _P["q_HV"],
    _P["AFs"],
    _P["n_cyl"],
    _P["X_Oc"],
)
C_VOL1, C_VOL2, C_VOL3 = _P["c_vol1"], _P["c_vol2"], _P["c_vol3"]
ETA_SC, X_CV, ETA_IGCH = _P["eta_sc"], _P["x_cv"], _P["eta_igch"]
C_FR1, C_FR2, C_FR3 = _P["c_fr1"], _P["c_fr2"], _P["c_fr3"]
A_EGRMAX, C_EGR1, C_EGR2, C_EGR3 = _P["A_egrmax"], _P["c_egr1"], _P["c_egr2"], _P["c_egr3"]
PI_EGROPT, K_EGR, TAU_EGR1, TAU_EGR2 = _P["Pi_egropt"], _P["K_egr"], _P["tau_egr1"], _P["tau_egr2"]
A_VGTMAX, R_T, BSR_OPT = _P["A_vgtmax"], _P["R_t"], _P["BSR_opt"]
C_M1, C_M2, C_M3, W_TLIN, C_MLIN = _P["c_m1"], _P["c_m2"], _P["c_m3"], _P["w_tlin"], _P["c_mlin"]
TURBINE_EFF_SMOOTH, C_M_BAND = _P["turbine_eff_smooth"], _P["c_m_band"]
K_T, C_F1, C_F2, C_VGT1, C_VGT2 = _P["K_t"], _P["c_f1"], _P["c_f2"], _P["c_vgt1"], _P["c_vgt2"]
ETA_TMMAX, TAU_VGT = _P["eta_tmmax"], _P["tau_vgt"]
R_COMP, C_PSI2, C_PHI2 = _P["R_c"], _P["c_psi2"], _P["c_phi2"]
C_WPSI1, C_WPSI2, C_WPSI3 = _P["c_wpsi1"], _P["c_wpsi2"], _P["c_wpsi3"]
C_WPHI1, C_WPHI2, C_WPHI3 = _P["c_wphi1"], _P["c_wphi2"], _P["c_wphi3"]
Q_C11, Q_C12, Q_C22 = _P["Q_c11"], _P["Q_c12"], _P["Q_c22"]
ETA_CMAX, W_COPT, PI_COPT, C_PI, J_T = (
    _P["eta_cmax"],
    _P["W_copt"],
    _P["pi_copt"],
    _P["c_pi"],
    _P["J_t"],
)
UA_E, UA_O, C_E, T_COOL = _P["UA_e"], _P["UA_o"], _P["C_e"], _P["T_cool"]
BETA_CYL, R_CYL, G_CYL, TAU_CYL = _P["beta_cyl"], _P["R_cyl"], _P["g_cyl"], _P["tau_cyl"]
PISTON_SPEED_SCALE = _P["piston_speed_scale"]

_jit = nb.njit(cache=True, fastmath=False, error_model="numpy")


@_jit
def _clip(v, lo, hi):
    return lo if v < lo else (hi if v > hi else v)


@_jit
def smooth_ramp(x, d):
    """max(x, 0) smoothed over |x| < d: the ramp convolved with the biweight kernel
    15/(16 d) (1 - (t/d)^2)^2. Exactly 0 for x <= -d and exactly x for x >= d; C3 (its second
    derivative is the kernel); nondecreasing. d <= 0 gives the plain ramp."""
    if x >= d:
        return x
    if x <= -d:
        return 0.0
    u = x / d
    u2 = u * u
    # d r(u), r(u) = (u + 1)/2 + 15/16 (u^2/2 - u^4/6 + u^6/30 - 11/30): r(-1) = 0, r(1) = 1
    poly = u2 * (0.5 - u2 * (1.0 / 6.0 - u2 / 30.0)) - 11.0 / 30.0
    return d * (0.5 * (u + 1.0) + 0.9375 * poly)


@_jit
def turbine_c_m(w_t, p):
    """The turbine-efficiency curvature c_m(w_t) [-] of eta_t = eta_tmmax - c_m (BSR - BSR_opt)^2.

    Published fit (flag turbine_eff_smooth = 0): c_m = 0 below c_m2, a linear ramp to c_mlin at
    w_tlin, then c_m1 (w_t - c_m2)^c_m3. With x = w_t - c_m2 and x_lin = w_tlin - c_m2 it equals
    c_m1 max(x, x_lin)^c_m3 * clip(x / x_lin, 0, 1) (c_m1 x_lin^c_m3 = c_mlin). The smooth form
    (flag 1) replaces both max(., 0) ramps in that product by ``smooth_ramp`` of half-width
    c_m_band: identical to the published fit for w_t <= c_m2 - c_m_band and w_t >= w_tlin +
    c_m_band, C3 and nondecreasing in between (docs/turbine-efficiency-smoothing.md)."""
    x = w_t - p[C_M2]
    x_lin = p[W_TLIN] - p[C_M2]
    if p[TURBINE_EFF_SMOOTH] > 0.5:
        d = p[C_M_BAND]
        r_hi = smooth_ramp(x - x_lin, d)
        return p[C_M1] * (x_lin + r_hi) ** p[C_M3] * (smooth_ramp(x, d) - r_hi) / x_lin
    if x <= 0.0:
        return 0.0
    if x >= x_lin:
        return p[C_M1] * x ** p[C_M3]
    return p[C_MLIN] * x / x_lin


@_jit
def kernel_parameters(values):
    """The vector the kernels read, (N_PARAMS,): values (PARAM_NAMES order) and DERIVED_NAMES
    after them, computed by the same compiled pow() the right-hand side called for them."""
    p = np.empty(N_PARAMS)
    p[:RC_POW_IG] = values   # one value per PARAM_NAMES entry (a size error otherwise)
    p[RC_POW_IG] = p[R_C_CR] ** (1.0 - p[GAMMA_C])
    p[RC_POW_GA1] = p[R_C_CR] ** (p[GAMMA_A] - 1.0)
    p[RC_POW_1GA] = p[R_C_CR] ** (1.0 - p[GAMMA_A])
    return p


@_jit
def rhs(x, n_e, u_delta, u_egr_cmd, u_vgt_cmd, p, transient, dx, y):
    """Evaluate dx/dt (written into dx, (NX,)) and the algebraic outputs (into y, (NY,)).

    n_e [rpm], u_delta [mg/cycle/cyl], u_egr_cmd [% open], u_vgt_cmd [% open] (delayed).
    """
    p_im = max(x[IP_IM], 1.0e4)
    p_em = max(x[IP_EM], 1.0e4)
    x_oim = _clip(x[IX_OIM], 0.0, 1.0)
    x_oem = _clip(x[IX_OEM], 0.0, 1.0)
    w_t = max(x[IW_T], 100.0)
    t_im = p[T_IM]
    gam_a = p[GAMMA_A]

    # --- cylinder: flows, lambda, torque --------------------------------------------------
    n_piston = max(n_e, 0.0) * p[PISTON_SPEED_SCALE]
    eta_vol = p[C_VOL1] * math.sqrt(p_im) + p[C_VOL2] * math.sqrt(n_piston) + p[C_VOL3]
    w_ei = eta_vol * p_im * n_e * p[V_D] / (120.0 * p[R_A] * t_im)
    w_f = 1.0e-6 * u_delta * n_e * p[N_CYL] / 120.0
    w_eo = w_f + w_ei
    of_s = p[AFS] * p[X_OC]
    lam = w_ei * x_oim / (w_f * of_s) if w_f > 1e-9 else 1.0e3
    lam = min(lam, 1.0e3)
    x_oe = max(0.0, (w_ei * x_oim - w_f * of_s) / w_eo)
    w_ig = (
        p[ETA_IGCH]
        * min(1.0, lam)
        * (1.0 - p[RC_POW_IG])
        * u_delta
        * p[Q_HV]
        * 1.0e-6
        * p[N_CYL]
    )
    w_pump = p[V_D] * (p_em - p_im)
    nn = n_piston / 1000.0
    w_fric = p[V_D] * 1.0e5 * (p[C_FR1] * nn * nn + p[C_FR2] * nn + p[C_FR3])
    torque = (w_ig - w_pump - w_fric) / (4.0 * math.pi)

    # --- exhaust temperature: fixed point in x_r and T_1 -----------------------------------
    pi_e = p_em / p_im
    rc_g = p[RC_POW_GA1]
    x_r = 0.0
    t_1 = t_im
    t_e = t_im
    for _ in range(N_FIXED_POINT):
        q_in = w_f * p[Q_HV] * (1.0 - x_r) / w_eo
        x_p = 1.0 + q_in * p[X_CV] / (p[C_VA] * t_1 * rc_g)
        x_v = 1.0 + q_in * (1.0 - p[X_CV]) / (p[C_PA] * (q_in * p[X_CV] / p[C_VA] + t_1 * rc_g))
        x_r = _clip(pi_e ** (1.0 / gam_a) * x_p ** (-1.0 / gam_a) / (p[R_C_CR] * x_v), 0.0, 1.0)
        t_e = (
            p[ETA_SC]
            * pi_e ** (1.0 - 1.0 / gam_a)
            * p[RC_POW_1GA]
            * x_p ** (1.0 / gam_a - 1.0)
            * (q_in * ((1.0 - p[X_CV]) / p[C_PA] + p[X_CV] / p[C_VA]) + t_1 * rc_g)
        )
        t_e = min(t_e, 1500.0)
        t_1 = max(273.0, x_r * t_e + (1.0 - x_r) * t_im)

    # --- walls: cylinder wall shifts the exhaust temperature, exhaust wall absorbs heat ----
    t_wc_ss = p[T_COOL] + p[R_CYL] * p[BETA_CYL] * w_f * p[Q_HV]
    t_wc = x[IT_WC] if transient else t_wc_ss
    t_e_out = t_e - p[G_CYL] * (t_wc_ss - t_wc)
    cap_flow = w_eo * p[C_PE]
    a_wall = math.exp(-p[UA_E] / cap_flow)
    if transient:
        t_we = x[IT_WE]
    else:
        g_gas = cap_flow * (1.0 - a_wall)
        t_we = (g_gas * t_e_out + p[UA_O] * p[T_AMB]) / (g_gas + p[UA_O])
    t_em = t_we + (t_e_out - t_we) * a_wall

    # --- EGR valve ------------------------------------------------------------------------
    u_act = _clip(p[K_EGR] * x[IU_EGR1] - (p[K_EGR] - 1.0) * x[IU_EGR2], 0.0, 100.0)
    v = min(u_act, -p[C_EGR2] / (2.0 * p[C_EGR1]))
    f_egr = max(0.0, p[C_EGR1] * v * v + p[C_EGR2] * v + p[C_EGR3])
    pi_egr = _clip(p_im / p_em, p[PI_EGROPT], 1.0)
    psi_egr = 1.0 - ((1.0 - pi_egr) / (1.0 - p[PI_EGROPT]) - 1.0) ** 2
    w_egr = p[A_EGRMAX] * f_egr * p_em * psi_egr / math.sqrt(t_em * p[R_E])

    # --- turbine with VGT -----------------------------------------------------------------
    u_vgt = _clip(x[IU_VGT], 20.0, 100.0)
    pi_t = min(p[P_AMB] / p_em, 0.9999)
    arg = (u_vgt - p[C_VGT2]) / p[C_VGT1]
    f_vgt = max(0.0, p[C_F2] + p[C_F1] * math.sqrt(max(0.0, 1.0 - arg * arg)))
    w_tur = p[A_VGTMAX] * p_em * f_vgt * math.sqrt(1.0 - pi_t ** p[K_T]) / math.sqrt(t_em * p[R_E])
    gam_e = p[GAMMA_E]
    exp_t = 1.0 - pi_t ** (1.0 - 1.0 / gam_e)
    bsr = _clip(p[R_T] * w_t / math.sqrt(2.0 * p[C_PE] * t_em * exp_t), 0.0, 2.0 * p[BSR_OPT])
    c_m = turbine_c_m(w_t, p)
    eta_t = _clip(p[ETA_TMMAX] - c_m * (bsr - p[BSR_OPT]) ** 2, 0.2, 1.0)
    power_t = w_tur * p[C_PE] * t_em * exp_t * eta_t

    # --- compressor -----------------------------------------------------------------------
    pi_c = max(p_im / p[P_AMB], 1.0)
    head = pi_c ** (1.0 - 1.0 / gam_a) - 1.0
    r_c = p[R_COMP]
    psi_c = 2.0 * p[C_PA] * p[T_AMB] * head / (r_c * r_c * w_t * w_t)
    c_psi1 = p[C_WPSI1] * w_t * w_t + p[C_WPSI2] * w_t + p[C_WPSI3]
    c_phi1 = max(0.1, p[C_WPHI1] * w_t * w_t + p[C_WPHI2] * w_t + p[C_WPHI3])
    d_psi = psi_c - p[C_PSI2]
    phi_c = max(0.0, p[C_PHI2] + math.sqrt(max(0.0, 1.0 - c_psi1 * d_psi * d_psi) / c_phi1))
    w_c = max(1.0e-4, p[P_AMB] * math.pi * r_c**3 * w_t * phi_c / (p[R_A] * p[T_AMB]))
    chi1 = w_c - p[W_COPT]
    chi2 = (pi_c - 1.0) ** p[C_PI] - p[PI_COPT]
    eta_c = max(
        0.2,
        p[ETA_CMAX]
        - (p[Q_C11] * chi1 * chi1 + 2.0 * p[Q_C12] * chi1 * chi2 + p[Q_C22] * chi2 * chi2),
    )
    power_c = w_c * p[C_PA] * p[T_AMB] * head / eta_c

    # --- derivatives ----------------------------------------------------------------------
    dx[IP_IM] = p[R_A] * t_im / p[V_IM] * (w_c + w_egr - w_ei)
    dx[IP_EM] = p[R_E] * t_em / p[V_EM] * (w_eo - w_tur - w_egr)
    dx[IX_OIM] = (
        p[R_A] * t_im / (p_im * p[V_IM]) * ((x_oem - x_oim) * w_egr + (p[X_OC] - x_oim) * w_c)
    )
    dx[IX_OEM] = p[R_E] * t_em / (p_em * p[V_EM]) * (x_oe - x_oem) * w_eo
    dx[IW_T] = (power_t - power_c) / (p[J_T] * w_t)
    dx[IU_EGR1] = (u_egr_cmd - x[IU_EGR1]) / p[TAU_EGR1]
    dx[IU_EGR2] = (u_egr_cmd - x[IU_EGR2]) / p[TAU_EGR2]
    dx[IU_VGT] = (u_vgt_cmd - x[IU_VGT]) / p[TAU_VGT]
    if transient:
        dx[IT_WE] = (cap_flow * (t_e_out - t_em) - p[UA_O] * (t_we - p[T_AMB])) / p[C_E]
        dx[IT_WC] = (t_wc_ss - t_wc) / p[TAU_CYL]
    else:
        dx[IT_WE] = 0.0
        dx[IT_WC] = 0.0

    y[0] = p_im
    y[1] = p_em
    y[2] = min(w_egr / (w_c + w_egr), 0.9)
    y[3] = w_c
    y[4] = w_egr
    y[5] = w_tur
    y[6] = w_ei
    y[7] = w_f
    y[8] = torque
    y[9] = lam
    y[10] = t_e
    y[11] = t_em
    y[12] = t_we
    y[13] = t_wc
    y[14] = w_t
    y[15] = eta_c
    y[16] = eta_t
    y[17] = pi_c
    y[18] = u_act
    y[19] = u_vgt
    y[20] = x_r
    y[21] = t_1
    y[22] = x_oim
    y[23] = x_oem


def evaluate(x, n_e, u_delta, u_egr_cmd, u_vgt_cmd_open, params_vec, transient=True):
    """Python-friendly wrapper: returns (dx (NX,), y (NY,)) for one engine."""
    dx = np.empty(NX)
    y = np.empty(NY)
    rhs(
        np.asarray(x, dtype=np.float64),
        float(n_e),
        float(u_delta),
        float(u_egr_cmd),
        float(u_vgt_cmd_open),
        params_vec,
        bool(transient),
        dx,
        y,
    )
    return dx, y


# --- integrator and equilibrium kernels (same file: see PARAM_NAMES) ----------------------
@nb.njit(cache=True)
def rk4_substeps(x, buf, pos, n_sub, h, n_e, u_delta, u_egr, u_vgt, p, transient, d_egr, d_vgt,
                 k1, k2, k3, k4, xt, y, y0):
    """Advance one engine by n_sub RK4 steps of h seconds. buf (2, L) ring of commands;
    returns the new ring position. y0 (NY,) gets the outputs at the start (the first stage's:
    the delayed commands enter only the actuators' derivatives, not the outputs)."""
    ring = buf.shape[1]
    for j in range(n_sub):
        buf[0, pos % ring] = u_egr
        buf[1, pos % ring] = u_vgt
        ue = buf[0, (pos - d_egr) % ring]
        uv = buf[1, (pos - d_vgt) % ring]
        pos += 1
        rhs(x, n_e, u_delta, ue, uv, p, transient, k1, y)
        if j == 0:
            y0[:] = y
        for i in range(NX):
            xt[i] = x[i] + 0.5 * h * k1[i]
        rhs(xt, n_e, u_delta, ue, uv, p, transient, k2, y)
        for i in range(NX):
            xt[i] = x[i] + 0.5 * h * k2[i]
        rhs(xt, n_e, u_delta, ue, uv, p, transient, k3, y)
        for i in range(NX):
            xt[i] = x[i] + h * k3[i]
        rhs(xt, n_e, u_delta, ue, uv, p, transient, k4, y)
        for i in range(NX):
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return pos


@nb.njit(cache=True)
def series_one(
    x, buf, pos, n_sub, h, speed, fuel_mg, u_egr, u_vgt, p, transient, d_egr, d_vgt, out
):
    k1 = np.empty(NX)
    k2 = np.empty(NX)
    k3 = np.empty(NX)
    k4 = np.empty(NX)
    xt = np.empty(NX)
    y = np.empty(NY)
    for k in range(speed.size):
        pos = rk4_substeps(x, buf, pos, n_sub, h, speed[k], fuel_mg[k], u_egr[k], u_vgt[k], p,
                           transient, d_egr, d_vgt, k1, k2, k3, k4, xt, y, out[k])
    return pos


@nb.njit(cache=True, parallel=True)
def series_batch(
    X, BUF, pos, n_sub, h, speed, fuel_mg, u_egr, u_vgt, p, transient, d_egr, d_vgt, out
):
    for e in nb.prange(X.shape[0]):
        series_one(X[e], BUF[e], pos, n_sub, h, speed[e], fuel_mg[e], u_egr[e], u_vgt[e], p,
                   transient, d_egr, d_vgt, out[e])
    return pos + n_sub * speed.shape[1]


@nb.njit(cache=True)
def step_one(x, buf, pos, n_sub, h, n_e, u_delta, u_egr, u_vgt, p, transient, d_egr, d_vgt, y):
    """One controller period of one engine (series_one of one sample); y (NY,) gets the
    outputs at its start."""
    return series_one(x, buf, pos, n_sub, h, np.full(1, n_e), np.full(1, u_delta),
                      np.full(1, u_egr), np.full(1, u_vgt), p, transient, d_egr, d_vgt,
                      y.reshape((1, y.size)))


@nb.njit(cache=True)
def outputs_one(x, n_e, u_delta, p, transient, y):
    dx = np.empty(NX)
    # The delayed commands only enter the actuator derivatives, not the outputs.
    rhs(x, n_e, u_delta, 0.0, 0.0, p, transient, dx, y)


@nb.njit(cache=True)
def full_state(z, u_egr, u_vgt_open, x):
    x[IP_IM] = z[0]
    x[IP_EM] = z[1]
    x[IX_OIM] = z[2]
    x[IX_OEM] = z[3]
    x[IW_T] = z[4]
    x[IU_EGR1] = u_egr
    x[IU_EGR2] = u_egr
    x[IU_VGT] = u_vgt_open
    x[IT_WE] = 0.0
    x[IT_WC] = 0.0


@nb.njit(cache=True)
def gas_residual(z, n_e, u_delta, u_egr, u_vgt_open, p, y):
    x = np.empty(NX)
    dx = np.empty(NX)
    full_state(z, u_egr, u_vgt_open, x)
    rhs(x, n_e, u_delta, u_egr, u_vgt_open, p, False, dx, y)
    r = np.empty(5)
    r[0] = dx[IP_IM]
    r[1] = dx[IP_EM]
    r[2] = dx[IX_OIM]
    r[3] = dx[IX_OEM]
    r[4] = dx[IW_T]
    return r
