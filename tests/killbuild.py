"""A build killed outright (SIGKILL on its whole process group) a few times, then resumed.

SIGKILL is what a power cut, the OOM killer or a cluster preemption does: no clean-up
runs, so the atomic writer's temporary files (``.<name>.<random>.part``) and Snakemake's
lock stay behind. :func:`kill_and_resume` starts ``snakemake -c2`` up to four times and
kills it at seeded random moments; half of the kills are pinned to a write in a take
directory (``results/takes/``): as soon as a new temporary file shows there the whole
group is stopped (SIGSTOP, so the writer cannot finish its rename) and then killed, so
the next run does meet the leftovers that once wedged the release. After each kill it
runs ``snakemake --unlock``, and at the end the build to completion, as the README says.
The shared sample build (``conftest.sample_build``) is made this way, so every test of
the built sample also checks that a killed and resumed build is the right one.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from snakemake_local import snakemake_argv

from corpus_tools.atomic import is_temp_name

SEED = 13
"""Seed of the kill moments (printed with the record)."""


def temp_files(root: Path) -> list[Path]:
    """The atomic writer's temporary files under ``root``."""
    if not root.is_dir():
        return []
    return [Path(d) / f for d, _, files in os.walk(root) for f in files if is_temp_name(f)]


def _snakemake(*args: str, cwd: Path, **kwargs: Any):
    bindir = str(Path(sys.executable).parent)
    env = {**os.environ, "PATH": bindir + os.pathsep + os.environ.get("PATH", "")}
    return snakemake_argv(*args), {"cwd": cwd, "env": env, **kwargs}


def _wait_and_kill(proc: subprocess.Popen, deadline_s: float, until=None) -> bool:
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


def kill_and_resume(work: Path, log_path: Path, seed: int = SEED) -> dict[str, Any]:
    """Kill ``snakemake -c2`` in ``work`` up to four times, unlock, then build it whole.

    Returns the record: ``moments`` (s after each start when it was killed),
    ``leftovers`` (temporary files in results/takes after each kill), ``unlock_errors``,
    the final build's ``returncode`` and ``output`` (its last 6000 characters), and what
    it left: ``releases`` (the names under corpus/) and ``temps_after`` (temporary files
    under results/takes and corpus/), taken before any other test touches the build.
    """
    rng = random.Random(seed)
    staging = work / "results" / "takes"
    moments: list[float] = []
    leftovers: list[int] = []
    unlock_errors: list[str] = []
    with open(log_path, "wb") as log:
        for attempt in range(4):
            cmd, kw = _snakemake("-c2", cwd=work)
            proc = subprocess.Popen(
                cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True, **kw
            )
            started = time.monotonic()
            if attempt % 2 == 0:
                # the first write into staging after a random delay (leftovers of the
                # earlier kills are not writes: only a new temporary file counts)
                delay, old = rng.uniform(0.0, 30.0), set(temp_files(staging))

                def writing(delay=delay, old=old, started=started) -> bool:
                    if time.monotonic() - started < delay:
                        return False
                    return bool(set(temp_files(staging)) - old)

                killed = _wait_and_kill(proc, 1200, until=writing)
            else:
                killed = _wait_and_kill(proc, rng.uniform(5.0, 60.0))
            if not killed:
                break
            moments.append(round(time.monotonic() - started, 1))
            leftovers.append(len(temp_files(staging)))
            cmd, kw = _snakemake("--unlock", cwd=work)
            unlock = subprocess.run(cmd, capture_output=True, text=True, **kw)
            if unlock.returncode != 0:
                unlock_errors.append(unlock.stderr[-2000:])
    cmd, kw = _snakemake("-c2", cwd=work)
    final = subprocess.run(cmd, capture_output=True, text=True, timeout=1500, **kw)
    corpus = work / "corpus"
    return {
        "releases": sorted(p.name for p in corpus.iterdir()) if corpus.is_dir() else [],
        "temps_after": [str(p) for p in temp_files(staging) + temp_files(corpus)],
        "seed": seed,
        "moments": moments,
        "leftovers": leftovers,
        "unlock_errors": unlock_errors,
        "returncode": final.returncode,
        "output": (final.stdout + final.stderr)[-6000:],
    }
