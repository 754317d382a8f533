"""Rule figure_validation: LPV models against the plant over a cycle."""

from airpath.io import read_parquet
from airpath.logs import run_logged
from airpath.report.ident_figures import cycle_validation_figure


def main(log, smk):
    cycle_validation_figure(read_parquet(smk.input[0]), smk.wildcards.cycle, smk.output[0],
                            smk.params.structure)


run_logged("figure_validation", snakemake.log[0], main, snakemake)
