"""Faulty raw takes made from real generated files (test helpers, never library code).

A DV file is whole 120,000-byte DIF frames, each self-contained (its own timecode,
audio and picture), so the faults of real tapes can be made from a generated sample DV
byte for byte:

* :func:`drop_dv_frames`: frames lost in capture (the timecode jumps forward, the audio
  skips their samples);
* :func:`restart_dv_timecode`: a camera stopped and restarted on a new timecode origin
  (the frames from one on carry other labels; picture and audio untouched).

:func:`faulty_pattern` lays out a pattern's raw directory with one take's DV replaced,
the other files linked to the sample's (raw data is never modified).
"""

from __future__ import annotations

import csv
import os
import shutil
from pathlib import Path

import numpy as np

from corpus_tools.io.dv import (
    DV_FRAME_BYTES,
    copy_byte_range,
    read_frame_timecodes,
    set_frame_timecodes,
)


def drop_dv_frames(src: Path, dst: Path, first: int, n: int) -> None:
    """Copy DV ``src`` to ``dst`` without frames ``[first, first + n)``."""
    size = src.stat().st_size
    with open(src, "rb") as fin, open(dst, "wb") as fout:
        copy_byte_range(fin.fileno(), fout.fileno(), 0, first * DV_FRAME_BYTES)
        rest = (first + n) * DV_FRAME_BYTES
        copy_byte_range(fin.fileno(), fout.fileno(), rest, size - rest)


def restart_dv_timecode(src: Path, dst: Path, first: int, new_tc_frame: int) -> None:
    """Copy DV ``src`` to ``dst``; frames from ``first`` on count from ``new_tc_frame``."""
    shutil.copyfile(src, dst)
    tc = read_frame_timecodes(dst)
    tc[first:] = new_tc_frame + np.arange(tc.size - first)
    set_frame_timecodes(dst, tc)


def read_table(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle, delimiter="\t"))


def write_table(path: Path, rows: list[dict[str, str]]) -> None:
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(
            handle, fieldnames=list(rows[0]), delimiter="\t", lineterminator="\n"
        )
        writer.writeheader()
        writer.writerows(rows)


def faulty_pattern(sample: Path, pattern: str, out: Path, take: str) -> tuple[Path, Path]:
    """``out/<pattern>``: the sample pattern's raw files, linked, with ``take``'s DV a
    private copy to fault. Returns (the raw directory, the take's DV path there)."""
    src = sample / pattern
    raw = out / pattern
    for sub in ("dv", "mocap", "dat"):
        (raw / sub).mkdir(parents=True)
        for f in (src / sub).iterdir():
            os.symlink(f, raw / sub / f.name)
    for f in src.iterdir():
        if f.is_file():
            shutil.copyfile(f, raw / f.name)
    row = next(r for r in read_table(raw / "takes.tsv") if r["take"] == take)
    dv = raw / row["dv"]
    dv.unlink()
    return raw, dv
