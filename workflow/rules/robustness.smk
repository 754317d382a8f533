# Beyond the study: Monte Carlo robustness to plant and sensor error, real-time evidence.

ROBUST = config["robustness"]
SAMPLES = list(range(ROBUST["n_samples"]))
# the rules whose {cycle} runs over the Monte Carlo's cycles (robustness.cycles)
ROBUSTNESS_CYCLE_RULES = ("robustness_sample", "robustness_table", "figure_robustness")


wildcard_constraints:
    sample="[0-9]+",


rule robustness_sample:
    input:
        unpack(all_controller_inputs),
        **PLANT_INPUT,
        trajectory=res("cycles/{cycle}.parquet"),
    output:
        res("robustness/{cycle}/sample_{sample}.parquet"),
    params:
        **plant_params(),
        controller_config=mpc_params(),
        robustness=canonical(ROBUST),
        controllers=canonical(ROBUSTNESS_CONTROLLERS),
        window_s=lambda wc: canonical(ROBUST.get("window_s", config["closed_loop"]["window_s"])),
    resources:
        mem_mb=1500,
        runtime=30,
    log:
        res("logs/robustness/{cycle}/sample_{sample}.log"),
    benchmark:
        res("benchmarks/robustness/{cycle}/sample_{sample}.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/robustness_sample.py"


rule robustness_table:
    input:
        expand(res("robustness/{{cycle}}/sample_{sample}.parquet"), sample=SAMPLES),
    output:
        table=report(res("tables/robustness_{cycle}.csv"), caption="../report/robustness.rst",
                     category="Robustness", subcategory="{cycle}"),
        samples=res("robustness/{cycle}/samples.parquet"),
    log:
        res("logs/tables/robustness_{cycle}.log"),
    benchmark:
        res("benchmarks/tables/robustness_{cycle}.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/robustness_table.py"


rule figure_robustness:
    input:
        res("robustness/{cycle}/samples.parquet"),
    output:
        png=report(res("figures/robustness_{cycle}.png"), caption="../report/robustness.rst",
                   category="Robustness", subcategory="{cycle}"),
        pdf=res("figures/robustness_{cycle}.pdf"),
    log:
        res("logs/figures/robustness_{cycle}.log"),
    benchmark:
        res("benchmarks/figures/robustness_{cycle}.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_robustness.py"


rule figure_solve_times:
    input:
        **controller_runs("closed_loop/{cycle}/{controller}.parquet", COMPARED_CONTROLLERS),
    output:
        png=report(res("figures/solve_times_{cycle}.png"), caption="../report/closed_loop.rst",
                   category="Closed loop", subcategory="{cycle}"),
        pdf=res("figures/solve_times_{cycle}.pdf"),
    params:
        dt_s=canonical(config["numerics"]["dt_control_s"]),
    log:
        res("logs/figures/solve_times_{cycle}.log"),
    benchmark:
        res("benchmarks/figures/solve_times_{cycle}.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_solve_times.py"
