$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  Configuration of the airpath study. Unknown keys are errors everywhere. Semantic checks that a
  schema cannot express (strictly increasing grids, x_min < x_max, ...) run right after this in
  airpath.config.check_config.
type: object
additionalProperties: false
definitions:
  positive: {type: number, exclusiveMinimum: 0}
  nonnegative: {type: number, minimum: 0}
  fraction: {type: number, minimum: 0, maximum: 1}
  percent: {type: number, minimum: 0, maximum: 100}
  seed: {type: integer, minimum: 0}
  fmu_variable:                 # an FMU variable: study value = FMU value * scale + offset
    oneOf:
      - {type: string}
      - type: object
        additionalProperties: false
        required: [name]
        properties:
          name: {type: string}
          scale: {type: number}
          offset: {type: number}
  grid_point:
    type: object
    additionalProperties: false
    required: [speed_rpm, fuel_mm3]
    properties:
      speed_rpm: {$ref: "#/definitions/positive"}
      fuel_mm3: {$ref: "#/definitions/positive"}
  grid:
    type: array
    items: {type: number, exclusiveMinimum: 0}
    minItems: 2
  response:
    type: object
    additionalProperties: false
    required: [tau_s, overshoot_pct]
    properties:
      tau_s: {type: number, exclusiveMinimum: 0, maximum: 30}
      overshoot_pct: {type: number, minimum: 0, exclusiveMaximum: 100}
  bounds:
    type: array
    items: {type: number}
    minItems: 2
    maxItems: 2
  weights_log10:                # q_p_im optional: without it, fixed at 1 / p_im_scale_bar^2
    type: object
    additionalProperties: false
    required: [x_egr_priority, r_egr, r_vgt]
    properties:
      q_p_im: {type: number}
      x_egr_priority: {type: number}
      r_egr: {type: number}
      r_vgt: {type: number}
properties:
  results_dir: {type: string, pattern: "^[A-Za-z0-9_./-]+$"}
  engine:
    type: object
    additionalProperties: false
    required: [parameters_file, displacement_l, n_cyl, rated_speed_rpm, idle_speed_rpm,
               governor_cutoff_rpm, fuel_density_mg_per_mm3, turbine_efficiency, thermal,
               overrides]
    properties:
      parameters_file: {type: string, minLength: 1}
      displacement_l: {type: number, exclusiveMinimum: 0.5, maximum: 20}
      n_cyl: {type: integer, minimum: 1, maximum: 16}
      rated_speed_rpm: {type: number, minimum: 1000, maximum: 6000}
      idle_speed_rpm: {type: number, minimum: 300, maximum: 1500}
      governor_cutoff_rpm: {type: number, minimum: 1000, maximum: 7000}
      fuel_density_mg_per_mm3: {type: number, minimum: 0.6, maximum: 1.0}
      # c_m of the turbine efficiency: smooth near c_m2 (default) or the published near-step
      # (docs/turbine-efficiency-smoothing.md)
      turbine_efficiency: {enum: [smooth, published]}
      thermal:
        type: object
        additionalProperties: false
        properties:
          UA_e_W_per_K: {$ref: "#/definitions/positive"}
          UA_o_W_per_K: {$ref: "#/definitions/positive"}
          C_e_J_per_K: {$ref: "#/definitions/positive"}
          T_cool_K: {type: number, minimum: 280, maximum: 420}
          beta: {type: number, minimum: 0, maximum: 0.5}
          R_cyl_K_per_W: {type: number, minimum: 0, maximum: 0.1}
          g_cyl: {type: number, minimum: 0, maximum: 2}
          tau_cyl_s: {$ref: "#/definitions/positive"}
      overrides:
        type: object
        additionalProperties: {type: number}
  numerics:
    type: object
    additionalProperties: false
    required: [dt_control_s, substeps]
    properties:
      dt_control_s: {type: number, exclusiveMinimum: 0, maximum: 0.1}
      substeps: {type: integer, minimum: 1, maximum: 100}
  grid:
    type: object
    additionalProperties: false
    required: [speed_rpm, fuel_mm3]
    properties:
      speed_rpm: {$ref: "#/definitions/grid"}
      fuel_mm3: {$ref: "#/definitions/grid"}
  setpoints:
    type: object
    additionalProperties: false
    properties:
      x_egr_low_speed_low_fuel: {type: number, minimum: 0, maximum: 0.6}
      x_egr_low_speed_high_fuel: {type: number, minimum: 0, maximum: 0.6}
      x_egr_high_speed_low_fuel: {type: number, minimum: 0, maximum: 0.6}
      x_egr_high_speed_high_fuel: {type: number, minimum: 0, maximum: 0.6}
      lambda_min: {type: number, exclusiveMinimum: 1, maximum: 3}
      vgt_closed_low_speed_low_fuel_pct: {$ref: "#/definitions/percent"}
      vgt_closed_low_speed_high_fuel_pct: {$ref: "#/definitions/percent"}
      vgt_closed_high_speed_low_fuel_pct: {$ref: "#/definitions/percent"}
      vgt_closed_high_speed_high_fuel_pct: {$ref: "#/definitions/percent"}
      egr_min_pct: {$ref: "#/definitions/percent"}
      egr_max_pct: {$ref: "#/definitions/percent"}
      vgt_min_pct: {$ref: "#/definitions/percent"}
      vgt_max_pct: {$ref: "#/definitions/percent"}
  step_comparison:
    type: object
    additionalProperties: false
    required: [speed_rpm, fuel_mm3, duration_s, schedule]
    properties:
      speed_rpm: {$ref: "#/definitions/positive"}
      fuel_mm3: {$ref: "#/definitions/positive"}
      duration_s: {type: number, exclusiveMinimum: 0, maximum: 3600}
      schedule:
        type: array
        items:
          type: object
          additionalProperties: false
          required: [t_s]
          properties:
            t_s: {$ref: "#/definitions/nonnegative"}
            delta_speed_rpm: {type: number}
            delta_fuel_mm3: {type: number}
            delta_u_egr_pct: {type: number}
            delta_u_vgt_pct: {type: number}
  cycles:
    type: object
    minProperties: 1
    propertyNames: {pattern: "^[a-z][a-z0-9_]*$"}
    additionalProperties:
      type: object
      additionalProperties: false
      required: [file, regulation]
      properties:
        file: {type: string, minLength: 1}
        regulation: {enum: [whtc, ftp]}
  cycle_options:
    type: object
    additionalProperties: false
    required: [motoring]
    properties:
      # Only minus_40pct: the engine's full-load curve (from the set-point maps) has no
      # motoring curve, which the library's other rules (motoring_curve, idle_to_n_hi) need.
      motoring: {enum: [minus_40pct]}
  excitation:
    type: object
    additionalProperties: false
    required: [duration_s, step_fraction, hold_min_s, hold_max_s, seed_train, seed_val]
    properties:
      duration_s: {type: number, minimum: 2, maximum: 3600}
      step_fraction: {type: number, exclusiveMinimum: 0, maximum: 0.5}
      min_abs_step_egr_pct: {$ref: "#/definitions/nonnegative"}
      min_abs_step_vgt_pct: {$ref: "#/definitions/nonnegative"}
      min_abs_step_fuel_mm3: {$ref: "#/definitions/nonnegative"}
      hold_min_s: {$ref: "#/definitions/positive"}
      hold_max_s: {$ref: "#/definitions/positive"}
      distribution: {enum: [sign, uniform]}
      seed_train: {$ref: "#/definitions/seed"}
      seed_val: {$ref: "#/definitions/seed"}
  ident:
    type: object
    additionalProperties: false
    properties:
      refine: {enum: ["off", "on", "auto"]}
      arx_backend: {enum: [sysidentpy, lstsq]}
      max_nfev: {type: integer, minimum: 1}
      structure: {enum: [delayed, first_order]}
      max_delay_samples: {type: integer, minimum: 0, maximum: 20}
      max_taps: {type: integer, minimum: 1, maximum: 4}
      max_state_lags: {type: integer, minimum: 1, maximum: 3}
      ridge_lambdas:
        type: array
        minItems: 1
        items: {$ref: "#/definitions/nonnegative"}
      ridge_margin: {type: number, minimum: 0, exclusiveMaximum: 1}
      score: {enum: [h50, freerun, freerun_h50]}
      ridge_scales:
        type: array
        minItems: 5
        maxItems: 5
        items: {$ref: "#/definitions/positive"}
  validation:
    type: object
    additionalProperties: false
    required: [perturbation_fraction, seed, window_s]
    properties:
      perturbation_fraction: {type: number, minimum: 0, exclusiveMaximum: 1}
      seed: {$ref: "#/definitions/seed"}
      window_s:
        type: array
        items: {$ref: "#/definitions/nonnegative"}
        minItems: 2
        maxItems: 2
  figures:
    type: object
    additionalProperties: false
    required: [ident_point, ahead_model, ahead_points]
    properties:
      ident_point: {$ref: "#/definitions/grid_point"}
      ahead_model: {enum: [A, B, C]}
      ahead_points:
        type: array
        minItems: 1
        maxItems: 4
        items: {$ref: "#/definitions/grid_point"}
  mpc:
    type: object
    additionalProperties: false
    required: [horizon, x_min, x_max, u_min, u_max, slack_weight]
    properties:
      horizon: {type: integer, minimum: 2, maximum: 500}
      x_min: {type: array, items: {type: number}, minItems: 2, maxItems: 2}
      x_max: {type: array, items: {type: number}, minItems: 2, maxItems: 2}
      u_min: {type: array, items: {type: number, minimum: 0, maximum: 100}, minItems: 2, maxItems: 2}
      u_max: {type: array, items: {type: number, minimum: 0, maximum: 100}, minItems: 2, maxItems: 2}
      slack_weight: {$ref: "#/definitions/positive"}
      slack_linear_weight: {$ref: "#/definitions/nonnegative"}
      model_refresh_tol: {$ref: "#/definitions/nonnegative"}
      warm_start: {enum: [lqr, shift, previous, none]}
      accept_inaccurate: {type: boolean}
      active_tol: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
      prestabilise: {type: boolean}
      osqp: {type: object}
      structure: {enum: [delayed, first_order]}
      fuel_disturbance: {type: boolean}
      preview_s: {type: number, minimum: 0}
      active_set_iterations: {type: integer, minimum: 0, maximum: 100}
      authority_pct:
        oneOf:
          - {type: "null"}
          - {type: array, items: {$ref: "#/definitions/positive"}, minItems: 2, maxItems: 2}
      estimator:
        type: object
        additionalProperties: false
        required: [kind]
        properties:
          kind: {enum: [kalman, difference]}
          measurement_std: {type: array, items: {$ref: "#/definitions/positive"}, minItems: 2, maxItems: 2}
          process_std: {type: array, items: {$ref: "#/definitions/positive"}, minItems: 2, maxItems: 2}
      feedforward:
        type: object
        additionalProperties: false
        required: [kind]
        properties:
          kind: {enum: [static, model]}
          q_p_im: {$ref: "#/definitions/nonnegative"}
          q_x_egr: {$ref: "#/definitions/nonnegative"}
          r_egr: {$ref: "#/definitions/positive"}
          r_vgt: {$ref: "#/definitions/positive"}
          reference:
            type: array
            uniqueItems: true
            items: {enum: [p_im, x_egr]}
  tuning:
    type: object
    additionalProperties: false
    required: [desired, spec, regions, points_per_region, x_egr_scale, p_im_scale_bar,
               fuel_step_mm3, min_step, t_before_s, t_after_s, cycle, search, pi, example_point,
               certificate, limits]
    properties:
      p_im_scale_bar: {$ref: "#/definitions/positive"}
      cycle:
        type: object
        additionalProperties: false
        required: [cycle, segment_s, window_s, warm_up_s, n_windows]
        properties:
          cycle: {type: string}
          segment_s: {type: array, items: {type: number, minimum: 0}, minItems: 2, maxItems: 2}
          window_s: {$ref: "#/definitions/positive"}
          warm_up_s: {type: number, minimum: 0}
          n_windows: {type: integer, minimum: 0, maximum: 20}
          weight: {type: number, minimum: 0}
          travel_weight: {type: number, minimum: 0}
          travel_max_ratio: {$ref: "#/definitions/positive"}
          violation_weight: {type: number, minimum: 0}
          norm_p: {type: number, minimum: 1}
          error_max_ratio: {type: number, exclusiveMinimum: 0}
          step_violation_weight: {type: number, exclusiveMinimum: 0}
      desired:
        type: object
        additionalProperties: false
        required: [p_im, x_egr]
        properties:
          p_im: {$ref: "#/definitions/response"}
          x_egr: {$ref: "#/definitions/response"}
      spec:
        type: object
        additionalProperties: false
        required: [t90_max_s, overshoot_max_pct]
        properties:
          t90_max_s:
            type: object
            additionalProperties: false
            required: [p_im, x_egr]
            properties:
              p_im: {$ref: "#/definitions/positive"}
              x_egr: {$ref: "#/definitions/positive"}
          overshoot_max_pct:
            type: object
            additionalProperties: false
            required: [p_im, x_egr]
            properties:
              p_im: {$ref: "#/definitions/nonnegative"}
              x_egr: {$ref: "#/definitions/nonnegative"}
      regions:
        type: object
        additionalProperties: false
        required: [speed_threshold_rpm, fuel_threshold_mm3, x_egr_threshold]
        properties:
          speed_threshold_rpm: {$ref: "#/definitions/positive"}
          fuel_threshold_mm3: {$ref: "#/definitions/positive"}
          x_egr_threshold: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
      points_per_region: {type: integer, minimum: 1, maximum: 20}
      x_egr_scale: {$ref: "#/definitions/positive"}
      fuel_step_mm3: {$ref: "#/definitions/positive"}
      min_step:
        type: object
        additionalProperties: false
        required: [p_im, x_egr]
        properties:
          p_im: {$ref: "#/definitions/nonnegative"}
          x_egr: {$ref: "#/definitions/nonnegative"}
      t_before_s: {$ref: "#/definitions/positive"}
      t_after_s: {type: number, minimum: 1, maximum: 60}
      search:
        type: object
        additionalProperties: false
        required: [method, max_evaluations, seed, start_log10, bounds_log10]
        properties:
          method: {enum: [cobyqa, nelder-mead, powell, differential_evolution]}
          max_evaluations: {type: integer, minimum: 1, maximum: 10000}
          seed: {$ref: "#/definitions/seed"}
          start_log10: {$ref: "#/definitions/weights_log10"}
          bounds_log10:
            type: object
            additionalProperties: false
            required: [x_egr_priority, r_egr, r_vgt]
            properties:
              q_p_im: {$ref: "#/definitions/bounds"}
              x_egr_priority: {$ref: "#/definitions/bounds"}
              r_egr: {$ref: "#/definitions/bounds"}
              r_vgt: {$ref: "#/definitions/bounds"}
      pi:
        type: object
        additionalProperties: false
        required: [start_log10, bounds_log10]
        properties:
          start_log10:
            type: object
            additionalProperties: false
            required: [kp_vgt, ki_vgt, kp_egr, ki_egr]
            properties:
              kp_vgt: {type: number}
              ki_vgt: {type: number}
              kp_egr: {type: number}
              ki_egr: {type: number}
          bounds_log10:
            type: object
            additionalProperties: false
            required: [kp_vgt, ki_vgt, kp_egr, ki_egr]
            properties:
              kp_vgt: {$ref: "#/definitions/bounds"}
              ki_vgt: {$ref: "#/definitions/bounds"}
              kp_egr: {$ref: "#/definitions/bounds"}
              ki_egr: {$ref: "#/definitions/bounds"}
      example_point:
        type: object
        additionalProperties: false
        required: [speed_rpm, fuel_mm3, model]
        properties:
          speed_rpm: {$ref: "#/definitions/positive"}
          fuel_mm3: {$ref: "#/definitions/positive"}
          model: {enum: [A, B, C]}
      certificate:
        type: object
        additionalProperties: false
        required: [slowest_mode_s]
        properties:
          slowest_mode_s: {$ref: "#/definitions/positive"}
      limits:
        type: object
        additionalProperties: false
        required: [solver, block_s, fine_s, growth, max_block_s, move_weight_s, fd_step_pct,
                   max_iterations]
        properties:
          solver: {enum: [least_squares, l-bfgs-b]}
          block_s: {type: number, exclusiveMinimum: 0, maximum: 10}
          fine_s: {type: number, minimum: 0, maximum: 60}
          growth: {type: number, minimum: 1, maximum: 10}
          max_block_s: {type: number, exclusiveMinimum: 0, maximum: 60}
          move_weight_s: {$ref: "#/definitions/nonnegative"}
          fd_step_pct: {type: number, exclusiveMinimum: 0, maximum: 10}
          max_iterations: {type: integer, minimum: 1, maximum: 1000}
  closed_loop:
    type: object
    additionalProperties: false
    required: [window_s, controllers, tip_in_out, preview_s, cycle_limits]
    properties:
      window_s:
        type: array
        items: {$ref: "#/definitions/nonnegative"}
        minItems: 2
        maxItems: 2
      cycle_limits:
        type: object
        additionalProperties: false
        required: [horizon_s, block_s, fine_s, growth, max_block_s, resolve_s, move_weight,
                   x_egr_weight_p_im, preview_s, iterations, preview_iterations]
        properties:
          horizon_s: {$ref: "#/definitions/positive"}
          block_s: {$ref: "#/definitions/positive"}
          fine_s: {$ref: "#/definitions/nonnegative"}
          growth: {type: number, minimum: 1}
          max_block_s: {$ref: "#/definitions/positive"}
          resolve_s: {$ref: "#/definitions/positive"}
          move_weight: {$ref: "#/definitions/nonnegative"}
          x_egr_weight_p_im: {$ref: "#/definitions/positive"}
          preview_s: {$ref: "#/definitions/positive"}
          iterations: {type: integer, minimum: 1, maximum: 100}
          preview_iterations: {type: integer, minimum: 1, maximum: 100}
      controllers:
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [mpc_A, mpc_B, mpc_C, mpc_C_fuel_off, mpc_A_preview, ff_only, pi]}
      preview_s: {type: number, exclusiveMinimum: 0}
      tip_in_out:
        type: object
        additionalProperties: false
        required: [speed_rpm, fuel_low_mm3, fuel_high_mm3, t_before_s, t_after_s]
        properties:
          speed_rpm: {$ref: "#/definitions/positive"}
          fuel_low_mm3: {$ref: "#/definitions/positive"}
          fuel_high_mm3: {$ref: "#/definitions/positive"}
          t_before_s: {$ref: "#/definitions/positive"}
          t_after_s: {$ref: "#/definitions/positive"}
  robustness:
    type: object
    additionalProperties: false
    required: [n_samples, seed, cycles]
    properties:
      n_samples: {type: integer, minimum: 1, maximum: 10000}
      seed: {$ref: "#/definitions/seed"}
      cycles: {type: array, items: {type: string}, minItems: 1, uniqueItems: true}
      window_s:
        type: array
        items: {$ref: "#/definitions/nonnegative"}
        minItems: 2
        maxItems: 2
      turbine_efficiency: {type: number, minimum: 0, exclusiveMaximum: 0.5}
      turbine_flow: {type: number, minimum: 0, exclusiveMaximum: 0.5}
      compressor_efficiency: {type: number, minimum: 0, exclusiveMaximum: 0.5}
      compressor_flow: {type: number, minimum: 0, exclusiveMaximum: 0.5}
      volumetric_efficiency: {type: number, minimum: 0, exclusiveMaximum: 0.5}
      wall_heat_transfer: {type: number, minimum: 0, exclusiveMaximum: 0.5}
      map_offset_max_bar: {$ref: "#/definitions/nonnegative"}
      map_noise_std_bar: {$ref: "#/definitions/nonnegative"}
      x_egr_delay_max_samples: {type: integer, minimum: 0, maximum: 100}
      x_egr_bias_max_fraction: {type: number, minimum: 0, exclusiveMaximum: 1}
  plant:                        # the engine model the study runs on (airpath.engines)
    type: object
    additionalProperties: false
    properties:
      kind: {enum: [builtin, fmu]}
      fmu:
        type: object
        additionalProperties: false
        required: [files, variables]
        properties:
          files:
            oneOf:
              - {type: string}
              - {type: object, additionalProperties: false, required: [I, II],
                 properties: {I: {type: string}, II: {type: string}}}
          variables:
            type: object
            additionalProperties: {$ref: "#/definitions/fmu_variable"}
          start:
            type: object
            additionalProperties: {$ref: "#/definitions/fmu_variable"}
          case_parameter:
            type: object
            additionalProperties: false
            required: [name, I, II]
            properties:
              name: {type: string}
              I: {type: [boolean, number]}
              II: {type: [boolean, number]}
          parameters:
            type: object
            additionalProperties: {type: [boolean, number]}
          step_size_s: {$ref: "#/definitions/positive"}
          tolerance: {type: [number, "null"], exclusiveMinimum: 0}
          min_real_time_factor: {$ref: "#/definitions/positive"}
          settle:
            type: object
            additionalProperties: false
            properties:
              window_s: {$ref: "#/definitions/positive"}
              max_s: {$ref: "#/definitions/positive"}
              p_im_rel: {$ref: "#/definitions/positive"}
              x_egr_abs: {$ref: "#/definitions/positive"}
required: [results_dir, engine, numerics, grid, setpoints, step_comparison, cycles, cycle_options, excitation,
           ident, validation, figures, mpc, tuning, closed_loop, robustness]
