"""Rule figure_plant_smoothing: published vs smooth turbine efficiency, from the comparison's
tables."""

from airpath.io import read_parquet, read_parquet_metadata
from airpath.logs import run_logged
from airpath.report.plant_figures import plant_smoothing_figure


def main(log, smk):
    curve = read_parquet(smk.input.curve)
    meta = read_parquet_metadata(smk.input.curve)
    band = (float(meta["band_lo_rad_s"]), float(meta["band_hi_rad_s"]))
    plant_smoothing_figure(read_parquet(smk.input.table),
                           {c: curve[c].to_numpy() for c in curve.columns}, band, smk.output.png)


run_logged("figure_plant_smoothing", snakemake.log[0], main, snakemake)
