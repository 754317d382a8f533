"""Rule figure_tuning_example: the study's Fig. 8 (before and after tuning at one point)."""

from airpath.calibration import StepExperiment, desired_responses, mpc_weights, step_cases
from airpath.closed_loop import run_closed_loop
from airpath.control.factory import region_table
from airpath.control.mpc_controller import RegionScheduledMPC, weights_by_region
from airpath.engine.params import params_from_config
from airpath.engine.torque import OperatingMaps
from airpath.io import read_parquet
from airpath.logs import run_logged
from airpath.lpv import LPVModel
from airpath.mpc import MPCConfig
from airpath.report.tuning_figures import tuning_example_figure
from airpath.study import REGION_LABELS
from airpath.tuning import OperatingPoint


def main(log, smk):
    tun, num = smk.params.tuning, smk.params.numerics
    ex = tun["example_point"]
    params = params_from_config(smk.params.engine)
    maps = OperatingMaps(read_parquet(smk.input.steady_state))
    table = region_table(read_parquet(smk.input.regions))
    region = table.lookup(ex["speed_rpm"], ex["fuel_mm3"])
    model = ex["model"]
    lpv_path = [p for p in smk.input.lpv if p.endswith(f"model_{model}.parquet")][0]
    cfg = MPCConfig.from_dict(dict(smk.params.mpc), source="config: mpc")
    lpv = LPVModel.from_table(read_parquet(lpv_path), structure=cfg.structure)
    tuned = weights_by_region(read_parquet(smk.input.weights), model)[region]
    start = mpc_weights({k: 10.0 ** v for k, v in tun["search"]["start_log10"].items()},
                        tun["x_egr_scale"])
    dt = num["dt_control_s"]
    pt = OperatingPoint(region, -1, -1, float(ex["speed_rpm"]), float(ex["fuel_mm3"]), "example")
    case = step_cases(params, maps, [pt], StepExperiment(tun["fuel_step_mm3"], tun["t_before_s"],
                                                         tun["t_after_s"]), dt)[0]
    runs = {}
    for label, w in (("start weights", start), ("tuned weights", tuned)):
        ctl = RegionScheduledMPC(f"mpc_{model}", lpv, cfg, {region: w})
        runs[label] = run_closed_loop(params, case.traj, ctl, dt, num["substeps"], x0=case.x0)
    desired = desired_responses(tun["desired"], dt)
    tuning_example_figure(runs, desired, f"MPC-{model} at {ex['speed_rpm']:g} rpm, "
                          f"{ex['fuel_mm3']:g} mm$^3$: fuel step +{tun['fuel_step_mm3']:g} "
                          f"mm$^3$ (region {region} {REGION_LABELS[region]})", smk.output[0])


run_logged("figure_tuning_example", snakemake.log[0], main, snakemake)
