"""Rule cycle: a normalized cycle table to speed, torque, fuel and set-points at 20 ms."""

from airpath.engine.cycles import denormalise, load_cycle, resample
from airpath.engine.torque import OperatingMaps, cycle_trajectory
from airpath.io import read_parquet, write_parquet
from airpath.logs import run_logged


def main(log, smk):
    maps = OperatingMaps(read_parquet(smk.input.steady_state), source=smk.input.steady_state)
    eng = smk.params.engine
    curve = maps.full_load_curve(eng["idle_speed_rpm"], eng["governor_cutoff_rpm"])
    cycle = load_cycle(smk.input.table, smk.params.cycle["regulation"])
    den = denormalise(cycle, curve, motoring=smk.params.options["motoring"])
    log.info("%s: %d s, characteristic speeds %s", smk.wildcards.cycle, len(cycle),
             {k: round(v, 1) for k, v in den.speeds.items()})
    trace = resample(den, dt_s=smk.params.numerics["dt_control_s"])
    traj = cycle_trajectory(maps, trace)
    log.info("speed %.0f..%.0f rpm, torque %.0f..%.0f N m, fuel %.1f..%.1f mm^3, %d motoring "
             "samples", traj.speed_rpm.min(), traj.speed_rpm.max(), traj.torque_nm.min(),
             traj.torque_nm.max(), traj.fuel_mm3.min(), traj.fuel_mm3.max(),
             int(traj.motoring.sum()))
    write_parquet(traj, smk.output[0], metadata=den.metadata())


run_logged("cycle", snakemake.log[0], main, snakemake)
