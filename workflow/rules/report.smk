# Report stage: the study report, one self-contained HTML file. Its findings read the tables and
# Parquet files named here; its tables and figures sections show the study's tables and figures
# (common.smk: study_tables, study_figures), its run times the jobs' benchmark files. params:
# the whole config, so any config change rebuilds the report.


# The report's summary as a figure: each controller's cycle errors against the cycle limits.
rule figure_summary:
    input:
        **{f"closed_loop_{c}": res(f"tables/closed_loop_{c}.csv") for c in CYCLES},
        **({} if BLACK_BOX else {"limits": res("tables/cycle_limits.csv")}),
    output:
        png=report(res("figures/summary.png"), caption="../report/summary.rst",
                   category="Study report"),
        pdf=res("figures/summary.pdf"),
    params:
        cycles=canonical(CYCLES),
    log:
        res("logs/figures/summary.log"),
    benchmark:
        res("benchmarks/figures/summary.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/figure_summary.py"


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
        job_records=".snakemake/metadata",   # the workflow's job records: the critical path
    log:
        res("logs/report/report.log"),
    benchmark:
        res("benchmarks/report/report.tsv"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/report.py"
