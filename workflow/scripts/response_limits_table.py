"""Rule response_limits_table: the per-region and tip-in/out response limits in one table."""

import pandas as pd

from airpath.io import read_parquet, write_csv, write_parquet
from airpath.logs import run_logged
from airpath.tuning.limits import TABLE_COLUMNS


def main(log, smk):
    parts = [read_parquet(p, TABLE_COLUMNS, finite=()) for p in smk.input]
    table = pd.concat([p for p in parts if len(p)], ignore_index=True)
    table = table.sort_values(["region", "speed_rpm", "fuel_mm3", "case", "output"],
                              kind="stable").reset_index(drop=True)
    cases = table.drop_duplicates(["region", "point", "case"])
    log.info("%d cases, %.1f s CPU in all (%.1f s per case at most)\n%s", len(cases),
             cases.run_time_cpu_s.sum(), table.run_time_cpu_s.max(), table.to_string())
    write_parquet(table, smk.output.table)
    write_csv(table, smk.output.csv)


run_logged("response_limits_table", snakemake.log[0], main, snakemake)
