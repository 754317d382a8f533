"""Rule tip_in_out_baselines: the fuel tip-in and tip-out of feed-forward only and the PI, the
same steps as rule tip_in_out's (the MPCs'), with the plant's response limit beside each."""


from airpath.control.factory import controller_from_tables
from airpath.engine.torque import OperatingMaps
from airpath.engines import engine_from_config
from airpath.io import read_parquet, write_csv, write_parquet
from airpath.logs import run_logged
from airpath.report.tables import tip_in_out_verdicts
from airpath.tuning.experiment import desired_responses, tip_in_out_runs, tip_in_out_steps

BASELINES = ("ff_only", "pi")


def main(log, smk):
    params = engine_from_config(smk.params.engine, getattr(smk.params, "plant", None))
    maps = OperatingMaps(read_parquet(smk.input.steady_state))
    num, tip = smk.params.numerics, smk.params.tip
    dt = num["dt_control_s"]
    desired = desired_responses(smk.params.desired, dt)
    steps = tip_in_out_steps(params, maps, tip["speed_rpm"], tip["fuel_low_mm3"],
                             tip["fuel_high_mm3"], tip["t_before_s"], tip["t_after_s"], dt)
    tables = {"regions": read_parquet(smk.input.regions),
              "pi_gains": read_parquet(smk.input.pi_gains)}
    # every baseline gets the tables: each reads what its family needs (feed-forward none)
    controllers = {name: (lambda name=name: controller_from_tables(
        name, mpc=smk.params.mpc, dt_s=dt, **tables)) for name in BASELINES}
    runs, metrics = tip_in_out_runs(params, steps, controllers, dt, num["substeps"], desired)
    limits = getattr(smk.input, "limits", None)   # none for a black-box plant
    table = tip_in_out_verdicts(metrics, read_parquet(limits) if limits else None,
                                smk.params.spec)
    log.info("\n%s", table.to_string())
    write_parquet(runs, smk.output.series)
    write_csv(table, smk.output.table)


run_logged("tip_in_out_baselines", snakemake.log[0], main, snakemake)
