"""Rule tuning_weights: the 18 (model, region) results in one table."""

import pandas as pd

from airpath.io import read_parquet, write_csv, write_parquet
from airpath.logs import run_logged


def main(log, smk):
    table = pd.concat([read_parquet(p, ["model", "region", "q_p_im", "q_x_egr", "r_egr",
                                        "r_vgt", "spec_met", "meets_spec_or_limit"])
                       for p in smk.input],
                      ignore_index=True).sort_values(["model", "region"])
    log.info("spec met in %d of %d (model, region) pairs, spec or limit in %d",
             int(table.spec_met.sum()), len(table), int(table.meets_spec_or_limit.sum()))
    write_parquet(table, smk.output.table)
    write_csv(table, smk.output.csv)


run_logged("tuning_weights", snakemake.log[0], main, snakemake)
