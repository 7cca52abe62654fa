# The workflow profile (found through the `profiles` link): Snakemake reads it on every
# run, also under `--profile workflow/profiles/slurm`, and its keys win over that
# profile's. So it holds what suits every executor; execution settings that differ on a
# cluster (latency-wait, jobs, default-resources) live in the slurm profile only.
cores: 2
scheduler: greedy
printshellcmds: false
# a failed job prints its log (the one-line error of corpus-tools) in the terminal
show-failed-logs: true
rerun-incomplete: true
keep-going: false
# Snakemake 9 re-hashes every small input once per output after each job (145 inputs x
# 290 outputs for a normalize job: tens of seconds); our jobs depend on their own inputs
# only, so mtimes (and params) are enough to decide what to re-run.
max-checksum-file-size: 0
# No conda environments or containers here (pip with pinned constraints), so the
# software-env trigger has nothing to detect; skipping it saves a pass over the metadata
# of every output (~0.3 s of a no-op run at full size).
rerun-triggers: [mtime, params, input, code]
