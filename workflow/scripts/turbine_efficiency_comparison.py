"""Rule turbine_efficiency_comparison: set-point maps and VGT-to-p_im gains of the plant with the
published and with the smooth turbine efficiency, and both c_m curves over the smoothing band
(docs/turbine-efficiency-smoothing.md)."""

import numba
import numpy as np

from airpath.engine.maps import SetpointSpec
from airpath.engine.params import EngineParams
from airpath.engine.smoothing import (
    GAIN_COLUMN,
    MODES,
    band,
    c_m_curves,
    compare_turbine_efficiency,
    gain_dips,
)
from airpath.io import write_parquet
from airpath.logs import run_logged


def main(log, smk):
    numba.set_num_threads(max(1, smk.threads))
    params = EngineParams.from_config(smk.params.engine)
    grid = smk.params.grid
    shape = (len(grid["speed_rpm"]), len(grid["fuel_mm3"]))
    table = compare_turbine_efficiency(params, grid["speed_rpm"], grid["fuel_mm3"],
                                       SetpointSpec.from_config(smk.params.setpoints))
    lo, hi = band(params)
    meta = {"units": "p_im_bar bar; x_egr -; u_egr_pct % open; u_vgt_pct % closed; "
                     "turbo_speed_rad_s rad/s; dp_im_du_vgt_bar_per_pct bar per % closed",
            "c_m2_rad_s": repr(params.c_m2), "w_tlin_rad_s": repr(params.w_tlin),
            "band_lo_rad_s": repr(lo), "band_hi_rad_s": repr(hi)}
    for mode in MODES:
        t = table[table.turbine_efficiency == mode]
        gain = t[GAIN_COLUMN].to_numpy().reshape(shape)
        meta[f"gain_dips_{mode}"] = str(gain_dips(gain))
        log.info("%s: gain %.2f..%.2f mbar per %% closed, %d isolated dips, %d points in the "
                 "band [%.0f, %.0f] rad/s, max solver residual %.1e", mode, 1e3 * gain.min(),
                 1e3 * gain.max(), gain_dips(gain), int(t.in_band.sum()), lo, hi,
                 t.solver_residual.max())
    pub, smooth = (table[table.turbine_efficiency == m].reset_index(drop=True) for m in MODES)
    log.info("smooth - published: p_im up to %.4f bar", float(np.max(np.abs(
        smooth.p_im_bar - pub.p_im_bar))))
    write_parquet(table, smk.output.table, metadata=meta)
    write_parquet(c_m_curves(params), smk.output.curve,
                  metadata={"band_lo_rad_s": repr(lo), "band_hi_rad_s": repr(hi)})


run_logged("turbine_efficiency_comparison", snakemake.log[0], main, snakemake)
