"""Rule figure_closed_loop."""

from airpath.io import read_parquet
from airpath.logs import run_logged
from airpath.report.closed_loop_figures import closed_loop_figure


def main(log, smk):
    runs = {name: read_parquet(smk.input[name], ["t_s", "p_im_bar", "x_egr"])
            for name in smk.input.keys()}
    closed_loop_figure(runs, smk.wildcards.cycle, smk.output[0])


run_logged("figure_closed_loop", snakemake.log[0], main, snakemake)
