"""Rule figure_robustness."""

from airpath.io import read_parquet
from airpath.logs import run_logged
from airpath.report.closed_loop_figures import robustness_figure


def main(log, smk):
    robustness_figure(read_parquet(smk.input[0]), smk.wildcards.cycle, smk.output[0])


run_logged("figure_robustness", snakemake.log[0], main, snakemake)
