"""How the cost before any job runs grows with the corpus: ``snakemake -n`` on N patterns.

Builds one scratch workflow per N (default 1, 4 and 16) whose config lists the same raw
full-size pattern session N times, under speaker ids ``G01``..``GNN`` (each speaker one
pattern, 875 items, 6 takes: the DAG of N full-size patterns; nothing is built), and
times in each:

* ``snakemake --list-rules``: Snakefile parse (config, tables, rule definitions);
* ``snakemake -n``: parse and DAG (every job's inputs and outputs, existence and mtime
  checks, the job list);

with the peak RSS of the Snakemake process (``wait4``'s ``ru_maxrss``). Each command runs
``--repeat`` times (median kept). It prints the curve, the cost per added pattern (slope
between the smallest and largest N) and the issue's target (16 patterns: at most 10 s
and 400 MB). ``--profile N`` also runs ``snakemake -n`` on N patterns under cProfile and
prints the functions with most cumulative and own time (where parse and DAG time goes).

The workflow and library come from git ``HEAD`` (``--source worktree``: the working
tree), or from ``--snapshot DIR``, an existing snapshot (``full_session.py`` passes its
own). The raw session is ``--raw DIR`` (the directory holding ``full/``, as made by
``corpus-tools sample DIR --items all --patterns full``), or ``--fake DIR``: only the
tables and the raw files' existence matter to the DAG, so this writes a ``full/`` with
the full-size tables (the inventory's 875 items in 6 takes, 3 s apart) and empty media
files, in a second instead of generating 11 GB.

Usage::

    python benchmarks/dag_growth.py --raw /work/fullsize/raw
    python benchmarks/dag_growth.py --raw /work/fullsize/raw --patterns 1,16 --profile 16
    python benchmarks/dag_growth.py --fake /tmp/fake-raw
"""

from __future__ import annotations

import argparse
import json
import os
import pstats
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml
from full_session import RunResult, _check, _snakemake, job_stats, run, snapshot

PATTERN = "full"
TARGET_PATTERNS = 16
TARGET_S = 10.0
TARGET_MB = 400.0


def make_workflow(base: Path, dest: Path, raw: Path, n: int) -> None:
    """A copy of the snapshot ``base`` whose config lists ``raw`` under ``n`` speakers."""
    shutil.copytree(
        base,
        dest,
        symlinks=True,
        ignore=shutil.ignore_patterns(
            "__pycache__", ".snakemake", "results", "logs", "corpus", "manifests"
        ),
    )
    cfg_path = dest / "config" / "config.yaml"
    cfg = yaml.safe_load(cfg_path.read_text())
    cfg["corpus"]["name"] = "atr-av-growth"
    speakers = [f"G{i + 1:02d}" for i in range(n)]
    cfg["speakers"] = speakers
    cfg_path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    for sid in speakers:
        spk = {
            "id": sid,
            "raw": str(raw),
            "patterns": [PATTERN],
            "layout": "config/layouts/atr137.tsv",
            "coverage": "warn",
            "acoustic_delay_s": 0.0,
        }
        (dest / "config" / "speakers" / f"{sid}.yaml").write_text(
            yaml.safe_dump(spk, sort_keys=False)
        )


def make_fake_raw(dest: Path, inventory: Path, n_takes: int = 6) -> Path:
    """A raw session for the DAG only: full-size ``takes.tsv``/``cuts.tsv``, empty media.

    Every inventory item is cut once, the items split into ``n_takes`` takes in
    inventory order, 2 s long and 3 s apart (``HH:MM:SS;10``: valid drop-frame
    timecodes, take ``k`` in hour ``k``); the DV, C3D and DAT files exist but are empty
    (no job runs).
    """
    import csv

    with open(inventory, newline="", encoding="utf-8") as fh:
        items = [row["item_id"] for row in csv.DictReader(fh, delimiter="\t")]
    pdir = dest / PATTERN
    for sub in ("dv", "mocap", "dat"):
        (pdir / sub).mkdir(parents=True, exist_ok=True)
    per_take = -(-len(items) // n_takes)
    takes = [f"{PATTERN}_t{k + 1}" for k in range(n_takes)]
    lines = ["take\tdv\tc3d\tdat"]
    for take in takes:
        lines.append(f"{take}\tdv/{take}.dv\tmocap/{take}.c3d\tdat/{PATTERN}_tape1.wav")
        (pdir / "dv" / f"{take}.dv").touch()
        (pdir / "mocap" / f"{take}.c3d").touch()
    (pdir / "dat" / f"{PATTERN}_tape1.wav").touch()
    (pdir / "takes.tsv").write_text("\n".join(lines) + "\n")
    cuts = ["item_id\ttake\ttc_in\ttc_out"]
    for i, item in enumerate(items):
        k, sec = divmod(i, per_take)
        m, s = divmod(sec * 3, 60)
        cuts.append(
            f"{item}\t{takes[k]}\t{k + 1:02d}:{m:02d}:{s:02d};10"
            f"\t{k + 1:02d}:{m:02d}:{s + 2:02d};10"
        )
    (pdir / "cuts.tsv").write_text("\n".join(cuts) + "\n")
    return dest


def measure(wf: Path, env: dict[str, str], logs: Path, repeat: int) -> dict[str, Any]:
    sm = _snakemake()

    def timed(name: str, *args: str) -> tuple[float, float, float, RunResult, list[float]]:
        results = [
            run([sm, *args], cwd=wf, env=env, log=logs / f"{name}.{i}.log")
            for i in range(repeat)
        ]
        for r in results:
            _check(r, f"snakemake {' '.join(args)} in {wf}")
        walls = [r.wall_s for r in results]
        rss = statistics.median(r.max_rss_mb for r in results)
        cpu = statistics.median(r.cpu_s for r in results)
        return statistics.median(walls), cpu, rss, results[-1], walls

    list_s, list_cpu, list_mb, _, list_all = timed("list_rules", "--list-rules")
    dry_s, dry_cpu, dry_mb, dry, dry_all = timed("dry_run", "-n")
    stats = job_stats(Path(dry.log).read_text())
    return {
        "list_rules_s": round(list_s, 3),
        "list_rules_cpu_s": list_cpu,
        "list_rules_rss_mb": list_mb,
        "dry_run_s": round(dry_s, 3),
        "dry_run_cpu_s": dry_cpu,
        "max_rss_mb": dry_mb,
        "jobs": stats.get("total"),
        "all_s": {"list_rules": list_all, "dry_run": dry_all},
    }


def profile(wf: Path, env: dict[str, str], logs: Path, top: int) -> dict[str, Any]:
    """``snakemake -n`` under cProfile: the functions with most cumulative and own time."""
    out = logs / "dry_run.prof"
    cmd = [sys.executable, "-m", "cProfile", "-o", str(out), _snakemake(), "-n"]
    result = run(cmd, cwd=wf, env=env, log=logs / "profile.log")
    _check(result, "cProfile snakemake -n")
    stats = pstats.Stats(str(out))
    rows: dict[str, list] = {}
    for key in ("cumulative", "tottime"):
        listed = sorted(
            stats.stats.items(), key=lambda kv: kv[1][3 if key == "cumulative" else 2]
        )
        rows[key] = [
            {
                "function": f"{Path(fn[0]).name}:{fn[1]}({fn[2]})",
                "calls": v[1],
                "tottime_s": round(v[2], 3),
                "cumtime_s": round(v[3], 3),
            }
            for fn, v in listed[::-1][:top]
        ]
    return {"wall_s": result.wall_s, "prof": str(out), **rows}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--raw", type=Path, help="raw session (holds full/)")
    source.add_argument(
        "--fake", type=Path, help="write a fake raw session (tables, empty media) here"
    )
    parser.add_argument("--patterns", default="1,4,16", help="comma list of N")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--source", choices=("head", "worktree"), default="head")
    parser.add_argument("--snapshot", type=Path, help="use this workflow snapshot")
    parser.add_argument("--workdir", type=Path, help="scratch directory (default: /tmp)")
    parser.add_argument("--profile", type=int, help="also profile snakemake -n on N")
    parser.add_argument("--top", type=int, default=25, help="profile rows to print")
    parser.add_argument(
        "--json", type=Path, default=Path(tempfile.gettempdir()) / "dag_growth.json"
    )
    args = parser.parse_args(argv)

    if args.fake:
        base_dir = args.snapshot or Path(__file__).resolve().parent.parent
        raw = make_fake_raw(args.fake.resolve(), base_dir / "config" / "inventory.tsv")
    else:
        raw = args.raw.resolve()
    if not (raw / PATTERN / "cuts.tsv").is_file():
        raise SystemExit(f"{raw}: no {PATTERN}/cuts.tsv (pass the session directory)")
    work = (
        args.workdir or Path(tempfile.mkdtemp(prefix="dag_growth.", dir="/tmp"))
    ).resolve()
    work.mkdir(parents=True, exist_ok=True)
    if args.snapshot:
        base = args.snapshot.resolve()
        code = {"snapshot": str(base)}
    else:
        base = work / "base"
        shutil.rmtree(base, ignore_errors=True)
        code = snapshot(base, args.source)
    env = dict(os.environ)
    env["PYTHONPATH"] = str(base) + os.pathsep + env.get("PYTHONPATH", "")
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    ns = sorted(
        {int(n) for n in args.patterns.split(",")}
        | ({args.profile} if args.profile else set())
    )
    fig: dict[str, Any] = {
        "code": code,
        "raw": str(raw),
        "load_at_start": os.getloadavg(),
        "repeat": args.repeat,
        "rows": [],
    }
    print(f"work directory {work}; load average {os.getloadavg()[0]:.2f} (2 shared cores)")
    for n in ns:
        wf = work / f"n{n:02d}"
        shutil.rmtree(wf, ignore_errors=True)
        make_workflow(base, wf, raw, n)
        logs = work / f"logs-n{n:02d}"
        shutil.rmtree(logs, ignore_errors=True)
        logs.mkdir()
        if n in {int(x) for x in args.patterns.split(",")}:
            t0 = time.monotonic()
            row = {"patterns": n, **measure(wf, env, logs, args.repeat)}
            fig["rows"].append(row)
            print(
                f"{n:3d} patterns: {row['jobs']} jobs, "
                f"--list-rules {row['list_rules_s']:.2f} s "
                f"({row['list_rules_rss_mb']:.0f} MB), -n {row['dry_run_s']:.2f} s "
                f"{row['dry_run_cpu_s']:.2f} s CPU "
                f"({row['max_rss_mb']:.0f} MB)  [{time.monotonic() - t0:.0f} s]",
                flush=True,
            )
        if n == args.profile:
            fig["profile"] = {"patterns": n, **profile(wf, env, logs, args.top)}
    fig["load_at_end"] = os.getloadavg()
    rows = fig["rows"]
    if len(rows) >= 2:
        lo, hi = rows[0], rows[-1]
        fig["per_pattern_s"] = round(
            (hi["dry_run_s"] - lo["dry_run_s"]) / (hi["patterns"] - lo["patterns"]), 3
        )
        fig["per_pattern_mb"] = round(
            (hi["max_rss_mb"] - lo["max_rss_mb"]) / (hi["patterns"] - lo["patterns"]), 1
        )
    print()
    print("wall s and CPU s (user + system, less sensitive to other users' load):")
    print(
        f"{'patterns':>8s} {'jobs':>6s} {'parse s':>8s} {'CPU s':>6s} {'-n s':>7s} "
        f"{'CPU s':>6s} {'-n MB':>7s}"
    )
    for r in rows:
        print(
            f"{r['patterns']:8d} {r['jobs']:>6} {r['list_rules_s']:8.2f} "
            f"{r['list_rules_cpu_s']:6.2f} {r['dry_run_s']:7.2f} {r['dry_run_cpu_s']:6.2f} "
            f"{r['max_rss_mb']:7.0f}"
        )
    if "per_pattern_s" in fig:
        print(
            f"per added pattern: {fig['per_pattern_s']:.2f} s, "
            f"{fig['per_pattern_mb']:.0f} MB"
        )
    top = next((r for r in rows if r["patterns"] == TARGET_PATTERNS), None)
    if top is not None:
        met = top["dry_run_s"] <= TARGET_S and top["max_rss_mb"] <= TARGET_MB
        print(
            f"target -n on {TARGET_PATTERNS} patterns <= {TARGET_S:.0f} s and "
            f"{TARGET_MB:.0f} MB: {'met' if met else 'MISSED'} "
            f"({top['dry_run_s']:.1f} s, {top['max_rss_mb']:.0f} MB)"
        )
    if "profile" in fig:
        p = fig["profile"]
        for key in ("cumulative", "tottime"):
            print(
                f"\nprofile of -n on {p['patterns']} patterns ({p['wall_s']:.1f} s under "
                f"cProfile), top by {key}:"
            )
            for r in p[key]:
                print(
                    f"  {r['cumtime_s']:8.2f} {r['tottime_s']:8.2f} {r['calls']:>9} "
                    f"{r['function']}"
                )
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(fig, indent=2) + "\n")
    print(f"\nfigures written to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
