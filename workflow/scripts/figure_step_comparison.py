"""Rule figure_step_comparison."""

from airpath.io import read_parquet
from airpath.logs import run_logged
from airpath.report.plant_figures import step_comparison_figure


def main(log, smk):
    step_comparison_figure(read_parquet(smk.input[0], ["t_s", "case", "p_im_bar", "x_egr"]),
                           smk.output[0])


run_logged("figure_step_comparison", snakemake.log[0], main, snakemake)
