# snakemake --profile workflow/profiles/slurm    (README: "Building on a cluster")
#
# Every job is submitted with sbatch by snakemake-executor-plugin-slurm (pinned in
# constraints.txt). Fill in two settings first, in the environment or here:
#   CORPUS_SLURM_PARTITION   the partition to submit to (sinfo lists them)
#   CORPUS_SLURM_ACCOUNT     the account to charge (sacctmgr show assoc user=$USER);
#                            set it empty (export CORPUS_SLURM_ACCOUNT=) on a cluster
#                            without accounts
# The workflow refuses to start while either is unset (workflow/rules/cluster.smk).
#
# What a job asks for comes from its rule: `threads` becomes --cpus-per-task, and
# `resources: mem_mb` (--mem) and `runtime` (--time, minutes) follow the peaks measured
# at full size (see the comments in workflow/rules/*.smk and benchmarks/README.md). The
# defaults below only cover a rule that sets none.
#
# The workflow profile (workflow/profiles/default, through the `profiles` link) is read
# too and its keys win: the scheduler, rerun triggers and checksum limit come from there.
executor: slurm
jobs: 100
# files written on one node appear on another (and on the submitting host) after the
# shared filesystem's attribute cache expires
latency-wait: 60
default-resources:
  slurm_partition: "$CORPUS_SLURM_PARTITION"
  slurm_account: "$CORPUS_SLURM_ACCOUNT"
  mem_mb: 1000
  runtime: 30
# SLURM's own log of every job (the Snakemake job step's output, named by SLURM job id)
# under logs/slurm/rule_<rule>/[<wildcards>/]<jobid>.log beside the rules' logs; kept
# for successful jobs too, deleted after 10 days
slurm-logdir: logs/slurm
slurm-keep-successful-logs: true
