# Identification stage: excitation of Case I / Case II at every grid point, per-point models
# A, B, C, the LPV tables, and their open-loop validation over the cycles (Table I).


rule excitation:
    priority: 20        # the identification and every tuning wait for it
    input:
        **PLANT_INPUT,
        steady_state=res("plant/steady_state.parquet"),
    output:
        res("excitation/case_{case}.parquet"),
    params:
        **plant_params(),
        excitation=canonical(config["excitation"]),
        experiments=lambda wc: list(dict.fromkeys(
            m.experiment for m in study.MODELS.values() if m.case == wc.case)),
    threads: 1          # 2 threads waited for both cores while single-core jobs took them
    resources:
        mem_mb=4000,
        runtime=30,
    log:
        res("logs/excitation/case_{case}.log"),
    benchmark:
        res("benchmarks/excitation/case_{case}.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/excitation.py"


rule identify:
    priority: 20
    input:
        excitation=lambda wc: res(f"excitation/case_{study.MODELS[wc.model].case}.parquet"),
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
    benchmark:
        res("benchmarks/ident/model_{model}.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/identify.py"


rule lpv:
    priority: 20
    input:
        res("ident/model_{model}.parquet"),
    output:
        res("lpv/model_{model}.parquet"),
    params:
        grid=canonical(config["grid"]),
    log:
        res("logs/lpv/model_{model}.log"),
    benchmark:
        res("benchmarks/lpv/model_{model}.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/lpv.py"


rule validate:
    input:
        **PLANT_INPUT,
        trajectory=res("cycles/{cycle}.parquet"),
        **model_inputs("lpv/model_{model}.parquet"),
    output:
        series=res("validation/{cycle}.parquet"),
        table=report(res("tables/model_validation_{cycle}.csv"), caption="../report/validation.rst",
                     category="Identification", subcategory="{cycle}"),
    params:
        **plant_params(),
        validation=canonical(config["validation"]),
        structure=canonical(config["ident"]["structure"]),
        models=canonical(MODELS),
    resources:
        mem_mb=2000,
        runtime=20,
    log:
        res("logs/validation/{cycle}.log"),
    benchmark:
        res("benchmarks/validation/{cycle}.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/validate.py"


rule figure_ident_point:
    input:
        case_I=res("excitation/case_I.parquet"),
        case_II=res("excitation/case_II.parquet"),
        model_A=res("ident/model_A.parquet"),
        model_C=res("ident/model_C.parquet"),
    output:
        png=report(res("figures/ident_validation_point.png"), caption="../report/ident_point.rst",
                   category="Identification"),
        pdf=res("figures/ident_validation_point.pdf"),
    params:
        point=canonical(config["figures"]["ident_point"]),
        structure=canonical(config["ident"]["structure"]),
    log:
        res("logs/figures/ident_validation_point.log"),
    benchmark:
        res("benchmarks/figures/ident_validation_point.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_ident_point.py"


rule figure_ahead_prediction:
    input:
        excitation=lambda wc: res(
            f"excitation/case_{study.MODELS[config['figures']['ahead_model']].case}.parquet"),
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
    benchmark:
        res("benchmarks/figures/ident_ahead_prediction.tsv"),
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
    benchmark:
        res("benchmarks/figures/model_validation_{cycle}.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_validation.py"
