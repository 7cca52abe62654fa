"""Start-up costs in two checkouts, interleaved: per-take jobs, or a built workflow's.

Usage: ``python benchmarks/startup.py BASELINE_CHECKOUT [THIS_CHECKOUT] [--rounds N]``
times ``corpus-tools <cmd> --help`` (a per-take job's start-up); each checkout runs with
its own ``.venv``. With ``--built DIR`` (a built workflow directory, e.g. the sample
after ``snakemake -c2``) it times instead, in DIR, ``snakemake -n`` and the no-op
rebuild ``snakemake -c1`` with each checkout's Snakefile (``-s CHECKOUT/Snakefile``:
the workflow code is what differs; Snakemake and ``corpus_tools`` are this
interpreter's), beside Snakemake's own floor in the same run: ``snakemake -n`` on an
empty Snakefile in the same directory. Each run must find nothing to do (checked);
``--target FILE`` (repeated) asks for those files instead of the default target.
The runs alternate (A B, B A, ...) so that the load of a shared machine falls on both
alike; printed are medians of the wall time and of the process's CPU time (user +
system, less sensitive to the load) and their ratios, and the load average.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

COMMANDS = (
    "probe", "sync", "segment", "normalize", "facemap", "reference", "qc-take", "release",
)  # fmt: skip


def run_once(root: Path, command: str) -> tuple[float, float]:
    code = (
        f"import sys; sys.argv = ['corpus-tools', {command!r}, '--help']; "
        "from corpus_tools.cli import main; main()"
    )
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run(
        [str(root / ".venv/bin/python"), "-c", code],
        cwd=root,
        capture_output=True,
        check=True,
        env=dict(os.environ, PYTHONPATH=str(root)),
    )
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    return wall, cpu


def run_snakemake(built: Path, snakefile: Path, *args: str) -> tuple[float, float]:
    """Wall and CPU seconds of ``snakemake -s snakefile args`` in ``built``; it must
    succeed and (but for the floor's one rule without files) find nothing to do."""
    snakemake = Path(sys.executable).parent / "snakemake"
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    done = subprocess.run(
        [str(snakemake), "-s", str(snakefile), *args],
        cwd=built,
        capture_output=True,
        text=True,
        env=dict(os.environ, PATH=f"{snakemake.parent}{os.pathsep}{os.environ['PATH']}"),
    )
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    text = done.stdout + done.stderr
    idle = "Nothing to be done" in text or "neither input nor output" in text
    if done.returncode != 0 or not idle:
        raise SystemExit(f"snakemake -s {snakefile} {' '.join(args)} in {built}: {text}")
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    return wall, cpu


def main_built(
    roots: dict[str, Path], built: Path, rounds: int, targets: list[str]
) -> None:
    """``snakemake -n`` and the no-op in ``built`` per checkout, and the floor."""
    floor = Path(tempfile.mkdtemp(prefix="startup-floor.")) / "Snakefile"
    floor.write_text("rule all:\n    input: []\n")
    cases = {"floor -n": (floor, ("-n",))}
    for key, root in roots.items():
        cases[f"{key} -n"] = (root / "Snakefile", ("-n", *targets))
        cases[f"{key} no-op"] = (root / "Snakefile", ("-c1", *targets))
    wall: dict[str, list[float]] = {k: [] for k in cases}
    cpu: dict[str, list[float]] = {k: [] for k in cases}
    load = [os.getloadavg()[0]]
    for r in range(rounds):
        order = list(cases) if r % 2 == 0 else list(cases)[::-1]
        for key in order:
            snakefile, extra = cases[key]
            w, c = run_snakemake(built, snakefile, *extra)
            wall[key].append(w)
            cpu[key].append(c)
        load.append(os.getloadavg()[0])
    print(f"{built}: median of {rounds} interleaved runs, s (cpu = user + sys); load "
          f"average {min(load):.1f}-{max(load):.1f} on {os.cpu_count()} cores")  # fmt: skip
    base_cpu = statistics.median(cpu["floor -n"])
    print(f"{'run':16s} {'wall':>6s} {'cpu':>6s} {'cpu/floor':>9s}")
    for key in cases:
        w, c = statistics.median(wall[key]), statistics.median(cpu[key])
        print(f"{key:16s} {w:6.2f} {c:6.2f} {c / base_cpu:9.2f}")
    for what in ("-n", "no-op"):
        a = statistics.median(cpu[f"baseline {what}"])
        b = statistics.median(cpu[f"this {what}"])
        print(f"this / baseline, {what} cpu: {b / a:.2f} ({a:.2f} -> {b:.2f} s)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("baseline", type=Path)
    parser.add_argument("this", type=Path, nargs="?", default=Path(__file__).parents[1])
    parser.add_argument("--rounds", type=int, default=9)
    parser.add_argument("--built", type=Path, help="time -n and the no-op in this build")
    parser.add_argument(
        "--target", action="append", default=[], help="with --built: a target (repeat)"
    )
    args = parser.parse_args()
    roots = {"baseline": args.baseline.resolve(), "this": args.this.resolve()}
    if args.built:
        main_built(roots, args.built.resolve(), args.rounds, args.target)
        return
    wall = {(k, c): [] for k in roots for c in COMMANDS}
    cpu = {(k, c): [] for k in roots for c in COMMANDS}
    for r in range(args.rounds):
        for i, command in enumerate(COMMANDS):
            order = list(roots) if (r + i) % 2 == 0 else list(roots)[::-1]
            for key in order:
                w, c = run_once(roots[key], command)
                wall[(key, command)].append(w)
                cpu[(key, command)].append(c)
    print(f"median of {args.rounds} interleaved runs, ms (cpu = user + sys)")
    print(f"{'command':10s} {'wall base':>9s} {'this':>6s} {'ratio':>5s}"
          f" {'cpu base':>8s} {'this':>6s} {'ratio':>5s}")  # fmt: skip
    for command in COMMANDS:
        wa, wb = (statistics.median(wall[(k, command)]) * 1e3 for k in roots)
        ca, cb = (statistics.median(cpu[(k, command)]) * 1e3 for k in roots)
        ratios = f"{wb / wa:5.2f} {ca:8.0f} {cb:6.0f} {cb / ca:5.2f}"
        print(f"{command:10s} {wa:9.0f} {wb:6.0f} {ratios}")


if __name__ == "__main__":
    main()
