"""Rule report: the study report (findings next to the study's numbers, every table and figure,
config, package versions, run times) as one self-contained HTML file."""

from airpath.logs import run_logged
from airpath.report.html import build_report, write_text_atomic


def main(log, smk):
    config, inp = smk.params.config, smk.input
    text, findings = build_report(
        step_comparison=inp.step_comparison, tip_in_out=inp.tip_in_out,
        validation={c: inp[f"validation_{c}"] for c in smk.params.cycles},
        closed_loop={c: inp[f"closed_loop_{c}"] for c in smk.params.cycles},
        tables=list(inp.tables), figures=list(inp.figures), benchmarks=list(inp.benchmarks),
        benchmarks_dir=smk.params.benchmarks, results_dir=smk.params.results, config=config,
        period_ms=1000.0 * float(config["numerics"]["dt_control_s"]),
        job_records=smk.params.job_records)
    for f in findings:
        log.info("[%s] %s: %s | study %s | this run %s | %s", f.id, f.verdict, f.claim, f.study,
                 f.this_run, f.note)
    write_text_atomic(text, smk.output[0])


run_logged("report", snakemake.log[0], main, snakemake)
