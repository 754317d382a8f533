# Identification stage: excitation of Case I / Case II at every grid point, per-point models
# A, B, C, the LPV tables, and their open-loop validation over the cycles (Table I).

MODEL_CASE = {"A": "I", "B": "II", "C": "II"}


wildcard_constraints:
    case="I|II",
    model="A|B|C",


rule excitation:
    input:
        parameters=config["engine"]["parameters_file"],
        steady_state="results/plant/steady_state.parquet",
    output:
        "results/excitation/case_{case}.parquet",
    params:
        engine=config["engine"],
        numerics=config["numerics"],
        excitation=config["excitation"],
        experiments=lambda wc: ["egr_vgt"] if wc.case == "I" else ["egr_vgt", "egr_vgt_fuel"],
    threads: 2
    resources:
        mem_mb=4000,
        runtime=30,
    log:
        "results/logs/excitation/case_{case}.log",
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/excitation.py"


rule identify:
    input:
        excitation=lambda wc: f"results/excitation/case_{MODEL_CASE[wc.model]}.parquet",
        steady_state="results/plant/steady_state.parquet",
    output:
        "results/ident/model_{model}.parquet",
    params:
        ident=config["ident"],
    resources:
        mem_mb=4000,
        runtime=20,
    log:
        "results/logs/ident/model_{model}.log",
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/identify.py"


rule lpv:
    input:
        "results/ident/model_{model}.parquet",
    output:
        "results/lpv/model_{model}.parquet",
    params:
        grid=config["grid"],
    log:
        "results/logs/lpv/model_{model}.log",
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/lpv_assemble.py"


rule validate:
    input:
        parameters=config["engine"]["parameters_file"],
        trajectory="results/cycles/{cycle}.parquet",
        lpv=expand("results/lpv/model_{model}.parquet", model=["A", "B", "C"]),
    output:
        series="results/validation/{cycle}.parquet",
        table="results/tables/model_validation_{cycle}.csv",
    params:
        engine=config["engine"],
        numerics=config["numerics"],
        validation=config["validation"],
    resources:
        mem_mb=2000,
        runtime=20,
    log:
        "results/logs/validation/{cycle}.log",
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/validate.py"


rule figure_ident_point:
    input:
        case_I="results/excitation/case_I.parquet",
        case_II="results/excitation/case_II.parquet",
        models=expand("results/ident/model_{model}.parquet", model=["A", "C"]),
    output:
        "results/figures/ident_validation_point.png",
    params:
        point=config["figures"]["ident_point"],
    log:
        "results/logs/figures/ident_validation_point.log",
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_ident_point.py"


rule figure_validation:
    input:
        "results/validation/{cycle}.parquet",
    output:
        "results/figures/model_validation_{cycle}.png",
    log:
        "results/logs/figures/model_validation_{cycle}.log",
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_validation.py"
