"""Rule figure_ahead_prediction: 1 s-ahead predictions of both structures at a few points."""

from airpath.io import read_parquet
from airpath.logs import run_logged
from airpath.report.ident_figures import ahead_prediction_figure


def main(log, smk):
    points = [(p["speed_rpm"], p["fuel_mm3"]) for p in smk.params.points]
    ahead_prediction_figure(read_parquet(smk.input.excitation), read_parquet(smk.input.model),
                            smk.params.model, points, smk.output.png)


run_logged("figure_ahead_prediction", snakemake.log[0], main, snakemake)
