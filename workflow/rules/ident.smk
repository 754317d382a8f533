# Identification stage: excitation of Case I / Case II at every grid point, per-point models
# A, B, C, the LPV tables, and their open-loop validation over the cycles (Table I).

MODEL_CASE = {"A": "I", "B": "II", "C": "II"}


wildcard_constraints:
    case="I|II",
    model="A|B|C",


rule excitation:
    input:
        parameters=config["engine"]["parameters_file"],
        steady_state=res("plant/steady_state.parquet"),
    output:
        res("excitation/case_{case}.parquet"),
    params:
        engine=canonical(config["engine"]),
        numerics=canonical(config["numerics"]),
        excitation=canonical(config["excitation"]),
        experiments=lambda wc: ["egr_vgt"] if wc.case == "I" else ["egr_vgt", "egr_vgt_fuel"],
    threads: 2
    resources:
        mem_mb=4000,
        runtime=30,
    log:
        res("logs/excitation/case_{case}.log"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/excitation.py"


rule identify:
    input:
        excitation=lambda wc: res(f"excitation/case_{MODEL_CASE[wc.model]}.parquet"),
        steady_state=res("plant/steady_state.parquet"),
    output:
        res("ident/model_{model}.parquet"),
    params:
        ident=canonical(config["ident"]),
    resources:
        mem_mb=4000,
        runtime=20,
    log:
        res("logs/ident/model_{model}.log"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/identify.py"


rule lpv:
    input:
        res("ident/model_{model}.parquet"),
    output:
        res("lpv/model_{model}.parquet"),
    params:
        grid=canonical(config["grid"]),
    log:
        res("logs/lpv/model_{model}.log"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/lpv_assemble.py"


rule validate:
    input:
        parameters=config["engine"]["parameters_file"],
        trajectory=res("cycles/{cycle}.parquet"),
        lpv=expand(res("lpv/model_{model}.parquet"), model=MODELS),
    output:
        series=res("validation/{cycle}.parquet"),
        table=report(res("tables/model_validation_{cycle}.csv"), caption="../report/validation.rst",
                     category="Identification", subcategory="{cycle}"),
    params:
        engine=canonical(config["engine"]),
        numerics=canonical(config["numerics"]),
        validation=canonical(config["validation"]),
        structure=canonical(config["ident"]["structure"]),
        models=canonical(MODELS),
    resources:
        mem_mb=2000,
        runtime=20,
    log:
        res("logs/validation/{cycle}.log"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/validate.py"


rule figure_ident_point:
    input:
        case_I=res("excitation/case_I.parquet"),
        case_II=res("excitation/case_II.parquet"),
        models=[res("ident/model_A.parquet"), res("ident/model_C.parquet")],
    output:
        png=report(res("figures/ident_validation_point.png"), caption="../report/ident_point.rst",
                   category="Identification"),
        pdf=res("figures/ident_validation_point.pdf"),
    params:
        point=canonical(config["figures"]["ident_point"]),
        structure=canonical(config["ident"]["structure"]),
    log:
        res("logs/figures/ident_validation_point.log"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_ident_point.py"


rule figure_ahead_prediction:
    input:
        excitation=lambda wc: res(
            f"excitation/case_{MODEL_CASE[config['figures']['ahead_model']]}.parquet"),
        model=res(f"ident/model_{config['figures']['ahead_model']}.parquet"),
    output:
        png=report(res("figures/ident_ahead_prediction.png"), caption="../report/ahead.rst",
                   category="Identification"),
        pdf=res("figures/ident_ahead_prediction.pdf"),
    params:
        model=canonical(config["figures"]["ahead_model"]),
        points=canonical(config["figures"]["ahead_points"]),
    log:
        res("logs/figures/ident_ahead_prediction.log"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_ahead_prediction.py"


rule figure_validation:
    input:
        res("validation/{cycle}.parquet"),
    output:
        png=report(res("figures/model_validation_{cycle}.png"), caption="../report/validation.rst",
                   category="Identification", subcategory="{cycle}"),
        pdf=res("figures/model_validation_{cycle}.pdf"),
    params:
        structure=canonical(config["ident"]["structure"]),
    log:
        res("logs/figures/model_validation_{cycle}.log"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_validation.py"
