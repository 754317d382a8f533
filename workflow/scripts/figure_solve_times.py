"""Rule figure_solve_times: real-time evidence of the MPCs over a cycle."""

from airpath.io import read_parquet
from airpath.logs import run_logged
from airpath.report.closed_loop_figures import solve_time_figure
from airpath.study import controller_spec


def main(log, smk):
    runs = {name: read_parquet(smk.input[name], ["solve_time_ms", "iterations"])
            for name in smk.input.keys() if controller_spec(name).family_spec.solves_qp}
    solve_time_figure(runs, smk.wildcards.cycle, smk.params.dt_s * 1e3, smk.output[0])


run_logged("figure_solve_times", snakemake.log[0], main, snakemake)
