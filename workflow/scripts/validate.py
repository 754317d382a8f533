"""Rule validate: open-loop validation of LPV models A, B, C over a cycle (Table I)."""

from airpath.engine.params import params_from_config
from airpath.engine.torque import cycle_window
from airpath.ident.metrics import error_table
from airpath.ident.validation import open_loop_validation, predictions
from airpath.io import read_parquet, write_csv, write_parquet
from airpath.logs import run_logged
from airpath.lpv import LPVModel


def main(log, smk):
    params = params_from_config(smk.params.engine)
    val = smk.params.validation
    traj = cycle_window(read_parquet(smk.input.trajectory), val["window_s"])
    models = {}
    for path in smk.input.lpv:
        lpv = LPVModel.from_table(read_parquet(path), source=path)
        models[path.split("model_")[-1].removesuffix(".parquet")] = lpv
    num = smk.params.numerics
    res = open_loop_validation(params, traj, models, val["perturbation_fraction"], val["seed"],
                               num["dt_control_s"], num["substeps"])
    table = error_table(smk.wildcards.cycle, res[["p_im_bar", "x_egr"]].to_numpy(),
                        predictions(res, sorted(models)))
    log.info("%s, %d samples:\n%s", smk.wildcards.cycle, len(res), table.to_string())
    write_parquet(res, smk.output.series)
    write_csv(table, smk.output.table)


run_logged("validate", snakemake.log[0], main, snakemake)
