# Local runs on one machine: snakemake --profile workflow/profiles/default
# (The Snakefile sits at the top level, so Snakemake does not pick this folder up by itself:
# name it with --profile, or with --workflow-profile workflow/profiles/default.)
# Every key is a snakemake command-line option; an option given on the command line wins.

cores: 2                 # the study is sized for 2 cores (the rules' threads: are at most 2)
rerun-incomplete: true   # a killed run resumes: half-written outputs are redone, not trusted
keep-going: false        # stop at the first failed job (its log names the file and field)
printshellcmds: false    # the rules run scripts, not shell commands
latency-wait: 5          # seconds to wait for an output on a slow (network) file system

# Resources of the rules that declare none (figures, tables, LPV assembly, regions, report):
# small, at most what the smallest declaring rule asks for. The rules that do the work declare
# their own (workflow/rules/*.smk, `resources:`):
#   steady_state 2000 MB / 20 min (2 threads)   excitation 4000 MB / 30 min (2 threads)
#   turbine_efficiency_comparison 2000 MB / 10 min (2 threads)
#   identify 4000 MB / 20 min   validate 2000 MB / 20 min   cycle, step_comparison 1000 MB / 10 min
#   tune_pair 1500 MB / 30 min  tune_pi 1000 MB / 20 min
#   closed_loop, robustness_sample 1500 MB / 30 min
# Those values are not repeated here (set-resources would silently override later edits).
default-resources:
  mem_mb: 1000
  runtime: 10
# To cap memory on a small machine, add e.g.:  resources: {mem_mb: 6000}
