# The full study: 11 x 9 operating points, 600 s cycle windows, N = 50 at 20 ms.
# Every value is checked against workflow/schemas/config.schema.yaml before any job runs.

results_dir: results           # every artefact and log lands below this folder

engine:
  parameters_file: resources/engine/parameters.csv  # published Wahlstrom-Eriksson set (13 L)
  displacement_l: 4.5          # rescaled engine (docs/plant-model.md)
  n_cyl: 4
  rated_speed_rpm: 2800
  idle_speed_rpm: 800
  governor_cutoff_rpm: 3000    # full-load torque falls linearly to zero above the grid
  fuel_density_mg_per_mm3: 0.83
  turbine_efficiency: smooth   # smooth | published (docs/turbine-efficiency-smoothing.md)
  thermal:                     # wall-temperature model (Case I algebraic, Case II states)
    UA_e_W_per_K: 104.6
    UA_o_W_per_K: 41.8
    C_e_J_per_K: 3500.0
    T_cool_K: 363.0
    beta: 0.15
    R_cyl_K_per_W: 0.003
    g_cyl: 0.3
    tau_cyl_s: 10.0
  overrides: {}                # any engine parameter by name (SI), after rescaling

numerics:
  dt_control_s: 0.02           # controller and identification sample period
  substeps: 4                  # RK4 steps per period (5 ms)

grid:
  speed_rpm: [800, 1000, 1200, 1400, 1600, 1800, 2000, 2200, 2400, 2600, 2800]
  fuel_mm3: [10, 20, 30, 40, 50, 60, 70, 80, 90]

setpoints:
  x_egr_low_speed_low_fuel: 0.15
  x_egr_low_speed_high_fuel: 0.02
  x_egr_high_speed_low_fuel: 0.25
  x_egr_high_speed_high_fuel: 0.05
  lambda_min: 1.3
  vgt_closed_low_speed_low_fuel_pct: 70.0
  vgt_closed_low_speed_high_fuel_pct: 90.0
  vgt_closed_high_speed_low_fuel_pct: 50.0
  vgt_closed_high_speed_high_fuel_pct: 65.0
  egr_min_pct: 2.0
  egr_max_pct: 50.0
  vgt_min_pct: 5.0
  vgt_max_pct: 92.0

step_comparison:               # the study's Figs. 2-3 on this engine
  speed_rpm: 2000
  fuel_mm3: 40
  duration_s: 440
  schedule:                    # offsets from the start point (its feed-forward) from t_s on
    - {t_s: 10, delta_u_egr_pct: 10}
    - {t_s: 20, delta_u_vgt_pct: 10}
    - {t_s: 30, delta_u_egr_pct: 0, delta_u_vgt_pct: 0}
    - {t_s: 40, delta_fuel_mm3: 20}
    - {t_s: 240, delta_fuel_mm3: 20, delta_speed_rpm: 400}

cycles:                        # name -> normalized table (time_s,speed_pct,torque_pct)
  whtc:
    file: resources/cycles/whtc.csv
    regulation: whtc
  # The US heavy-duty FTP table is not shipped (no faithful copy exists here). To add it:
  # ftp:
  #   file: /path/to/ftp_hd_transient.csv
  #   regulation: ftp

cycle_options:
  motoring: minus_40pct        # motoring torque -40 % of full load, the only rule (the engine
                               # model has no motoring curve); the fuel of overrun and
                               # motoring points is the grid's lowest fuel

excitation:                    # random steps around each point's steady state, 20 ms samples
  duration_s: 60               # per point and split (train, val)
  step_fraction: 0.1           # about 10 % of the steady-state magnitude
  min_abs_step_egr_pct: 2.0    # floors, so an input near 0 is still excited
  min_abs_step_vgt_pct: 2.0
  min_abs_step_fuel_mm3: 1.0
  hold_min_s: 0.4
  hold_max_s: 3.0
  distribution: sign           # sign: +-step_fraction; uniform: anywhere in between
  seed_train: 1
  seed_val: 2

ident:
  refine: auto                 # off | on | auto (keep free-run refinement if validation improves)
  arx_backend: sysidentpy      # sysidentpy (cross-checked against lstsq) | lstsq
  max_nfev: 100
  structure: delayed           # structure of record: delayed | first_order (the study's); both
                               # are identified and validated, controllers use first_order
                               # until the delay-aware MPC (docs/model-structure.md)
  max_delay_samples: 5         # delayed structure search: per input a delay 0..5 samples,
  max_taps: 2                  #   1..2 taps, and 1..2 state lags
  max_state_lags: 2
  ridge_lambdas: [0.0, 0.001, 0.01, 0.1, 1.0]  # ridge toward the neighbours' estimate (zero
                               # coupling); the strongest within ridge_margin of the best
  ridge_margin: 0.01           #   validation error is kept (docs/identification-ridge.md)
  ridge_scales: [0.1, 0.05, 5.0, 5.0, 5.0]  # deviations the model is used at: p_im [bar],
                               # x_egr [-], EGR [%], VGT [%], fuel [mm3]
  score: h50                   # ridge weight and refinement chosen on: h50 (1 s-ahead error,
                               # the MPC's) | freerun (the study's) | freerun_h50

validation:                    # open loop over each cycle (the study's Table I)
  perturbation_fraction: 0.05  # +-5 % random perturbation of EGR and VGT at every step
  seed: 7
  window_s: [0, 1800]          # seconds from the cycle's start (clipped to its length)

figures:
  ident_point: {speed_rpm: 2000, fuel_mm3: 60}   # per-point validation figure (Models A, C)
  ahead_model: B                                # 1 s-ahead predictions of both structures
  ahead_points: [{speed_rpm: 1200, fuel_mm3: 20}, {speed_rpm: 2400, fuel_mm3: 80}]

mpc:                           # the study's rate-based MPC (Section III)
  horizon: 50                  # N, steps of numerics.dt_control_s (the MPC's period)
  x_min: [0.9, 0.0]            # soft state bounds: p_im [bar], x_egr [-]
  x_max: [3.5, 0.5]
  u_min: [0.0, 0.0]            # hard input bounds: EGR [% open], VGT [% closed]
  u_max: [100.0, 100.0]
  slack_weight: 1.0e+4         # mu on eps' eps
  model_refresh_tol: 0.1       # refresh A, B, P only when rho moved this fraction of a cell
                               # (20 rpm, 1 mm3): 18 % of the benchmark's steps; tracking
                               # -0.1 / +0.2 % vs every step (benchmarks/mpc_step.py)
  osqp: {}                     # overrides of the real-time OSQP defaults (airpath.mpc.config)
  structure: delayed           # prediction model: delayed (transport delays and lags of the
                               # identified models) | first_order (the study's)
  fuel_disturbance: true       # Model C: the measured fuel change enters the prediction
                               # (the study's form leaves the fuel column inert)
  preview_s: 0.0               # reference preview [s] of the study's MPCs: 0, they are causal
                               # (checked); MPC-A with preview is its own row, mpc_A_preview,
                               # with closed_loop.preview_s (docs/mpc-preview.md)
  estimator:                   # state estimate fed to the QP (docs/mpc-state-estimate.md)
    kind: kalman               # kalman (on the rate-based model) | difference (the study's)
    measurement_std: [0.005, 0.005]   # p_im [bar], x_egr [-]
    process_std: [0.002, 0.002]       # per sample, on the rate dx
  feedforward:                 # what the feedback builds on (docs/mpc-dynamic-feedforward.md):
    kind: static               # model: the LPV model in a model loop under its own LQR, which
    q_p_im: 10000.0            # uses the actuators' full authority when the targets or the
    q_x_egr: 1000.0            # operating point move (open loop: it cannot destabilise the
    r_egr: 1.0                 # feedback) | static: the study's look-up table alone.
    r_vgt: 0.01                # Weights [1/bar^2, 1/(-)^2, 1/%^2] of the model loop's LQR.
                               # static (the study's table): the model loop traded x_egr for
                               # p_im and slowed the tip-in (the note has the numbers)
    reference: []              # outputs whose feedback reference is the model loop's response
                               # (none: the feedback tracks the targets)

tuning:                        # the study's Section IV, automated
  desired:                     # G(z): time constant and overshoot of the desired response,
    p_im: {tau_s: 0.8, overshoot_pct: 2.0}    # the tracking objective (t90 1.8 s)
    x_egr: {tau_s: 0.5, overshoot_pct: 2.0}   # (t90 1.1 s)
  spec:                        # what "meets the specification" means (the study: < 2 s, < 5 %)
    t90_max_s: {p_im: 2.0, x_egr: 2.0}
    overshoot_max_pct: {p_im: 5.0, x_egr: 5.0}
  regions:
    speed_threshold_rpm: 1700
    fuel_threshold_mm3: 50
    x_egr_threshold: 0.15
  points_per_region: 2         # representative points (centroid, then farthest)
  fuel_step_mm3: 10            # fuel steps up and down from the nominal fuel
  min_step: {p_im: 0.02, x_egr: 0.01}   # smaller target changes are not scored
  t_before_s: 0.5
  t_after_s: 5.0
  x_egr_scale: 10.0            # an x_egr error of 0.01 weighs like 0.1 bar of p_im at priority 1
  p_im_scale_bar: 0.1          # the normalized search: q_p_im = 1 / 0.1^2, so r = 1 makes a
                               # move of 1 % per sample cost like a 0.1 bar p_im error
  cycle:                       # cycle data in the objective (docs/calibration-objective.md)
    cycle: whtc
    segment_s: [1200, 1800]    # the only part of a cycle the calibration sees; must be
                               # disjoint from closed_loop.window_s (checked)
    window_s: 30               # scored seconds per window, after
    warm_up_s: 2               # unscored seconds (the loop starts at the equilibrium)
    n_windows: 2               # per region: the windows with most samples in the region
    weight: 1.0                # of the error ratio against feed-forward only's
    travel_weight: 0.1         # per unit of actuator travel ratio above the causal limit's
                               # over the same windows (what the engine needs; the limit of
                               # closed_loop.cycle_limits over segment_s)
    travel_max_ratio: 1.25     # constraint: travel <= 1.25 x the causal limit's, per actuator
    violation_weight: 10.0     # per mean soft-bound violation (0.1 bar, 0.01 x_egr units)
    norm_p: 4                  # the error ratios' 4-norm over the outputs: leans on the worse
    error_max_ratio: 1.0       # constraint: neither output's error above feed-forward only's
                               # (without it the search traded x_egr away: x_egr priority at
                               # its lower bound in 9 of 18 pairs, x_egr +5 to +27 % over ff
                               # only on WHTC 0-600 s)
    step_violation_weight: 0.05   # the fuel steps' spec violations as a soft cost (no weight
                               # set meets them all, docs/calibration-objective.md); the
                               # travel and fallback constraints stay hard
  search:
    method: cobyqa
    max_evaluations: 22         # per pair; at 20 the search missed weights the search before
                               # the exact active-set steps found (5 pairs; at 22 none:
                               # docs/calibration-search-budget.md); each evaluation ~0.4 s
    seed: 0
    start_log10: {x_egr_priority: -1.0, r_egr: 0.5, r_vgt: 1.0}   # near the best of a grid on the
                               # WHTC 1200-1800 s windows of regions 2 and 3
    bounds_log10:
      x_egr_priority: [-2.5, 1.0]  # q_x_egr = q_p_im * priority * x_egr_scale^2: both stay in
                                   # the cost (free, the search switched x_egr off in places)
      r_egr: [-1.0, 3.0]           # relative to q_p_im = 1 / p_im_scale_bar^2
      r_vgt: [-1.0, 3.0]
  pi:                          # the production-style baseline, tuned the same way
    start_log10: {kp_vgt: 1.5, ki_vgt: 2.0, kp_egr: 2.0, ki_egr: 2.5}
    bounds_log10:
      kp_vgt: [0.0, 4.0]         # % VGT per bar
      ki_vgt: [0.0, 4.0]         # % VGT per bar s
      kp_egr: [1.0, 4.5]         # % EGR per unit EGR rate
      ki_egr: [1.0, 5.0]         # % EGR per unit EGR rate and s
  example_point: {speed_rpm: 1000, fuel_mm3: 40, model: A}   # the study's Fig. 8
  certificate:                 # weights whose unconstrained loop around the plant's own
    slowest_mode_s: 100.0      # linearization has a mode slower than this (spectral radius
                               # >= exp(-dt/100 s) = 0.9998, or unstable) are rejected; the
                               # plant's own slowest mode (exhaust wall) is 24-39 s
                               # (docs/mpc-stability-certificate.md)
  limits:                      # the plant's response limit (docs/response-limits.md): inputs
    solver: least_squares      # optimised open loop on the Case II plant with perfect knowledge;
    block_s: 0.1               # least_squares (Gauss-Newton) | l-bfgs-b; piecewise constant over
    fine_s: 2.0                # block_s for fine_s after the step, then each block growth times
    growth: 1.5                # the last, at most max_block_s
    max_block_s: 2.0
    move_weight_s: 0.01        # [s] per (100 % move)^2; tracking: integral of squared errors in
                               # units of each output's step (floor: min_step) [s]
    fd_step_pct: 0.1           # finite-difference step [% of travel]
    max_iterations: 20

closed_loop:                   # the study's Section V
  window_s: [0, 600]           # the first 600 s of each cycle
  controllers: [mpc_A, mpc_B, mpc_C, mpc_C_fuel_off, mpc_A_preview, ff_only, pi]
                               # mpc_C_fuel_off: Model C without the measured fuel term (the
                               # study's form; cycles only); mpc_A_preview: MPC-A seeing the
                               # targets preview_s ahead (a table row, not in the figures, the
                               # findings or the Monte Carlo: it is not causal)
  preview_s: 1.0               # mpc_A_preview's look-ahead [s] (mpc.preview_s of that row only;
                               # at most mpc.horizon steps: 1 s at N = 50, 20 ms)
  tip_in_out:                  # the study's Fig. 10: fuel tip-in and tip-out at 2000 rpm
    speed_rpm: 2000
    fuel_low_mm3: 30
    fuel_high_mm3: 60
    t_before_s: 1.0
    t_after_s: 20.0            # long enough for the steady-state error (walls settle slowly)
  cycle_limits:                # beyond the study: what a controller with perfect knowledge of the
                               # Case II plant and its state could reach over window_s (receding
                               # horizon on the plant itself; tables/cycle_limits.csv,
                               # docs/cycle-limits.md). Limits causal, causal_p_im, preview.
    horizon_s: 3.0             # causal limits: speed, fuel and both targets held over it
    block_s: 0.1               # inputs piecewise constant: blocks of block_s over the first fine_s,
    fine_s: 1.0                # then each block growth times the previous, at most max_block_s
    growth: 1.5
    max_block_s: 0.5
    resolve_s: 0.1             # the first resolve_s applied, then solved again from the state reached
    move_weight: 3.0           # per (100 %)^2 of each block-to-block move; errors weighted as
                               # tuning.p_im_scale_bar and tuning.x_egr_scale
    x_egr_weight_p_im: 0.01    # causal_p_im: the x_egr error's weight times this (the p_im end)
    preview_s: 6.0             # preview: speed, fuel and targets known 6 s ahead (horizon >= it)
    iterations: 2              # Gauss-Newton linearisations per re-solve, causal limits
    preview_iterations: 1      # and the preview limit (its shifted solution is nearly optimal)

robustness:                    # beyond the study: Monte Carlo over plant and sensor error
  n_samples: 10
  seed: 11
  cycles: [whtc]
  turbine_efficiency: 0.1      # +- fractions of the nominal values
  turbine_flow: 0.1
  compressor_efficiency: 0.1
  compressor_flow: 0.1
  volumetric_efficiency: 0.1
  wall_heat_transfer: 0.1
  map_offset_max_bar: 0.02     # MAP sensor offset in +-, and white noise std
  map_noise_std_bar: 0.005
  x_egr_delay_max_samples: 5   # estimate delayed by 0..5 samples (0..100 ms)
  x_egr_bias_max_fraction: 0.1 # and scaled by 1 +- 0.1
