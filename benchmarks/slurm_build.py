"""The sample build under SLURM against the local ``snakemake -c2`` build (issue 18).

Generates the default sample session once, then builds it twice in two scratch copies
of the workflow, one after the other on the same machine: ``snakemake -c2`` (the
default profile) and ``snakemake --profile workflow/profiles/slurm`` (every job through
``sbatch`` to the cluster of ``tools/slurm/cluster.sh``, which must be up). It prints:

* the wall time of each build, their ratio and the difference per submitted job;
* per job, from SLURM's own job-completion log (``jobcomp/filetxt``; 1 s resolution):
  the queue wait (``StartTime - SubmitTime``) and the time inside the allocation that is
  not the rule's command (``EndTime - StartTime`` minus the command's own time from the
  job's Snakemake benchmark TSV: the Snakemake job step that parses the workflow on the
  node, ``srun``, and the step's start-up), as medians and totals;
* whether both releases equal the committed record ``manifests/<release>/`` byte for
  byte.

The executor's first status check after a submission is ``--init-seconds`` later (the
plugin's default is 40 s; the test uses 5 s, as here by default): on a cluster this is
one more delay per wave of dependent jobs. Job states come from ``squeue`` (the test
cluster has no accounting database).

Usage::

    sudo tools/slurm/cluster.sh up
    python benchmarks/slurm_build.py [--workdir DIR] [--keep] [--init-seconds 5]
"""

from __future__ import annotations

import argparse
import csv
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
WORKFLOW_FILES = ("Snakefile", "workflow", "config", "manifests")
SUBMITTED = re.compile(
    r"Job (\d+) has been submitted with SLURM jobid (\d+) \(log: (.+)\)\."
)
PARTITION = "corpus"


def copy_workflow(dest: Path, raw: Path, release: str) -> Path:
    """A scratch copy of the workflow that sees the generated raw session (a symlink)."""
    dest.mkdir(parents=True)
    for name in WORKFLOW_FILES:
        src = REPO / name
        if src.is_dir():
            shutil.copytree(src, dest / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(src, dest / name)
    (dest / "profiles").symlink_to("workflow/profiles")
    shutil.rmtree(dest / "manifests" / release, ignore_errors=True)
    speaker = yaml.safe_load((dest / "config/speakers/SAMPLE.yaml").read_text())
    link = dest / speaker["raw"]
    link.parent.mkdir(parents=True)
    link.symlink_to(raw, target_is_directory=True)
    return dest


def run(work: Path, *args: str, env: dict[str, str]) -> tuple[float, str]:
    bindir = Path(sys.executable).parent
    env = {**os.environ, **env, "PATH": f"{bindir}{os.pathsep}{os.environ['PATH']}"}
    t0 = time.perf_counter()
    result = subprocess.run(
        [str(bindir / "snakemake"), *args],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
    )
    wall = time.perf_counter() - t0
    if result.returncode != 0:
        sys.exit(f"snakemake {' '.join(args)} failed in {work}:\n{result.stderr[-4000:]}")
    return wall, result.stdout + result.stderr


def same_as_record(work: Path, release: str) -> bool:
    committed = REPO / "manifests" / release
    return all(
        (work / "manifests" / release / p.name).read_bytes() == p.read_bytes()
        for p in committed.iterdir()
    )


def jobcomp_records() -> dict[str, dict[str, str]]:
    config = subprocess.run(
        ["scontrol", "show", "config"], capture_output=True, text=True, check=True
    ).stdout
    loc = next(
        line.split("=", 1)[1].strip()
        for line in config.splitlines()
        if "JobCompLoc" in line
    )
    records = {}
    for line in Path(loc).read_text().splitlines():
        fields = dict(part.split("=", 1) for part in line.split() if "=" in part)
        records[fields["JobId"]] = fields
    return records


def command_seconds(log: Path, work: Path) -> float:
    """The rule's command time (``s``) from the job's benchmark TSV, found via its log.

    The SLURM log (Snakemake's job step output) names the benchmark file.
    """
    text = log.read_text()
    match = re.search(r"benchmark: (\S+)", text)
    if not match:
        return 0.0  # a rule without a benchmark
    with open(work / match.group(1), newline="") as handle:
        return float(next(csv.DictReader(handle, delimiter="\t"))["s"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--workdir", type=Path, help="scratch directory (default: new in /tmp)"
    )
    parser.add_argument("--keep", action="store_true", help="keep the scratch directory")
    parser.add_argument("--init-seconds", type=int, default=5)
    args = parser.parse_args()
    config = yaml.safe_load((REPO / "config/config.yaml").read_text())
    release = f"{config['corpus']['name']}-{config['corpus']['version']}"
    root = args.workdir or Path(tempfile.mkdtemp(prefix="slurm-build-"))
    root.mkdir(parents=True, exist_ok=True)
    try:
        from corpus_tools.sample.session import generate_session

        raw = root / "raw"
        t0 = time.perf_counter()
        generate_session(
            raw, seed=2004, items="sample", patterns=("full", "half", "forehead")
        )
        print(f"sample session: {time.perf_counter() - t0:.1f} s (outside the builds)")
        local = copy_workflow(root / "local", raw, release)
        slurm = copy_workflow(root / "slurm", raw, release)
        load0 = os.getloadavg()
        wall_local, _ = run(local, "-c2", env={})
        env = {"CORPUS_SLURM_PARTITION": PARTITION, "CORPUS_SLURM_ACCOUNT": ""}
        wall_slurm, out = run(
            slurm,
            "--profile",
            "workflow/profiles/slurm",
            "--slurm-status-command",
            "squeue",
            "--slurm-init-seconds-before-status-checks",
            str(args.init_seconds),
            env=env,
        )
        load1 = os.getloadavg()
        submitted = {m.group(2): Path(m.group(3)) for m in SUBMITTED.finditer(out)}
        records = jobcomp_records()
        waits, outside, inside = [], [], []
        for slurm_id, log in submitted.items():
            rec = records[slurm_id]
            submit, start, end = (
                datetime.fromisoformat(rec[k])
                for k in ("SubmitTime", "StartTime", "EndTime")
            )
            cmd = command_seconds(log, slurm)
            waits.append((start - submit).total_seconds())
            inside.append(cmd)
            outside.append((end - start).total_seconds() - cmd)
        n = len(submitted)
        print(
            f"load average before {load0[0]:.1f}, after {load1[0]:.1f} (2 cores, shared)\n"
            f"local -c2 build:          {wall_local:7.1f} s\n"
            f"SLURM build ({n} jobs):    {wall_slurm:7.1f} s"
            f"   ratio {wall_slurm / wall_local:.2f}x,"
            f" (SLURM - local) / jobs = {(wall_slurm - wall_local) / n:.1f} s per job\n"
            f"per job (median / total): queue wait {statistics.median(waits):.0f} /"
            f" {sum(waits):.0f} s; in the allocation beside the command"
            f" {statistics.median(outside):.1f} / {sum(outside):.0f} s;"
            f" the command itself {statistics.median(inside):.1f} / {sum(inside):.0f} s\n"
            f"first status check {args.init_seconds} s after a submission\n"
            f"releases equal the committed record: local {same_as_record(local, release)},"
            f" SLURM {same_as_record(slurm, release)}"
        )
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
