"""Rule closed_loop: one controller over the window of one cycle on the Case II plant."""

import numba

from airpath.closed_loop import run_closed_loop
from airpath.control.factory import ControllerConfig, controller_from_tables
from airpath.engine.simulate import Numerics
from airpath.engine.torque import cycle_window
from airpath.engines import engine_from_config
from airpath.io import read_parquet, write_parquet
from airpath.logs import Progress, run_logged
from airpath.metrics import tracking_errors


def main(log, smk):
    numba.set_num_threads(1)
    name = smk.wildcards.controller
    params = engine_from_config(smk.params.engine, getattr(smk.params, "plant", None))
    traj = cycle_window(read_parquet(smk.input.trajectory), smk.params.window_s)
    inp = smk.input
    tables = {k: read_parquet(inp[k]) for k in ("regions", "lpv", "weights", "pi_gains")
              if k in inp.keys()}
    num = Numerics.from_config(smk.params.numerics)
    controller = controller_from_tables(
        name, config=ControllerConfig.from_config(smk.params.controller_config),
        dt_s=num.dt_control_s, source=inp.get("lpv", "lpv"), **tables)
    log.info("%s over %s: %d steps (%.0f s)", name, smk.wildcards.cycle, len(traj),
             len(traj) * num.dt_control_s)
    df = run_closed_loop(params, traj, controller, num.dt_control_s, num.substeps,
                         progress=Progress(log, f"{name} {smk.wildcards.cycle}"))
    log.info("tracking %s; step time median %.3f ms, max %.3f ms; fallbacks %d",
             {k: round(v, 5) for k, v in tracking_errors(df).items()},
             df.solve_time_ms.median(), df.solve_time_ms.max(), int(df.fallback.sum()))
    write_parquet(df, smk.output[0], metadata={"controller": name, "cycle": smk.wildcards.cycle})


run_logged("closed_loop", snakemake.log[0], main, snakemake)
