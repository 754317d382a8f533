"""Rule robustness_table: per controller, mean and worst over the Monte Carlo samples."""

import pandas as pd

from airpath.io import read_parquet, write_csv, write_parquet
from airpath.logs import run_logged
from airpath.report.tables import robustness_table


def main(log, smk):
    samples = pd.concat([read_parquet(p) for p in smk.input], ignore_index=True)
    table = robustness_table(smk.wildcards.cycle, samples)
    log.info("\n%s", table.to_string())
    write_parquet(samples, smk.output.samples)
    write_csv(table, smk.output.table)


run_logged("robustness_table", snakemake.log[0], main, snakemake)
