"""Rule tip_in_out: fuel tip-in and tip-out at constant speed for the three MPCs."""


from airpath.control.factory import build_controller
from airpath.engine.torque import OperatingMaps
from airpath.engines import engine_from_config
from airpath.io import read_parquet, write_csv, write_parquet
from airpath.logs import run_logged
from airpath.lpv import LPVModel
from airpath.mpc import MPCConfig
from airpath.regions import RegionTable
from airpath.report.tables import tip_in_out_verdicts
from airpath.study import CONTROLLERS, STUDY_MPCS
from airpath.tuning.experiment import desired_responses, tip_in_out_runs, tip_in_out_steps


def main(log, smk):
    params = engine_from_config(smk.params.engine, getattr(smk.params, "plant", None))
    maps = OperatingMaps(read_parquet(smk.input.steady_state))
    regions = RegionTable.from_regions(read_parquet(smk.input.regions))
    weights = read_parquet(smk.input.weights)
    cfg = MPCConfig.from_config(dict(smk.params.mpc), source="config: mpc")
    num, tip = smk.params.numerics, smk.params.tip
    dt = num["dt_control_s"]
    desired = desired_responses(smk.params.desired, dt)
    steps = tip_in_out_steps(params, maps, tip["speed_rpm"], tip["fuel_low_mm3"],
                             tip["fuel_high_mm3"], tip["t_before_s"], tip["t_after_s"], dt)
    controllers = {}
    for name in STUDY_MPCS:
        path = smk.input[f"lpv_{CONTROLLERS[name].model}"]
        lpv = LPVModel.from_table(read_parquet(path), source=path, structure=cfg.structure)
        controllers[name] = (lambda name=name, lpv=lpv: build_controller(
            name, lpv=lpv, weights=weights, regions=regions, mpc_cfg=cfg))
    runs, metrics = tip_in_out_runs(params, steps, controllers, dt, num["substeps"], desired)
    limits = getattr(smk.input, "limits", None)   # none for a black-box plant
    table = tip_in_out_verdicts(metrics, read_parquet(limits) if limits else None,
                                smk.params.spec)
    log.info("\n%s", table.to_string())
    write_parquet(runs, smk.output.series)
    write_csv(table, smk.output.table)


run_logged("tip_in_out", snakemake.log[0], main, snakemake)
