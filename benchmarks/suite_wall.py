"""The test suite's wall time one test after another and in N pytest-xdist workers.

Runs ``pytest -q [ARGS]`` (the README's test command without ``-n``: the baseline) and
then ``pytest -q -n N [ARGS]`` on the same tree, one after the other in the same run,
each with a fresh ``--basetemp``, and prints per run the wall time, the CPU seconds of
pytest and everything it started (its children's rusage, so the builds' jobs too), the
load average before and after, pytest's closing line, and the ratio serial / parallel.
A run that fails is reported as failed (its figures then mean little). ``--durations``
rows of the serial run (``--durations K``) show where its time goes.

Examples::

    python benchmarks/suite_wall.py                      # the whole suite, -n 2
    python benchmarks/suite_wall.py -- -m "not slow"     # the quick tests only
    python benchmarks/suite_wall.py --order parallel-first -- tests/workflow
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _run(label: str, args: list[str], basetemp: Path) -> dict[str, object]:
    before = os.getloadavg()
    usage0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", f"--basetemp={basetemp}", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    wall = time.monotonic() - start
    usage1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (usage1.ru_utime - usage0.ru_utime) + (usage1.ru_stime - usage0.ru_stime)
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    return {
        "label": label,
        "wall_s": wall,
        "cpu_s": cpu,
        "load_before": before,
        "load_after": os.getloadavg(),
        "returncode": proc.returncode,
        "closing": lines[-1] if lines else "(no output)",
        "stdout": proc.stdout,
    }


def _durations(stdout: str) -> list[str]:
    lines = stdout.splitlines()
    start = next((i for i, ln in enumerate(lines) if "slowest" in ln), None)
    if start is None:
        return []
    row = re.compile(r"^\s*\d+\.\d+s (setup|call|teardown) ")
    return [ln for ln in lines[start + 1 :] if row.match(ln)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", "--workers", type=int, default=2)
    parser.add_argument("--durations", type=int, default=25, metavar="K")
    parser.add_argument(
        "--order", choices=("serial-first", "parallel-first"), default="serial-first"
    )
    parser.add_argument("pytest_args", nargs="*", help="after --: passed to pytest")
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory(prefix="suite-wall-") as tmp:
        runs = [
            ("serial", [f"--durations={args.durations}", *args.pytest_args]),
            (f"-n {args.workers}", ["-n", str(args.workers), *args.pytest_args]),
        ]
        if args.order == "parallel-first":
            runs.reverse()
        results = {
            label: _run(label, extra, Path(tmp) / label.replace(" ", ""))
            for label, extra in runs
        }
    serial, parallel = results["serial"], results[f"-n {args.workers}"]
    print(
        f"pytest {' '.join(args.pytest_args) or '(whole suite)'} on {os.cpu_count()} CPUs"
    )
    for r in results.values():
        load = " ".join(f"{x:.2f}" for x in r["load_before"])  # type: ignore[union-attr]
        after = " ".join(f"{x:.2f}" for x in r["load_after"])  # type: ignore[union-attr]
        status = "ok" if r["returncode"] == 0 else f"FAILED (exit {r['returncode']})"
        print(
            f"  {r['label']:>6}: wall {r['wall_s']:8.1f} s, CPU {r['cpu_s']:8.1f} s, "
            f"load {load} -> {after}, {status}: {r['closing']}"
        )
    ratio = float(serial["wall_s"]) / float(parallel["wall_s"])  # type: ignore[arg-type]
    print(f"  serial / -n {args.workers} wall: {ratio:.2f}x")
    rows = _durations(str(serial["stdout"]))
    if rows:
        print(f"  the serial run's {len(rows)} slowest:")
        for row in rows:
            print("    " + row)
    return 0 if serial["returncode"] == parallel["returncode"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
