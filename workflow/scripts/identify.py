"""Rule identify: per-point model A, B or C from the excitation data of its case."""

from airpath.ident.experiments import identify_grid
from airpath.ident.point import IdentConfig
from airpath.io import read_parquet, write_parquet
from airpath.logs import Progress, run_logged


def main(log, smk):
    model = smk.wildcards.model
    data = read_parquet(smk.input.excitation, ["point", "experiment", "split", "p_im_bar", "x_egr",
                                               "u_egr_pct", "u_vgt_pct", "fuel_mm3"])
    steady = read_parquet(smk.input.steady_state)
    cfg = IdentConfig.from_mapping(smk.params.ident, source="config: ident")
    rows = identify_grid(data, steady, model, cfg, progress=Progress(log, f"model {model}"))
    log.info("model %s: spectral radius max %.4f; estimator %s; validation free-run MAE p_im "
             "mean %.4f bar, x_egr mean %.4f; fit time %.1f s total", model,
             rows.spectral_radius.max(), rows.estimator.value_counts().to_dict(),
             rows.freerun_mae_p_im_bar.mean(), rows.freerun_mae_x_egr.mean(),
             rows.fit_time_s.sum())
    write_parquet(rows, smk.output[0], metadata={
        "model": model,
        "units": "x = (p_im bar, x_egr -); u = (EGR % open, VGT % closed[, fuel mm^3/stroke])"})


run_logged("identify", snakemake.log[0], main, snakemake)
