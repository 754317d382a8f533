"""Rule cycle: a normalized cycle table to speed, torque, fuel and set-points at 20 ms."""

from airpath.cycles.trajectory import cycle_trajectory
from airpath.engine.simulate import Numerics
from airpath.engine.torque import OperatingMaps
from airpath.io import read_parquet, write_parquet
from airpath.logs import run_logged


def main(log, smk):
    maps = OperatingMaps(read_parquet(smk.input.steady_state), source=smk.input.steady_state)
    eng = smk.params.engine
    traj = cycle_trajectory(
        smk.input.table, smk.params.cycle["regulation"], maps,
        idle_speed_rpm=eng["idle_speed_rpm"], governor_cutoff_rpm=eng["governor_cutoff_rpm"],
        dt_s=Numerics.from_config(smk.params.numerics).dt_control_s,
        motoring=smk.params.options["motoring"],
    )
    den, tab = traj.denormalised, traj.table
    log.info("%s: %d s, characteristic speeds %s", smk.wildcards.cycle, len(den.table),
             {k: round(v, 1) for k, v in den.speeds.items()})
    log.info("speed %.0f..%.0f rpm, torque %.0f..%.0f N m, fuel %.1f..%.1f mm^3, %d motoring "
             "samples", tab.speed_rpm.min(), tab.speed_rpm.max(), tab.torque_nm.min(),
             tab.torque_nm.max(), tab.fuel_mm3.min(), tab.fuel_mm3.max(),
             int(tab.motoring.sum()))
    write_parquet(tab, smk.output[0], metadata=traj.metadata())


run_logged("cycle", snakemake.log[0], main, snakemake)
