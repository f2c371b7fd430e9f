# SLURM cluster profile (snakemake-executor-plugin-slurm):
#   snakemake --profile workflow/profiles/slurm --configfile config/city.yaml
# Every rule becomes a SLURM job with the resources below (the rules declare
# laptop-sized ones; these replace them on the cluster).  Set your account and
# partition here or on the command line:
#   --default-resources slurm_account=<account> slurm_partition=<partition>
executor: slurm
jobs: 200                  # jobs queued or running at once
latency-wait: 60           # seconds to wait for outputs on a shared file system
rerun-incomplete: true
keep-going: true           # a failed dataset does not stop the others
printshellcmds: true
retries: 1                 # one retry (e.g. a node lost)
default-resources:
  mem_mb: 4000
  runtime: 30              # minutes
  cpus_per_task: 1
set-threads:
  reconstruct: 16
set-resources:
  synth_dataset:
    mem_mb: 4000
    runtime: 60
  reconstruct:             # SIFT, matching and stereo use every core of the job
    mem_mb: 32000
    runtime: 360
    cpus_per_task: 16
  tiles:
    mem_mb: 8000
    runtime: 30
  segment:                 # one building tile per job
    mem_mb: 8000
    runtime: 60
  join:
    mem_mb: 8000
    runtime: 30
  evaluate:
    mem_mb: 8000
    runtime: 30
  summary:
    mem_mb: 4000
    runtime: 20
