# Closed-loop stage (the study's Section V): each controller over each cycle, the cycle limits
# (what perfect knowledge of the plant could reach over the same window), tip-in/out.


rule closed_loop:
    input:
        unpack(controller_inputs),
        **PLANT_INPUT,
        trajectory=res("cycles/{cycle}.parquet"),
    output:
        res("closed_loop/{cycle}/{controller}.parquet"),
    params:
        **plant_params(),
        controller_config=controller_params,
        window_s=canonical(config["closed_loop"]["window_s"]),
    resources:
        mem_mb=1500,
        runtime=30,
    log:
        res("logs/closed_loop/{cycle}/{controller}.log"),
    benchmark:
        res("benchmarks/closed_loop/{cycle}/{controller}.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/closed_loop.py"


rule closed_loop_table:
    input:
        **controller_runs("closed_loop/{cycle}/{controller}.parquet"),
    output:
        report(res("tables/closed_loop_{cycle}.csv"), caption="../report/closed_loop.rst",
               category="Closed loop", subcategory="{cycle}"),
    params:
        bounds=control_bounds(),
    log:
        res("logs/tables/closed_loop_{cycle}.log"),
    benchmark:
        res("benchmarks/tables/closed_loop_{cycle}.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/closed_loop_table.py"


rule cycle_limit:
    input:
        **PLANT_INPUT,
        trajectory=res("cycles/{cycle}.parquet"),
    output:
        res("cycle_limits/{cycle}/{limit}.parquet"),
    params:
        **plant_params(),
        bounds=input_bounds(),
        limits=cycle_limit_params,
        window_s=canonical(config["closed_loop"]["window_s"]),
    resources:
        mem_mb=1000,
        runtime=20,
    log:
        res("logs/cycle_limits/{cycle}/{limit}.log"),
    benchmark:
        res("benchmarks/cycle_limits/{cycle}/{limit}.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/cycle_limit.py"


rule cycle_limits_table:
    input:
        expand(res("cycle_limits/{cycle}/{limit}.parquet"), cycle=CYCLES, limit=CYCLE_LIMITS),
    output:
        report(res("tables/cycle_limits.csv"), caption="../report/cycle_limits.rst",
               category="Closed loop", subcategory="cycle limits"),
    log:
        res("logs/tables/cycle_limits.log"),
    benchmark:
        res("benchmarks/tables/cycle_limits.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/cycle_limits_table.py"


rule tip_in_out:
    input:
        **PLANT_INPUT,
        steady_state=res("plant/steady_state.parquet"),
        weights=res("tuning/weights.parquet"),
        regions=res("tuning/regions.parquet"),
        **model_inputs("lpv/model_{model}.parquet"),
        **({} if BLACK_BOX else {"limits": res("tuning/limits/tip.parquet")}),
    output:
        series=res("closed_loop/tip_in_out.parquet"),
        table=report(res("tables/tip_in_out.csv"), caption="../report/tip_in_out.rst",
                     category="Closed loop", subcategory="tip-in/out"),
    params:
        **plant_params(),
        controller_config=mpc_params(),
        controllers=list(study.STUDY_MPCS),
        tip=canonical(config["closed_loop"]["tip_in_out"]),
        desired=canonical(config["tuning"]["desired"]),
        spec=canonical(config["tuning"]["spec"]),
    log:
        res("logs/closed_loop/tip_in_out.log"),
    benchmark:
        res("benchmarks/closed_loop/tip_in_out.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/tip_in_out.py"


# The tip-in/out of feed-forward only and the PI (rule tip_in_out runs the MPCs): the report's
# tip-in/out figure and summary hold the MPCs against both baselines and the plant's limit.
rule tip_in_out_baselines:
    input:
        **PLANT_INPUT,
        steady_state=res("plant/steady_state.parquet"),
        regions=res("tuning/regions.parquet"),
        pi_gains=res("tuning/pi_gains.parquet"),
        **({} if BLACK_BOX else {"limits": res("tuning/limits/tip.parquet")}),
    output:
        series=res("closed_loop/tip_in_out_baselines.parquet"),
        table=report(res("tables/tip_in_out_baselines.csv"), caption="../report/tip_in_out.rst",
                     category="Closed loop", subcategory="tip-in/out"),
    params:
        **plant_params(),
        controller_config=input_bounds(),
        controllers=["ff_only", "pi"],
        tip=canonical(config["closed_loop"]["tip_in_out"]),
        desired=canonical(config["tuning"]["desired"]),
        spec=canonical(config["tuning"]["spec"]),
    log:
        res("logs/closed_loop/tip_in_out_baselines.log"),
    benchmark:
        res("benchmarks/closed_loop/tip_in_out_baselines.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/tip_in_out.py"


rule figure_closed_loop:
    input:
        **controller_runs("closed_loop/{cycle}/{controller}.parquet", COMPARED_CONTROLLERS),
        **({} if BLACK_BOX else {"limit": res("cycle_limits/{cycle}/causal.parquet")}),
    output:
        png=report(res("figures/closed_loop_{cycle}.png"), caption="../report/closed_loop.rst",
                   category="Closed loop", subcategory="{cycle}"),
        pdf=res("figures/closed_loop_{cycle}.pdf"),
    log:
        res("logs/figures/closed_loop_{cycle}.log"),
    benchmark:
        res("benchmarks/figures/closed_loop_{cycle}.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_closed_loop.py"


rule figure_tip_in_out:
    input:
        series=res("closed_loop/tip_in_out.parquet"),
        baselines=res("closed_loop/tip_in_out_baselines.parquet"),
        **({} if BLACK_BOX else {"limit": res("tuning/limits/tip_series.parquet")}),
    output:
        png=report(res("figures/tip_in_out.png"), caption="../report/tip_in_out.rst",
                   category="Closed loop", subcategory="tip-in/out"),
        pdf=res("figures/tip_in_out.pdf"),
    log:
        res("logs/figures/tip_in_out.log"),
    benchmark:
        res("benchmarks/figures/tip_in_out.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_tip_in_out.py"
