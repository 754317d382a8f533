"""Rule figure_setpoint_maps."""

from airpath.io import read_parquet
from airpath.logs import run_logged
from airpath.report.plant_figures import setpoint_maps_figure


def main(log, smk):
    setpoint_maps_figure(read_parquet(smk.input[0]), smk.output[0])


run_logged("figure_setpoint_maps", snakemake.log[0], main, snakemake)
