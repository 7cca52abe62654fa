"""Full-scale benchmark of the whole workflow on one generated pattern session (issue #17).

Generates a raw session of the ``full`` pattern (by default the whole inventory: 875
items, realistic item and pause lengths, about 45 minutes of DV in takes of 7.5-9
minutes), builds it with ``snakemake -c2`` in a scratch copy of the workflow, and prints:

* the floor, measured in the same run on the same bytes and disk: ``cp -r`` of the raw
  pattern directory plus SHA-256 of its files by the release's own function
  (``hashlib``, the honest floor), with coreutils ``sha256sum`` beside it (the floor of
  earlier runs); the build's ratio to both;
* the build: wall time, number of jobs, and per stage (rule family: a rule's name
  without ``_<speaker>_<pattern>_<take>``, so a new stage gets its own line) the sum and
  max of job time, CPU seconds, peak RSS, bytes written (``io_out``, ``wchar``) against
  the bytes the stage must write (the size of its jobs' declared outputs);
* the parse cost: ``snakemake --list-rules`` (parse only) and ``snakemake -n`` (parse and
  DAG) on the full-size session, before and after the build;
* a no-op rebuild (nothing changed; "Nothing to be done" is checked; these quick
  commands run ``--repeat`` times, 3 by default, and the median is kept);
* two incremental rebuilds: after one cut's ``tc_out`` of one take moves by one frame,
  then after ten more cuts move, spread over every take (which jobs re-ran, why, and the
  time as a fraction of the full build); the corpus patch version is bumped with each,
  since the release refuses new content under an already released version;
* per take: its length and the time and peak RSS of each of its per-take jobs (does
  memory grow with take length?);
* the growth of ``snakemake -n`` with the corpus: ``benchmarks/dag_growth.py`` on 1, 4
  and 16 copies of the pattern (``--no-growth`` to skip).

The figures also go to a JSON file. Nothing is timed against a threshold here: every
target of the issue is printed as met or missed with its figure.

Peak RSS is measured two ways. Snakemake's ``max_rss`` sums the RSS of a job's process
tree, sampled every 0.5 s for the first 15 s and every 30 s after that, so it can miss a
short peak of a long job. This script also polls every ``corpus-tools`` process of the
build every 0.5 s and keeps its ``VmHWM`` (the kernel's high-water mark of its RSS, so
a peak between polls is not missed; only the last poll interval of a process's life is).

The workflow and library are taken from git ``HEAD`` by default (``--source worktree``
for the working tree): other engineers edit the working tree while a long run goes on,
and the run must use one consistent version. The snapshot's ``corpus_tools`` is put
first on ``PYTHONPATH`` for every job. The raw session is seen by the build through a
hard-linked view (own copies of ``takes.tsv`` and ``cuts.tsv``), so the incremental step
changes a cut without touching the generated (reusable, ``--raw``) session.

Usage::

    python benchmarks/full_session.py                      # full size: ~1 h or more
    python benchmarks/full_session.py --items sample       # the small default session
    python benchmarks/full_session.py --items 120          # 120 items spread over the
                                                           # inventory (about one take)
    python benchmarks/full_session.py --workdir /tmp/fsb --keep --json fsb.json
    python benchmarks/full_session.py --raw /tmp/fsb/raw   # reuse a generated session

Needs about 3.5x the raw session's size free on the scratch disk (the raw session, the
floor's copy while it is timed, the build's products); the full-size raw session is about
12 GB.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import psutil
import yaml

from corpus_tools.timecode import format_timecode, parse_timecode

REPO = Path(__file__).resolve().parents[1]
SPEAKER = "FULL"
PATTERN = "full"
CORPUS_NAME = "atr-av-bench"
#: what the scratch workflow needs from the repository
SNAPSHOT_PATHS = ("Snakefile", "workflow", "config", "corpus_tools")
DV_FRAME_BYTES = 120_000
FRAME_S = 1001 / 30000
POLL_S = 0.5
LOAD_EVERY_S = 10.0
#: targets of issue #17 (figures to report, not test thresholds)
TARGET_FLOOR_RATIO = 2.0
TARGET_NOOP_S = 2.0
TARGET_DRY_RUN_BUILT_S = 2.0
TARGET_GROWTH_S = 10.0
TARGET_GROWTH_MB = 400.0
GROWTH_PATTERNS = (1, 4, 16)
TARGET_ONE_CUT_FRACTION = 0.10
TARGET_TEN_CUTS_FRACTION = 0.25
TEN_CUTS = 10
TARGET_PEAK_RSS_MB = 1024.0
#: per-take job families always expected (rule name = <family>_<speaker>_<pattern>_<take>);
#: other per-take families (new stages) are found from the rule names of the build
TAKE_FAMILIES = ("segment", "normalize", "facemap", "proxy", "qc_take")
#: the floor's hash: the release's own function, in a Python process of the snapshot
HASHLIB_CODE = """\
import sys
from corpus_tools.release.manifest import sha256_file
with open(sys.argv[1]) as fh:
    for path in fh.read().splitlines():
        print(f"{sha256_file(path).sha256}  {path}")
"""


# ----------------------------------------------------------------------------- running


@dataclass(frozen=True)
class RunResult:
    """One timed command: wall time and the resources of its whole process tree.

    ``max_rss_mb`` is ``ru_maxrss`` from ``wait4``: the peak RSS of the largest single
    process of the tree (not a sum). ``fs_read_bytes``/``fs_write_bytes`` are the tree's
    block I/O (``ru_inblock``/``ru_oublock`` x 512): reads served by the page cache do
    not count.
    """

    cmd: str
    wall_s: float
    returncode: int
    cpu_s: float
    max_rss_mb: float
    fs_read_bytes: int
    fs_write_bytes: int
    log: str


@dataclass
class ProcRecord:
    """What the poller saw of one ``corpus-tools`` process."""

    stage: str
    key: str
    first_s: float
    last_s: float
    hwm_mb: float = 0.0
    cpu_s: float = 0.0
    rchar: int = 0
    wchar: int = 0
    read_bytes: int = 0
    write_bytes: int = 0


@dataclass
class Poller:
    """Poll a process tree: per ``corpus-tools`` process peak RSS and I/O, load average.

    Runs in a thread while a build runs; ``t0`` is the build's start (monotonic).
    """

    t0: float
    procs: dict[int, ProcRecord] = field(default_factory=dict)
    load: list[tuple[float, float, float, float]] = field(default_factory=list)
    max_processes: int = 0
    _stop: threading.Event = field(default_factory=threading.Event)

    def run(self, pid: int) -> None:
        try:
            root = psutil.Process(pid)
        except psutil.NoSuchProcess:
            return
        next_load = 0.0
        while not self._stop.is_set():
            now = time.monotonic() - self.t0
            if now >= next_load:
                self.load.append((round(now, 1), *os.getloadavg()))
                next_load = now + LOAD_EVERY_S
            try:
                children = root.children(recursive=True)
            except psutil.NoSuchProcess:
                break
            self.max_processes = max(self.max_processes, len(children))
            for child in children:
                self._sample(child, now)
            self._stop.wait(POLL_S)

    def stop(self) -> None:
        self._stop.set()

    def _sample(self, proc: psutil.Process, now: float) -> None:
        rec = self.procs.get(proc.pid)
        try:
            if rec is None:
                cmd = proc.cmdline()
                stage_key = _corpus_tools_job(cmd)
                if stage_key is None:
                    return
                rec = self.procs[proc.pid] = ProcRecord(*stage_key, now, now)
            with open(f"/proc/{proc.pid}/status") as fh:
                for line in fh:
                    if line.startswith("VmHWM:"):
                        rec.hwm_mb = max(rec.hwm_mb, int(line.split()[1]) / 1024)
                        break
            times = proc.cpu_times()
            rec.cpu_s = round(times.user + times.system, 2)
            with open(f"/proc/{proc.pid}/io") as fh:
                io = dict(line.split(": ") for line in fh.read().splitlines())
            rec.rchar, rec.wchar = int(io["rchar"]), int(io["wchar"])
            rec.read_bytes, rec.write_bytes = int(io["read_bytes"]), int(io["write_bytes"])
            rec.last_s = now
        except (OSError, psutil.Error, KeyError, ValueError):
            pass  # the process ended between listing and reading


def _corpus_tools_job(cmd: list[str]) -> tuple[str, str] | None:
    """``(stage, key)`` of a ``corpus-tools <stage> ...`` python process, else None.

    The key names the job: the value of ``--take`` or the file name of its summary,
    records, receipt or output argument.
    """
    idx = next((i for i, a in enumerate(cmd) if a.endswith("corpus-tools")), None)
    if idx is None or idx == 0 or idx + 1 >= len(cmd):
        return None  # the bash wrapper (corpus-tools is its argv[0]..) or no stage
    if "python" not in Path(cmd[0]).name:
        return None
    stage = cmd[idx + 1]
    args = cmd[idx + 2 :]
    if stage == "qc":
        return stage, ""  # one job per speaker and pattern; its arguments are lists
    for flag in ("--take", "--summary", "--records", "--receipt", "--out", "--figure"):
        if flag in args and args.index(flag) + 1 < len(args):
            value = args[args.index(flag) + 1]
            return stage, value if flag == "--take" else Path(value).name
    return stage, ""


def run(
    cmd: list[str],
    *,
    cwd: Path,
    env: dict[str, str],
    log: Path,
    poller: Poller | None = None,
) -> RunResult:
    """Run ``cmd`` (output to ``log``), time it, and get its tree's rusage by ``wait4``."""
    t0 = time.monotonic()
    with open(log, "wb") as out:
        proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=out, stderr=subprocess.STDOUT)
        thread = None
        if poller is not None:
            poller.t0 = t0
            thread = threading.Thread(target=poller.run, args=(proc.pid,), daemon=True)
            thread.start()
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.monotonic() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
    if thread is not None:
        poller.stop()
        thread.join()
    return RunResult(
        cmd=" ".join(cmd),
        wall_s=round(wall, 3),
        returncode=proc.returncode,
        cpu_s=round(usage.ru_utime + usage.ru_stime, 2),
        max_rss_mb=round(usage.ru_maxrss / 1024, 1),
        fs_read_bytes=usage.ru_inblock * 512,
        fs_write_bytes=usage.ru_oublock * 512,
        log=str(log),
    )


def _tail(path: str | Path, n: int = 40) -> str:
    lines = Path(path).read_text(errors="replace").splitlines()
    return "\n".join(lines[-n:])


def _check(result: RunResult, what: str) -> None:
    if result.returncode != 0:
        raise RuntimeError(
            f"{what} failed (exit {result.returncode}); log {result.log}:\n"
            + _tail(result.log)
        )


# ------------------------------------------------------------------------------- setup


def _git(*args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(REPO), *args], check=True, capture_output=True, text=True
    ).stdout.strip()


def snapshot(dest: Path, source: str) -> dict[str, Any]:
    """Copy the workflow and library into ``dest`` (from git HEAD or the working tree)."""
    dest.mkdir(parents=True)
    info: dict[str, Any] = {"source": source, "commit": _git("rev-parse", "HEAD")}
    if source == "head":
        tar = subprocess.run(
            ["git", "-C", str(REPO), "archive", "--format=tar", "HEAD", *SNAPSHOT_PATHS],
            check=True,
            capture_output=True,
        ).stdout
        subprocess.run(["tar", "-x", "-C", str(dest)], input=tar, check=True)
    else:
        for name in SNAPSHOT_PATHS:
            src = REPO / name
            if src.is_dir():
                shutil.copytree(
                    src, dest / name, ignore=shutil.ignore_patterns("__pycache__")
                )
            else:
                shutil.copy2(src, dest / name)
        info["dirty"] = _git("status", "--porcelain", "--", *SNAPSHOT_PATHS).splitlines()
    (dest / "profiles").symlink_to("workflow/profiles")
    return info


def write_config(wf: Path, raw: Path, *, proxies: bool = True) -> None:
    """Point the scratch workflow at the benchmark speaker only (``proxies`` False: no
    MP4 proxies and no viewer pages, config ``proxy.enabled``/``viewer.enabled``)."""
    cfg_path = wf / "config" / "config.yaml"
    cfg = yaml.safe_load(cfg_path.read_text())
    cfg["corpus"]["name"] = CORPUS_NAME
    cfg["speakers"] = [SPEAKER]
    if not proxies:
        cfg.setdefault("proxy", {})["enabled"] = False
        cfg.setdefault("viewer", {})["enabled"] = False
    cfg_path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    speaker = {
        "id": SPEAKER,
        "raw": str(raw),
        "patterns": [PATTERN],
        "layout": "config/layouts/atr137.tsv",
        "coverage": "warn",
        "acoustic_delay_s": 0.0,
    }
    (wf / "config" / "speakers" / f"{SPEAKER}.yaml").write_text(
        yaml.safe_dump(speaker, sort_keys=False)
    )


def generate(
    raw: Path, items: str, seed: int, wf: Path, env: dict[str, str], logs: Path
) -> RunResult:
    """Generate the raw session (``corpus-tools sample``, or a spread inventory subset)."""
    if items in ("all", "sample"):
        cmd = ["corpus-tools", "sample", str(raw), "--items", items]
        cmd += ["--patterns", PATTERN, "--speaker", SPEAKER, "--seed", str(seed)]
    else:
        n = int(items)
        rows = (wf / "config" / "inventory.tsv").read_text().splitlines()
        header, body = rows[0], [r for r in rows[1:] if r.strip()]
        if not 1 <= n <= len(body):
            raise SystemExit(f"--items {n}: choose 1..{len(body)}, 'sample' or 'all'")
        picked = sorted({round(i * len(body) / n) for i in range(n)})
        subset = logs.parent / f"inventory-{n}.tsv"
        subset.write_text("\n".join([header, *(body[i] for i in picked)]) + "\n")
        code = (
            "import sys\n"
            "from corpus_tools.sample.session import generate_session\n"
            "generate_session(sys.argv[1], items='all', patterns=(sys.argv[2],),\n"
            "    speaker=sys.argv[3], seed=int(sys.argv[4]), inventory_path=sys.argv[5])\n"
        )
        cmd = [sys.executable, "-c", code, str(raw), PATTERN, SPEAKER, str(seed)]
        cmd.append(str(subset))
    result = run(cmd, cwd=wf, env=env, log=logs / "generate.log")
    _check(result, "generating the raw session")
    return result


def make_view(raw: Path, view: Path) -> str:
    """A hard-linked view of the raw pattern directory with its own TSV tables."""
    src, dst = raw / PATTERN, view / PATTERN
    how = "hardlink"
    for path in sorted(src.rglob("*")):
        target = dst / path.relative_to(src)
        if path.is_dir():
            target.mkdir(parents=True, exist_ok=True)
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        if path.suffix == ".tsv":
            shutil.copy2(path, target)
            continue
        try:
            os.link(path, target)
        except OSError:
            shutil.copy2(path, target)
            how = "copy"
    return how


def _files(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*") if p.is_file())


def du_unique(paths: list[Path]) -> dict[str, int]:
    """Files and bytes under ``paths``, each inode once (the release hard-links)."""
    seen: set[tuple[int, int]] = set()
    n = size = blocks = 0
    for root in paths:
        for path in root.rglob("*") if root.exists() else ():
            st = path.lstat()
            if not path.is_file() or (st.st_dev, st.st_ino) in seen:
                continue
            seen.add((st.st_dev, st.st_ino))
            n += 1
            size += st.st_size
            blocks += st.st_blocks * 512
    return {"files": n, "bytes": size, "disk_bytes": blocks}


def io_floor(src: Path, scratch: Path, env: dict[str, str], logs: Path) -> dict[str, Any]:
    """Copy and hash the raw pattern directory: the least any build of it must do.

    ``cp -r`` to the scratch disk (coreutils: ``copy_file_range`` in the kernel), then
    SHA-256 of every file twice: with the release's own function
    (:func:`corpus_tools.release.manifest.sha256_file`, ``hashlib``) in a Python process
    of the snapshot, and with coreutils ``sha256sum``. Both hashes must agree (same
    bytes). The honest floor is copy + ``hashlib``; copy + ``sha256sum`` is kept for
    comparison with earlier runs (``sha256sum`` is much slower than OpenSSL's SHA-256 on
    CPUs with SHA extensions).
    """
    files = _files(src)
    nbytes = sum(p.stat().st_size for p in files)
    copy_dst = scratch / "floor-copy"
    cp = run(
        ["cp", "-r", str(src), str(copy_dst)], cwd=scratch, env=env, log=logs / "cp.log"
    )
    _check(cp, "cp -r")
    shutil.rmtree(copy_dst)
    listing = logs / "floor-files.txt"
    listing.write_text("".join(f"{p}\n" for p in files))
    py = run(
        [sys.executable, "-c", HASHLIB_CODE, str(listing)],
        cwd=scratch,
        env=env,
        log=logs / "hashlib.log",
    )
    _check(py, "hashlib sha256")
    sha = run(
        ["sha256sum", *map(str, files)], cwd=scratch, env=env, log=logs / "sha256sum.log"
    )
    _check(sha, "sha256sum")
    same = Path(py.log).read_text() == Path(sha.log).read_text()
    if not same:
        raise RuntimeError(f"hashlib and sha256sum disagree: {py.log} vs {sha.log}")
    return {
        "bytes": nbytes,
        "files": len(files),
        "cp_s": cp.wall_s,
        "cp_cpu_s": cp.cpu_s,
        "cp_MB_s": round(nbytes / 1e6 / cp.wall_s, 1),
        "hashlib_s": py.wall_s,
        "hashlib_cpu_s": py.cpu_s,
        "hashlib_MB_s": round(nbytes / 1e6 / py.wall_s, 1),
        "sha256sum_s": sha.wall_s,
        "sha256sum_cpu_s": sha.cpu_s,
        "sha256sum_MB_s": round(nbytes / 1e6 / sha.wall_s, 1),
        "same_digests": same,
        "floor_s": round(cp.wall_s + py.wall_s, 2),
        "floor_sha256sum_s": round(cp.wall_s + sha.wall_s, 2),
    }


# ----------------------------------------------------------------------------- parsing


def _family(rel: Path) -> str:
    """Rule family of a benchmark TSV path relative to results/benchmarks (no log entry)."""
    parts = rel.parts
    if parts[0] in ("release", "sample"):
        return parts[0]
    if len(parts) == 3:  # <speaker>/<pattern>/<rule>.tsv
        return rel.stem
    return parts[2]  # <speaker>/<pattern>/<family>/<take>.tsv


def _cpu(fig: dict[str, Any], name: str) -> str:
    """The median CPU seconds of a quick command, as printed ("-" if not recorded)."""
    cpu = fig["parse"].get("cpu_s", {}).get(name)
    return "-" if cpu is None else f"{cpu:.2f} s"


def _output_bytes(path: Path) -> int:
    """Size of a declared output: a file, or the files of a ``directory()`` output."""
    if path.is_file():
        return path.stat().st_size
    if path.is_dir():
        return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())
    return 0


def rule_family(rule: str) -> str:
    """A rule's family: its name without the ``_<speaker>_<pattern>_<take>`` of a take rule.

    ``segment_FULL_full_full_t1`` -> ``segment``; a wildcard rule (``sync``) is its own
    family. A new stage gets its own line this way without being named here.
    """
    return rule.split(f"_{SPEAKER}_", 1)[0]


def job_blocks(text: str) -> list[dict[str, Any]]:
    """The jobs a Snakemake log announces: ``rule``, ``output`` (list) and ``benchmark``."""
    jobs: list[dict[str, Any]] = []
    current: dict[str, Any] | None = None
    for line in text.splitlines():
        match = re.match(r"^(?:local)?(?:rule|checkpoint) (\S+):$", line)
        if match:
            current = {"rule": match.group(1), "output": [], "benchmark": None}
            jobs.append(current)
            continue
        if not line.startswith("    "):
            current = None
        if current is None:
            continue
        key, _, value = line.strip().partition(": ")
        if key == "output":
            current["output"] = value.split(", ")
        elif key == "benchmark":
            current["benchmark"] = value
    return jobs


def _num(value: str | None) -> float | None:
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None


def read_benchmarks(
    wf: Path, since: float | None = None, log_text: str = ""
) -> list[dict[str, Any]]:
    """One record per Snakemake benchmark TSV (newer than ``since``, a wall-clock time).

    The job's rule and declared outputs come from the run's log (``log_text``): the
    family is the rule's (:func:`rule_family`), ``declared_bytes`` the size of the
    outputs the job declared, as found after the run.
    """
    root = wf / "results" / "benchmarks"
    by_bench = {j["benchmark"]: j for j in job_blocks(log_text) if j["benchmark"]}
    jobs = []
    for path in sorted(root.rglob("*.tsv")):
        if since is not None and path.stat().st_mtime < since:
            continue
        with open(path, newline="") as fh:
            row = next(csv.DictReader(fh, delimiter="\t"))
        rel = path.relative_to(root)
        block = by_bench.get(str(path.relative_to(wf)))
        declared = None
        if block is not None:
            declared = sum(_output_bytes(wf / out) for out in block["output"])
        jobs.append(
            {
                "job": str(rel.with_suffix("")),
                "rule": block["rule"] if block else None,
                "family": rule_family(block["rule"]) if block else _family(rel),
                "s": _num(row.get("s")),
                "max_rss_mb": _num(row.get("max_rss")),
                "io_in_mb": _num(row.get("io_in")),
                "io_out_mb": _num(row.get("io_out")),
                "cpu_time_s": _num(row.get("cpu_time")),
                "declared_mb": round(declared / 2**20, 1) if declared is not None else None,
            }
        )
    return jobs


def _max(values: list[float | None]) -> float | None:
    vals = [v for v in values if v is not None]
    return round(max(vals), 1) if vals else None


def _sum(values: list[float | None]) -> float | None:
    vals = [v for v in values if v is not None]
    return round(sum(vals), 1) if vals else None


def stage_table(
    jobs: list[dict[str, Any]],
    procs: list[ProcRecord],
    rusage: list[ProcRecord] | None = None,
) -> dict[str, Any]:
    """Per rule family: jobs, time, CPU, peak RSS, bytes written against bytes declared.

    ``sum_s``/``max_s``/``cpu_s``/``io_out_mb`` are from the benchmark TSVs (Snakemake
    samples the job's process tree); ``proc_cpu_s``, ``wchar_mb`` and ``max_hwm_mb`` from
    the poller's last look at each ``corpus-tools`` process (its own counters).
    ``declared_mb`` is what the stage must write: the size of its jobs' declared outputs.
    ``exact_cpu_s`` (with ``rusage``, :func:`read_rusage`) is the CPU the stage's commands
    reported themselves, their children included: the figure to trust (Snakemake's
    ``cpu_time`` samples the tree and misses short-lived children).
    """
    table: dict[str, Any] = {}
    for fam in sorted({j["family"] for j in jobs}, key=_stage_order):
        rows = [j for j in jobs if j["family"] == fam]
        seen = [p for p in procs if _proc_family(p) == fam]
        exact = [p for p in rusage or [] if _proc_family(p) == fam]
        table[fam] = {
            "jobs": len(rows),
            "sum_s": _sum([r["s"] for r in rows]),
            "max_s": _max([r["s"] for r in rows]),
            "cpu_s": _sum([r["cpu_time_s"] for r in rows]),
            "proc_cpu_s": round(sum(p.cpu_s for p in seen), 1) if seen else None,
            "exact_cpu_s": round(sum(p.cpu_s for p in exact), 1) if exact else None,
            "max_rss_mb": _max([r["max_rss_mb"] for r in rows]),
            "max_hwm_mb": _max([p.hwm_mb for p in seen]),
            "io_in_mb": _sum([r["io_in_mb"] for r in rows]),
            "io_out_mb": _sum([r["io_out_mb"] for r in rows]),
            "declared_mb": _sum([r["declared_mb"] for r in rows]),
            "rchar_mb": round(sum(p.rchar for p in seen) / 2**20, 1) if seen else None,
            "wchar_mb": round(sum(p.wchar for p in seen) / 2**20, 1) if seen else None,
            "span_s": (
                round(max(p.last_s for p in seen) - min(p.first_s for p in seen), 1)
                if seen
                else None
            ),
        }
    return table


_ORDER = ("sample", "probe", "sync", "plan", "segment", "reference", "normalize")
_ORDER += ("facemap_figure", "facemap", "proxy", "qc_take", "qc", "release")


def _stage_order(fam: str) -> int:
    return _ORDER.index(fam) if fam in _ORDER else len(_ORDER)


def _proc_family(rec: ProcRecord) -> str:
    """The rule family of a polled process (``facemap --figure`` alone: the figure rule).

    A ``corpus-tools <stage>`` process counts for the family of the same name (``-`` as
    ``_``), except ``tape-drift`` (rule ``fit_tape_drift``) and ``view`` (``viewer``); a
    new stage whose sub-command and rule family differ gets no poller figures until it is
    named here (its benchmark TSV figures are still there).
    """
    if rec.stage == "facemap" and rec.key.endswith(".png"):
        return "facemap_figure"
    renamed = {"tape-drift": "fit_tape_drift", "view": "viewer"}
    return renamed.get(rec.stage, rec.stage.replace("-", "_"))  # qc-take: qc_take


def read_rusage(path: Path) -> list[ProcRecord]:
    """The ``CORPUS_TOOLS_RUSAGE`` lines of a build (:mod:`corpus_tools.cli`): one record
    per finished ``corpus-tools`` command with its exact CPU (own + waited-for children:
    facemap's workers, ffmpeg) and peak RSS; ``first_s``/``last_s`` are not known (0)."""
    out = []
    try:
        lines = path.read_text().splitlines()
    except OSError:
        return out
    for line in lines:
        try:
            rec = json.loads(line)
        except ValueError:
            continue
        stage_key = _corpus_tools_job(["python", "corpus-tools", *rec["argv"]])
        if stage_key is None:
            continue
        out.append(
            ProcRecord(*stage_key, 0.0, 0.0, hwm_mb=rec["maxrss_mb"], cpu_s=rec["cpu_s"])
        )
    return out


def job_stats(text: str) -> dict[str, int]:
    """The first "Job stats" table of a Snakemake log: ``{rule: count}`` (with total)."""
    lines = text.splitlines()
    try:
        start = next(i for i, line in enumerate(lines) if line.startswith("Job stats:"))
    except StopIteration:
        return {}
    stats: dict[str, int] = {}
    for line in lines[start + 3 :]:
        parts = line.split()
        if len(parts) != 2 or not parts[1].isdigit():
            break
        stats[parts[0]] = int(parts[1])
    return stats


def job_reasons(text: str) -> dict[str, str]:
    """``{rule: reason}`` of the jobs a (dry-)run lists (first reason per rule).

    Read from the per-job blocks (``rule X:`` ... ``reason: ...``) and, for rules not
    found there, from the dry run's closing "Reasons:" summary (reason, then the rules).
    """
    reasons: dict[str, str] = {}
    lines = text.splitlines()
    if "Reasons:" in lines:
        current = None
        for line in lines[lines.index("Reasons:") + 1 :]:
            if not line.startswith("    "):
                break
            if not line.startswith("        ") and line.rstrip().endswith(":"):
                current = line.strip()[:-1]
            elif current and line.startswith("        "):
                for rule in line.strip().split(", "):
                    reasons.setdefault(rule, current)
    rule = None
    for line in lines:
        match = re.match(r"^(?:local)?rule (\S+):$", line.strip())
        if match:
            rule = match.group(1)
            continue
        if rule and line.strip().startswith("reason:"):
            reasons[rule] = line.strip()[len("reason:") :].strip()[:300]
            rule = None
    return reasons


# ------------------------------------------------------------------------ incremental


def _read_cuts(pattern_dir: Path) -> tuple[list[str], list[str], list[dict[str, str]]]:
    with open(pattern_dir / "takes.tsv", newline="") as fh:
        takes = [r["take"] for r in csv.DictReader(fh, delimiter="\t")]
    with open(pattern_dir / "cuts.tsv", newline="") as fh:
        reader = csv.DictReader(fh, delimiter="\t")
        cuts = list(reader)
    return takes, list(reader.fieldnames or ()), cuts


def _shorten(pattern_dir: Path, fields: list[str], cuts: list[dict[str, str]], rows):
    """``tc_out`` of ``cuts[i]`` for ``i`` in ``rows`` one frame earlier; a new cuts.tsv."""
    changes = []
    for i in rows:
        row = cuts[i]
        old = row["tc_out"]
        new_frame = parse_timecode(old) - 1
        if new_frame <= parse_timecode(row["tc_in"]):
            raise RuntimeError(f"cut {row['item_id']} is one frame long; cannot shorten it")
        row["tc_out"] = format_timecode(new_frame)
        changes.append(
            {
                "take": row["take"],
                "item_id": row["item_id"],
                "tc_out_old": old,
                "tc_out_new": row["tc_out"],
            }
        )
    cuts_path = pattern_dir / "cuts.tsv"
    tmp = cuts_path.with_suffix(".tsv.tmp")
    with open(tmp, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fields, delimiter="\t", lineterminator="\n")
        writer.writeheader()
        writer.writerows(cuts)
    os.replace(tmp, cuts_path)  # a new file: never writes through a hard link
    return changes


def change_one_cut(pattern_dir: Path) -> dict[str, Any]:
    """Move one cut's ``tc_out`` one frame earlier: the middle item of the middle take."""
    takes, fields, cuts = _read_cuts(pattern_dir)
    take = takes[len(takes) // 2]
    in_take = [i for i, c in enumerate(cuts) if c["take"] == take]
    return _shorten(pattern_dir, fields, cuts, [in_take[len(in_take) // 2]])[0]


def change_spread_cuts(pattern_dir: Path, n: int, skip: set[str]) -> list[dict[str, Any]]:
    """Move ``n`` cuts' ``tc_out`` one frame earlier, spread over every take of the pattern.

    The takes get ``n // takes`` cuts each, the first ``n % takes`` one more (fewer in a
    take with fewer items); within a take they are evenly spaced over its items not in
    ``skip`` (changed before).
    """
    takes, fields, cuts = _read_cuts(pattern_dir)
    if n < len(takes):
        raise RuntimeError(f"{n} cuts cannot touch every one of {len(takes)} takes")
    rows = []
    for t, take in enumerate(takes):
        free = [
            i for i, c in enumerate(cuts) if c["take"] == take and c["item_id"] not in skip
        ]
        count = min(n // len(takes) + (1 if t < n % len(takes) else 0), len(free))
        rows += [free[int((j + 0.5) * len(free) / count)] for j in range(count)]
    return _shorten(pattern_dir, fields, cuts, rows)


def bump_version(wf: Path) -> str:
    """Bump the corpus patch version: changed content is refused under a released one."""
    cfg_path = wf / "config" / "config.yaml"
    cfg = yaml.safe_load(cfg_path.read_text())
    major, minor, patch = str(cfg["corpus"]["version"]).split(".")
    cfg["corpus"]["version"] = f"{major}.{minor}.{int(patch) + 1}"
    cfg_path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return cfg["corpus"]["version"]


def classify_rerun(stats: dict[str, int], takes: list[str]) -> dict[str, Any]:
    """Split the re-run rules into the changed takes' jobs, pattern/corpus ones and others.

    The pattern's ``cut_list`` (the merged cut list) and ``plan`` read the changed cuts
    and ``qc`` summarises the pattern; ``release``, ``viewer`` (it reads the release)
    and ``all`` are the corpus. A take rule is either one rule per take (``segment_<spk>
    _<pattern>_<take>``) or one wildcard rule (``segment``), whose job count must not
    exceed the number of changed takes. Any other rule (probe, sync: they do not read
    cuts), or a take rule of another take, is unexpected; a changed take's segment,
    normalize, facemap or qc_take job that did not re-run is missing.
    """
    rules = {r: c for r, c in stats.items() if r != "total"}
    suffixes = tuple(f"_{SPEAKER}_{PATTERN}_{take}" for take in takes)
    level = {"cut_list", "plan", "qc", "release", "viewer", "all"}
    wildcard = {f for f in TAKE_FAMILIES if f in rules}
    expected = {f"{fam}{suffix}" for fam in TAKE_FAMILIES for suffix in suffixes}
    done = {r for r in rules if r.endswith(suffixes)}
    done |= {f"{f}{suffix}" for f in wildcard for suffix in suffixes}
    unexpected = [
        r
        for r in rules
        if r not in level
        and not r.endswith(suffixes)
        and not (r in wildcard and rules[r] <= len(takes))
    ]
    missing = {
        e for e in expected - done if not any(e.startswith(f + "_") for f in wildcard)
    }
    missing |= {f for f in wildcard if rules[f] < len(takes)}
    return {
        "rules": rules,
        "jobs": stats.get("total", 0),
        "pattern_or_corpus_level": sorted(r for r in rules if r in level),
        "unexpected": sorted(unexpected),
        "missing": sorted(missing),
    }


# ---------------------------------------------------------------------------- per take


def take_families(jobs: list[dict[str, Any]], takes: list[str]) -> list[str]:
    """Families with one job per take (a benchmark TSV `.../<family>/<take>`), in order."""
    fams = {j["family"] for j in jobs for t in takes if j["job"].endswith(f"/{t}")}
    return sorted(fams, key=lambda f: (_stage_order(f), f))


def per_take(raw_pattern: Path, jobs: list[dict[str, Any]], procs: list[ProcRecord]):
    """Per take: DV length and the time and peak RSS of each of its per-take jobs."""
    with open(raw_pattern / "takes.tsv", newline="") as fh:
        takes = list(csv.DictReader(fh, delimiter="\t"))
    families = take_families(jobs, [row["take"] for row in takes])
    out = []
    for row in takes:
        take = row["take"]
        n_frames = (raw_pattern / row["dv"]).stat().st_size // DV_FRAME_BYTES
        entry: dict[str, Any] = {"take": take, "dv_min": round(n_frames * FRAME_S / 60, 2)}
        for fam in families:
            job = next(
                (j for j in jobs if j["family"] == fam and j["job"].endswith(f"/{take}")),
                None,
            )
            recs = [p for p in procs if _proc_family(p) == fam and _proc_take(p, take)]
            entry[f"{fam}_s"] = job["s"] if job else None
            entry[f"{fam}_rss_mb"] = job["max_rss_mb"] if job else None
            entry[f"{fam}_hwm_mb"] = _max([p.hwm_mb for p in recs])
        out.append(entry)
    return out


def _proc_take(rec: ProcRecord, take: str) -> bool:
    return rec.key == take or rec.key.startswith(f"{take}.") or rec.key == f"{take}.json"


# ------------------------------------------------------------------------------ report


def _fmt(value: Any, unit: str = "") -> str:
    if value is None:
        return "NA"
    if isinstance(value, float):
        return f"{value:,.1f}{unit}"
    return f"{value}{unit}"


def _rate(mb: float | None, s: float | None) -> str:
    return f"{mb / s:,.0f}" if mb and s else "NA"


def print_report(fig: dict[str, Any]) -> None:
    b, f = fig["build"], fig["floor"]
    print()
    print(
        f"session: {fig['session']['takes']} takes, {fig['session']['items']} items, "
        f"{fig['session']['dv_min']:.1f} min of DV, raw {f['bytes'] / 1e9:.2f} GB "
        f"({f['files']} files); "
        + (f"generated in {fig['generate_s']:.0f} s" if fig["generate_s"] else "reused")
    )
    print(
        f"code: {fig['code']['commit'][:10]} ({fig['code']['source']}); "
        f"load average during the build: min {fig['load']['min']:.2f} "
        f"mean {fig['load']['mean']:.2f} max {fig['load']['max']:.2f} "
        f"(2 cores, shared with other users: ratios are measured in this same run)"
    )
    print(
        f"quick commands (snakemake --version, --list-rules, -n, no-op): median of "
        f"{fig['options']['repeat']} runs"
    )
    print()
    print(f"{'figure':44s} {'value':>14s}")
    rows = [
        ("full build wall time (snakemake -c2)", f"{b['wall_s']:.1f} s"),
        ("jobs", str(b["jobs"])),
        ("CPU time of the build tree", f"{b['cpu_s']:.1f} s"),
        ("peak RSS, largest process (wait4)", f"{b['max_rss_mb']:.0f} MB"),
        ("peak RSS, largest job (benchmark max_rss)", f"{_fmt(b['max_job_rss_mb'])} MB"),
        ("peak RSS, largest job (VmHWM poll)", f"{_fmt(b['max_job_hwm_mb'])} MB"),
        ("  largest job", b["max_job"]),
        ("bytes read, jobs' io_in (sum)", f"{_fmt(b['io_in_mb'])} MB"),
        ("bytes written, jobs' io_out (sum)", f"{_fmt(b['io_out_mb'])} MB"),
        ("bytes declared as outputs (sum)", f"{_fmt(b['declared_mb'])} MB"),
        ("bytes read by jobs (rchar, incl. cache)", f"{_fmt(b['rchar_mb'])} MB"),
        ("bytes written by jobs (wchar)", f"{_fmt(b['wchar_mb'])} MB"),
        (
            "block I/O of the tree in / out",
            f"{b['fs_read_bytes'] / 2**20:,.0f} / {b['fs_write_bytes'] / 2**20:,.0f} MB",
        ),
        ("products: results+corpus (du, links once)", f"{b['du']['bytes'] / 1e9:.2f} GB"),
        ("floor: cp -r raw", f"{f['cp_s']:.1f} s ({f['cp_MB_s']:.0f} MB/s)"),
        (
            "floor: SHA-256 by hashlib (the release's)",
            f"{f['hashlib_s']:.1f} s ({f['hashlib_MB_s']:.0f} MB/s)",
        ),
        (
            "floor: SHA-256 by coreutils sha256sum",
            f"{f['sha256sum_s']:.1f} s ({f['sha256sum_MB_s']:.0f} MB/s)",
        ),
        ("honest floor (cp + hashlib)", f"{f['floor_s']:.1f} s"),
        ("old floor (cp + sha256sum)", f"{f['floor_sha256sum_s']:.1f} s"),
        ("build / honest floor", f"{fig['ratio_build_floor']:.2f}x"),
        ("build / old floor", f"{fig['ratio_build_floor_sha256sum']:.2f}x"),
        (
            "CPU: build tree / honest floor",
            f"{b['cpu_s']:.0f} / {f['cp_cpu_s'] + f['hashlib_cpu_s']:.0f} s = "
            f"{b['cpu_s'] / max(f['cp_cpu_s'] + f['hashlib_cpu_s'], 0.01):.2f}x",
        ),
        ("snakemake --version (startup)", f"{fig['parse']['version_s']:.2f} s"),
        ("snakemake --list-rules (parse)", f"{fig['parse']['list_rules_s']:.2f} s"),
        (
            "snakemake -n, nothing built (parse + DAG)",
            f"{fig['parse']['dry_run_s']:.2f} s ({_cpu(fig, 'dry_run')} CPU)",
        ),
        (
            "snakemake -n, all built",
            f"{fig['parse']['dry_run_built_s']:.2f} s ({_cpu(fig, 'dry_run_built')} CPU)",
        ),
        (
            "no-op rebuild",
            f"{fig['noop']['wall_s']:.2f} s ({_cpu(fig, 'noop')} CPU, "
            f"{'nothing to be done' if fig['noop']['nothing_to_do'] else 'RAN JOBS'})",
        ),
    ]
    for key in ("incremental", "ten_cuts"):
        inc = fig.get(key)
        if inc:
            n = len(inc["change"]) if isinstance(inc["change"], list) else 1
            rows.append(
                (
                    f"rebuild after {n} changed cut{'s' if n > 1 else ''}",
                    f"{inc['wall_s']:.1f} s ({inc['fraction']:.1%} of full)",
                )
            )
            rows.append(("  jobs re-run", str(inc["jobs"])))
    for name, value in rows:
        print(f"{name:44s} {value:>14s}")
    print()
    print("per stage (rule family; benchmark TSVs + the poller; CPU s = the commands' own")
    print("getrusage with their children (CORPUS_TOOLS_RUSAGE); 'decl.' = the size of the")
    print("outputs the stage's jobs declare, what it must write; wch/decl = bytes written")
    print("by its processes (wchar) per byte declared; MB/s = declared MB per job second):")
    print(
        f"{'stage':15s} {'jobs':>4s} {'sum s':>7s} {'max s':>6s} {'CPU s':>7s} "
        f"{'hwm MB':>6s} {'in MB':>7s} {'out MB':>7s} {'wchar':>7s} {'decl.':>7s} "
        f"{'wch/decl':>8s} {'MB/s':>5s}"
    )
    for fam, st in b["stages"].items():
        cpu = next(
            (st.get(k) for k in ("exact_cpu_s", "cpu_s", "proc_cpu_s") if st.get(k)),
            None,
        )
        written = st["wchar_mb"] if st["wchar_mb"] is not None else st["io_out_mb"]
        ratio = (
            f"{written / st['declared_mb']:.2f}"
            if written is not None and st["declared_mb"]
            else "NA"
        )
        print(
            f"{fam:15s} {st['jobs']:4d} {_fmt(st['sum_s']):>7s} {_fmt(st['max_s']):>6s} "
            f"{_fmt(cpu):>7s} {_fmt(st['max_hwm_mb']):>6s} {_fmt(st['io_in_mb']):>7s} "
            f"{_fmt(st['io_out_mb']):>7s} {_fmt(st['wchar_mb']):>7s} "
            f"{_fmt(st['declared_mb']):>7s} {ratio:>8s} "
            f"{_rate(st['declared_mb'], st['sum_s']):>5s}"
        )
    bare = fig.get("build_without_proxies")
    if bare is not None:
        print()
        print(
            f"build without MP4 proxies and viewer pages: {bare['wall_s']:.1f} s, "
            f"{_fmt(bare['cpu_s'])} s CPU, {bare['job_stats'].get('total')} jobs, load "
            f"mean {bare['load_mean']}; summed job s: "
            + ", ".join(f"{fam} {_fmt(st['sum_s'])}" for fam, st in bare["stages"].items())
        )
        print(
            "  CPU s per stage (the commands' own getrusage, children included): "
            + ", ".join(
                f"{fam} {_fmt(st.get('exact_cpu_s'))}" for fam, st in bare["stages"].items()
            )
        )
    print()
    fams = fig.get("take_families", list(TAKE_FAMILIES))
    print(
        f"{'take':10s} {'DV min':>6s} "
        + " ".join(f"{fam[:9] + ' s':>11s} {'hwm MB':>6s}" for fam in fams)
    )
    for t in fig["takes"]:
        print(
            f"{t['take']:10s} {t['dv_min']:6.2f} "
            + " ".join(
                f"{_fmt(t.get(fam + '_s')):>11s} {_fmt(t.get(fam + '_hwm_mb')):>6s}"
                for fam in fams
            )
        )
    growth = fig.get("growth")
    if growth and growth.get("rows"):
        print()
        print("growth: snakemake -n, nothing built, N full-size patterns (median)")
        for row in growth["rows"]:
            print(
                f"  {row['patterns']:3d} patterns {row['jobs']:>6} jobs "
                f"{row['dry_run_s']:7.2f} s ({row['dry_run_cpu_s']:.2f} s CPU) "
                f"{row['max_rss_mb']:7.0f} MB"
            )
    for key in ("incremental", "ten_cuts"):
        inc = fig.get(key)
        if not inc:
            continue
        print()
        print(f"{key}: {inc['change']}")
        print(f"  re-run rules: {inc['rules']}")
        print(f"  pattern/corpus-level re-runs: {inc['pattern_or_corpus_level']}")
        if inc["unexpected"]:
            print(f"  UNEXPECTED re-runs: {inc['unexpected']}")
            for rule in inc["unexpected"][:3]:
                print(f"    reason {rule}: {inc['reasons'].get(rule, '?')}")
        if inc["missing"]:
            print(f"  MISSING re-runs: {inc['missing']}")
    print()
    for name, t in fig["targets"].items():
        state = {True: "met", False: "MISSED", None: "not run"}[t["met"]]
        print(f"target {name:40s} {state:7s} {t['figure']}")


# -------------------------------------------------------------------------------- main


def _snakemake() -> str:
    local = Path(sys.executable).parent / "snakemake"
    return str(local) if local.exists() else shutil.which("snakemake") or "snakemake"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--workdir", type=Path, help="scratch directory (default: new, /tmp)"
    )
    parser.add_argument("--keep", action="store_true", help="keep the scratch directory")
    parser.add_argument(
        "--items",
        default="all",
        help="'all' (875 items, default), 'sample' (small session) or N items spread "
        "over the inventory",
    )
    parser.add_argument("--seed", type=int, default=2004)
    parser.add_argument("--raw", type=Path, help="reuse this generated raw session")
    parser.add_argument("--source", choices=("head", "worktree"), default="head")
    parser.add_argument("--cores", type=int, default=2)
    parser.add_argument(
        "--repeat", type=int, default=3, help="runs of each quick command (median kept)"
    )
    parser.add_argument(
        "--no-ten-cuts",
        dest="ten_cuts",
        action="store_false",
        help="skip the rebuild after ten changed cuts spread over every take",
    )
    parser.add_argument(
        "--no-growth",
        dest="growth",
        action="store_false",
        help="skip benchmarks/dag_growth.py (snakemake -n on 1, 4, 16 patterns)",
    )
    parser.add_argument(
        "--no-without-proxies",
        dest="without_proxies",
        action="store_false",
        help="skip the build without MP4 proxies and viewer pages (run before the "
        "full build, in its own copy of the workflow, to say what they add)",
    )
    parser.add_argument(
        "--json",
        type=Path,
        default=Path(tempfile.gettempdir()) / "full_session.json",
        help="where to write the figures (default: %(default)s)",
    )
    args = parser.parse_args(argv)

    work = args.workdir or Path(tempfile.mkdtemp(prefix="full_session.", dir="/tmp"))
    work = work.resolve()
    work.mkdir(parents=True, exist_ok=True)
    marker = work / ".full_session"
    if marker.exists():  # a previous run of this script: drop its build, keep raw/
        for name in ("wf", "wf-noproxy", "view", "logs", "floor-copy", "growth"):
            shutil.rmtree(work / name, ignore_errors=True)
    elif any(work.iterdir()):
        raise SystemExit(f"{work}: not empty and not a work directory of this script")
    marker.touch()
    if (work / "raw").exists() and not args.raw:
        raise SystemExit(f"{work / 'raw'} exists: pass --raw {work / 'raw'} to reuse it")
    logs = work / "logs"
    logs.mkdir()
    print(f"work directory: {work}", flush=True)
    try:
        figures = benchmark(args, work, logs)
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    print_report(figures)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(figures, indent=2) + "\n")
    print(f"\nfigures written to {args.json}")
    return 0


def _step(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)


def benchmark(args: argparse.Namespace, work: Path, logs: Path) -> dict[str, Any]:
    fig: dict[str, Any] = {
        "issue": 17,
        "host": {
            "cpus": os.cpu_count(),
            "mem_total_gb": round(psutil.virtual_memory().total / 1e9, 1),
            "python": platform.python_version(),
            "load_at_start": os.getloadavg(),
        },
        "options": {
            "items": args.items,
            "seed": args.seed,
            "cores": args.cores,
            "repeat": args.repeat,
        },
    }
    wf = work / "wf"
    fig["code"] = snapshot(wf, args.source)
    env = dict(os.environ)
    env["PYTHONPATH"] = str(wf) + os.pathsep + env.get("PYTHONPATH", "")
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    sm = _snakemake()
    fig["snakemake"] = subprocess.run(
        [sm, "--version"], capture_output=True, text=True, env=env
    ).stdout.strip()

    # the raw session
    if args.raw:
        raw = args.raw.resolve()
        fig["generate_s"] = None
        fig["options"]["raw"] = str(raw)
    else:
        raw = work / "raw"
        _step(f"generating the raw session (--items {args.items}) into {raw}")
        gen = generate(raw, args.items, args.seed, wf, env, logs)
        fig["generate_s"] = gen.wall_s
        fig["generate"] = asdict(gen)
        _step(f"generated in {gen.wall_s:.0f} s, peak RSS {gen.max_rss_mb:.0f} MB")
    view = work / "view"
    fig["view"] = make_view(raw, view)
    write_config(wf, view)
    pattern_dir = view / PATTERN

    raw_bytes = sum(p.stat().st_size for p in _files(pattern_dir))
    free = shutil.disk_usage(work).free
    need = int(2.5 * raw_bytes)
    _step(f"raw pattern dir {raw_bytes / 1e9:.2f} GB; {free / 1e9:.1f} GB free")
    if free < need:
        raise RuntimeError(
            f"{work}: {free / 1e9:.1f} GB free, need about {need / 1e9:.1f} GB "
            "(floor copy + build products)"
        )
    with open(pattern_dir / "cuts.tsv") as fh:
        n_items = sum(1 for _ in fh) - 1
    with open(pattern_dir / "takes.tsv") as fh:
        n_takes = sum(1 for _ in fh) - 1
    dv_frames = (
        sum(p.stat().st_size for p in (pattern_dir / "dv").iterdir()) // DV_FRAME_BYTES
    )
    fig["session"] = {
        "takes": n_takes,
        "items": n_items,
        "dv_min": round(dv_frames * FRAME_S / 60, 2),
        "raw_bytes": raw_bytes,
    }

    # the I/O floor, same bytes, same disk, same run
    _step("I/O floor: cp -r and sha256sum of the raw pattern directory")
    fig["floor"] = io_floor(pattern_dir, work, env, logs)
    _step(f"floor {fig['floor']['floor_s']} s")

    def snake(name: str, *extra: str, poller: Poller | None = None) -> RunResult:
        cmd = [sm, *extra]
        senv = {**env, "CORPUS_TOOLS_RUSAGE": str(logs / f"{name}.rusage.jsonl")}
        return run(cmd, cwd=wf, env=senv, log=logs / f"{name}.log", poller=poller)

    quick_cpu: dict[str, float] = {}

    def repeated(name: str, *extra: str) -> tuple[RunResult, float, list[float]]:
        """Run a quick command ``--repeat`` times: the last result, median and all times
        (the median CPU seconds, user + system of the tree, go to ``quick_cpu``)."""
        results = [snake(f"{name}.{i}", *extra) for i in range(args.repeat)]
        for result in results:
            _check(result, f"snakemake {' '.join(extra)}")
        quick_cpu[name] = sorted(r.cpu_s for r in results)[len(results) // 2]
        times = sorted(r.wall_s for r in results)
        return results[-1], times[len(times) // 2], [r.wall_s for r in results]

    # parse cost
    _step("parse cost: snakemake --version, --list-rules, -n")
    _, version_s, version_all = repeated("version", "--version")
    lst, list_s, list_all = repeated("list_rules", "--list-rules")
    dry, dry_s, dry_all = repeated("dry_run", "-n")
    planned = job_stats(Path(dry.log).read_text())
    fig["parse"] = {
        "version_s": version_s,
        "list_rules_s": list_s,
        "dry_run_s": dry_s,
        "all_s": {"version": version_all, "list_rules": list_all, "dry_run": dry_all},
        "dry_run_jobs": planned.get("total"),
        "rules": len(Path(lst.log).read_text().split()),
        "cpu_s": quick_cpu,  # median CPU s per quick command (filled as they run)
    }

    # the build without MP4 proxies and viewer pages, in its own copy (then removed)
    if args.without_proxies:
        fig["build_without_proxies"] = build_without_proxies(
            args, wf, work, view, env, logs, sm
        )

    # the full build
    _step(f"full build: snakemake -c{args.cores} ({planned.get('total')} jobs planned)")
    poller = Poller(time.monotonic())
    build = snake("build", f"-c{args.cores}", poller=poller)
    loads = [one for _, one, _, _ in poller.load] or [0.0]
    fig["load"] = {
        "min": min(loads),
        "mean": round(sum(loads) / len(loads), 2),
        "max": max(loads),
        "samples_t_1_5_15": poller.load,
    }
    if build.returncode != 0:
        fig["build_failure"] = {
            "returncode": build.returncode,
            "log_tail": _tail(build.log, 80),
        }
        _step(f"BUILD FAILED (exit {build.returncode}); log {build.log}")
        print(_tail(build.log, 80), flush=True)
    _step(f"build finished in {build.wall_s:.0f} s (exit {build.returncode})")
    build_text = Path(build.log).read_text()
    jobs = read_benchmarks(wf, log_text=build_text)
    procs = list(poller.procs.values())
    stats = job_stats(build_text)
    stages = stage_table(jobs, procs, read_rusage(logs / "build.rusage.jsonl"))
    biggest = max(procs, key=lambda p: p.hwm_mb, default=None)
    biggest_bench = max(
        (j for j in jobs if j["max_rss_mb"] is not None),
        key=lambda j: j["max_rss_mb"],
        default=None,
    )
    fig["build"] = {
        "wall_s": build.wall_s,
        "returncode": build.returncode,
        "jobs": stats.get("total"),
        "job_stats": stats,
        "benchmark_files": len(jobs),
        "cpu_s": build.cpu_s,
        "max_rss_mb": build.max_rss_mb,
        "max_job_rss_mb": biggest_bench["max_rss_mb"] if biggest_bench else None,
        "max_job_rss_job": biggest_bench["job"] if biggest_bench else None,
        "max_job_hwm_mb": round(biggest.hwm_mb, 1) if biggest else None,
        "max_job": f"{biggest.stage} {biggest.key}" if biggest else "NA",
        "io_in_mb": _sum([j["io_in_mb"] for j in jobs]),
        "io_out_mb": _sum([j["io_out_mb"] for j in jobs]),
        "declared_mb": _sum([j["declared_mb"] for j in jobs]),
        "rchar_mb": round(sum(p.rchar for p in procs) / 2**20, 1),
        "wchar_mb": round(sum(p.wchar for p in procs) / 2**20, 1),
        "fs_read_bytes": build.fs_read_bytes,
        "fs_write_bytes": build.fs_write_bytes,
        "max_concurrent_processes": poller.max_processes,
        "du": du_unique([wf / "results", wf / "corpus"]),
        "stages": stages,
        "jobs_detail": jobs,
        "processes": [asdict(p) for p in sorted(procs, key=lambda p: p.first_s)],
    }
    fig["ratio_build_floor"] = round(build.wall_s / fig["floor"]["floor_s"], 2)
    fig["ratio_build_floor_sha256sum"] = round(
        build.wall_s / fig["floor"]["floor_sha256sum_s"], 2
    )
    fig["takes"] = per_take(pattern_dir, jobs, procs)
    fig["take_families"] = take_families(jobs, [t["take"] for t in fig["takes"]])

    # dry run and no-op on the built session
    _step("snakemake -n and a no-op rebuild on the built session")
    _, fig["parse"]["dry_run_built_s"], fig["parse"]["all_s"]["dry_run_built"] = repeated(
        "dry_run_built", "-n"
    )
    noop, noop_s, noop_all = repeated("noop", f"-c{args.cores}")
    noop_text = Path(noop.log).read_text()
    fig["noop"] = {
        "wall_s": noop_s,
        "all_s": noop_all,
        "returncode": noop.returncode,
        "nothing_to_do": "Nothing to be done" in noop_text,
        "job_stats": job_stats(noop_text),
    }

    def rebuild(name: str, changes: list[dict[str, Any]]) -> dict[str, Any]:
        """Re-run the build after ``changes`` to the cut list (version bumped first)."""
        version = bump_version(wf)  # a released version never changes content
        _step(f"{name}: {len(changes)} cut(s) changed, version {version}")
        dry = snake(f"dry_run_{name}", "-n")
        since = time.time()
        inc = snake(name, f"-c{args.cores}")
        text = Path(inc.log).read_text()
        out = {
            "change": changes if len(changes) > 1 else changes[0],
            "version": version,
            "wall_s": inc.wall_s,
            "returncode": inc.returncode,
            "fraction": round(inc.wall_s / build.wall_s, 4),
            "dry_run_s": dry.wall_s,
            **classify_rerun(job_stats(text), sorted({c["take"] for c in changes})),
            "reasons": job_reasons(Path(dry.log).read_text()),
            "jobs_detail": read_benchmarks(wf, since=since, log_text=text),
        }
        if inc.returncode != 0:
            out["log_tail"] = _tail(inc.log, 80)
        _step(f"{name}: {inc.wall_s:.1f} s ({out['fraction']:.1%} of the build)")
        return out

    # one cut of one take moves by one frame; then ten cuts spread over every take
    one = change_one_cut(pattern_dir)
    fig["incremental"] = rebuild("incremental", [one])
    if args.ten_cuts:
        ten = change_spread_cuts(pattern_dir, TEN_CUTS, skip={one["item_id"]})
        fig["ten_cuts"] = rebuild("ten_cuts", ten)

    # growth of the parse and DAG cost with the number of patterns (nothing built)
    if args.growth:
        _step(f"growth: snakemake -n on {GROWTH_PATTERNS} full-size patterns")
        growth_json = logs / "growth.json"
        cmd = [sys.executable, str(REPO / "benchmarks" / "dag_growth.py")]
        cmd += [
            "--raw",
            str(view),
            "--snapshot",
            str(wf),
            "--workdir",
            str(work / "growth"),
        ]
        cmd += ["--patterns", ",".join(map(str, GROWTH_PATTERNS))]
        cmd += ["--repeat", str(args.repeat), "--json", str(growth_json)]
        result = run(cmd, cwd=work, env=env, log=logs / "growth.log")
        _check(result, "dag_growth.py")
        fig["growth"] = json.loads(growth_json.read_text())
    fig["targets"] = targets(fig)
    fig["host"]["load_at_end"] = os.getloadavg()
    if args.keep:
        fig["workdir"] = str(work)
    return fig


def build_without_proxies(
    args: argparse.Namespace,
    wf: Path,
    work: Path,
    view: Path,
    env: dict[str, str],
    logs: Path,
    sm: str,
) -> dict[str, Any]:
    """Build the same session with ``proxy.enabled`` and ``viewer.enabled`` false in a
    copy of the snapshot ``wf`` (its own results and release), and remove the copy."""
    bare = work / "wf-noproxy"
    shutil.copytree(wf, bare, symlinks=True)
    write_config(bare, view, proxies=False)
    benv = dict(env)
    benv["PYTHONPATH"] = str(bare) + os.pathsep + env.get("PYTHONPATH", "")
    benv["CORPUS_TOOLS_RUSAGE"] = str(logs / "build_noproxy.rusage.jsonl")
    _step(f"build without MP4 proxies and viewer pages: snakemake -c{args.cores}")
    poller = Poller(time.monotonic())
    result = run(
        [sm, f"-c{args.cores}"], cwd=bare, env=benv, log=logs / "build_noproxy.log",
        poller=poller,
    )  # fmt: skip
    _step(f"built without proxies in {result.wall_s:.0f} s (exit {result.returncode})")
    text = Path(result.log).read_text()
    jobs = read_benchmarks(bare, log_text=text)
    loads = [one for _, one, _, _ in poller.load] or [0.0]
    out = {
        "wall_s": result.wall_s,
        "returncode": result.returncode,
        "cpu_s": result.cpu_s,
        "job_stats": job_stats(text),
        "load_mean": round(sum(loads) / len(loads), 2),
        "stages": stage_table(
            jobs,
            list(poller.procs.values()),
            read_rusage(logs / "build_noproxy.rusage.jsonl"),
        ),
    }
    if result.returncode != 0:
        out["log_tail"] = _tail(result.log, 80)
    shutil.rmtree(bare, ignore_errors=True)
    return out


def _proxy_line(stages: dict[str, Any]) -> str:
    """What the MP4 proxy stage adds (a family named like ``proxy``/``mp4``), if any."""
    fams = [f for f in stages if "proxy" in f or "mp4" in f]
    if not fams:
        return "no MP4 proxy stage in this build"
    parts = []
    for fam in fams:
        st = stages[fam]
        cpu = st.get("exact_cpu_s") or st["cpu_s"]
        parts.append(f"{fam} {_fmt(st['sum_s'])} s job time, {_fmt(cpu)} s CPU")
    return "MP4 proxies: " + "; ".join(parts)


def targets(fig: dict[str, Any]) -> dict[str, Any]:
    """Every target of issue #17: met (True), missed (False) or not run (None)."""
    b, f = fig["build"], fig["floor"]
    ok = b["returncode"] == 0
    peak = max(v for v in (b["max_job_rss_mb"], b["max_job_hwm_mb"], 0.0) if v is not None)
    out: dict[str, Any] = {
        "build <= 2x honest floor": {
            "met": ok and fig["ratio_build_floor"] <= TARGET_FLOOR_RATIO,
            "figure": f"{fig['ratio_build_floor']:.2f}x ({b['wall_s']:.0f} s vs cp + "
            f"hashlib {f['floor_s']:.0f} s; {fig['ratio_build_floor_sha256sum']:.2f}x "
            f"cp + sha256sum {f['floor_sha256sum_s']:.0f} s); " + _proxy_line(b["stages"]),
        },
    }
    bare = fig.get("build_without_proxies")
    if bare is not None:
        ok_bare = bare["returncode"] == 0
        ratio_bare = bare["wall_s"] / f["floor_s"]
        with_without = b["wall_s"] / bare["wall_s"]
        out["build without proxies and viewer <= 2x honest floor"] = {
            "met": ok_bare and ratio_bare <= TARGET_FLOOR_RATIO,
            "figure": f"{ratio_bare:.2f}x ({bare['wall_s']:.0f} s vs {f['floor_s']:.0f} s; "
            f"load mean {bare['load_mean']})",
        }
        out["build with proxies and viewer <= 2x the build without (issue 16)"] = {
            "met": ok and ok_bare and with_without <= 2.0,
            "figure": f"{with_without:.2f}x "
            f"({b['wall_s']:.0f} s vs {bare['wall_s']:.0f} s)",
        }
    out |= {
        "no-op rebuild <= 2 s": {
            "met": fig["noop"]["nothing_to_do"] and fig["noop"]["wall_s"] <= TARGET_NOOP_S,
            "figure": f"{fig['noop']['wall_s']:.2f} s",
        },
        "snakemake -n, all built <= 2 s": {
            "met": fig["parse"]["dry_run_built_s"] <= TARGET_DRY_RUN_BUILT_S,
            "figure": f"{fig['parse']['dry_run_built_s']:.2f} s",
        },
    }
    growth = fig.get("growth")
    rows = {r["patterns"]: r for r in (growth or {}).get("rows", [])}
    top = rows.get(max(GROWTH_PATTERNS))
    out["growth: -n on 16 patterns <= 10 s, 400 MB"] = {
        "met": None
        if top is None
        else top["dry_run_s"] <= TARGET_GROWTH_S and top["max_rss_mb"] <= TARGET_GROWTH_MB,
        "figure": "not measured (--no-growth)"
        if top is None
        else ", ".join(
            f"{n}: {r['dry_run_s']:.1f} s ({r['dry_run_cpu_s']:.1f} s CPU) "
            f"{r['max_rss_mb']:.0f} MB"
            for n, r in rows.items()
        ),
    }
    for key, name, limit in (
        ("incremental", "one changed cut <= 10% of the build", TARGET_ONE_CUT_FRACTION),
        ("ten_cuts", "ten cuts over every take <= 25%", TARGET_TEN_CUTS_FRACTION),
    ):
        inc = fig.get(key)
        if inc is None:
            out[name] = {"met": None, "figure": "not run (--no-ten-cuts)"}
            continue
        clean = inc["returncode"] == 0 and not inc["unexpected"] and not inc["missing"]
        out[name] = {
            "met": clean and inc["fraction"] <= limit,
            "figure": f"{inc['fraction']:.1%} ({inc['wall_s']:.0f} s, {inc['jobs']} jobs; "
            f"unexpected {len(inc['unexpected'])}, missing {len(inc['missing'])})",
        }
    out["peak RSS of any job <= 1 GB"] = {
        "met": ok and peak <= TARGET_PEAK_RSS_MB,
        "figure": f"{peak:.0f} MB ({b['max_job']})",
    }
    return out


if __name__ == "__main__":
    sys.exit(main())
