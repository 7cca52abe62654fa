"""Full-scale benchmark of the whole workflow on one generated pattern session (issue #8).

Generates a raw session of the ``full`` pattern (by default the whole inventory: 875
items, realistic item and pause lengths, about 50 minutes of DV in takes of 7.5-9
minutes), builds it with ``snakemake -c2`` in a scratch copy of the workflow, and prints:

* the build: wall time, number of jobs, time per stage (sum and max of the per-job
  Snakemake benchmark TSVs, by rule family), peak RSS of the largest job, bytes read and
  written (per-job ``io_in``/``io_out``, the whole tree's block I/O from ``wait4``, and
  ``du`` of ``results/`` + ``corpus/`` with hard links counted once);
* the I/O floor measured in the same run on the same disk: ``cp -r`` of the raw pattern
  directory and ``sha256sum`` of its files, and the ratio of the build to that floor;
* the parse cost: ``snakemake --list-rules`` (parse only) and ``snakemake -n`` (parse and
  DAG) on the full-size session;
* a no-op rebuild (nothing changed; "Nothing to be done" is checked; these quick
  commands run ``--repeat`` times, 3 by default, and the median is kept) and an incremental
  rebuild after one cut's ``tc_out`` of one take moves by one frame (which jobs re-ran,
  why, and the time as a fraction of the full build); the corpus patch version is bumped
  with it, since the release refuses new content under an already released version;
* per take: its length and the peak RSS of its segment, normalize and facemap jobs (does
  memory grow with take length?).

The figures also go to a JSON file. Nothing is timed against a threshold here: the
targets of the issue are reported as met or missed.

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
#: targets of issue #8 (figures to report, not test thresholds)
TARGET_FLOOR_RATIO = 2.0
TARGET_NOOP_S = 5.0
TARGET_INCREMENTAL_FRACTION = 0.10
TARGET_PEAK_RSS_MB = 1536.0
#: per-take job families (rule name = <family>_<speaker>_<pattern>_<take>)
TAKE_FAMILIES = ("segment", "normalize", "facemap", "proxy", "qc_take")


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


def write_config(wf: Path, raw: Path) -> None:
    """Point the scratch workflow at the benchmark speaker only."""
    cfg_path = wf / "config" / "config.yaml"
    cfg = yaml.safe_load(cfg_path.read_text())
    cfg["corpus"]["name"] = CORPUS_NAME
    cfg["speakers"] = [SPEAKER]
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
    """Time ``cp -r`` of ``src`` to the scratch disk and ``sha256sum`` of its files."""
    files = _files(src)
    nbytes = sum(p.stat().st_size for p in files)
    copy_dst = scratch / "floor-copy"
    cp = run(
        ["cp", "-r", str(src), str(copy_dst)], cwd=scratch, env=env, log=logs / "cp.log"
    )
    _check(cp, "cp -r")
    shutil.rmtree(copy_dst)
    sha = run(
        ["sha256sum", *map(str, files)], cwd=scratch, env=env, log=logs / "sha256sum.log"
    )
    _check(sha, "sha256sum")
    return {
        "bytes": nbytes,
        "files": len(files),
        "cp_s": cp.wall_s,
        "cp_MB_s": round(nbytes / 1e6 / cp.wall_s, 1),
        "sha256sum_s": sha.wall_s,
        "sha256sum_MB_s": round(nbytes / 1e6 / sha.wall_s, 1),
        "floor_s": round(cp.wall_s + sha.wall_s, 2),
    }


# ----------------------------------------------------------------------------- parsing


def _family(rel: Path) -> str:
    """Rule family of a benchmark TSV path relative to results/benchmarks."""
    parts = rel.parts
    if parts[0] in ("release", "sample"):
        return parts[0]
    if len(parts) == 3:  # <speaker>/<pattern>/<rule>.tsv
        return rel.stem
    return parts[2]  # <speaker>/<pattern>/<family>/<take>.tsv


def _num(value: str | None) -> float | None:
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None


def read_benchmarks(wf: Path, since: float | None = None) -> list[dict[str, Any]]:
    """One record per Snakemake benchmark TSV (newer than ``since``, a wall-clock time)."""
    root = wf / "results" / "benchmarks"
    jobs = []
    for path in sorted(root.rglob("*.tsv")):
        if since is not None and path.stat().st_mtime < since:
            continue
        with open(path, newline="") as fh:
            row = next(csv.DictReader(fh, delimiter="\t"))
        rel = path.relative_to(root)
        jobs.append(
            {
                "job": str(rel.with_suffix("")),
                "family": _family(rel),
                "s": _num(row.get("s")),
                "max_rss_mb": _num(row.get("max_rss")),
                "io_in_mb": _num(row.get("io_in")),
                "io_out_mb": _num(row.get("io_out")),
                "cpu_time_s": _num(row.get("cpu_time")),
            }
        )
    return jobs


def _max(values: list[float | None]) -> float | None:
    vals = [v for v in values if v is not None]
    return round(max(vals), 1) if vals else None


def _sum(values: list[float | None]) -> float | None:
    vals = [v for v in values if v is not None]
    return round(sum(vals), 1) if vals else None


def stage_table(jobs: list[dict[str, Any]], procs: list[ProcRecord]) -> dict[str, Any]:
    """Per rule family: jobs, sum/max time, peak RSS (benchmark and VmHWM), I/O."""
    table: dict[str, Any] = {}
    for fam in sorted({j["family"] for j in jobs}, key=_stage_order):
        rows = [j for j in jobs if j["family"] == fam]
        seen = [p for p in procs if _proc_family(p) == fam]
        table[fam] = {
            "jobs": len(rows),
            "sum_s": _sum([r["s"] for r in rows]),
            "max_s": _max([r["s"] for r in rows]),
            "max_rss_mb": _max([r["max_rss_mb"] for r in rows]),
            "max_hwm_mb": _max([p.hwm_mb for p in seen]),
            "io_in_mb": _sum([r["io_in_mb"] for r in rows]),
            "io_out_mb": _sum([r["io_out_mb"] for r in rows]),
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
    """The rule family of a polled process (``facemap --figure`` alone: the figure rule)."""
    if rec.stage == "facemap" and rec.key.endswith(".png"):
        return "facemap_figure"
    return rec.stage.replace("-", "_")  # qc-take: the qc_take rules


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


def change_one_cut(pattern_dir: Path) -> dict[str, Any]:
    """Move one cut's ``tc_out`` one frame earlier: the middle item of the middle take."""
    takes_path, cuts_path = pattern_dir / "takes.tsv", pattern_dir / "cuts.tsv"
    with open(takes_path, newline="") as fh:
        takes = [r["take"] for r in csv.DictReader(fh, delimiter="\t")]
    with open(cuts_path, newline="") as fh:
        reader = csv.DictReader(fh, delimiter="\t")
        fields, cuts = reader.fieldnames, list(reader)
    take = takes[len(takes) // 2]
    in_take = [i for i, c in enumerate(cuts) if c["take"] == take]
    row = cuts[in_take[len(in_take) // 2]]
    old = row["tc_out"]
    new_frame = parse_timecode(old) - 1
    if new_frame <= parse_timecode(row["tc_in"]):
        raise RuntimeError(f"cut {row['item_id']} is one frame long; cannot shorten it")
    row["tc_out"] = format_timecode(new_frame)
    tmp = cuts_path.with_suffix(".tsv.tmp")
    with open(tmp, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fields, delimiter="\t", lineterminator="\n")
        writer.writeheader()
        writer.writerows(cuts)
    os.replace(tmp, cuts_path)  # a new file: never writes through a hard link
    return {
        "take": take,
        "item_id": row["item_id"],
        "tc_out_old": old,
        "tc_out_new": row["tc_out"],
    }


def bump_version(wf: Path) -> str:
    """Bump the corpus patch version: changed content is refused under a released one."""
    cfg_path = wf / "config" / "config.yaml"
    cfg = yaml.safe_load(cfg_path.read_text())
    major, minor, patch = str(cfg["corpus"]["version"]).split(".")
    cfg["corpus"]["version"] = f"{major}.{minor}.{int(patch) + 1}"
    cfg_path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return cfg["corpus"]["version"]


def classify_rerun(stats: dict[str, int], take: str) -> dict[str, Any]:
    """Split the re-run rules into that take's jobs, pattern/corpus-level ones and others.

    The pattern's ``plan`` reads the changed cut list and ``qc`` summarises the pattern;
    ``release`` and ``all`` are the corpus. Any other take's job is unexpected.
    """
    rules = {r: c for r, c in stats.items() if r != "total"}
    expected = {f"{fam}_{SPEAKER}_{PATTERN}_{take}" for fam in TAKE_FAMILIES}
    level = {"plan", "qc", "release", "all"}
    return {
        "rules": rules,
        "jobs": stats.get("total", 0),
        "pattern_or_corpus_level": sorted(r for r in rules if r in level),
        "unexpected": sorted(r for r in rules if r not in expected | level),
        "missing": sorted(expected - set(rules)),
    }


# ---------------------------------------------------------------------------- per take


def per_take(raw_pattern: Path, jobs: list[dict[str, Any]], procs: list[ProcRecord]):
    """Per take: DV length and the peak RSS of its per-take jobs."""
    with open(raw_pattern / "takes.tsv", newline="") as fh:
        takes = list(csv.DictReader(fh, delimiter="\t"))
    out = []
    for row in takes:
        take = row["take"]
        n_frames = (raw_pattern / row["dv"]).stat().st_size // DV_FRAME_BYTES
        entry: dict[str, Any] = {"take": take, "dv_min": round(n_frames * FRAME_S / 60, 2)}
        for fam in ("probe", "sync", *TAKE_FAMILIES):
            job = next((j for j in jobs if j["job"].endswith(f"{fam}/{take}")), None)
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
        f"load average during the build: min {fig['load']['min']:.2f} "
        f"mean {fig['load']['mean']:.2f} max {fig['load']['max']:.2f} "
        f"(2 cores, shared)"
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
        ("bytes read by jobs (rchar, incl. cache)", f"{_fmt(b['rchar_mb'])} MB"),
        ("bytes written by jobs (wchar)", f"{_fmt(b['wchar_mb'])} MB"),
        (
            "block I/O of the tree in / out",
            f"{b['fs_read_bytes'] / 2**20:,.0f} / {b['fs_write_bytes'] / 2**20:,.0f} MB",
        ),
        ("products: results+corpus (du, links once)", f"{b['du']['bytes'] / 1e9:.2f} GB"),
        ("I/O floor: cp -r raw", f"{f['cp_s']:.1f} s ({f['cp_MB_s']:.0f} MB/s)"),
        (
            "I/O floor: sha256sum raw",
            f"{f['sha256sum_s']:.1f} s ({f['sha256sum_MB_s']:.0f} MB/s)",
        ),
        ("I/O floor (cp + sha256sum)", f"{f['floor_s']:.1f} s"),
        ("build / floor", f"{fig['ratio_build_floor']:.2f}x"),
        ("snakemake --version (startup)", f"{fig['parse']['version_s']:.2f} s"),
        ("snakemake --list-rules (parse)", f"{fig['parse']['list_rules_s']:.2f} s"),
        ("snakemake -n, nothing built (parse + DAG)", f"{fig['parse']['dry_run_s']:.2f} s"),
        ("snakemake -n, all built", f"{fig['parse']['dry_run_built_s']:.2f} s"),
        (
            "no-op rebuild",
            f"{fig['noop']['wall_s']:.2f} s "
            f"({'nothing to be done' if fig['noop']['nothing_to_do'] else 'RAN JOBS'})",
        ),
        (
            "incremental rebuild (one cut)",
            f"{fig['incremental']['wall_s']:.1f} s "
            f"({fig['incremental']['fraction']:.1%} of full)",
        ),
        ("  jobs re-run", str(fig["incremental"]["jobs"])),
    ]
    for name, value in rows:
        print(f"{name:44s} {value:>14s}")
    print()
    print(
        f"{'stage':15s} {'jobs':>5s} {'sum s':>8s} {'max s':>8s} {'span s':>8s} "
        f"{'rss MB':>7s} {'hwm MB':>7s} {'in MB':>8s} {'out MB':>8s}"
    )
    for fam, s in b["stages"].items():
        print(
            f"{fam:15s} {s['jobs']:5d} {_fmt(s['sum_s']):>8s} {_fmt(s['max_s']):>8s} "
            f"{_fmt(s['span_s']):>8s} {_fmt(s['max_rss_mb']):>7s} "
            f"{_fmt(s['max_hwm_mb']):>7s} {_fmt(s['io_in_mb']):>8s} "
            f"{_fmt(s['io_out_mb']):>8s}"
        )
    print()
    print(
        f"{'take':10s} {'DV min':>6s} "
        + " ".join(f"{fam + ' s':>11s} {'hwm MB':>6s}" for fam in TAKE_FAMILIES)
    )
    for t in fig["takes"]:
        print(
            f"{t['take']:10s} {t['dv_min']:6.2f} "
            + " ".join(
                f"{_fmt(t[fam + '_s']):>11s} {_fmt(t[fam + '_hwm_mb']):>6s}"
                for fam in TAKE_FAMILIES
            )
        )
    inc = fig["incremental"]
    print()
    print(f"incremental change: {inc['change']}")
    print(f"re-run rules: {inc['rules']}")
    print(f"pattern/corpus-level re-runs: {inc['pattern_or_corpus_level']}")
    if inc["unexpected"]:
        print(f"UNEXPECTED re-runs: {inc['unexpected']}")
        for rule in inc["unexpected"][:3]:
            print(f"  reason {rule}: {inc['reasons'].get(rule, '?')}")
    print()
    for name, t in fig["targets"].items():
        print(f"target {name:28s} {'met' if t['met'] else 'MISSED':6s} {t['figure']}")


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
        for name in ("wf", "view", "logs", "floor-copy"):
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
        "issue": 8,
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
        return run(cmd, cwd=wf, env=env, log=logs / f"{name}.log", poller=poller)

    def repeated(name: str, *extra: str) -> tuple[RunResult, float, list[float]]:
        """Run a quick command ``--repeat`` times: the last result, median and all times."""
        results = [snake(f"{name}.{i}", *extra) for i in range(args.repeat)]
        for result in results:
            _check(result, f"snakemake {' '.join(extra)}")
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
    }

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
    jobs = read_benchmarks(wf)
    procs = list(poller.procs.values())
    stats = job_stats(Path(build.log).read_text())
    stages = stage_table(jobs, procs)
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
    fig["takes"] = per_take(pattern_dir, jobs, procs)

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

    # incremental: one cut of one take moves by one frame
    change = change_one_cut(pattern_dir)
    change["version"] = bump_version(wf)  # a released version never changes content
    _step(f"incremental: {change}")
    dry_inc = snake("dry_run_incremental", "-n")
    inc_text = Path(dry_inc.log).read_text()
    since = time.time()
    inc = snake("incremental", f"-c{args.cores}")
    inc_stats = job_stats(Path(inc.log).read_text())
    fig["incremental"] = {
        "change": change,
        "wall_s": inc.wall_s,
        "returncode": inc.returncode,
        "fraction": round(inc.wall_s / build.wall_s, 4),
        "dry_run_s": dry_inc.wall_s,
        **classify_rerun(inc_stats, change["take"]),
        "reasons": job_reasons(inc_text),
        "jobs_detail": read_benchmarks(wf, since=since),
    }
    if inc.returncode != 0:
        fig["incremental"]["log_tail"] = _tail(inc.log, 80)
    fig["targets"] = targets(fig)
    fig["host"]["load_at_end"] = os.getloadavg()
    if args.keep:
        fig["workdir"] = str(work)
    return fig


def targets(fig: dict[str, Any]) -> dict[str, Any]:
    b, inc = fig["build"], fig["incremental"]
    peak = max(v for v in (b["max_job_rss_mb"], b["max_job_hwm_mb"], 0.0) if v is not None)
    return {
        "build <= 2x I/O floor": {
            "met": b["returncode"] == 0 and fig["ratio_build_floor"] <= TARGET_FLOOR_RATIO,
            "figure": f"{fig['ratio_build_floor']:.2f}x ({b['wall_s']:.0f} s vs "
            f"{fig['floor']['floor_s']:.0f} s)",
        },
        "no-op rebuild < 5 s": {
            "met": fig["noop"]["nothing_to_do"] and fig["noop"]["wall_s"] < TARGET_NOOP_S,
            "figure": f"{fig['noop']['wall_s']:.2f} s",
        },
        "incremental: that take only": {
            "met": inc["returncode"] == 0 and not inc["unexpected"] and not inc["missing"],
            "figure": f"{inc['jobs']} jobs; unexpected {len(inc['unexpected'])}, "
            f"missing {inc['missing']}",
        },
        "incremental < 10% of full": {
            "met": inc["fraction"] < TARGET_INCREMENTAL_FRACTION,
            "figure": f"{inc['fraction']:.1%} ({inc['wall_s']:.0f} s)",
        },
        "peak RSS of any job < 1.5 GB": {
            "met": b["returncode"] == 0 and peak < TARGET_PEAK_RSS_MB,
            "figure": f"{peak:.0f} MB ({b['max_job']})",
        },
    }


if __name__ == "__main__":
    sys.exit(main())
