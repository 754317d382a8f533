# Calibration stage (the study's Section IV): regions, per-(model, region) automatic tuning.

REGION_IDS = [1, 2, 3, 4, 5, 6]


wildcard_constraints:
    region="[1-6]",


rule regions:
    input:
        res("plant/steady_state.parquet"),
    output:
        res("tuning/regions.parquet"),
    params:
        regions=canonical(config["tuning"]["regions"]),
    log:
        res("logs/tuning/regions.log"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/tuning_regions.py"


rule tune_pair:
    input:
        parameters=config["engine"]["parameters_file"],
        steady_state=res("plant/steady_state.parquet"),
        regions=res("tuning/regions.parquet"),
        lpv=res("lpv/model_{model}.parquet"),
        cycle=res(f"cycles/{config['tuning']['cycle']['cycle']}.parquet"),
        limits=res("tuning/limits/{region}.parquet"),
    output:
        res("tuning/pairs/{model}_{region}.parquet"),
    params:
        family=lambda wc: f"mpc_{wc.model}",
        evaluation_window_s=canonical(config["closed_loop"]["window_s"]),
        engine=canonical(config["engine"]),
        numerics=canonical(config["numerics"]),
        mpc=canonical(config["mpc"]),
        tuning=tuning_params("mpc"),
    resources:
        mem_mb=1500,
        runtime=30,
    log:
        res("logs/tuning/{model}_{region}.log"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/tune_pair.py"


rule tuning_weights:
    input:
        expand(res("tuning/pairs/{model}_{region}.parquet"), model=MODELS, region=REGION_IDS),
    output:
        table=res("tuning/weights.parquet"),
        csv=report(res("tables/tuning_weights.csv"), caption="../report/tuning.rst",
                   category="Calibration"),
    log:
        res("logs/tuning/weights.log"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/tuning_weights.py"


rule tune_pi:
    input:
        parameters=config["engine"]["parameters_file"],
        steady_state=res("plant/steady_state.parquet"),
        regions=res("tuning/regions.parquet"),
        cycle=res(f"cycles/{config['tuning']['cycle']['cycle']}.parquet"),
        limits=res("tuning/limits/{region}.parquet"),
    output:
        res("tuning/pi/{region}.parquet"),
    params:
        family="pi",
        evaluation_window_s=canonical(config["closed_loop"]["window_s"]),
        engine=canonical(config["engine"]),
        numerics=canonical(config["numerics"]),
        mpc=canonical({k: config["mpc"][k] for k in ("u_min", "u_max", "x_min", "x_max")}),
        tuning=tuning_params("pi"),
    resources:
        mem_mb=1000,
        runtime=20,
    log:
        res("logs/tuning/pi_{region}.log"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/tune_pair.py"


rule pi_gains:
    input:
        expand(res("tuning/pi/{region}.parquet"), region=REGION_IDS),
    output:
        table=res("tuning/pi_gains.parquet"),
        csv=report(res("tables/tuning_pi_gains.csv"), caption="../report/tuning.rst",
                   category="Calibration"),
    log:
        res("logs/tuning/pi_gains.log"),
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
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_regions.py"


rule tuning_example:
    input:
        parameters=config["engine"]["parameters_file"],
        steady_state=res("plant/steady_state.parquet"),
        regions=res("tuning/regions.parquet"),
        weights=res("tuning/weights.parquet"),
        lpv=res(f"lpv/model_{config['tuning']['example_point']['model']}.parquet"),
    output:
        res("tuning/example.parquet"),
    params:
        engine=canonical(config["engine"]),
        numerics=canonical(config["numerics"]),
        mpc=canonical(config["mpc"]),
        tuning=canonical(config["tuning"]),
    resources:
        mem_mb=1000,
        runtime=20,
    log:
        res("logs/tuning/example.log"),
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
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_tuning_example.py"


# The plant's response limit (docs/response-limits.md): the best response any controller could
# give on the Case II plant within the input bounds, per region's step cases (in parallel with
# the tuning) and for the tip-in/out; not an input of any controller.
rule response_limits:
    input:
        parameters=config["engine"]["parameters_file"],
        steady_state=res("plant/steady_state.parquet"),
        regions=res("tuning/regions.parquet"),
    output:
        table=res("tuning/limits/{region}.parquet"),
        series=res("tuning/limits/{region}_series.parquet"),
    params:
        engine=canonical(config["engine"]),
        numerics=canonical(config["numerics"]),
        mpc=canonical({"u_min": config["mpc"]["u_min"], "u_max": config["mpc"]["u_max"]}),
        tuning=limits_params(),
    resources:
        mem_mb=1000,
        runtime=20,
    log:
        res("logs/tuning/limits_{region}.log"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/response_limits.py"


rule response_limits_tip:
    input:
        parameters=config["engine"]["parameters_file"],
        steady_state=res("plant/steady_state.parquet"),
    output:
        table=res("tuning/limits/tip.parquet"),
        series=res("tuning/limits/tip_series.parquet"),
    params:
        engine=canonical(config["engine"]),
        numerics=canonical(config["numerics"]),
        mpc=canonical({"u_min": config["mpc"]["u_min"], "u_max": config["mpc"]["u_max"]}),
        tuning=limits_params(),
        tip=canonical(config["closed_loop"]["tip_in_out"]),
    resources:
        mem_mb=1000,
        runtime=20,
    log:
        res("logs/tuning/limits_tip.log"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/response_limits.py"


rule response_limits_table:
    input:
        expand(res("tuning/limits/{region}.parquet"), region=REGION_IDS + ["tip"]),
    output:
        table=res("tuning/response_limits.parquet"),
        csv=report(res("tables/response_limits.csv"), caption="../report/response_limits.rst",
                   category="Calibration"),
    log:
        res("logs/tuning/response_limits.log"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/response_limits_table.py"


rule figure_response_limits:
    input:
        table=res("tuning/response_limits.parquet"),
        series=expand(res("tuning/limits/{region}_series.parquet"), region=REGION_IDS + ["tip"]),
    output:
        png=report(res("figures/response_limits.png"), caption="../report/response_limits.rst",
                   category="Calibration"),
        pdf=res("figures/response_limits.pdf"),
    log:
        res("logs/figures/response_limits.log"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_response_limits.py"
