"""Rule step_comparison: the study's Case I / Case II step comparison on this engine."""

from airpath.engine.simulate import Numerics
from airpath.engine.steady_state import equilibrium
from airpath.engine.step_test import thermal_step_comparison
from airpath.engine.torque import OperatingMaps
from airpath.engines import engine_from_config
from airpath.io import read_parquet, write_parquet
from airpath.logs import run_logged
from airpath.metrics import settling_time_s


def main(log, smk):
    params = engine_from_config(smk.params.engine, getattr(smk.params, "plant", None))
    step = smk.params.step
    maps = OperatingMaps(read_parquet(smk.input.steady_state), source=smk.input.steady_state)
    ff = maps.lookup(step["speed_rpm"], step["fuel_mm3"])
    u_egr, u_vgt = float(ff["u_egr_pct"]), float(ff["u_vgt_pct"])
    num = Numerics.from_config(smk.params.numerics)
    df = thermal_step_comparison(params, step["speed_rpm"], step["fuel_mm3"], u_egr, u_vgt,
                                 step["schedule"], step["duration_s"], num.dt_control_s,
                                 num.substeps)
    # Response times after each operating-point step, to the shared final equilibrium.
    times = [e["t_s"] for e in step["schedule"]] + [step["duration_s"]]
    for k, e in enumerate(step["schedule"]):
        if not ({"delta_fuel_mm3", "delta_speed_rpm"} & set(e)):
            continue
        seg = df[(df.t_s >= e["t_s"]) & (df.t_s < times[k + 1])]
        last = seg[seg.case == "I"].iloc[-1]
        fin = equilibrium(params, last.speed_rpm, last.fuel_mm3, last.u_egr_pct, last.u_vgt_pct)
        for case in ("I", "II"):
            d = df[df.case == case]
            t90 = settling_time_s(d.t_s.to_numpy(), d.p_im_bar.to_numpy(), e["t_s"],
                                  times[k + 1], y_final=fin.p_im_bar)
            log.info("step at %.0f s: Case %s p_im 90 %% time %.2f s", e["t_s"], case, t90)
    write_parquet(df, smk.output[0], metadata={"u_egr_start_pct": repr(u_egr),
                                               "u_vgt_start_pct": repr(u_vgt)})


run_logged("step_comparison", snakemake.log[0], main, snakemake)
