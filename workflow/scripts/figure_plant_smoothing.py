"""Rule figure_plant_smoothing."""

import numpy as np

from airpath.engine.params import params_from_config
from airpath.engine.smoothing import band, c_m_curve, with_mode
from airpath.io import read_parquet
from airpath.logs import run_logged
from airpath.report.plant_figures import plant_smoothing_figure


def main(log, smk):
    params = params_from_config(smk.params.engine)
    lo, hi = band(params)
    w = np.linspace(lo - 0.5 * params.c_m_band, hi + 0.5 * params.c_m_band, 801)
    curve = {"w_t_rad_s": w, "published": c_m_curve(with_mode(params, "published"), w),
             "smooth": c_m_curve(with_mode(params, "smooth"), w)}
    plant_smoothing_figure(read_parquet(smk.input[0]), curve, (lo, hi), smk.output.png)


run_logged("figure_plant_smoothing", snakemake.log[0], main, snakemake)
