# The small study: the same DAG as config/config.yaml on a 3 x 3 grid, short excitation and a
# 60 s cycle window; a few minutes on 2 cores. Run: snakemake --cores 2 --configfile config/ci.yaml
# Keys not set here keep their config/config.yaml values (Snakemake merges the two files).

results_dir: results-ci

grid:
  speed_rpm: [800, 1600, 2400]
  fuel_mm3: [10, 50, 90]

step_comparison:
  speed_rpm: 1600
  fuel_mm3: 50
  duration_s: 120
  schedule:
    - {t_s: 5, delta_u_egr_pct: 10}
    - {t_s: 10, delta_u_vgt_pct: 10}
    - {t_s: 15, delta_u_egr_pct: 0, delta_u_vgt_pct: 0}
    - {t_s: 20, delta_fuel_mm3: 20}

excitation:
  duration_s: 20
  step_fraction: 0.1
  min_abs_step_egr_pct: 2.0
  min_abs_step_vgt_pct: 2.0
  min_abs_step_fuel_mm3: 1.0
  hold_min_s: 0.4
  hold_max_s: 3.0
  distribution: sign
  seed_train: 1
  seed_val: 2

validation:
  perturbation_fraction: 0.05
  seed: 7
  window_s: [0, 60]

figures:
  ident_point: {speed_rpm: 1600, fuel_mm3: 50}
