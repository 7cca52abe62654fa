"""Per-take job start-up: ``corpus-tools <cmd> --help`` in two checkouts, interleaved.

Usage: ``python benchmarks/startup.py BASELINE_CHECKOUT [THIS_CHECKOUT] [--rounds N]``.
Each checkout runs with its own ``.venv``. The runs alternate (A B, B A, ...) so that the
load of a shared machine falls on both alike; printed are medians of the wall time and of
the process's CPU time (user + system, less sensitive to the load) and their ratios.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("baseline", type=Path)
    parser.add_argument("this", type=Path, nargs="?", default=Path(__file__).parents[1])
    parser.add_argument("--rounds", type=int, default=9)
    args = parser.parse_args()
    roots = {"baseline": args.baseline.resolve(), "this": args.this.resolve()}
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
