# The small study through the local SLURM writes beside the local small run, to compare them:
#   snakemake ... --configfile config/ci.yaml workflow/profiles/slurm/local/results.yaml
results_dir: results-ci-slurm
