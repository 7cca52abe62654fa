"""DV clip copying: the kernel copy of ``cut_dv`` against a Python read/write loop.

Cuts every item of one take of a raw session (its ``cuts.tsv`` rows, ``[tc_in, tc_out)``
located by the take's own per-frame timecodes) twice per round: once with
:func:`corpus_tools.io.dv.cut_dv` (``os.copy_file_range``, see ``copy_byte_range``) and
once with the loop it replaced (``read`` 64 frames into a Python buffer, ``write`` it),
alternating which goes first. Prints per method the median wall time, the CPU time of
this process (user and system), the throughput, and checks that both wrote the same
bytes (SHA-256 of every clip, and the clip against the source's byte range).

The source take is read once before the first round so both methods see it in the page
cache; the clips go to ``--out`` (default a temporary directory under /tmp) and are
deleted after each method.

Usage::

    python benchmarks/dv_cut_speed.py /work/fullsize/raw/full            # longest take
    python benchmarks/dv_cut_speed.py RAW/full --take full_t1 --rounds 5
    python benchmarks/dv_cut_speed.py --dv RAW/full/dv/full_t1.dv   # no cut list: clips
                                    # of 90 frames every 107 (about a take's share)
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import os
import resource
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

from corpus_tools.atomic import atomic_path
from corpus_tools.io.dv import DV_FRAME_BYTES, cut_dv, read_frame_timecodes
from corpus_tools.io.dv_dif import open_dif
from corpus_tools.timecode import parse_timecode


def cut_dv_buffered(src: Path, dst: Path, first_frame: int, n_frames: int) -> None:
    """The copy loop ``cut_dv`` used before the kernel copy (same checks, same bytes)."""
    dif = open_dif(src, (0, 1))
    open_dif(src, (first_frame, first_frame + n_frames))
    remaining = n_frames * DV_FRAME_BYTES
    with open(dif.path, "rb") as fin, atomic_path(dst) as tmp, open(tmp, "wb") as fout:
        fin.seek(first_frame * DV_FRAME_BYTES)
        while remaining:
            chunk = fin.read(min(remaining, 64 * DV_FRAME_BYTES))
            fout.write(chunk)
            remaining -= len(chunk)


def take_ranges(pattern_dir: Path, take: str | None) -> tuple[str, Path, list]:
    """``(take, dv, [(item, first_frame, n_frames)])`` of one take (default: longest)."""
    with open(pattern_dir / "takes.tsv", newline="") as fh:
        takes = {r["take"]: r for r in csv.DictReader(fh, delimiter="\t")}
    if take is None:
        take = max(takes, key=lambda t: (pattern_dir / takes[t]["dv"]).stat().st_size)
    dv = pattern_dir / takes[take]["dv"]
    tc = read_frame_timecodes(dv)
    index = {int(f): i for i, f in enumerate(tc)}
    with open(pattern_dir / "cuts.tsv", newline="") as fh:
        rows = [r for r in csv.DictReader(fh, delimiter="\t") if r["take"] == take]
    ranges = []
    for r in rows:
        first = parse_timecode(r["tc_in"])
        n = parse_timecode(r["tc_out"]) - first
        ranges.append((r["item_id"], index[first], n))
    return take, dv, ranges


def even_ranges(dv: Path, clip: int, step: int) -> list:
    """Clips of ``clip`` frames every ``step`` frames over the whole file."""
    n = dv.stat().st_size // DV_FRAME_BYTES
    return [(f"c{k:04d}", first, clip) for k, first in enumerate(range(0, n - clip, step))]


def _cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def run_once(method, dv: Path, ranges: list, out: Path) -> tuple[float, float, dict]:
    out.mkdir(parents=True, exist_ok=True)
    t0, c0 = time.perf_counter(), _cpu()
    for item, first, n in ranges:
        method(dv, out / f"{item}.dv", first, n)
    wall, cpu = time.perf_counter() - t0, _cpu() - c0
    digests = {}
    for p in sorted(out.iterdir()):
        with open(p, "rb") as fh:
            digests[p.name] = hashlib.file_digest(fh, "sha256").hexdigest()
    shutil.rmtree(out)
    return wall, cpu, digests


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "pattern_dir", type=Path, nargs="?", help="raw <session>/<pattern> directory"
    )
    parser.add_argument("--dv", type=Path, help="a DV file to cut evenly instead")
    parser.add_argument("--clip-frames", type=int, default=90)
    parser.add_argument("--step-frames", type=int, default=107)
    parser.add_argument("--take", help="take id (default: the longest DV)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--out", type=Path, help="scratch directory for the clips")
    args = parser.parse_args(argv)

    if args.dv:
        dv, take = args.dv, args.dv.stem
        ranges = even_ranges(dv, args.clip_frames, args.step_frames)
    elif args.pattern_dir:
        take, dv, ranges = take_ranges(args.pattern_dir, args.take)
    else:
        parser.error("give a pattern directory or --dv")
    nbytes = sum(n for _, _, n in ranges) * DV_FRAME_BYTES
    scratch = Path(tempfile.mkdtemp(prefix="dv_cut.", dir=args.out or "/tmp"))
    print(
        f"take {take}: {len(ranges)} clips, {nbytes / 1e9:.2f} GB of {dv.name} "
        f"({dv.stat().st_size / 1e9:.2f} GB); load average {os.getloadavg()[0]:.2f} "
        f"(2 shared cores)",
        flush=True,
    )
    with open(dv, "rb") as fh:  # into the page cache, for both methods alike
        while fh.read(1 << 24):
            pass
    methods = {"kernel copy (cut_dv)": cut_dv, "read/write loop": cut_dv_buffered}
    times: dict[str, list[tuple[float, float]]] = {name: [] for name in methods}
    digests: dict[str, dict] = {}
    try:
        for r in range(args.rounds):
            order = list(methods) if r % 2 == 0 else list(methods)[::-1]
            for name in order:
                wall, cpu, dig = run_once(methods[name], dv, ranges, scratch / "clips")
                times[name].append((wall, cpu))
                if digests.setdefault(name, dig) != dig:
                    raise SystemExit(f"{name}: different bytes in round {r + 1}")
                print(f"  round {r + 1} {name:22s} {wall:6.2f} s wall {cpu:6.2f} s CPU")
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    a, b = digests.values()
    same = a == b
    with open(dv, "rb") as fh:  # the first clip against the source's bytes
        item, first, n = ranges[0]
        fh.seek(first * DV_FRAME_BYTES)
        truth = hashlib.sha256(fh.read(n * DV_FRAME_BYTES)).hexdigest()
    same_as_source = a[f"{item}.dv"] == truth
    print()
    print(f"{'method':24s} {'wall s':>8s} {'CPU s':>8s} {'MB/s':>8s}   (median of rounds)")
    med = {}
    for name, runs in times.items():
        wall = statistics.median(w for w, _ in runs)
        cpu = statistics.median(c for _, c in runs)
        med[name] = (wall, cpu)
        print(f"{name:24s} {wall:8.2f} {cpu:8.2f} {nbytes / 1e6 / wall:8.0f}")
    (kw, kc), (bw, bc) = med.values()
    print(f"kernel / loop: wall {kw / bw:.2f}x, CPU {kc / bc:.2f}x")
    print(
        f"same bytes: {same} ({len(a)} clips); first clip equals the source range: "
        f"{same_as_source}"
    )
    return 0 if same and same_as_source else 1


if __name__ == "__main__":
    sys.exit(main())
