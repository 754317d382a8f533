"""Rule figure_tuning_example: the study's Fig. 8 (before and after tuning at one point)."""

from airpath.engine.simulate import Numerics
from airpath.io import read_parquet
from airpath.logs import run_logged
from airpath.report.tuning_figures import tuning_example_figure
from airpath.study import REGION_LABELS
from airpath.tuning.config import TuningConfig
from airpath.tuning.experiment import desired_responses


def main(log, smk):
    tun = TuningConfig.from_config(smk.params.tuning)
    ex = tun.need("example_point")
    table = read_parquet(smk.input[0])
    runs = {label: g.reset_index(drop=True) for label, g in table.groupby("run", sort=False)}
    model, region = str(table["model"].iloc[0]), int(table["region"].iloc[0])
    dt = Numerics.from_config(smk.params.numerics).dt_control_s
    desired = desired_responses(tun.need("desired"), dt)
    tuning_example_figure(runs, desired, f"MPC-{model} at {ex.speed_rpm:g} rpm, "
                          f"{ex.fuel_mm3:g} mm$^3$: fuel step +{tun.need('step').fuel_step_mm3:g} "
                          f"mm$^3$ (region {region} {REGION_LABELS[region]})", smk.output[0])


run_logged("figure_tuning_example", snakemake.log[0], main, snakemake)
