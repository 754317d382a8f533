# Calibration stage (the study's Section IV): regions, per-(model, region) automatic tuning.


rule regions:
    input:
        res("plant/steady_state.parquet"),
    output:
        res("tuning/regions.parquet"),
    params:
        regions=canonical(config["tuning"]["regions"]),
    log:
        res("logs/tuning/regions.log"),
    benchmark:
        res("benchmarks/tuning/regions.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/regions.py"


rule tuning_cycle_limit:
    priority: 10        # every tuning job waits for it: before the evaluation's cycle limits
    input:
        **PLANT_INPUT,
        trajectory=res(f"cycles/{config['tuning']['cycle']['cycle']}.parquet"),
    output:
        res("tuning/cycle_limit.parquet"),
    params:
        **plant_params(),
        bounds=input_bounds(),
        limits=lambda wc: cycle_limit_params(wc, "causal"),
        window_s=canonical(config["tuning"]["cycle"]["segment_s"]),
        limit="causal",
        cycle=canonical(config["tuning"]["cycle"]["cycle"]),
    resources:
        mem_mb=1000,
        runtime=20,
    log:
        res("logs/tuning/cycle_limit.log"),
    benchmark:
        res("benchmarks/tuning/cycle_limit.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/cycle_limit.py"


rule tune_pair:
    input:
        **PLANT_INPUT,
        steady_state=res("plant/steady_state.parquet"),
        regions=res("tuning/regions.parquet"),
        lpv=res("lpv/model_{model}.parquet"),
        cycle=res(f"cycles/{config['tuning']['cycle']['cycle']}.parquet"),
        **limit_inputs(),
    output:
        res("tuning/pairs/{model}_{region}.parquet"),
    params:
        family=lambda wc: f"mpc_{wc.model}",
        **plant_params(),
        controller_config=mpc_params(),
        tuning=tuning_params("mpc"),
    resources:
        mem_mb=1500,
        runtime=30,
    log:
        res("logs/tuning/{model}_{region}.log"),
    benchmark:
        res("benchmarks/tuning/{model}_{region}.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/tune_pair.py"


rule tuning_weights:
    input:
        expand(res("tuning/pairs/{model}_{region}.parquet"), model=MODELS, region=REGIONS),
    output:
        table=res("tuning/weights.parquet"),
        csv=report(res("tables/tuning_weights.csv"), caption="../report/tuning.rst",
                   category="Calibration"),
    log:
        res("logs/tuning/weights.log"),
    benchmark:
        res("benchmarks/tuning/weights.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/tuning_weights.py"


rule tune_pi:
    input:
        **PLANT_INPUT,
        steady_state=res("plant/steady_state.parquet"),
        regions=res("tuning/regions.parquet"),
        cycle=res(f"cycles/{config['tuning']['cycle']['cycle']}.parquet"),
        **limit_inputs(),
    output:
        res("tuning/pi/{region}.parquet"),
    params:
        family="pi",
        **plant_params(),
        controller_config=control_bounds(),
        tuning=tuning_params("pi"),
    resources:
        mem_mb=1000,
        runtime=20,
    log:
        res("logs/tuning/pi_{region}.log"),
    benchmark:
        res("benchmarks/tuning/pi_{region}.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/tune_pair.py"


rule pi_gains:
    input:
        expand(res("tuning/pi/{region}.parquet"), region=REGIONS),
    output:
        table=res("tuning/pi_gains.parquet"),
        csv=report(res("tables/tuning_pi_gains.csv"), caption="../report/tuning.rst",
                   category="Calibration"),
    log:
        res("logs/tuning/pi_gains.log"),
    benchmark:
        res("benchmarks/tuning/pi_gains.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/pi_gains.py"


rule figure_regions:
    input:
        res("tuning/regions.parquet"),
    output:
        png=report(res("figures/tuning_regions.png"), caption="../report/regions.rst",
                   category="Calibration"),
        pdf=res("figures/tuning_regions.pdf"),
    log:
        res("logs/figures/tuning_regions.log"),
    benchmark:
        res("benchmarks/figures/tuning_regions.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_regions.py"


rule tuning_example:
    input:
        **PLANT_INPUT,
        steady_state=res("plant/steady_state.parquet"),
        regions=res("tuning/regions.parquet"),
        weights=res("tuning/weights.parquet"),
        lpv=res(f"lpv/model_{config['tuning']['example_point']['model']}.parquet"),
    output:
        res("tuning/example.parquet"),
    params:
        **plant_params(),
        mpc=mpc_params(),
        tuning=canonical(config["tuning"]),
    resources:
        mem_mb=1000,
        runtime=20,
    log:
        res("logs/tuning/example.log"),
    benchmark:
        res("benchmarks/tuning/example.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/tuning_example.py"


rule figure_tuning_example:
    input:
        res("tuning/example.parquet"),
    output:
        png=report(res("figures/tuning_example.png"), caption="../report/tuning.rst",
                   category="Calibration"),
        pdf=res("figures/tuning_example.pdf"),
    params:
        numerics=canonical(config["numerics"]),
        tuning=canonical(config["tuning"]),
    log:
        res("logs/figures/tuning_example.log"),
    benchmark:
        res("benchmarks/figures/tuning_example.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_tuning_example.py"


# The plant's response limit (docs/response-limits.md): the best response any controller could
# give on the Case II plant within the input bounds, per region's step cases (in parallel with
# the tuning) and for the tip-in/out; not an input of any controller.
rule response_limits:
    priority: 10        # the tuning of its region waits for it
    input:
        **PLANT_INPUT,
        steady_state=res("plant/steady_state.parquet"),
        regions=res("tuning/regions.parquet"),
    output:
        table=res("tuning/limits/{region}.parquet"),
        series=res("tuning/limits/{region}_series.parquet"),
    params:
        **plant_params(),
        bounds=input_bounds(),
        tuning=limits_params(),
    resources:
        mem_mb=1000,
        runtime=20,
    log:
        res("logs/tuning/limits_{region}.log"),
    benchmark:
        res("benchmarks/tuning/limits_{region}.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/response_limits.py"


rule response_limits_tip:
    input:
        **PLANT_INPUT,
        steady_state=res("plant/steady_state.parquet"),
    output:
        table=res("tuning/limits/tip.parquet"),
        series=res("tuning/limits/tip_series.parquet"),
    params:
        **plant_params(),
        bounds=input_bounds(),
        tuning=limits_params(),
        tip=canonical(config["closed_loop"]["tip_in_out"]),
    resources:
        mem_mb=1000,
        runtime=20,
    log:
        res("logs/tuning/limits_tip.log"),
    benchmark:
        res("benchmarks/tuning/limits_tip.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/response_limits.py"


rule response_limits_table:
    input:
        expand(res("tuning/limits/{region}.parquet"), region=REGIONS + ["tip"]),
    output:
        table=res("tuning/response_limits.parquet"),
        csv=report(res("tables/response_limits.csv"), caption="../report/response_limits.rst",
                   category="Calibration"),
    log:
        res("logs/tuning/response_limits.log"),
    benchmark:
        res("benchmarks/tuning/response_limits.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/response_limits_table.py"


rule figure_response_limits:
    input:
        table=res("tuning/response_limits.parquet"),
        series=expand(res("tuning/limits/{region}_series.parquet"), region=REGIONS + ["tip"]),
    output:
        png=report(res("figures/response_limits.png"), caption="../report/response_limits.rst",
                   category="Calibration"),
        pdf=res("figures/response_limits.pdf"),
    log:
        res("logs/figures/response_limits.log"),
    benchmark:
        res("benchmarks/figures/response_limits.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_response_limits.py"
