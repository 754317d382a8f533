"""Rule tune_pair / tune_pi: automatic tuning of one controller family in one region."""

import numba
import numpy as np
import pandas as pd

from airpath.calibration import (
    closed_loop_radius,
    empty_region_row,
    integral_controllable,
    limit_columns,
    mpc_weights,
    plant_linearizations,
    prepare_cycle_windows,
    result_row,
    search_order,
    stability_margin,
    tune_region,
    tuning_spec,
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
from airpath.tuning.cycle_score import CycleObjectiveConfig


def main(log, smk):
    numba.set_num_threads(1)
    family = smk.params.family  # "mpc_A" | "mpc_B" | "mpc_C" | "pi"
    region = int(smk.wildcards.region)
    tun, num = smk.params.tuning, smk.params.numerics
    dt = num["dt_control_s"]
    p_im_scale = tun["p_im_scale_bar"]
    params = params_from_config(smk.params.engine)
    maps = OperatingMaps(read_parquet(smk.input.steady_state), source=smk.input.steady_state)
    table = region_table(read_parquet(smk.input.regions))
    points = representative_points(table, region, tun["points_per_region"])
    mpc = smk.params.mpc
    if family == "pi":
        start, bounds = tun["pi"]["start_log10"], tun["pi"]["bounds_log10"]

        def make_controller(g):
            return GainScheduledPI({region: PIGains(**g)}, dt_s=dt, u_min=mpc["u_min"],
                                   u_max=mpc["u_max"])
    else:
        start, bounds = tun["search"]["start_log10"], tun["search"]["bounds_log10"]
        cfg = MPCConfig.from_dict(dict(mpc), source="config: mpc")
        lpv = LPVModel.from_table(read_parquet(smk.input.lpv), source=smk.input.lpv,
                                  structure=cfg.structure)

        def make_controller(w):
            return RegionScheduledMPC(family, lpv, cfg,
                                      {region: mpc_weights(w, tun["x_egr_scale"], p_im_scale)})
    model = family.removeprefix("mpc_")

    def mpc_columns(row, weights, lins, excluded):
        w = mpc_weights(weights, tun["x_egr_scale"], p_im_scale)
        row["q_p_im"], row["q_x_egr"] = w.q_p_im, w.q_x_egr
        row["closed_loop_spectral_radius_max"] = (
            closed_loop_radius(make_controller(weights), lins) if lins else np.nan)
        row["stability_margin"] = stability_margin(tun["certificate"]["slowest_mode_s"], dt)
        # Certified: stable with the margin at every grid point of the region where the
        # model allows offset-free control at all.
        row["certified"] = bool(row["closed_loop_spectral_radius_max"] < row["stability_margin"])
        row["certificate_excluded"] = ";".join(f"{s:g}/{f:g}" for s, f in excluded) or "none"

    if not points:
        log.info("region %d has no grid point: nothing to tune, start values kept", region)
        row = empty_region_row(model, region, {k: 10.0 ** start[k] for k in search_order(start)})
        row.update(limit_columns(None, []))
        if family != "pi":
            mpc_columns(row, row, (), ())
        write_parquet(pd.DataFrame([row]), smk.output[0])
        return
    log.info("%s, region %d, points %s", family, region,
             [(p.speed_rpm, p.fuel_mm3) for p in points])
    lins, excluded = (), []
    if family != "pi":   # the certificate is checked at every grid point of the region
        nodes = table.to_frame().query("region == @region")[["speed_rpm", "fuel_mm3"]]
        nodes = list(nodes.itertuples(index=False, name=None))
        all_lins = plant_linearizations(params, maps, nodes, dt, num["substeps"])
        lins = []
        for lin in all_lins:
            if integral_controllable(lin, lpv.at(lin.speed_rpm, lin.fuel_mm3).dc_gain()):
                lins.append(lin)
            else:
                excluded.append((lin.speed_rpm, lin.fuel_mm3))
        if excluded:
            log.warning("model %s is not integral-controllable at %s (the sign of its "
                        "steady-state gain determinant differs from the plant's): no "
                        "offset-free loop on it is stable there; left out of the certificate",
                        model, excluded)
        log.info("certificate at %d grid points (margin %.6f)", len(lins),
                 stability_margin(tun["certificate"]["slowest_mode_s"], dt))

    cycle_cfg = CycleObjectiveConfig.from_config(tun["cycle"], smk.params.evaluation_window_s)
    traj = read_parquet(smk.input.cycle)
    region_of_sample = np.array([table.lookup(s, f) for s, f in
                                 zip(traj["speed_rpm"], traj["fuel_mm3"], strict=True)])
    windows = prepare_cycle_windows(params, traj, region_of_sample, region, cycle_cfg, dt,
                                    num["substeps"])
    log.info("cycle windows (%s %g-%g s): %s", cycle_cfg.cycle, *cycle_cfg.segment_s,
             [(w.start_s, int(w.in_region.sum())) for w in windows])
    limits = read_parquet(smk.input.limits)
    result = tune_region(params, maps, points, make_controller, tun, dict(start), dict(bounds),
                         dt, num["substeps"], log=log, label=f"{family} region {region}",
                         linearizations=lins, limits=limits, cycle_windows=windows,
                         cycle_cfg=cycle_cfg, x_bounds=(mpc["x_min"], mpc["x_max"]))
    row = result_row(model, region, result, points, spec=tuning_spec(tun))
    row.update(limit_columns(limits, points))
    if family != "pi":
        mpc_columns(row, result.weights, lins, excluded)
    log.info("result: %s", row)
    write_parquet(pd.DataFrame([row]), smk.output[0])


run_logged("tune_pair", snakemake.log[0], main, snakemake)
