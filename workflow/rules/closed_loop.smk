# Closed-loop stage (the study's Section V): each controller over each cycle, tip-in/out.



wildcard_constraints:
    controller="mpc_A|mpc_B|mpc_C|mpc_C_fuel_off|ff_only|pi",


rule closed_loop:
    input:
        unpack(controller_inputs),
        parameters=config["engine"]["parameters_file"],
        trajectory=res("cycles/{cycle}.parquet"),
    output:
        res("closed_loop/{cycle}/{controller}.parquet"),
    params:
        engine=canonical(config["engine"]),
        numerics=canonical(config["numerics"]),
        mpc=controller_params,
        window_s=canonical(config["closed_loop"]["window_s"]),
    resources:
        mem_mb=1500,
        runtime=30,
    log:
        res("logs/closed_loop/{cycle}/{controller}.log"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/closed_loop.py"


rule closed_loop_table:
    input:
        expand(res("closed_loop/{{cycle}}/{controller}.parquet"), controller=CONTROLLERS),
    output:
        report(res("tables/closed_loop_{cycle}.csv"), caption="../report/closed_loop.rst",
               category="Closed loop", subcategory="{cycle}"),
    params:
        mpc=canonical(config["mpc"]),
    log:
        res("logs/tables/closed_loop_{cycle}.log"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/closed_loop_table.py"


rule tip_in_out:
    input:
        parameters=config["engine"]["parameters_file"],
        steady_state=res("plant/steady_state.parquet"),
        weights=res("tuning/weights.parquet"),
        regions=res("tuning/regions.parquet"),
        lpv=expand(res("lpv/model_{model}.parquet"), model=MODELS),
        limits=res("tuning/limits/tip.parquet"),
    output:
        series=res("closed_loop/tip_in_out.parquet"),
        table=report(res("tables/tip_in_out.csv"), caption="../report/tip_in_out.rst",
                     category="Closed loop", subcategory="tip-in/out"),
    params:
        engine=canonical(config["engine"]),
        numerics=canonical(config["numerics"]),
        mpc=canonical(config["mpc"]),
        tip=canonical(config["closed_loop"]["tip_in_out"]),
        desired=canonical(config["tuning"]["desired"]),
        spec=canonical(config["tuning"]["spec"]),
    log:
        res("logs/closed_loop/tip_in_out.log"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/tip_in_out.py"


rule figure_closed_loop:
    input:
        expand(res("closed_loop/{{cycle}}/{controller}.parquet"), controller=CONTROLLERS),
    output:
        png=report(res("figures/closed_loop_{cycle}.png"), caption="../report/closed_loop.rst",
                   category="Closed loop", subcategory="{cycle}"),
        pdf=res("figures/closed_loop_{cycle}.pdf"),
    log:
        res("logs/figures/closed_loop_{cycle}.log"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_closed_loop.py"


rule figure_tip_in_out:
    input:
        res("closed_loop/tip_in_out.parquet"),
    output:
        png=report(res("figures/tip_in_out.png"), caption="../report/tip_in_out.rst",
                   category="Closed loop", subcategory="tip-in/out"),
        pdf=res("figures/tip_in_out.pdf"),
    log:
        res("logs/figures/tip_in_out.log"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_tip_in_out.py"
