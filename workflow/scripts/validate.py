"""Rule validate: open-loop validation of LPV models A, B, C over a cycle (Table I), in both
structures (the structure of record first), with the MPC's 50-step-ahead errors."""

from airpath.engine.simulate import Numerics
from airpath.engine.torque import cycle_window
from airpath.engines import engine_from_config
from airpath.ident.validation import model_key, open_loop_validation, validation_table
from airpath.io import read_parquet, write_csv, write_parquet
from airpath.logs import run_logged
from airpath.lpv import LPVModel
from airpath.structure import STRUCTURE_NAMES


def main(log, smk):
    params = engine_from_config(smk.params.engine, getattr(smk.params, "plant", None))
    val = smk.params.validation
    record = smk.params.structure
    structures = [record] + [s for s in STRUCTURE_NAMES if s != record]
    traj = cycle_window(read_parquet(smk.input.trajectory), val["window_s"])
    models = {}
    for model in smk.params.models:
        path = smk.input[f"lpv_{model}"]
        table = read_parquet(path)
        for st in structures:
            models[(model, st)] = LPVModel.from_table(table, name=model, source=path, structure=st)
    num = Numerics.from_config(smk.params.numerics)
    res = open_loop_validation(params, traj, {model_key(*k): v for k, v in models.items()},
                               val["perturbation_fraction"], val["seed"], num.dt_control_s,
                               num.substeps)
    table = validation_table(smk.wildcards.cycle, res, models, structures,
                             dt_s=num.dt_control_s)
    log.info("%s, %d samples:\n%s", smk.wildcards.cycle, len(res), table.to_string())
    write_parquet(res, smk.output.series, metadata={"structure_of_record": record})
    write_csv(table, smk.output.table)


run_logged("validate", snakemake.log[0], main, snakemake)
