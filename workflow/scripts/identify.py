"""Rule identify: per-point models A, B or C from the excitation data of its case, in the study's
first-order structure and the delayed structure chosen on the validation data."""

from airpath.ident.experiments import identify_grid
from airpath.ident.point import IdentConfig
from airpath.io import read_parquet, write_parquet
from airpath.logs import Progress, run_logged


def main(log, smk):
    model = smk.wildcards.model
    data = read_parquet(smk.input.excitation, ["point", "experiment", "split", "p_im_bar", "x_egr",
                                               "u_egr_pct", "u_vgt_pct", "fuel_mm3"])
    steady = read_parquet(smk.input.steady_state)
    cfg = IdentConfig.from_config(smk.params.ident, source="config: ident")
    rows = identify_grid(data, steady, model, cfg, progress=Progress(log, f"model {model}"),
                         log=log.info)
    for structure, g in rows.groupby("structure", sort=False):
        log.info("model %s, %s (%s): spectral radius max %.4f; estimator %s; ridge %s; "
                 "validation MAE p_im free run %.4f / 50 steps %.4f bar, x_egr %.4f / %.4f; "
                 "fit time %.1f s", model, structure, g.structure_spec.iloc[0],
                 g.spectral_radius.max(), g.estimator.value_counts().to_dict(),
                 g.ridge_lambda.value_counts().to_dict(), g.freerun_mae_p_im_bar.mean(),
                 g.h50_mae_p_im_bar.mean(), g.freerun_mae_x_egr.mean(), g.h50_mae_x_egr.mean(),
                 g.fit_time_s.sum())
    write_parquet(rows, smk.output[0], metadata={
        "model": model, "structure_of_record": cfg.structure,
        "units": "x = (p_im bar, x_egr -); u = (EGR % open, VGT % closed[, fuel mm^3/stroke])"})


run_logged("identify", snakemake.log[0], main, snakemake)
