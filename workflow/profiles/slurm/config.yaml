# A SLURM cluster through the Snakemake executor plugin:
#   pip install -e ".[slurm]"        # airpath[slurm] = snakemake-executor-plugin-slurm
#   snakemake --profile workflow/profiles/slurm
# Replace the <...> placeholders here (a --default-resources on the command line would replace
# this whole block). Run from a login node inside a screen/tmux session; Snakemake stays light and
# submits one SLURM job per Snakemake job. The results folder must be on a file system that the
# compute nodes share with the login node.

executor: slurm
jobs: 50                 # Snakemake jobs queued or running at once
latency-wait: 60         # shared file systems show new files late
rerun-incomplete: true
keep-going: false
printshellcmds: false
retries: 1               # one resubmission (node failure, preemption)

default-resources:
  slurm_partition: "<partition>"
  slurm_account: "<account>"
  mem_mb: 1000           # figures, tables, LPV assembly, regions, report
  runtime: 10            # minutes

# Jobs that use more than one thread (numba batch simulation over the grid points).
set-threads:
  steady_state: 4
  excitation: 8

# The per-point, per-region and per-controller jobs, sized for the full study (99 points,
# 600 s windows); the rules' own resources: are the minimum (see workflow/rules/*.smk).
set-resources:
  steady_state:
    mem_mb: 2000
    runtime: 20
  cycle:
    mem_mb: 1000
    runtime: 10
  step_comparison:
    mem_mb: 1000
    runtime: 10
  excitation:             # Case I / Case II: every grid point in one batch run
    mem_mb: 4000
    runtime: 30
  identify:               # models A, B, C: every point's fit
    mem_mb: 4000
    runtime: 20
  validate:
    mem_mb: 2000
    runtime: 20
  tune_pair:              # 3 models x 6 regions
    mem_mb: 1500
    runtime: 30
  tune_pi:                # 6 regions
    mem_mb: 1000
    runtime: 20
  closed_loop:            # cycles x controllers
    mem_mb: 1500
    runtime: 30
  robustness_sample:      # Monte Carlo samples
    mem_mb: 1500
    runtime: 30
  tip_in_out:
    mem_mb: 1000
    runtime: 20
  figure_tuning_example:
    mem_mb: 1000
    runtime: 20
