"""A build killed outright (SIGKILL on the whole process group) resumes as the README
says, `snakemake --unlock` then `snakemake -c2`, and gives the same release.

SIGKILL is what a power cut, the OOM killer or a cluster preemption does: no clean-up
runs, so the atomic writer's temporary files (``.<name>.<random>.part``) and Snakemake's
lock stay behind. The build runs in a directory whose path has spaces and non-ASCII
characters (`収録 話者A`), raw session included, so this is also the full sample build
in such paths. The kill moments are random (seeded, printed). Half of them are pinned to
a write in a take directory (results/takes/): as soon as a temporary file shows there
the whole group is stopped (SIGSTOP, so the writer cannot finish its rename) and then
killed, so that the next run does meet the leftovers that once wedged the release.
"""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from conftest import REPO, copy_workflow, run_snakemake
from corpus_tools.atomic import is_temp_name
from corpus_tools.release.manifest import diff_manifests

pytestmark = pytest.mark.slow

CONFIG = yaml.safe_load((REPO / "config/config.yaml").read_text())
RELEASE = f"{CONFIG['corpus']['name']}-{CONFIG['corpus']['version']}"
SEED = 13


def _temps(root: Path) -> list[Path]:
    if not root.is_dir():
        return []
    return [Path(d) / f for d, _, files in os.walk(root) for f in files if is_temp_name(f)]


def _start(work: Path, log) -> subprocess.Popen:
    bindir = str(Path(sys.executable).parent)
    env = {**os.environ, "PATH": bindir + os.pathsep + os.environ.get("PATH", "")}
    return subprocess.Popen(
        [str(Path(bindir) / "snakemake"), "-c2"],
        cwd=work,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,  # its own process group: jobs included
    )


def _wait_and_kill(proc, deadline_s: float, until=None) -> bool:
    """Kill ``proc``'s process group at ``deadline_s`` or when ``until()`` is true;
    False if the build ended by itself first."""
    start = time.monotonic()
    while time.monotonic() - start < deadline_s:
        if proc.poll() is not None:
            return False
        if until is not None and until():
            os.killpg(proc.pid, signal.SIGSTOP)  # freeze the moment: the writer too
            break
        time.sleep(0.002)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    return True


def test_killed_build_resumes_to_the_same_release(tmp_path):
    rng = random.Random(SEED)
    root = tmp_path / "収録 話者A"
    work = copy_workflow(root / "work flow")
    shutil.rmtree(work / "manifests" / RELEASE, ignore_errors=True)  # compared below
    spk_path = work / "config/speakers/SAMPLE.yaml"
    spk = yaml.safe_load(spk_path.read_text())
    spk["raw"] = str(root / "raw disk" / "SAMPLE")
    spk_path.write_text(yaml.safe_dump(spk, allow_unicode=True), encoding="utf-8")
    staging = work / "results" / "takes"
    moments, leftovers = [], []
    with open(tmp_path / "killed-runs.log", "wb") as log:
        for attempt in range(4):
            proc = _start(work, log)
            started = time.monotonic()
            if attempt % 2 == 0:
                # the first write into staging after a random delay (leftovers of the
                # earlier kills are not writes: only a new temporary file counts)
                delay, old = rng.uniform(0.0, 30.0), set(_temps(staging))

                def writing(delay=delay, old=old, started=started):
                    if time.monotonic() - started < delay:
                        return False
                    return bool(set(_temps(staging)) - old)

                killed = _wait_and_kill(proc, 1200, until=writing)
            else:
                killed = _wait_and_kill(proc, rng.uniform(5.0, 60.0))
            if not killed:
                break
            moments.append(round(time.monotonic() - started, 1))
            leftovers.append(len(_temps(staging)))
            unlock = run_snakemake(work, "--unlock")
            assert unlock.returncode == 0, unlock.stderr[-2000:]
    print(f"killed after {moments} s; staging temp files after each kill: {leftovers}")
    assert moments, "the build finished before the first kill"
    assert sum(leftovers) >= 1, "no kill left a temporary file in staging to resume over"
    result = run_snakemake(work, "-c2")
    assert result.returncode == 0, (result.stdout + result.stderr)[-4000:]
    release = work / "corpus" / RELEASE
    diff = diff_manifests(REPO / "manifests" / RELEASE / "manifest-sha256.txt",
                          release / "manifest-sha256.txt")  # fmt: skip
    assert diff.identical, "resumed build differs from the record:\n" + diff.summary()
    verify = subprocess.run(
        [str(Path(sys.executable).parent / "corpus-tools"), "verify", str(release)],
        capture_output=True,
        text=True,
    )
    assert verify.returncode == 0, verify.stdout + verify.stderr
    assert _temps(staging) == [] and _temps(release) == []
    assert [p.name for p in (work / "corpus").iterdir()] == [RELEASE]
