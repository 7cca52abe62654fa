"""Benchmark C3D clip writing: the numpy writer against ezc3d 1.7.2, same bytes.

Cuts consecutive clips from one C3D trial, as the segment stage does (a window read with
:func:`corpus_tools.io.c3d.read_c3d` ``frames=``, then the clip written), and writes each
clip twice: with the numpy writer (``engine="auto"``, what the pipeline uses) and with
ezc3d (``engine="ezc3d"``, what wrote the released corpus). Prints per engine the total
and median write time, the process RSS growth over the writes (ezc3d leaks ~3 MB per
write), the template's one-off cost, the I/O floor (writing the same bytes from memory to
new files) and whether every clip's bytes are identical.

Usage::

    python benchmarks/c3d_write_speed.py                      # synthetic take, 126 clips
    python benchmarks/c3d_write_speed.py --c3d TAKE.c3d --clips 126
    python benchmarks/c3d_write_speed.py --frames-range 200 2000 --seed 3

The trial is read as a read-only input; clips go to a temporary directory. Nothing is
asserted: the figures are printed for a person to judge.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from corpus_tools.io import c3d as c3d_module  # noqa: E402
from corpus_tools.io.c3d import read_c3d, write_c3d  # noqa: E402


def _rss_mb(field: str = "VmRSS") -> float:
    """``field`` of /proc/self/status in MB (VmRSS now, VmHWM the peak)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def _synthetic_take(path: Path, n_frames: int, n_markers: int, seed: int) -> None:
    """A 120 Hz trial with a face-like spread of markers, noise and 2 % gaps."""
    rng = np.random.default_rng(seed)
    base = rng.uniform(-120.0, 120.0, size=(1, n_markers, 3)) + np.array([0, 0, 1500.0])
    pts = base + rng.normal(0.0, 2.0, size=(n_frames, n_markers, 3))
    pts[rng.random((n_frames, n_markers)) < 0.02] = np.nan
    res = rng.uniform(0.1, 2.0, size=(n_frames, n_markers))
    labels = [f"M{i:03d}" for i in range(n_markers)]
    write_c3d(path, labels, pts, start_timecode="01:00:00;00", residuals=res)


def _clip_windows(
    n_frames: int, n_clips: int, lo: int, hi: int, seed: int
) -> list[tuple[int, int]]:
    """Consecutive ``(first, count)`` windows of whole video frames (4 mocap frames)."""
    rng = np.random.default_rng(seed)
    out, first = [], 0
    for _ in range(n_clips):
        count = 4 * int(rng.integers(lo // 4, hi // 4 + 1))
        if first + count > n_frames:
            first = 0
        out.append((first, count))
        first += count + 4 * int(rng.integers(10, 60))  # a pause between items
    return out


def _write_clip(trial_path: Path, window: tuple[int, int], out: Path, engine: str) -> float:
    """Read one window, write it as a clip with ``engine``; seconds spent writing."""
    first, count = window
    clip = read_c3d(trial_path, frames=(first, first + count))
    points = np.asarray(clip.points)
    stored = np.asarray(clip.residuals, dtype=np.float64)
    t = time.perf_counter()
    c3d_module._write(
        out,
        clip.labels,
        points,
        c3d_module._quantized_residuals(points, stored, out),
        rate_hz=clip.rate_hz,
        start_tc_frame=clip.start_tc_frame,
        start_subframe=0,
        subframes_per_frame=clip.subframes_per_frame or 4,
        subject_prefix=None,
        first_frame=0,
        engine=engine,
    )
    return time.perf_counter() - t


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--c3d", type=Path, help="trial to cut (default: synthetic)")
    parser.add_argument("--clips", type=int, default=126)
    parser.add_argument("--frames-range", type=int, nargs=2, default=(120, 1100))
    parser.add_argument("--markers", type=int, default=137, help="synthetic trial only")
    parser.add_argument("--take-frames", type=int, default=61200, help="synthetic only")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory(prefix="c3d-bench-") as tmp:
        tmp_dir = Path(tmp)
        trial_path = args.c3d
        if trial_path is None:
            trial_path = tmp_dir / "take.c3d"
            _synthetic_take(trial_path, args.take_frames, args.markers, args.seed)
        head = read_c3d(trial_path, frames=(0, 1))
        n_frames = c3d_module._open(trial_path).n_frames
        windows = _clip_windows(n_frames, args.clips, *args.frames_range, args.seed)
        total_frames = sum(c for _, c in windows)
        print(
            f"trial {trial_path.name}: {head.n_markers} markers, {n_frames} frames; "
            f"{len(windows)} clips, {total_frames} frames "
            f"({total_frames * head.n_markers * 16 / 1e6:.1f} MB of frames)"
        )
        c3d_module._template.cache_clear()
        t = time.perf_counter()
        c3d_module._template(
            head.labels, head.rate_hz, None, head.start_tc_frame is not None
        )
        template_s = time.perf_counter() - t
        print(f"template (2 ezc3d writes + check, once per label set): {template_s:.3f} s")

        results: dict[str, list[float]] = {}
        for engine in ("auto", "ezc3d"):  # numpy first: ezc3d's leak stays out of it
            out_dir = tmp_dir / engine
            out_dir.mkdir()
            rss0 = _rss_mb()
            times = [
                _write_clip(trial_path, w, out_dir / f"c{i:03d}.c3d", engine)
                for i, w in enumerate(windows)
            ]
            results[engine] = times
            name = "numpy" if engine == "auto" else "ezc3d"
            median_ms = statistics.median(times) * 1e3
            print(
                f"{name:6s} write: total {sum(times):7.3f} s, median {median_ms:6.2f} "
                f"ms/clip, RSS +{_rss_mb() - rss0:6.1f} MB over the writes "
                f"(peak so far {_rss_mb('VmHWM'):.0f} MB)"
            )
        blobs = [p.read_bytes() for p in sorted((tmp_dir / "auto").iterdir())]
        floor_dir = tmp_dir / "floor"
        floor_dir.mkdir()
        t = time.perf_counter()
        for i, blob in enumerate(blobs):
            (floor_dir / f"c{i:03d}.c3d").write_bytes(blob)
        floor_s = time.perf_counter() - t
        print(f"I/O floor (the same bytes, from memory, to new files): {floor_s:7.3f} s")
        same = sum(
            (tmp_dir / "auto" / f"c{i:03d}.c3d").read_bytes()
            == (tmp_dir / "ezc3d" / f"c{i:03d}.c3d").read_bytes()
            for i in range(len(windows))
        )
        speedup = sum(results["ezc3d"]) / sum(results["auto"])
        print(f"identical bytes: {same}/{len(windows)} clips; speed-up {speedup:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
