# Report stage: the study report, one self-contained HTML file. Its findings section reads the
# tables and Parquet files named here; the tables and figures sections show every CSV under
# tables/ and every PNG under figures/ (name a new artefact in `input:` so the report waits for
# it). params: the whole config, so any config change rebuilds the report.


rule report:
    input:
        step_comparison=res("plant/step_thermal_comparison.parquet"),
        validation=expand(res("tables/model_validation_{cycle}.csv"), cycle=CYCLES),
        closed_loop=expand(res("tables/closed_loop_{cycle}.csv"), cycle=CYCLES),
        tip_in_out=res("tables/tip_in_out.csv"),
        tuning=[res("tables/tuning_weights.csv"), res("tables/tuning_pi_gains.csv")],
        figures=[
            res("figures/step_thermal_comparison.png"),
            res("figures/setpoint_maps.png"),
            res("figures/plant_smoothing.png"),
            res("figures/ident_validation_point.png"),
            res("figures/ident_ahead_prediction.png"),
            res("figures/tuning_regions.png"),
            res("figures/tuning_example.png"),
            res("figures/tip_in_out.png"),
            *expand(res("figures/model_validation_{cycle}.png"), cycle=CYCLES),
            *expand(res("figures/closed_loop_{cycle}.png"), cycle=CYCLES),
        ],
        # stages beyond the study, when their rules are part of the workflow
        solve_times=lambda wc: (
            expand(res("figures/solve_times_{cycle}.png"), cycle=CYCLES)
            if workflow.is_rule("figure_solve_times") else []),
        robustness=lambda wc: (
            expand(res("tables/robustness_{cycle}.csv"), cycle=config["robustness"]["cycles"])
            + expand(res("figures/robustness_{cycle}.png"), cycle=config["robustness"]["cycles"])
            if workflow.is_rule("robustness_table") and workflow.is_rule("figure_robustness")
            else []),
    output:
        report(res("report.html"), caption="../report/study_report.rst", category="Study report"),
    params:
        config=canonical(config),
        results=lambda wc, output: os.path.dirname(output[0]),  # the results folder
    log:
        res("logs/report/report.log"),
    conda:
        "../envs/airpath.yaml"
    script:
        "../scripts/report.py"
