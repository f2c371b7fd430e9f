# Default profile (picked up automatically by snakemake): a laptop with 2 cores.
cores: 2
printshellcmds: true
rerun-incomplete: true
