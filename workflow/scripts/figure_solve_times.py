"""Rule figure_solve_times: real-time evidence of the MPCs over a cycle."""

from pathlib import Path

from airpath.io import read_parquet
from airpath.logs import run_logged
from airpath.report.closed_loop_figures import solve_time_figure


def main(log, smk):
    runs = {Path(p).stem: read_parquet(p, ["solve_time_ms", "iterations"]) for p in smk.input
            if Path(p).stem.startswith("mpc_")}
    solve_time_figure(runs, smk.wildcards.cycle, smk.params.dt_s * 1e3, smk.output[0])


run_logged("figure_solve_times", snakemake.log[0], main, snakemake)
