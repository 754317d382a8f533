"""Rule pi_gains: the six regions' PI gains in one table."""

import pandas as pd

from airpath.control.pi import GAIN_NAMES
from airpath.io import read_parquet, write_csv, write_parquet
from airpath.logs import run_logged


def main(log, smk):
    table = pd.concat([read_parquet(p, ["region", *GAIN_NAMES, "spec_met", "meets_spec_or_limit"])
                       for p in smk.input], ignore_index=True).sort_values("region")
    table["model"] = "pi"
    log.info("PI: spec met in %d of %d regions, spec or limit in %d",
             int(table.spec_met.sum()), len(table), int(table.meets_spec_or_limit.sum()))
    write_parquet(table, smk.output.table)
    write_csv(table, smk.output.csv)


run_logged("pi_gains", snakemake.log[0], main, snakemake)
