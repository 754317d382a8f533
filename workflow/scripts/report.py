"""Rule report: the study report (findings next to the study's numbers, every table and figure,
config, package versions, run times) as one self-contained HTML file."""

from airpath.logs import run_logged
from airpath.report.html import build_report, write_text_atomic


def main(log, smk):
    config = smk.params.config
    text, findings = build_report(
        step_comparison=smk.input.step_comparison, validation=list(smk.input.validation),
        closed_loop=list(smk.input.closed_loop), tip_in_out=smk.input.tip_in_out,
        results_dir=smk.params.results, config=config,
        period_ms=1000.0 * float(config["mpc"]["dt_s"]), exclude_logs=[smk.log[0]])
    for f in findings:
        log.info("[%s] %s: %s | study %s | this run %s | %s", f.id, f.verdict, f.claim, f.study,
                 f.this_run, f.note)
    write_text_atomic(text, smk.output[0])


run_logged("report", snakemake.log[0], main, snakemake)
