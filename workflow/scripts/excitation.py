"""Rule excitation: random-step experiments at every grid point, one batch run per split."""

import numba

from airpath.engine.simulate import Numerics
from airpath.engines import engine_from_config
from airpath.ident.experiments import ExcitationSpec, run_excitation
from airpath.io import read_parquet, write_parquet
from airpath.logs import Progress, run_logged


def main(log, smk):
    numba.set_num_threads(max(1, smk.threads))
    params = engine_from_config(smk.params.engine, getattr(smk.params, "plant", None))
    steady = read_parquet(smk.input.steady_state,
                          ["speed_rpm", "fuel_mm3", "p_im_bar", "x_egr", "u_egr_pct", "u_vgt_pct"])
    spec = ExcitationSpec.from_config(smk.params.excitation)
    case = smk.wildcards.case
    num = Numerics.from_config(smk.params.numerics)
    log.info("Case %s: %d points, experiments %s, %.0f s per split", case, len(steady),
             smk.params.experiments, spec.duration_s)
    df = run_excitation(params, steady, spec, transient=(case == "II"),
                        experiments=tuple(smk.params.experiments), dt_s=num.dt_control_s,
                        substeps=num.substeps, progress=Progress(log, f"excitation case {case}",
                                                                    every_pct=1))
    log.info("%d rows; p_im %.3f..%.3f bar, x_egr %.3f..%.3f", len(df), df.p_im_bar.min(),
             df.p_im_bar.max(), df.x_egr.min(), df.x_egr.max())
    write_parquet(df, smk.output[0], metadata={"case": case, "dt_s": repr(num.dt_control_s)})


run_logged("excitation", snakemake.log[0], main, snakemake)
