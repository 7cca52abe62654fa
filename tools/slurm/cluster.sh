#!/usr/bin/env bash
# A single-node SLURM cluster on this machine, for tests/workflow/test_slurm.py and for
# trying the slurm profile (workflow/profiles/slurm) before a real cluster.
#
#   tools/slurm/cluster.sh up       install slurm-wlm and munge (Debian, as root), write
#                                   /etc/slurm/slurm.conf for this host, start munged,
#                                   slurmctld and slurmd; wait until the node is idle
#   tools/slurm/cluster.sh status   daemons, node and queue
#   tools/slurm/cluster.sh down     cancel jobs, stop the daemons this script started,
#                                   remove the config, state and logs it wrote
#
# Both `up` and `down` are idempotent: `up` on a running cluster checks it and returns,
# `down` on a stopped one does nothing. The packages stay installed after `down`.
#
# The cluster: one node (this host, its CPUs and memory as `slurmd -C` reports them),
# one partition `corpus` (the default), consumable cores and memory (a job gets the
# --cpus-per-task and --mem it asks for; a job above its --mem is killed), no
# accounting database: slurmctld writes one line per finished job to
# $LOGS/jobcomp.log (jobcomp/filetxt) and keeps finished jobs visible to
# `squeue --states=all` for MinJobAge seconds, which is what the SLURM executor
# plugin's `--slurm-status-command squeue` reads. No slurmdbd, so no accounts.
set -euo pipefail

CONF=/etc/slurm/slurm.conf
MARK="# written by corpus-tools tools/slurm/cluster.sh"
STATE=/var/lib/corpus-slurm
LOGS=/var/log/corpus-slurm
RUN=$STATE/run
PARTITION=corpus
# finished jobs stay in slurmctld's memory this long: the plugin polls with squeue
# only when MinJobAge >= 3 x its first status-check delay
MIN_JOB_AGE=900

die() {
	echo "cluster.sh: $*" >&2
	exit 1
}

need_root() {
	[ "$(id -u)" -eq 0 ] || die "must run as root (installs packages, starts daemons)"
}

running() { # pidfile
	[ -s "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null
}

install_packages() {
	if dpkg-query -W -f='${Status}\n' slurm-wlm munge 2>/dev/null |
		grep -cx 'install ok installed' | grep -qx 2; then
		return
	fi
	command -v apt-get >/dev/null || die "apt-get not found: install slurm-wlm and munge by hand"
	echo "cluster.sh: installing slurm-wlm and munge"
	apt-get update -q >/dev/null
	DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
		slurm-wlm munge >/dev/null
}

write_conf() {
	if [ -e "$CONF" ] && ! head -n1 "$CONF" | grep -qF "$MARK"; then
		die "$CONF exists and was not written by this script: not touching it"
	fi
	local node host
	node=$(slurmd -C | head -n1) # NodeName=<host> CPUs=... RealMemory=...
	host=$(hostname -s)
	mkdir -p "$(dirname "$CONF")" "$STATE/ctld" "$STATE/d" "$RUN" "$LOGS"
	cat >"$CONF.tmp" <<EOF
$MARK (delete with: tools/slurm/cluster.sh down)
ClusterName=corpus
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$STATE/ctld
SlurmdSpoolDir=$STATE/d
SlurmctldPidFile=$RUN/slurmctld.pid
SlurmdPidFile=$RUN/slurmd.pid
SlurmctldLogFile=$LOGS/slurmctld.log
SlurmdLogFile=$LOGS/slurmd.log
# processes tracked by parent id (no cgroup set-up needed inside a container)
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
# memory sampled every 5 s; a job above its --mem is killed (OUT_OF_MEMORY)
JobAcctGatherType=jobacct_gather/linux
JobAcctGatherFrequency=5
JobAcctGatherParams=OverMemoryKill
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$LOGS/jobcomp.log
MinJobAge=$MIN_JOB_AGE
ReturnToService=2
$node State=UNKNOWN
PartitionName=$PARTITION Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
	mv "$CONF.tmp" "$CONF"
}

wait_for() { # seconds description command...
	local limit=$1 what=$2
	shift 2
	for _ in $(seq "$limit"); do
		if "$@" >/dev/null 2>&1; then return 0; fi
		sleep 1
	done
	echo "cluster.sh: $what did not happen within $limit s; last log lines:" >&2
	tail -n 20 "$LOGS"/slurmctld.log "$LOGS"/slurmd.log "$LOGS"/munged.log >&2 2>/dev/null || true
	exit 1
}

node_idle() {
	sinfo -h -N -o '%T' | grep -qx idle
}

up() {
	need_root
	install_packages
	write_conf
	if [ ! -s /etc/munge/munge.key ]; then
		mungekey --create --keyfile=/etc/munge/munge.key
		chown munge:munge /etc/munge/munge.key
		chmod 0400 /etc/munge/munge.key
	fi
	install -d -o munge -g munge -m 0755 /run/munge
	install -d -o munge -g munge -m 0700 "$STATE/munge"
	touch "$LOGS/munged.log" && chown munge:munge "$LOGS/munged.log"
	if ! running "$STATE/munge/munged.pid"; then
		runuser -u munge -- munged --pid-file="$STATE/munge/munged.pid" \
			--log-file="$LOGS/munged.log" --seed-file="$STATE/munge/munged.seed"
	fi
	wait_for 20 "munge" munge -n
	if ! running "$RUN/slurmctld.pid"; then
		slurmctld
	else
		scontrol reconfigure >/dev/null
	fi
	wait_for 30 "slurmctld answering" scontrol ping
	running "$RUN/slurmd.pid" || slurmd
	wait_for 60 "node $(hostname -s) idle" node_idle
	echo "cluster.sh: up: partition $PARTITION on $(hostname -s)" \
		"($(sinfo -h -o '%c CPUs, %m MB'))"
}

stop() { # pidfile name
	if running "$1"; then
		local pid
		pid=$(cat "$1")
		kill "$pid"
		for _ in $(seq 30); do
			kill -0 "$pid" 2>/dev/null || return 0
			sleep 0.5
		done
		echo "cluster.sh: $2 (pid $pid) did not stop; sending SIGKILL" >&2
		kill -9 "$pid" 2>/dev/null || true
	fi
}

down() {
	need_root
	if running "$RUN/slurmctld.pid"; then
		scancel --full --user=root 2>/dev/null || true
	fi
	stop "$RUN/slurmd.pid" slurmd
	stop "$RUN/slurmctld.pid" slurmctld
	stop "$STATE/munge/munged.pid" munged
	if [ -e "$CONF" ] && head -n1 "$CONF" | grep -qF "$MARK"; then
		rm -f "$CONF"
	fi
	rm -rf "$STATE" "$LOGS"
	echo "cluster.sh: down"
}

status() {
	local name pidfile
	for name in munged slurmctld slurmd; do
		case $name in
		munged) pidfile=$STATE/munge/munged.pid ;;
		*) pidfile=$RUN/$name.pid ;;
		esac
		if running "$pidfile"; then
			echo "$name: running (pid $(cat "$pidfile"))"
		else
			echo "$name: not running"
		fi
	done
	if running "$RUN/slurmctld.pid"; then
		sinfo
		squeue
	fi
}

case "${1:-}" in
up) up ;;
down) down ;;
status) status ;;
*)
	echo "usage: $0 up|down|status" >&2
	exit 2
	;;
esac
