# Report stage: the study report, one self-contained HTML file. Its findings read the tables and
# Parquet files named here; its tables and figures sections show the study's tables and figures
# (common.smk: study_tables, study_figures), its run times the jobs' benchmark files. params:
# the whole config, so any config change rebuilds the report.


rule report:
    input:
        step_comparison=res("plant/step_thermal_comparison.parquet"),
        tip_in_out=res("tables/tip_in_out.csv"),
        **{f"validation_{c}": res(f"tables/model_validation_{c}.csv") for c in CYCLES},
        **{f"closed_loop_{c}": res(f"tables/closed_loop_{c}.csv") for c in CYCLES},
        tables=study_tables(),
        figures=study_figures(),
        benchmarks=run_time_files,
    output:
        report(res("report.html"), caption="../report/study_report.rst", category="Study report"),
    params:
        config=canonical(config),
        cycles=canonical(CYCLES),
        results=lambda wc, output: os.path.dirname(output[0]),  # the results folder
        benchmarks=lambda wc, output: os.path.join(os.path.dirname(output[0]), "benchmarks"),
    log:
        res("logs/report/report.log"),
    benchmark:
        res("benchmarks/report/report.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/report.py"
