"""Rule figure_ident_point: validation split at one point, Model A (Case I) and C (Case II)."""

from airpath.io import read_parquet
from airpath.logs import run_logged
from airpath.report.ident_figures import ident_point_figure


def main(log, smk):
    pt = smk.params.point
    models = {m: read_parquet(smk.input[f"model_{m}"]) for m in ("A", "C")}
    ident_point_figure({"A": read_parquet(smk.input.case_I), "C": read_parquet(smk.input.case_II)},
                       models, pt["speed_rpm"], pt["fuel_mm3"], smk.output[0],
                       smk.params.structure)


run_logged("figure_ident_point", snakemake.log[0], main, snakemake)
