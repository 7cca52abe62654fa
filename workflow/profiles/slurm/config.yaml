# snakemake --profile workflow/profiles/slurm (needs snakemake-executor-plugin-slurm)
executor: slurm
jobs: 100
scheduler: greedy
rerun-incomplete: true
latency-wait: 60
default-resources:
  slurm_partition: "default"
  mem_mb: 2000
  runtime: 60
max-checksum-file-size: 0
rerun-triggers: [mtime, params, input, code]
