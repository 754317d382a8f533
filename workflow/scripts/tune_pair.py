"""Rule tune_pair / tune_pi: automatic tuning of one controller family in one region."""

import numba
import numpy as np
import pandas as pd

from airpath.calibration import (
    closed_loop_radius,
    empty_region_row,
    mpc_weights,
    plant_linearizations,
    result_row,
    search_order,
    stability_margin,
    tune_region,
)
from airpath.control.factory import region_table
from airpath.control.mpc_controller import RegionScheduledMPC
from airpath.control.pi import GainScheduledPI, PIGains
from airpath.engine.params import params_from_config
from airpath.engine.torque import OperatingMaps
from airpath.io import read_parquet, write_parquet
from airpath.logs import run_logged
from airpath.lpv import LPVModel
from airpath.mpc import MPCConfig
from airpath.tuning import representative_points


def main(log, smk):
    numba.set_num_threads(1)
    family = smk.params.family  # "mpc_A" | "mpc_B" | "mpc_C" | "pi"
    region = int(smk.wildcards.region)
    tun, num = smk.params.tuning, smk.params.numerics
    dt = num["dt_control_s"]
    params = params_from_config(smk.params.engine)
    maps = OperatingMaps(read_parquet(smk.input.steady_state), source=smk.input.steady_state)
    table = region_table(read_parquet(smk.input.regions))
    points = representative_points(table, region, tun["points_per_region"])
    if family == "pi":
        start, bounds = tun["pi"]["start_log10"], tun["pi"]["bounds_log10"]
        mpc = smk.params.mpc

        def make_controller(g):
            return GainScheduledPI({region: PIGains(**g)}, dt_s=dt, u_min=mpc["u_min"],
                                   u_max=mpc["u_max"])
    else:
        start, bounds = tun["search"]["start_log10"], tun["search"]["bounds_log10"]
        cfg = MPCConfig.from_dict(dict(smk.params.mpc), source="config: mpc")
        lpv = LPVModel.from_table(read_parquet(smk.input.lpv), source=smk.input.lpv,
                                  structure=cfg.structure)

        def make_controller(w):
            return RegionScheduledMPC(family, lpv, cfg,
                                      {region: mpc_weights(w, tun["x_egr_scale"])})
    model = family.removeprefix("mpc_")
    if not points:
        log.info("region %d has no grid point: nothing to tune, start values kept", region)
        row = empty_region_row(model, region, {k: 10.0 ** start[k] for k in search_order(start)})
        if family != "pi":
            row["q_x_egr"] = mpc_weights(row, tun["x_egr_scale"]).q_x_egr
            row["closed_loop_spectral_radius_max"] = np.nan   # no grid point to certify
            row["stability_margin"] = stability_margin(tun["certificate"]["slowest_mode_s"], dt)
            row["certified"] = False
        write_parquet(pd.DataFrame([row]), smk.output[0])
        return
    log.info("%s, region %d, points %s", family, region,
             [(p.speed_rpm, p.fuel_mm3) for p in points])
    lins = ()
    if family != "pi":   # the certificate is checked at every grid point of the region
        nodes = table.to_frame().query("region == @region")[["speed_rpm", "fuel_mm3"]]
        nodes = list(nodes.itertuples(index=False, name=None))
        lins = plant_linearizations(params, maps, nodes, dt, num["substeps"])
        log.info("certificate at %d grid points (margin %.6f)", len(lins),
                 stability_margin(tun["certificate"]["slowest_mode_s"], dt))
    result = tune_region(params, maps, points, make_controller, tun, dict(start), dict(bounds),
                         dt, num["substeps"], log=log, label=f"{family} region {region}",
                         linearizations=lins)
    row = result_row(model, region, result, points)
    if family != "pi":
        row["q_x_egr"] = mpc_weights(result.weights, tun["x_egr_scale"]).q_x_egr
        row["closed_loop_spectral_radius_max"] = closed_loop_radius(
            make_controller(result.weights), lins)
        row["stability_margin"] = stability_margin(tun["certificate"]["slowest_mode_s"], dt)
        # Certified: the loop is stable with the margin at every grid point of the region.
        row["certified"] = bool(row["closed_loop_spectral_radius_max"] < row["stability_margin"])
    log.info("result: %s", row)
    write_parquet(pd.DataFrame([row]), smk.output[0])


run_logged("tune_pair", snakemake.log[0], main, snakemake)
