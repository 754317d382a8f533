"""Rule steady_state: set-point maps, feed-forward map and equilibria on the grid."""

import numba
import numpy as np

from airpath.engine.maps import SetpointSpec, build_setpoint_maps, feedforward_from_setpoints
from airpath.engines import engine_from_config
from airpath.io import write_parquet
from airpath.logs import Progress, run_logged


def main(log, smk):
    numba.set_num_threads(max(1, smk.threads))
    params = engine_from_config(smk.params.engine, getattr(smk.params, "plant", None))
    grid = smk.params.grid
    spec = SetpointSpec.from_config(smk.params.setpoints)
    log.info("building set-point maps on %d x %d points", len(grid["speed_rpm"]),
             len(grid["fuel_mm3"]))
    table = build_setpoint_maps(params, grid["speed_rpm"], grid["fuel_mm3"], spec,
                                progress=Progress(log, "set-point maps"))
    ff = feedforward_from_setpoints(params, table)
    err = max(np.abs(ff["u_egr_pct"] - table["u_egr_pct"]).max(),
              np.abs(ff["u_vgt_pct"] - table["u_vgt_pct"]).max())
    log.info("feed-forward by inverse steady state: max difference to the calibration "
             "schedule %.2e %%", err)
    table["u_egr_pct"] = ff["u_egr_pct"].to_numpy()
    table["u_vgt_pct"] = ff["u_vgt_pct"].to_numpy()
    log.info("p_im %.3f..%.3f bar, x_egr %.3f..%.3f, lambda >= %.2f, limited_by %s",
             table.p_im_bar.min(), table.p_im_bar.max(), table.x_egr.min(), table.x_egr.max(),
             table["lambda"].min(), table.limited_by.value_counts().to_dict())
    write_parquet(table, smk.output[0], metadata={
        "units": "p_im_bar bar; x_egr -; u_egr_pct % open; u_vgt_pct % closed; torque_nm N m; "
                 "t_*_k K; maf_kg_s kg/s",
        "feedforward_inverse_max_diff_pct": repr(float(err)),
    })


run_logged("steady_state", snakemake.log[0], main, snakemake)
