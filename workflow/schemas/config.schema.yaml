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
  grid:
    type: array
    items: {type: number, exclusiveMinimum: 0}
    minItems: 2
properties:
  results_dir: {type: string, pattern: "^[A-Za-z0-9_./-]+$"}
  engine:
    type: object
    additionalProperties: false
    required: [parameters_file, displacement_l, n_cyl, rated_speed_rpm, idle_speed_rpm,
               governor_cutoff_rpm, fuel_density_mg_per_mm3, thermal, overrides]
    properties:
      parameters_file: {type: string, minLength: 1}
      displacement_l: {type: number, exclusiveMinimum: 0.5, maximum: 20}
      n_cyl: {type: integer, minimum: 1, maximum: 16}
      rated_speed_rpm: {type: number, minimum: 1000, maximum: 6000}
      idle_speed_rpm: {type: number, minimum: 300, maximum: 1500}
      governor_cutoff_rpm: {type: number, minimum: 1000, maximum: 7000}
      fuel_density_mg_per_mm3: {type: number, minimum: 0.6, maximum: 1.0}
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
      motoring: {enum: [minus_40pct, idle_to_n_hi]}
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
    required: [ident_point]
    properties:
      ident_point:
        type: object
        additionalProperties: false
        required: [speed_rpm, fuel_mm3]
        properties:
          speed_rpm: {$ref: "#/definitions/positive"}
          fuel_mm3: {$ref: "#/definitions/positive"}
required: [results_dir, engine, numerics, grid, setpoints, step_comparison, cycles, cycle_options, excitation,
           ident, validation, figures]
