"""Rule figure_tip_in_out."""

from airpath.io import read_parquet
from airpath.logs import run_logged
from airpath.report.closed_loop_figures import tip_in_out_figure


def main(log, smk):
    tip_in_out_figure(read_parquet(smk.input[0], ["controller", "direction", "t_s"]),
                      smk.output[0])


run_logged("figure_tip_in_out", snakemake.log[0], main, snakemake)
