"""The sample corpus rebuilt through a real SLURM cluster: the committed record's bytes.

`snakemake --profile workflow/profiles/slurm` submits every job with sbatch
(snakemake-executor-plugin-slurm) to the single-node cluster of `tools/slurm/cluster.sh`.
It runs in a hard-linked copy of the shared sample build (``conftest.sample_build``)
from which every product of the `full` pattern (probes, syncs, tape fit, reference,
plan, cuts, take directories and their reuse caches, QC), the release and the viewer
pages are removed: so a job of every rule of a face pattern, and the corpus-level ones,
run through SLURM from nothing, while the other two patterns' products stay as the
local build left them. SLURM's own job-completion log (jobcomp/filetxt, what `sacct
--completion` reads) must then hold one completed job per submitted job, run in the
workflow's directory, and the release's manifest and version record must equal the
committed `manifests/<release>/` byte for byte.

The cluster is the one `.ci/run` brings up; if none answers, the test brings one up
itself as root (and takes it down after), fails when `CORPUS_SLURM_REQUIRED=1` (CI)
says it must run, and is skipped otherwise (see README, "Building on a cluster").
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from conftest import REPO, copy_workflow, linked_copy, run_snakemake

CLUSTER = REPO / "tools" / "slurm" / "cluster.sh"
PARTITION = "corpus"
CONFIG = yaml.safe_load((REPO / "config/config.yaml").read_text())
RELEASE = f"{CONFIG['corpus']['name']}-{CONFIG['corpus']['version']}"
SUBMITTED = re.compile(
    r"Job (\d+) has been submitted with SLURM jobid (\d+) \(log: (.+)\)\."
)


def _partition_up() -> bool:
    if shutil.which("sinfo") is None:
        return False
    result = subprocess.run(
        ["sinfo", "-h", "-p", PARTITION, "-o", "%a %T"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    return result.returncode == 0 and result.stdout.startswith("up ")


@pytest.fixture(scope="module")
def cluster():
    """A SLURM cluster with partition `corpus`: running already, or brought up here."""
    started = False
    if not _partition_up():
        required = os.environ.get("CORPUS_SLURM_REQUIRED") == "1"
        if os.geteuid() != 0 or shutil.which("apt-get") is None:
            message = (
                "no SLURM cluster with partition 'corpus' and no root/apt-get to start one:"
                " run `sudo tools/slurm/cluster.sh up` first"
            )
            if required:
                pytest.fail(message + " (CORPUS_SLURM_REQUIRED=1)")
            pytest.skip(message)
        result = subprocess.run(
            [str(CLUSTER), "up"], capture_output=True, text=True, timeout=900
        )
        if result.returncode != 0 or not _partition_up():
            pytest.fail(
                "tools/slurm/cluster.sh up failed:\n"
                + (result.stdout + result.stderr)[-3000:]
            )
        started = True
    yield
    if started:
        subprocess.run([str(CLUSTER), "down"], capture_output=True, timeout=300)


def _jobcomp_log() -> Path:
    """Where slurmctld writes its job-completion records (JobCompLoc)."""
    out = subprocess.run(
        ["scontrol", "show", "config"], capture_output=True, text=True, check=True
    ).stdout
    fields = dict(
        (part.strip() for part in line.split("=", 1))
        for line in out.splitlines()
        if "=" in line
    )
    assert fields.get("JobCompType") == "jobcomp/filetxt", fields.get("JobCompType")
    return Path(fields["JobCompLoc"])


def _jobcomp_records(path: Path) -> dict[str, dict[str, str]]:
    """JobId -> the record's fields (``Key=Value`` pairs separated by spaces)."""
    records = {}
    for line in path.read_text().splitlines():
        fields = dict(part.split("=", 1) for part in line.split() if "=" in part)
        if "JobId" in fields:
            records[fields["JobId"]] = fields
    return records


REBUILT = "full"
"""The pattern whose every product is removed and rebuilt through SLURM."""

REBUILT_RULES = {
    "probe", "sync", "fit_tape_drift", "reference", "plan", "cut_list", "segment",
    "normalize", "facemap", "facemap_figure", "proxy", "qc_take", "qc", "release",
    "viewer",
}  # fmt: skip
"""Rules with a job in that rebuild: every rule of a face pattern and the corpus's."""

JOB_RULE = re.compile(r"^(?:local)?rule (\w+):\n(?:    .*\n)*?    jobid: (\d+)$", re.M)


@pytest.fixture(scope="module")
def slurm_build(cluster, sample_build, tmp_path_factory):
    work = tmp_path_factory.mktemp("slurm") / "wf"
    linked_copy(sample_build, work)
    # up to date first (another module may have edited and restored a file)
    local = run_snakemake(work, "-c2")
    assert local.returncode == 0, local.stderr[-3000:]
    for sub in (
        f"corpus/{RELEASE}",  # the committed record is what the rebuild must reproduce
        f"manifests/{RELEASE}",
        "results/release",
        "results/viewer",
        f"results/SAMPLE/{REBUILT}",
        f"results/takes/SAMPLE/{REBUILT}",
        f"results/reuse/SAMPLE/{REBUILT}",
    ):
        shutil.rmtree(work / sub)
    env = {"CORPUS_SLURM_PARTITION": PARTITION, "CORPUS_SLURM_ACCOUNT": ""}
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        result = run_snakemake(
            work,
            "--profile",
            "workflow/profiles/slurm",
            # no accounting database on the test cluster: job states from squeue, which
            # keeps finished jobs for MinJobAge; short jobs, so poll soon after submitting
            "--slurm-status-command",
            "squeue",
            "--slurm-init-seconds-before-status-checks",
            "1",
            timeout=1500,
            executor_plugins=True,
        )
    finally:
        for key, value in old.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    assert result.returncode == 0, (result.stdout + result.stderr)[-6000:]
    return work, result.stdout + result.stderr


@pytest.mark.slow
def test_every_job_ran_through_slurm(slurm_build):
    work, output = slurm_build
    submitted = {
        m.group(2): (m.group(1), Path(m.group(3))) for m in SUBMITTED.finditer(output)
    }
    planned = re.search(r"^total\s+(\d+)", output, flags=re.MULTILINE)
    assert planned, "no job statistics in Snakemake's output"
    # every job but `all` (a target without an action, done by Snakemake itself)
    assert len(submitted) == int(planned.group(1)) - 1, (len(submitted), planned.group(0))
    rules = {jobid: rule for rule, jobid in JOB_RULE.findall(output)}
    assert {rules[jobid] for jobid, _ in submitted.values()} == REBUILT_RULES
    records = _jobcomp_records(_jobcomp_log())
    for slurm_id, (_, log) in submitted.items():
        record = records.get(slurm_id)
        assert record is not None, f"SLURM job {slurm_id} not in the job-completion log"
        assert record["JobState"] == "COMPLETED", record
        assert record["ExitCode"] == "0:0", record
        assert record["Partition"] == PARTITION, record
        assert Path(record["WorkDir"]) == work, record
        assert log.is_file() and log.parent.is_relative_to(work / "logs" / "slurm"), log
    # the slurm profile's settings reach the jobs (the workflow profile, read too, does
    # not override them): the job step's command line, as its SLURM log shows it
    command = next(
        line for line in next(iter(submitted.values()))[1].read_text().splitlines()
        if "Command:" in line
    )  # fmt: skip
    assert "--latency-wait 60" in command, command
    # one run: every job carries the same SLURM job name (the plugin's run id)
    assert len({records[i]["Name"] for i in submitted}) == 1


@pytest.mark.slow
def test_release_equals_the_committed_record_byte_for_byte(slurm_build):
    work, _ = slurm_build
    committed = REPO / "manifests" / RELEASE
    assert committed.is_dir(), f"no committed record {committed.relative_to(REPO)}"
    names = sorted(p.name for p in committed.iterdir())
    assert names == sorted(p.name for p in (work / "manifests" / RELEASE).iterdir())
    for name in names:
        built = (work / "manifests" / RELEASE / name).read_bytes()
        assert built == (committed / name).read_bytes(), f"{name} differs from the record"
    bag_manifest = work / "corpus" / RELEASE / "manifest-sha256.txt"
    assert bag_manifest.read_bytes() == (committed / "manifest-sha256.txt").read_bytes()


@pytest.mark.parametrize(
    ("env", "missing"),
    [
        ({}, ["CORPUS_SLURM_ACCOUNT", "CORPUS_SLURM_PARTITION"]),
        ({"CORPUS_SLURM_PARTITION": "corpus"}, ["CORPUS_SLURM_ACCOUNT"]),
    ],
)
def test_the_slurm_profile_refuses_to_start_without_its_settings(tmp_path, env, missing):
    """No sbatch with a partition or account named "$CORPUS_SLURM_...": one clear line."""
    work = copy_workflow(tmp_path / "wf")
    clean = {k: v for k, v in os.environ.items() if not k.startswith("CORPUS_SLURM_")}
    result = subprocess.run(
        [str(Path(sys.executable).parent / "snakemake"), "--profile",
         "workflow/profiles/slurm", "-n"],
        cwd=work, env={**clean, **env}, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode != 0
    text = result.stdout + result.stderr
    message = next(line for line in text.splitlines() if "not set: export" in line)
    assert all(var in message for var in missing), message
    assert "README" in message
    if len(missing) == 1:
        assert "CORPUS_SLURM_PARTITION" not in message
