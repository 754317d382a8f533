"""Rules cycle_limit and tuning_cycle_limit: one cycle limit (causal, causal_p_im or preview)
over the closed-loop window of one cycle, or the causal limit over the calibration's segment
(the calibration's travel reference; docs/cycle-limits.md)."""

import json

import numba

from airpath.bounds import ControlBounds
from airpath.engine.params import EngineParams
from airpath.engine.simulate import Numerics
from airpath.engine.torque import cycle_window
from airpath.io import read_parquet, write_parquet
from airpath.logs import Progress, run_logged
from airpath.tuning.cycle_limits import CycleLimitSettings, cycle_limit, limit_row, limit_spec


def main(log, smk):
    numba.set_num_threads(1)
    cycle = getattr(smk.params, "cycle", None) or smk.wildcards.cycle
    limit = getattr(smk.params, "limit", None) or smk.wildcards.limit
    num, par = Numerics.from_config(smk.params.numerics), smk.params.limits
    bounds = ControlBounds.from_config(smk.params.bounds)
    params = EngineParams.from_config(smk.params.engine)
    traj = cycle_window(read_parquet(smk.input.trajectory), smk.params.window_s)
    settings = CycleLimitSettings.from_config(par["cycle_limits"])
    spec = limit_spec(limit, settings, par["scales"]["p_im_scale_bar"],
                      par["scales"]["x_egr_scale"])
    log.info("%s limit over %s %s s: %d samples; %s; %s", limit, cycle, smk.params.window_s,
             len(traj), spec, settings)
    df, info = cycle_limit(params, traj, spec, settings, num.dt_control_s, num.substeps,
                           bounds.u_min, bounds.u_max,
                           progress=Progress(log, f"{limit} {cycle}"))
    row = limit_row(cycle, spec, settings, df, info)
    log.info("%s", {k: round(v, 5) if isinstance(v, float) else v for k, v in row.items()})
    log.info("%d re-solves, %.2f linearisations each, mean horizon J %.4f s (from %.4f s at the "
             "shifted start), %d engine-periods simulated, %.1f s CPU", info["n_solves"],
             info["iterations_mean"], info["J_mean"], info["J0_mean"], info["periods"],
             info["cpu_s"])
    write_parquet(df, smk.output[0], metadata={"cycle": cycle, "limit": limit,
                                               "cycle_limit": json.dumps(row)})


run_logged("cycle_limit", snakemake.log[0], main, snakemake)
