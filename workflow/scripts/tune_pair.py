"""Rule tune_pair: automatic weight tuning of one MPC in one region."""

import numba
import pandas as pd

from airpath.calibration import StepExperiment, make_evaluate, result_row, step_cases
from airpath.control.mpc_controller import RegionScheduledMPC
from airpath.engine.params import params_from_config
from airpath.engine.torque import OperatingMaps
from airpath.io import read_parquet, write_parquet
from airpath.logs import run_logged
from airpath.lpv import LPVModel
from airpath.mpc import MPCConfig, MPCWeights
from airpath.tuning import DesiredResponse, TuningSpec, representative_points, tune_weights
from airpath.tuning.regions import RegionTable


def main(log, smk):
    numba.set_num_threads(1)
    model, region = smk.wildcards.model, int(smk.wildcards.region)
    tun = smk.params.tuning
    num = smk.params.numerics
    dt = num["dt_control_s"]
    params = params_from_config(smk.params.engine)
    steady = read_parquet(smk.input.steady_state)
    maps = OperatingMaps(steady, source=smk.input.steady_state)
    reg = read_parquet(smk.input.regions, ["speed_rpm", "fuel_mm3", "region"])
    table = RegionTable(maps.speed_grid_rpm, maps.fuel_grid_mm3,
                        reg.sort_values(["speed_rpm", "fuel_mm3"])["region"].to_numpy()
                        .reshape(maps.speed_grid_rpm.size, maps.fuel_grid_mm3.size))
    points = representative_points(table, region, tun["points_per_region"])
    search = tun["search"]
    start = {k: 10.0 ** v for k, v in search["start_log10"].items()}
    if not points:
        log.info("region %d has no grid point: nothing to tune, start weights kept", region)
        row = {"model": model, "region": region, **start, "spec_met": False,
               "n_evaluations": 0, "points": "", "method": "none"}
        write_parquet(pd.DataFrame([row]), smk.output[0])
        return
    log.info("model %s, region %d, points %s", model, region,
             [(p.speed_rpm, p.fuel_mm3) for p in points])
    lpv = LPVModel.from_table(read_parquet(smk.input.lpv), name=model, source=smk.input.lpv)
    cfg = MPCConfig.from_dict(dict(smk.params.mpc), source="config: mpc")
    desired = {o: DesiredResponse(v["tau_s"], v["overshoot_pct"], dt)
               for o, v in tun["desired"].items()}
    spec = TuningSpec(t90_max_s=dict(tun["spec"]["t90_max_s"]),
                      overshoot_max_pct=dict(tun["spec"]["overshoot_max_pct"]))
    log.info("targets: t90 %s s, overshoot %s %%",
             {o: round(v, 3) for o, v in spec.t90_max_s.items()}, spec.overshoot_max_pct)
    exp = StepExperiment(tun["fuel_step_mm3"], tun["t_before_s"], tun["t_after_s"])
    cases = step_cases(params, maps, points, exp, dt)

    def make_controller(w):
        return RegionScheduledMPC(f"mpc_{model}", lpv, cfg, {region: MPCWeights(**w)})

    evaluate = make_evaluate(params, cases, make_controller, desired, dt, num["substeps"],
                             min_step=tun["min_step"])
    result = tune_weights(evaluate, spec, search["start_log10"],
                          {k: tuple(v) for k, v in search["bounds_log10"].items()},
                          max_evaluations=search["max_evaluations"], seed=search["seed"],
                          method=search["method"], log=log, label=f"mpc_{model} region {region}",
                          on_error="penalise")
    row = result_row(model, region, result, points)
    log.info("result: %s", row)
    write_parquet(pd.DataFrame([row]), smk.output[0])


run_logged("tune_pair", snakemake.log[0], main, snakemake)
