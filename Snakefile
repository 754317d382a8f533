# The airpath study as a DAG: `snakemake --cores 2` runs everything below `results/`.
from pathlib import Path

from snakemake.utils import min_version, validate

min_version("9.0")


configfile: "config/config.yaml"


validate(config, "workflow/schemas/config.schema.yaml")

from airpath.config import check_config  # noqa: E402

check_config(config, source=", ".join(map(str, workflow.overwrite_configfiles)) or "config")

ENV = "workflow/envs/airpath.yaml"
CYCLES = sorted(config["cycles"])


include: "workflow/rules/plant.smk"
include: "workflow/rules/ident.smk"


rule all:
    input:
        "results/plant/steady_state.parquet",
        "results/plant/step_thermal_comparison.parquet",
        expand("results/cycles/{cycle}.parquet", cycle=CYCLES),
        "results/figures/step_thermal_comparison.png",
        "results/figures/setpoint_maps.png",
        expand("results/lpv/model_{model}.parquet", model=["A", "B", "C"]),
        expand("results/tables/model_validation_{cycle}.csv", cycle=CYCLES),
        expand("results/figures/model_validation_{cycle}.png", cycle=CYCLES),
        "results/figures/ident_validation_point.png",
