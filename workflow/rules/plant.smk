# Plant stage: steady-state and set-point maps, cycle trajectories, the thermal step comparison.


rule steady_state:
    input:
        **PLANT_INPUT,
    output:
        res("plant/steady_state.parquet"),
    params:
        engine=canonical(config["engine"]),
        grid=canonical(config["grid"]),
        setpoints=canonical(config["setpoints"]),
    threads: 2
    resources:
        mem_mb=2000,
        runtime=20,
    log:
        res("logs/plant/steady_state.log"),
    benchmark:
        res("benchmarks/plant/steady_state.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/steady_state.py"


rule turbine_efficiency_comparison:
    input:
        **PLANT_INPUT,
    output:
        table=res("plant/turbine_efficiency_comparison.parquet"),
        curve=res("plant/turbine_efficiency_curve.parquet"),
    params:
        engine=canonical(config["engine"]),
        grid=canonical(config["grid"]),
        setpoints=canonical(config["setpoints"]),
    threads: 1          # off the critical path: never hold both cores
    resources:
        mem_mb=2000,
        runtime=10,
    log:
        res("logs/plant/turbine_efficiency_comparison.log"),
    benchmark:
        res("benchmarks/plant/turbine_efficiency_comparison.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/turbine_efficiency_comparison.py"


rule cycle:
    input:
        table=lambda wc: config["cycles"][wc.cycle]["file"],
        steady_state=res("plant/steady_state.parquet"),
    output:
        res("cycles/{cycle}.parquet"),
    params:
        cycle=lambda wc: canonical(config["cycles"][wc.cycle]),
        options=canonical(config["cycle_options"]),
        **plant_params(),
    resources:
        mem_mb=1000,
        runtime=10,
    log:
        res("logs/cycles/{cycle}.log"),
    benchmark:
        res("benchmarks/cycles/{cycle}.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/cycle.py"


rule step_comparison:
    input:
        **PLANT_INPUT,
        steady_state=res("plant/steady_state.parquet"),
    output:
        res("plant/step_thermal_comparison.parquet"),
    params:
        **plant_params(),
        step=canonical(config["step_comparison"]),
    resources:
        mem_mb=1000,
        runtime=10,
    log:
        res("logs/plant/step_comparison.log"),
    benchmark:
        res("benchmarks/plant/step_comparison.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/step_comparison.py"


rule figure_step_comparison:
    input:
        res("plant/step_thermal_comparison.parquet"),
    output:
        png=report(res("figures/step_thermal_comparison.png"), caption="../report/step_comparison.rst",
                   category="Plant"),
        pdf=res("figures/step_thermal_comparison.pdf"),
    params:
        step=canonical(config["step_comparison"]),
    log:
        res("logs/figures/step_thermal_comparison.log"),
    benchmark:
        res("benchmarks/figures/step_thermal_comparison.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_step_comparison.py"


rule figure_setpoint_maps:
    input:
        res("plant/steady_state.parquet"),
    output:
        png=report(res("figures/setpoint_maps.png"), caption="../report/setpoint_maps.rst",
                   category="Plant"),
        pdf=res("figures/setpoint_maps.pdf"),
    log:
        res("logs/figures/setpoint_maps.log"),
    benchmark:
        res("benchmarks/figures/setpoint_maps.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_setpoint_maps.py"


rule figure_plant_smoothing:
    input:
        table=res("plant/turbine_efficiency_comparison.parquet"),
        curve=res("plant/turbine_efficiency_curve.parquet"),
    output:
        png=report(res("figures/plant_smoothing.png"), caption="../report/plant_smoothing.rst",
                   category="Plant"),
        pdf=res("figures/plant_smoothing.pdf"),
    log:
        res("logs/figures/plant_smoothing.log"),
    benchmark:
        res("benchmarks/figures/plant_smoothing.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_plant_smoothing.py"
