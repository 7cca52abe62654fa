"""Cut proposals on a raw session: speed, memory and accuracy, beside a plain energy VAD.

For every take of every pattern of a generated raw session (one with ``script.tsv`` and
the generator's truth under ``truth/``), runs ``corpus-tools propose-cuts`` as the
workflow does (one process per take, its take probe made first and the truth sync
given, so the sync stage is not measured) and measures the child process: wall and CPU
time per minute of take and peak RSS (``wait4``). Its table is scored against
``truth/<pattern>/readings.tsv`` and ``noises.tsv``:

* an item is **matched** when its row's speech is the item's valid reading (onset and
  offset within 0.1 s of the truth); a skipped item when its row is flagged ``skipped``;
* **skips / retakes flagged**: of the items the truth has skipped / read more than once;
* **noise proposed**: cut rows whose speech overlaps no reading of the truth;
* **boundary error**: ``|onset - truth|`` and ``|offset - truth|`` of matched rows (ms);
* **missed, flagged**: of the items not matched, those whose row a reviewer is sent to
  (flagged ``low_confidence`` or ``skipped``); **flagged rows**: all rows flagged
  ``low_confidence`` (what review costs).

Beside it, in the same run, the cut list a user would script by hand: an energy VAD
(10 ms RMS of the DAT through the same sync, a threshold above the take's
10th-percentile level, gaps under 0.3 s bridged, runs under 0.1 s dropped), its runs
given to the take's script rows in order, the same pre-/post-roll. It is run with each
threshold of :data:`VAD_DB` and the one that matches most items over the run is
reported (a user tuning it by hand on this very session). Scored the same way.

Usage::

    python benchmarks/propose_cuts.py RAW                 # every pattern with a script
    python benchmarks/propose_cuts.py RAW --patterns full --takes full_t1 full_t2
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from corpus_tools.io.wav import iter_blocks, probe_wav
from corpus_tools.propose.table import read_proposed
from corpus_tools.session.cutlist import read_takes
from corpus_tools.session.probe import probe_take

REPO = Path(__file__).resolve().parents[1]
PRE_ROLL_S, POST_ROLL_S = 0.15, 0.2
VAD_DB = (10.0, 15.0, 20.0, 25.0)
"""Thresholds the VAD is run with (dB above the 10th percentile); the best is reported."""
TOL_S = 0.1


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh, delimiter="\t"))


def energy_vad(
    dat: Path, sync: dict, duration_s: float, threshold_db: float
) -> list[tuple[float, float]]:
    """Speech runs (video clock, s) of a plain energy threshold (see the module)."""
    ratio = 1.0 + sync["drift_ppm"] * 1e-6
    rate = 48000
    hop = 480
    n = probe_wav(dat).n_samples
    a = max(0, int(sync["offset_s"] * rate))
    b = min(n, int((sync["offset_s"] + ratio * duration_s) * rate))
    levels = []
    rest = np.zeros(0)
    for block in iter_blocks(dat, 1 << 20, a, b, dtype="int16"):
        x = np.concatenate([rest, block[:, 0] / 32768.0])
        k = x.size // hop
        levels.append(
            10 * np.log10(np.mean(x[: k * hop].reshape(k, hop) ** 2, axis=1) + 1e-14)
        )
        rest = x[k * hop :]
    level = np.concatenate(levels)
    t = ((a + (np.arange(level.size) + 0.5) * hop) / rate - sync["offset_s"]) / ratio
    on = level > np.percentile(level, 10) + threshold_db
    runs = []
    edges = np.diff(np.concatenate([[0], on.astype(int), [0]]))
    for s, e in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        if runs and t[s] - runs[-1][1] < 0.3:
            runs[-1][1] = t[e - 1]
        else:
            runs.append([t[s], t[e - 1]])
    return [(float(s), float(e)) for s, e in runs if e - s >= 0.1]


def score(rows, readings, noises, errors, tally):
    """Add one take's rows (item -> (onset, offset, flags)) to the tallies."""
    by_item: dict[str, list[dict[str, str]]] = {}
    for r in readings:
        by_item.setdefault(r["item_id"], []).append(r)
    spans = [(float(r["onset_s"]), float(r["offset_s"])) for r in readings if r["onset_s"]]
    for item, rs in by_item.items():
        tally["items"] += 1
        read = [r for r in rs if r["kind"] != "skipped"]
        on, off, flags = rows.get(item, (None, None, ()))
        tally["flagged_rows"] += "low_confidence" in flags
        review = "low_confidence" in flags or "skipped" in flags
        if len(read) > 1:
            tally["retakes"] += 1
            tally["retakes_flagged"] += "retake" in flags
        if not read:
            tally["skips"] += 1
            tally["skips_flagged"] += "skipped" in flags
            tally["matched"] += "skipped" in flags
            tally["missed_flagged"] += "skipped" not in flags and review
            continue
        v = next(r for r in rs if r["valid"] == "1")
        t_on, t_off = float(v["onset_s"]), float(v["offset_s"])
        if on is not None and abs(on - t_on) <= TOL_S and abs(off - t_off) <= TOL_S:
            tally["matched"] += 1
            errors += [abs(on - t_on) * 1e3, abs(off - t_off) * 1e3]
        else:
            tally["missed_flagged"] += review
    for on, off, _ in rows.values():
        if on is not None and not any(a < off and b > on for a, b in spans):
            tally["noise_proposed"] += 1


def run_proposer(raw: Path, pattern: str, take: str, probe: Path, sync: Path, out: Path):
    """``corpus-tools propose-cuts`` as a child: (wall s, cpu s, peak RSS MB, rows)."""
    exe = Path(sys.executable).parent / "corpus-tools"
    cmd = [
        str(exe), "propose-cuts", "--take", take, "--pattern", pattern,
        "--raw-dir", str(raw), "--inventory", str(REPO / "config/inventory.tsv"),
        "--layout", str(REPO / "config/layouts/atr137.tsv"), "--probe", str(probe),
        "--sync", str(sync), "--pre-roll-s", str(PRE_ROLL_S), "--post-roll-s",
        str(POST_ROLL_S), "--out", str(out),
    ]  # fmt: skip
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    err = proc.stderr.read().decode() if proc.stderr else ""
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"propose-cuts failed on {take}: {err}")
    rows = {r.item_id: (r.onset_s, r.offset_s, r.flags) for r in read_proposed(out)}
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0, rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("raw", type=Path)
    ap.add_argument("--patterns", nargs="*")
    ap.add_argument("--takes", nargs="*")
    ap.add_argument("--work", type=Path, help="scratch directory (default: a temp dir)")
    args = ap.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="propose-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    print(f"load: {os.getloadavg()[0]:.1f} {os.getloadavg()[1]:.1f} "
          f"{os.getloadavg()[2]:.1f} on {os.cpu_count()} CPUs")  # fmt: skip
    truth_sync = {r["take"]: r for r in _rows(args.raw / "truth" / "sync.tsv")}
    keys = ("items", "matched", "skips", "skips_flagged", "retakes", "retakes_flagged",
            "noise_proposed", "missed_flagged", "flagged_rows")  # fmt: skip
    tallies = {k: dict.fromkeys(keys, 0) for k in ("proposer", "vad")}
    errors: dict[str, list[float]] = {"proposer": [], "vad": []}
    vad = {db: dict.fromkeys(keys, 0) for db in VAD_DB}
    vad_errors: dict[float, list[float]] = {db: [] for db in VAD_DB}
    per_min: list[tuple[float, float]] = []
    rss: list[float] = []
    patterns = args.patterns or [
        p.name for p in sorted(args.raw.iterdir()) if (p / "script.tsv").is_file()
    ]
    header = (
        f"{'take':12s} {'min':>5s} {'wall/min':>8s} {'cpu/min':>8s} {'RSS MB':>7s} "
        f"{'items':>5s} {'prop ok':>7s} {'VAD ok':>6s} {'prop med/p95 ms':>16s} "
        f"{'VAD med/p95 ms':>15s}"
    )
    print(header)
    for pattern in patterns:
        raw = args.raw / pattern
        takes = read_takes(raw / "takes.tsv")
        script = _rows(raw / "script.tsv")
        readings = _rows(args.raw / "truth" / pattern / "readings.tsv")
        noises = _rows(args.raw / "truth" / pattern / "noises.tsv")
        for name, take in takes.items():
            if args.takes and name not in args.takes:
                continue
            probe = work / f"{name}.probe.json"
            if not probe.is_file():
                doc = probe_take(
                    name, dv=raw / take.dv, c3d=raw / take.c3d, dat=raw / take.dat,
                    pattern=pattern, layout=REPO / "config/layouts/atr137.tsv",
                )  # fmt: skip
                probe.write_text(json.dumps(doc))
            duration = json.loads(probe.read_text())["dv"]["duration_s"]
            row = truth_sync[name]
            sync_doc = {"take": name, "dat": row["dat"], "offset_s": float(row["offset_s"]),
                        "drift_ppm": float(row["drift_ppm"])}  # fmt: skip
            sync = work / f"{name}.sync.json"
            sync.write_text(json.dumps(sync_doc))
            wall, cpu, peak, rows = run_proposer(
                raw, pattern, name, probe, sync, work / f"{name}.cuts.proposed.tsv"
            )
            minutes = duration / 60.0
            per_min.append((wall / minutes, cpu / minutes))
            rss.append(peak)
            tr = [r for r in readings if r["take"] == name]
            nz = [n for n in noises if n["take"] == name]
            before = {k: dict(v) for k, v in tallies.items()}
            before_vad = {k: dict(v) for k, v in vad.items()}
            e_p: list[float] = []
            score(rows, tr, nz, e_p, tallies["proposer"])
            e_v: dict[float, list[float]] = {}
            for db in VAD_DB:
                runs = energy_vad(raw / take.dat, sync_doc, duration, db)
                items = [r["item_id"] for r in script if r["take"] == name]
                vad_rows: dict[str, tuple] = {}
                for item, span in zip(items, runs, strict=False):
                    vad_rows[item] = (span[0], span[1], ())  # a re-read item: the later run
                e_v[db] = []
                score(vad_rows, tr, nz, e_v[db], vad[db])
            errors["proposer"] += e_p
            for db in VAD_DB:
                vad_errors[db] += e_v[db]
            n_items = tallies["proposer"]["items"] - before["proposer"]["items"]
            ok_p = tallies["proposer"]["matched"] - before["proposer"]["matched"]
            ok_v = max(vad[db]["matched"] - before_vad[db]["matched"] for db in VAD_DB)
            e_best = max(
                VAD_DB, key=lambda db: vad[db]["matched"] - before_vad[db]["matched"]
            )

            def fmt(e):
                return f"{np.median(e):.1f}/{np.percentile(e, 95):.1f}" if e else "-"

            print(
                f"{name:12s} {minutes:5.2f} {wall / minutes:8.2f} {cpu / minutes:8.2f} "
                f"{peak:7.0f} {n_items:5d} {ok_p:7d} {ok_v:6d} {fmt(e_p):>16s} "
                f"{fmt(e_v[e_best]):>15s}",
                flush=True,
            )
    print()
    print(
        f"proposer: median {statistics.median(w for w, _ in per_min):.2f} s wall, "
        f"{statistics.median(c for _, c in per_min):.2f} s CPU per minute of take; "
        f"peak RSS max {max(rss):.0f} MB (median {statistics.median(rss):.0f} MB)"
    )
    best = max(VAD_DB, key=lambda db: vad[db]["matched"])
    tallies["vad"], errors["vad"] = vad[best], vad_errors[best]
    print(
        "VAD thresholds (dB above the 10th percentile): "
        + ", ".join(f"{db:g}: {vad[db]['matched']} matched" for db in VAD_DB)
        + f"; best {best:g} dB"
    )
    for who in ("proposer", "vad"):
        t = tallies[who]
        e = np.array(errors[who])
        print(
            f"{who:8s}: items matched {t['matched']}/{t['items']} "
            f"({100 * t['matched'] / max(t['items'], 1):.2f} %), skips flagged "
            f"{t['skips_flagged']}/{t['skips']}, retakes flagged "
            f"{t['retakes_flagged']}/{t['retakes']}, noise proposed {t['noise_proposed']}; "
            f"missed, flagged {t['missed_flagged']}/{t['items'] - t['matched']}, flagged "
            f"rows {t['flagged_rows']}; "
            + (
                f"boundary |error| median {np.median(e):.1f} ms, p95 "
                f"{np.percentile(e, 95):.1f} ms (n {e.size})"
                if e.size
                else "no matched boundaries"
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
