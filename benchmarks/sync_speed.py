"""Speed, memory and accuracy of the per-take sync jobs on a raw session (issue #8).

Runs ``corpus-tools sync DV DAT`` for takes of a raw session (``<raw>/<pattern>/takes.tsv``,
as ``benchmarks/full_session.py`` generates it), each in its own process as a workflow job
runs it, for the working tree's ``corpus_tools`` and optionally for a git revision's
(``--baseline REV``, exported with ``git archive`` into a temporary directory), and
prints per take and source: wall time, CPU time (the job and the processes it waited
for, e.g. ffmpeg), peak RSS (``ru_maxrss`` of the job; the parent stays small), and,
when ``<raw>/truth/sync.tsv`` exists, the errors against the generator's truth at the
take's start and end and of the drift, also in units of the job's own standard errors.
With a baseline it also prints how far offset and drift moved between the two, in units
of the baseline's standard errors, and whether the two JSONs are the same bytes.

I/O per job: ``rchar`` (bytes the job asked ``read``/``pread`` for, page-cache hits
included; memory-mapped reads are not in it) and ``read_bytes`` (bytes that came from
the disk, mapped pages included), from the job's own ``/proc/self/io`` at exit. They
depend on what the page cache holds, so both sources read the same files in turn, and
which of them goes first alternates from take to take and run to run.
Start-up: ``--startup N`` also times ``corpus-tools sync --help`` N times per source
(the imports a job pays before it reads a byte).

Run from the repository with the virtual environment active, on a quiet machine (the
load average is printed before and after)::

    python benchmarks/sync_speed.py --raw /tmp/fsb-full/raw --takes full_t2 --baseline HEAD
    python benchmarks/sync_speed.py --raw /tmp/fsb-full/raw --repeat 3 --json /tmp/s.json

Nothing is written next to the raw session: outputs go to a temporary directory.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _read_tsv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f, delimiter="\t"))


def _export(rev: str, dest: Path) -> Path:
    """``corpus_tools`` of git revision ``rev`` under ``dest`` (returns ``dest``)."""
    archive = subprocess.run(
        ["git", "-C", str(REPO), "archive", rev, "corpus_tools"],
        capture_output=True,
        check=True,
    ).stdout
    dest.mkdir(parents=True, exist_ok=True)
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest


# The job as ``python -m corpus_tools.cli``, which copies its /proc/self/io at exit.
_WRAP = (
    "import atexit, os, runpy, shutil\n"
    "atexit.register(shutil.copyfile, '/proc/self/io', os.environ['SYNC_SPEED_IO'])\n"
    "runpy.run_module('corpus_tools.cli', run_name='__main__', alter_sys=True)\n"
)


def _proc_io(path: Path) -> dict[str, int]:
    """``rchar``, ``read_bytes``, ... of a copied ``/proc/<pid>/io``."""
    rows = (line.split(":") for line in path.read_text().splitlines() if ":" in line)
    return {k.strip(): int(v) for k, v in rows}


def _startup(source: Path, repeat: int, cwd: Path) -> dict[str, list[float]]:
    """Wall and CPU of ``corpus-tools sync --help``: the job's imports and parser."""
    env = {**os.environ, "PYTHONPATH": str(source)}
    cmd = [sys.executable, "-m", "corpus_tools.cli", "sync", "--help"]
    wall, cpu = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        # cwd: ``python -m`` puts the working directory first on sys.path
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, cwd=cwd)
        _, status, use = os.wait4(proc.pid, 0)
        wall.append(time.perf_counter() - t0)
        cpu.append(use.ru_utime + use.ru_stime)
        if os.waitstatus_to_exitcode(status) != 0:
            raise SystemExit(f"corpus-tools sync --help failed ({source})")
    return {"wall_s": wall, "cpu_s": cpu}


def _run_job(source: Path, dv: Path, dat: Path, take: str, out: Path) -> dict:
    """One ``corpus-tools sync`` process; wall, CPU and peak RSS from ``wait4``."""
    io_path = out / f"{take}.io"
    env = {**os.environ, "PYTHONPATH": str(source), "SYNC_SPEED_IO": str(io_path)}
    cmd = [sys.executable, "-c", _WRAP, "sync", str(dv), str(dat)]
    cmd += ["--take", take, "--out", str(out / f"{take}.json")]
    cmd += ["--figure", str(out / f"{take}.png")]
    with tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(
            cmd, env=env, stdout=subprocess.DEVNULL, stderr=err, cwd=out
        )
        _, status, use = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            err.seek(0)
            msg = err.read().decode(errors="replace")
            raise SystemExit(f"sync of {take} failed ({source}):\n{msg}")
    text = (out / f"{take}.json").read_text()
    io = _proc_io(io_path)
    return {
        "wall_s": wall,
        "cpu_s": use.ru_utime + use.ru_stime,
        "peak_rss_mb": use.ru_maxrss / 1024,
        "rchar_mb": io["rchar"] / 1e6,
        "disk_read_mb": io["read_bytes"] / 1e6,
        "result": json.loads(text),
        "text": text,
    }


def _errors(res: dict, truth: dict[str, str] | None) -> dict[str, float]:
    if truth is None:
        return {}
    dur = res["video_duration_s"]
    t_off, t_drift = float(truth["offset_s"]), float(truth["drift_ppm"])
    e0 = res["offset_s"] - t_off
    e1 = (res["offset_s"] + (1 + res["drift_ppm"] * 1e-6) * dur) - (
        t_off + (1 + t_drift * 1e-6) * dur
    )
    ed = res["drift_ppm"] - t_drift
    return {
        "err_start_ns": e0 * 1e9,
        "err_end_ns": e1 * 1e9,
        "err_drift_ppm": ed,
        "err_start_se": e0 / res["offset_se_s"],
        "err_drift_se": ed / res["drift_se_ppm"],
    }


def _med(xs: list[float]) -> float:
    return statistics.median(xs)


def _line(name: str, take: str, f: dict) -> str:
    """One take's figures for one source."""
    out = (
        f"{name:>10} {take:>10}: wall {_med(f['wall_s']):5.2f} s CPU "
        f"{_med(f['cpu_s']):5.2f} s peak RSS {f['peak_rss_mb']:5.0f} MB read "
        f"{_med(f['rchar_mb']):6.0f} MB (disk {_med(f['disk_read_mb']):5.0f} MB)"
    )
    if "err_start_ns" in f:
        out += (
            f"  err start {f['err_start_ns']:+7.1f} ns ({f['err_start_se']:+.2f} se),"
            f" end {f['err_end_ns']:+7.1f} ns, drift {f['err_drift_ppm']:+.5f} ppm"
            f" ({f['err_drift_se']:+.2f} se)"
        )
    return out


def _moved(take: str, b: dict, n: dict) -> str:
    """How a take's figures and result changed from the baseline ``b`` to ``n``."""
    d_off = n["offset_s"] - b["offset_s"]
    d_drift = n["drift_ppm"] - b["drift_ppm"]
    return (
        f"{take:>10}: wall {_med(b['wall_s']):5.2f} -> {_med(n['wall_s']):5.2f} s, CPU "
        f"{_med(b['cpu_s']):5.2f} -> {_med(n['cpu_s']):5.2f} s, peak RSS "
        f"{b['peak_rss_mb']:.0f} -> {n['peak_rss_mb']:.0f} MB, read "
        f"{_med(b['rchar_mb']):.0f} -> {_med(n['rchar_mb']):.0f} MB; "
        + (
            "JSON identical"
            if b["text"] == n["text"]
            else f"JSON differs: offset moved {d_off * 1e9:+.1f} ns "
            f"({d_off / b['offset_se_s']:+.2f} se), drift "
            f"{d_drift:+.6f} ppm ({d_drift / b['drift_se_ppm']:+.2f} se)"
        )
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--raw", required=True, help="raw session (read only)")
    p.add_argument("--pattern", default="full")
    p.add_argument("--takes", help="comma list of takes (default: all in takes.tsv)")
    p.add_argument("--baseline", help="git revision to compare with (e.g. HEAD)")
    p.add_argument("--repeat", type=int, default=1, help="runs per take and source")
    p.add_argument("--json", help="write all figures here")
    p.add_argument("--startup", type=int, default=0, help="also time `sync --help` N times")
    args = p.parse_args()

    raw = Path(args.raw)
    rows = _read_tsv(raw / args.pattern / "takes.tsv")
    if args.takes:
        wanted = args.takes.split(",")
        rows = [r for r in rows if r["take"] in wanted]
        if len(rows) != len(wanted):
            raise SystemExit(f"takes not in takes.tsv: {wanted}")
    truth_path = raw / "truth" / "sync.tsv"
    truth = (
        {(t["pattern"], t["take"]): t for t in _read_tsv(truth_path)}
        if truth_path.exists()
        else {}
    )
    tmp = Path(tempfile.mkdtemp(prefix="sync-speed-"))
    sources = {"worktree": REPO}
    try:
        if args.baseline:
            sources[args.baseline] = _export(args.baseline, tmp / "baseline")
        sources = {k[:12]: v for k, v in sources.items()}
        print(f"load average before: {os.getloadavg()}", flush=True)
        startup: dict[str, dict[str, list[float]]] = {}
        for _ in range(args.startup):  # interleaved: both sources see the same load
            for name, src in sources.items():
                one = _startup(src, 1, tmp)
                for k, v in one.items():
                    startup.setdefault(name, {}).setdefault(k, []).extend(v)
        for name, f in startup.items():
            print(
                f"{name:>12} start-up (sync --help, median of {args.startup}): wall "
                f"{_med(f['wall_s']):.2f} s, CPU {_med(f['cpu_s']):.2f} s",
                flush=True,
            )
        figures: dict[str, dict[str, dict]] = {name: {} for name in sources}
        outs = {name: tmp / f"out-{i}" for i, name in enumerate(sources)}
        for o in outs.values():
            o.mkdir()
        names = list(sources)
        for i_take, r in enumerate(rows):  # takes outer, sources inner: the same load
            dv, dat = raw / args.pattern / r["dv"], raw / args.pattern / r["dat"]
            by_source: dict[str, list[dict]] = {name: [] for name in names}
            for i in range(args.repeat):
                # who goes first alternates: the first run may find the DV out of the
                # page cache (see disk MB), the second finds it in
                order = names if (i_take + i) % 2 == 0 else names[::-1]
                for name in order:
                    by_source[name].append(
                        _run_job(sources[name], dv, dat, r["take"], outs[name])
                    )
            for name in names:
                runs = by_source[name]
                res = runs[-1]["result"]
                figures[name][r["take"]] = {
                    "wall_s": [x["wall_s"] for x in runs],
                    "cpu_s": [x["cpu_s"] for x in runs],
                    "peak_rss_mb": max(x["peak_rss_mb"] for x in runs),
                    "rchar_mb": [x["rchar_mb"] for x in runs],
                    "disk_read_mb": [x["disk_read_mb"] for x in runs],
                    "text": runs[-1]["text"],
                    "offset_s": res["offset_s"],
                    "drift_ppm": res["drift_ppm"],
                    "offset_se_s": res["offset_se_s"],
                    "drift_se_ppm": res["drift_se_ppm"],
                    "residual_rms_ms": res["residual_rms_ms"],
                    "video_duration_s": res["video_duration_s"],
                    **_errors(res, truth.get((args.pattern, r["take"]))),
                }
                print(_line(name, r["take"], figures[name][r["take"]]), flush=True)
        print(f"load average after: {os.getloadavg()}")
        if args.baseline:
            base, new = figures[args.baseline[:12]], figures["worktree"]
            print(f"\nworktree against {args.baseline} (medians):")
            for take, b in base.items():
                print(_moved(take, b, new[take]))
            keys = (("wall_s", "s"), ("cpu_s", "s"), ("rchar_mb", "MB"))
            for key, unit in (*keys, ("disk_read_mb", "MB")):
                tot = {k: sum(_med(f[key]) for f in v.values()) for k, v in figures.items()}
                ratio = tot["worktree"] / tot[args.baseline[:12]]
                print(
                    f"summed {key.split('_')[0]}: "
                    + ", ".join(f"{k} {v:.1f} {unit}" for k, v in tot.items())
                    + f" (worktree / baseline {ratio:.3f})"
                )
        if args.json:
            for per_take in figures.values():
                for fig in per_take.values():
                    fig.pop("text")
            out = {"takes": figures, "startup": startup, "load": os.getloadavg()}
            Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
