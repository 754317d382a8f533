"""Rule figure_regions."""

from airpath.io import read_parquet
from airpath.logs import run_logged
from airpath.report.tuning_figures import regions_figure


def main(log, smk):
    regions_figure(read_parquet(smk.input[0], ["speed_rpm", "fuel_mm3", "region"]),
                   smk.output[0])


run_logged("figure_regions", snakemake.log[0], main, snakemake)
