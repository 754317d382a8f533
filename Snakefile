# The airpath study as a DAG: `snakemake --cores 2` runs everything into results/.
from snakemake.utils import min_version, validate

min_version("9.0")


# `snakemake --report FILE` (Snakemake's own report: the DAG, run times, and the figures and
# tables the rules annotate with report:); results/report.html stays the study's report.
report: "workflow/report/workflow.rst"


configfile: "config/config.yaml"


# No NaN or infinity anywhere (the schema's ranges let them through), then the schema; the
# semantic checks follow in workflow/rules/common.smk.
from airpath.config import check_finite

check_finite(config, source=" + ".join(map(str, workflow.configfiles)) or "config")
validate(config, "workflow/schemas/config.schema.yaml")


include: "workflow/rules/common.smk"
include: "workflow/rules/plant.smk"
include: "workflow/rules/ident.smk"
include: "workflow/rules/tune.smk"
include: "workflow/rules/closed_loop.smk"
include: "workflow/rules/robustness.smk"
include: "workflow/rules/report.smk"


rule all:
    input:
        res("plant/steady_state.parquet"),
        res("plant/step_thermal_comparison.parquet"),
        expand(res("cycles/{cycle}.parquet"), cycle=CYCLES),
        res("figures/step_thermal_comparison.png"),
        res("figures/setpoint_maps.png"),
        res("figures/plant_smoothing.png"),
        expand(res("lpv/model_{model}.parquet"), model=MODELS),
        expand(res("tables/model_validation_{cycle}.csv"), cycle=CYCLES),
        expand(res("figures/model_validation_{cycle}.png"), cycle=CYCLES),
        res("figures/ident_validation_point.png"),
        res("figures/ident_ahead_prediction.png"),
        res("tuning/weights.parquet"),
        res("figures/tuning_regions.png"),
        res("figures/tuning_example.png"),
        res("tables/response_limits.csv"),
        res("figures/response_limits.png"),
        expand(res("tables/closed_loop_{cycle}.csv"), cycle=CYCLES),
        expand(res("figures/closed_loop_{cycle}.png"), cycle=CYCLES),
        res("tables/tip_in_out.csv"),
        res("figures/tip_in_out.png"),
        expand(res("figures/solve_times_{cycle}.png"), cycle=CYCLES),
        expand(res("tables/robustness_{cycle}.csv"), cycle=config["robustness"]["cycles"]),
        expand(res("figures/robustness_{cycle}.png"), cycle=config["robustness"]["cycles"]),
        res("report.html"),
