"""Rule closed_loop_table: the study's Tables II/III with solve times and violations."""

from airpath.bounds import ControlBounds
from airpath.io import read_parquet, write_csv
from airpath.logs import run_logged
from airpath.report.tables import closed_loop_table


def main(log, smk):
    runs = {name: read_parquet(smk.input[name], ["p_im_bar", "x_egr", "p_im_trg_bar", "x_egr_trg",
                                                 "solve_time_ms", "u_egr_pct", "u_vgt_pct", "t_s"])
            for name in smk.input.keys()}
    table = closed_loop_table(smk.wildcards.cycle, runs,
                              ControlBounds.from_config(smk.params.bounds))
    log.info("\n%s", table.to_string())
    write_csv(table, smk.output[0])


run_logged("closed_loop_table", snakemake.log[0], main, snakemake)
