# Site settings for the single-node SLURM of start.sh, layered over the shipped profile:
#   snakemake --profile workflow/profiles/slurm --workflow-profile workflow/profiles/slurm/local
# (a workflow profile's keys win over the profile's, key by key; a key given here replaces the
# profile's whole block, so default-resources repeats mem_mb and runtime). A cluster of your own
# needs the same few lines with its partition and account.
default-resources:
  slurm_partition: debug
  slurm_account: ci
  mem_mb: 1000
  runtime: 10
slurm-keep-successful-logs: true   # keep every job's SLURM log (.snakemake/slurm_logs/)
