"""The test suite's wall time one test after another and in N pytest-xdist workers.

Runs ``pytest -q [ARGS]`` (the README's test command without ``-n``: the baseline) and
then ``pytest -q -n N [ARGS]`` on the same tree, one after the other in the same run,
each with a fresh ``--basetemp``, and prints per run the wall time, the CPU seconds of
pytest and everything it started (its children's rusage, so the builds' jobs too), the
load average before and after, pytest's closing line, and the ratio serial / parallel.
A run that fails is reported as failed (its figures then mean little). ``--durations``
rows of the serial run (``--durations K``) show where its time goes.

``--snakemake-starts ROUNDS`` times instead what the suite pays at each of its ~100
``snakemake`` starts: ``snakemake -n`` in a fresh copy of the workflow through the
venv's ``snakemake`` script and through ``tests/snakemake_local.py`` (the tests'
launcher: no executor plugins), alternating, and prints the medians of wall and CPU
seconds (the child's user + system) and their ratio.

Examples::

    python benchmarks/suite_wall.py                      # the whole suite, -n 2
    python benchmarks/suite_wall.py --snakemake-starts 5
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


def _starts(rounds: int) -> int:
    """``snakemake -n``: the venv's script against the tests' launcher, alternating."""
    import statistics

    sys.path.insert(0, str(REPO / "tests"))
    from snakemake_local import snakemake_argv  # type: ignore[import-not-found]

    from conftest import copy_workflow  # type: ignore[import-not-found]

    kinds = {
        "snakemake script": snakemake_argv("-n", executor_plugins=True),
        "tests/snakemake_local.py": snakemake_argv("-n"),
    }
    times: dict[str, list[tuple[float, float]]] = {k: [] for k in kinds}
    load = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="suite-starts-") as tmp:
        work = copy_workflow(Path(tmp) / "wf")
        for i in range(rounds):
            order = list(kinds) if i % 2 == 0 else list(reversed(kinds))
            for kind in order:
                usage0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                start = time.monotonic()
                proc = subprocess.run(kinds[kind], cwd=work, capture_output=True)
                wall = time.monotonic() - start
                usage1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                if proc.returncode != 0:
                    print(f"{kind} failed:", proc.stderr.decode()[-2000:])
                    return 1
                cpu = (usage1.ru_utime - usage0.ru_utime) + (
                    usage1.ru_stime - usage0.ru_stime
                )
                times[kind].append((wall, cpu))
    after = os.getloadavg()
    print(f"snakemake -n in a fresh workflow copy, {rounds} rounds alternating, medians")
    print(f"  load {' '.join(f'{x:.2f}' for x in load)} -> "
          f"{' '.join(f'{x:.2f}' for x in after)}")  # fmt: skip
    med = {
        k: (statistics.median(w for w, _ in v), statistics.median(c for _, c in v))
        for k, v in times.items()
    }
    for kind, (wall, cpu) in med.items():
        print(f"  {kind:>24}: wall {wall:6.2f} s, CPU {cpu:6.2f} s")
    (wa, ca), (wb, cb) = med.values()
    print(f"  launcher / script: wall {wb / wa:.2f}x, CPU {cb / ca:.2f}x")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", "--workers", type=int, default=2)
    parser.add_argument("--snakemake-starts", type=int, default=0, metavar="ROUNDS")
    parser.add_argument("--durations", type=int, default=25, metavar="K")
    parser.add_argument(
        "--order", choices=("serial-first", "parallel-first"), default="serial-first"
    )
    parser.add_argument("pytest_args", nargs="*", help="after --: passed to pytest")
    args = parser.parse_args(argv)
    if args.snakemake_starts:
        return _starts(args.snakemake_starts)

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
