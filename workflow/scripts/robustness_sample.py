"""Rule robustness_sample: every controller on one perturbed plant with one set of sensor errors."""

import numba
import pandas as pd

from airpath.closed_loop import run_closed_loop
from airpath.control.factory import ControllerConfig, controller_from_tables
from airpath.engine.params import EngineParams
from airpath.engine.simulate import Numerics
from airpath.engine.torque import cycle_window
from airpath.io import read_parquet, write_parquet
from airpath.logs import run_logged
from airpath.metrics import tracking_errors
from airpath.report.tables import constraint_violations
from airpath.robustness import RobustnessSpec, perturbed_params, sample_draw, sensors_for
from airpath.study import MODELS, controller_spec


def main(log, smk):
    numba.set_num_threads(1)
    rob = dict(smk.params.robustness)
    spec = RobustnessSpec.from_config(rob)
    sample = int(smk.wildcards.sample)
    draw = sample_draw(spec, rob["seed"], sample)
    log.info("sample %d: %s", sample, draw)
    nominal = EngineParams.from_config(smk.params.engine)
    plant = perturbed_params(nominal, draw)
    traj = cycle_window(read_parquet(smk.input.trajectory), smk.params.window_s)
    num = Numerics.from_config(smk.params.numerics)
    config = ControllerConfig.from_config(smk.params.controller_config)
    rows = []
    inp = smk.input
    tables = {k: read_parquet(inp[k]) for k in ("regions", "weights", "pi_gains",
                                                *(f"lpv_{m}" for m in MODELS)) if k in inp.keys()}
    for name in smk.params.controllers:
        lpv = f"lpv_{controller_spec(name).model}"
        ctl = controller_from_tables(
            name, config=config, dt_s=num.dt_control_s, regions=tables["regions"],
            lpv=tables.get(lpv), weights=tables.get("weights"), pi_gains=tables.get("pi_gains"),
            source=inp.get(lpv, lpv))
        df = run_closed_loop(plant, traj, ctl, num.dt_control_s, num.substeps,
                             sensors=sensors_for(spec, draw))
        row = {"sample": sample, "controller": name, **draw}
        row.update(tracking_errors(df))
        row.update(constraint_violations(df, config.bounds))
        row["qp_failures"] = int(df.fallback.sum())
        rows.append(row)
        log.info("%s: %s", name, {k: round(v, 5) for k, v in tracking_errors(df).items()})
    write_parquet(pd.DataFrame(rows), smk.output[0])


run_logged("robustness_sample", snakemake.log[0], main, snakemake)
