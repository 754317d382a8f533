"""Rule figure_closed_loop."""

from pathlib import Path

from airpath.io import read_parquet
from airpath.logs import run_logged
from airpath.report.closed_loop_figures import closed_loop_figure


def main(log, smk):
    runs = {Path(p).stem: read_parquet(p, ["t_s", "p_im_bar", "x_egr"]) for p in smk.input}
    closed_loop_figure(runs, smk.wildcards.cycle, smk.output[0])


run_logged("figure_closed_loop", snakemake.log[0], main, snakemake)
