"""Rule figure_response_limits."""

import pandas as pd

from airpath.io import read_parquet
from airpath.logs import run_logged
from airpath.report.tuning_figures import response_limits_figure


def main(log, smk):
    table = read_parquet(smk.input.table, ["point", "case", "output", "t90_s"], finite=())
    series = pd.concat([read_parquet(p, ["case", "t_s"]) for p in smk.input.series],
                       ignore_index=True)
    response_limits_figure(table, series, smk.output.png)


run_logged("figure_response_limits", snakemake.log[0], main, snakemake)
