"""Rules tip_in_out and tip_in_out_baselines: fuel tip-in and tip-out at constant speed for
the three MPCs, or for feed-forward only and the PI (the same steps), with the plant's response
limit beside each."""

from airpath.control.factory import ControllerConfig, controller_from_tables
from airpath.engine.simulate import Numerics
from airpath.engine.torque import OperatingMaps
from airpath.engines import engine_from_config
from airpath.io import read_parquet, write_csv, write_parquet
from airpath.logs import run_logged
from airpath.report.tables import tip_in_out_verdicts
from airpath.study import MODELS, controller_spec
from airpath.tuning.config import TipInOut
from airpath.tuning.experiment import tip_in_out_experiment


def main(log, smk):
    params = engine_from_config(smk.params.engine, getattr(smk.params, "plant", None))
    maps = OperatingMaps(read_parquet(smk.input.steady_state))
    num, inp = Numerics.from_config(smk.params.numerics), smk.input
    dt = num.dt_control_s
    config = ControllerConfig.from_config(smk.params.controller_config)
    # every controller gets the tables: each reads what its family needs (feed-forward none)
    tables = {k: read_parquet(inp[k]) for k in ("regions", "weights", "pi_gains",
                                                *(f"lpv_{m}" for m in MODELS)) if k in inp.keys()}

    def make(name):
        lpv = f"lpv_{controller_spec(name).model}"
        return lambda: controller_from_tables(
            name, config=config, dt_s=dt, regions=tables["regions"], lpv=tables.get(lpv),
            weights=tables.get("weights"), pi_gains=tables.get("pi_gains"),
            source=inp.get(lpv, lpv))

    runs, metrics = tip_in_out_experiment(
        params, maps, TipInOut.from_config(smk.params.tip), smk.params.desired,
        {name: make(name) for name in smk.params.controllers}, dt, num.substeps)
    limits = getattr(inp, "limits", None)   # none for a black-box plant
    table = tip_in_out_verdicts(metrics, read_parquet(limits) if limits else None,
                                smk.params.spec)
    log.info("\n%s", table.to_string())
    write_parquet(runs, smk.output.series)
    write_csv(table, smk.output.table)


run_logged(snakemake.rule, snakemake.log[0], main, snakemake)
