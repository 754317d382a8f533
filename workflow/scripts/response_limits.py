"""Rules response_limits / response_limits_tip: the plant's response limit (the best response
any controller could give, docs/response-limits.md) for one region's calibration steps or for
the tip-in/out."""

import time

import numba

from airpath.bounds import ControlBounds
from airpath.engine.simulate import Numerics
from airpath.engine.torque import OperatingMaps
from airpath.engines import engine_from_config
from airpath.io import read_parquet, write_parquet
from airpath.logs import run_logged
from airpath.regions import RegionTable, representative_points
from airpath.tuning.config import TipInOut, TuningConfig
from airpath.tuning.experiment import desired_responses
from airpath.tuning.limits import calibration_limit_cases, response_limits, tip_limit_cases


def main(log, smk):
    numba.set_num_threads(1)
    tun = TuningConfig.from_config(smk.params.tuning)
    num = Numerics.from_config(smk.params.numerics)
    bounds = ControlBounds.from_config(smk.params.bounds)
    dt = num.dt_control_s
    params = engine_from_config(smk.params.engine, getattr(smk.params, "plant", None))
    maps = OperatingMaps(read_parquet(smk.input.steady_state), source=smk.input.steady_state)
    settings = tun.need("limits")
    if smk.rule == "response_limits_tip":
        tip = TipInOut.from_config(smk.params.tip)
        cases = tip_limit_cases(params, maps, tip.speed_rpm, tip.fuel_low_mm3, tip.fuel_high_mm3,
                                tip.t_before_s, tip.t_after_s, dt)
        label = f"tip-in/out at {tip.speed_rpm:g} rpm"
    else:
        region = int(smk.wildcards.region)
        table = RegionTable.from_regions(read_parquet(smk.input.regions))
        points = representative_points(table, region, tun.need("points_per_region"))
        cases = calibration_limit_cases(params, maps, points, tun.need("step"), dt)
        label = f"region {region}, points {[(p.speed_rpm, p.fuel_mm3) for p in points]}"
    log.info("response limits, %s: %d cases, %s", label, len(cases), settings)
    t0 = time.process_time()
    table, series = response_limits(params, cases, dt, num.substeps, bounds.u_min,
                                    bounds.u_max, desired_responses(tun.need("desired"), dt),
                                    tun.need("min_step"), settings, log=log)
    log.info("%d cases in %.1f s CPU\n%s", len(cases), time.process_time() - t0,
             table.to_string())
    write_parquet(table, smk.output.table)
    write_parquet(series, smk.output.series)


run_logged("response_limits", snakemake.log[0], main, snakemake)
