"""Snakemake's start-up in two environments, interleaved: what installed packages cost.

Usage::

    python benchmarks/snakemake_env.py BUILT_DIR VENV_A VENV_B [--rounds N]
        [--configfile FILE ...]

times, in the built workflow directory ``BUILT_DIR`` (after ``snakemake -c2``), with
each virtual environment's own ``snakemake``: ``snakemake -n``, the no-op rebuild
``snakemake -c2``, and Snakemake's own floor, ``snakemake -n`` on an empty Snakefile in
the same directory. Each workflow run must find nothing to do (checked). The two
environments alternate (A B, B A, ...) so the load of a shared machine falls on both
alike; printed are medians of wall and CPU time (user + system of the process tree) per
command and environment, their ratios B/A, and the load average. Made to measure the
``slurm`` extra: the SLURM executor plugin imports pandas, and Snakemake imports every
installed executor plugin at each start, so an environment with ``.[workflow]`` only
starts faster than one with ``.[workflow,slurm,dev]``.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import tempfile
import time
from pathlib import Path


def timed(cmd: list[str], cwd: Path) -> tuple[float, float, str]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    if proc.returncode != 0:
        raise SystemExit(
            f"{' '.join(cmd)} in {cwd}: exit {proc.returncode}\n{proc.stderr[-2000:]}"
        )
    return wall, cpu, proc.stdout + proc.stderr


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("built", type=Path)
    parser.add_argument("venv_a", type=Path)
    parser.add_argument("venv_b", type=Path)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--configfile", type=Path, nargs="*", default=[])
    args = parser.parse_args()
    built = args.built.resolve()
    extra = ["--configfile", *map(str, args.configfile)] if args.configfile else []
    empty = Path(tempfile.mkdtemp(prefix="empty-snakefile-")) / "Snakefile"
    empty.write_text("rule nothing:\n    output: []\n")
    commands = {
        "floor -n (empty Snakefile)": ["-n", "-s", str(empty)],
        "-n": ["-n", *extra],
        "no-op -c2": ["-c2", *extra],
    }
    venvs = {"A": args.venv_a.resolve(), "B": args.venv_b.resolve()}
    figures: dict[tuple[str, str], list[tuple[float, float]]] = {}
    load0 = os.getloadavg()
    for i in range(args.rounds):
        order = ("A", "B") if i % 2 == 0 else ("B", "A")
        for name, cmd_args in commands.items():
            for env in order:
                cmd = [str(venvs[env] / "bin" / "snakemake"), *cmd_args]
                wall, cpu, text = timed(cmd, built)
                if "floor" not in name and "Nothing to be done" not in text:
                    raise SystemExit(
                        f"{name} with {env}: the build is not up to date\n{text[-1500:]}"
                    )
                figures.setdefault((name, env), []).append((wall, cpu))
    load1 = os.getloadavg()
    print(f"built: {built}; rounds: {args.rounds}")
    print(f"A: {venvs['A']}\nB: {venvs['B']}")
    print(f"load average before {load0[0]:.2f}, after {load1[0]:.2f}")
    print(
        f"{'command':30s} {'A wall':>7s} {'A CPU':>7s} {'B wall':>7s} {'B CPU':>7s} "
        f"{'B/A wall':>8s} {'B/A CPU':>8s}"
    )
    for name in commands:
        a = figures[(name, "A")]
        b = figures[(name, "B")]
        aw, ac = (statistics.median(x) for x in zip(*a, strict=True))
        bw, bc = (statistics.median(x) for x in zip(*b, strict=True))
        print(
            f"{name:30s} {aw:7.2f} {ac:7.2f} {bw:7.2f} {bc:7.2f} "
            f"{bw / aw:8.2f} {bc / ac:8.2f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
