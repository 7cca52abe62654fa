"""Benchmark the proxy stage: encode cost per minute of video, by x264 preset.

For every DV clip with its WAV under ``DATA_DIR`` (a built take directory
``results/takes/<speaker>/<pattern>/<take>``: ``video/<item>.dv`` and
``audio/<item>.wav``), each preset encodes all clips with
:func:`corpus_tools.proxy.encode.encode_proxy` (one thread, as the workflow runs it). The
baseline, measured in the same run on the same clips, is the *floor* of any encoder:
ffmpeg decoding the DV and converting it to yuv420p into the null muxer. Printed per
preset: CPU seconds of the ffmpeg children (user + sys, from ``getrusage``, so a crowded
machine inflates wall time more than this), frames per CPU second, CPU seconds and MB per
minute of video, and the ratio to the floor. Medians over ``--repeat`` runs.

Usage::

    python benchmarks/proxy_speed.py results/takes/SAMPLE/full/full_t1
    python benchmarks/proxy_speed.py --presets ultrafast superfast veryfast --repeat 3 DIR

``--build-s S --build-video-min M``: also print what the proxies add to a build that took
S seconds on 2 cores for M minutes of video (e.g. the full-size run in
``benchmarks/README.md``), assuming the proxy jobs spread over both cores.

Nothing is asserted: the figures are printed for a person to judge.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from corpus_tools.proxy.encode import ProxySettings, encode_proxy, ffmpeg_exe


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _frames(dv: Path) -> int:
    from corpus_tools.io.dv import probe_dv

    return probe_dv(dv).n_frames


def _floor(clips: list[tuple[Path, Path, int]]) -> tuple[float, float]:
    """(CPU s, wall s) to decode every DV clip and convert it as the encoder does."""
    cpu0, t0 = _children_cpu(), time.perf_counter()
    for dv, _, _ in clips:
        subprocess.run(
            [ffmpeg_exe(), "-nostdin", "-loglevel", "error", "-threads", "1",
             "-filter_threads", "1", "-i", str(dv), "-vf",
             "scale=flags=bitexact,format=yuv420p", "-f", "null", "-"],
            check=True,
        )  # fmt: skip
    return _children_cpu() - cpu0, time.perf_counter() - t0


def _encode(clips, settings: ProxySettings, out: Path) -> tuple[float, float, int]:
    """(CPU s, wall s, total bytes) to encode every clip with these settings."""
    cpu0, t0 = _children_cpu(), time.perf_counter()
    size = 0
    for dv, wav, n in clips:
        check = encode_proxy(dv, wav, out / f"{dv.stem}.mp4", n_frames=n, settings=settings)
        size += check.size_bytes
    return _children_cpu() - cpu0, time.perf_counter() - t0, size


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("data_dir", type=Path, help="results/takes/<speaker>/<pattern>/<take>")
    p.add_argument("--presets", nargs="+", default=["ultrafast", "superfast", "veryfast"])
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--crf", type=int, default=ProxySettings.crf)
    p.add_argument("--keyint", type=int, default=ProxySettings.keyint)
    p.add_argument("--build-s", type=float, help="a build's wall time without proxies, s")
    p.add_argument("--build-video-min", type=float, help="minutes of video in that build")
    args = p.parse_args(argv)

    clips = []
    for dv in sorted((args.data_dir / "video").glob("*.dv")):
        wav = args.data_dir / "audio" / f"{dv.stem}.wav"
        clips.append((dv, wav, _frames(dv)))
    if not clips:
        print(f"{args.data_dir}/video holds no .dv clips", file=sys.stderr)
        return 2
    frames = sum(n for _, _, n in clips)
    minutes = frames * 1001 / 30000 / 60
    print(f"{len(clips)} clips, {frames} frames, {minutes:.3f} min of video; "
          f"{args.repeat} runs each, medians")  # fmt: skip
    floor = [_floor(clips) for _ in range(args.repeat)]
    floor_cpu = statistics.median(c for c, _ in floor)
    print(
        f"{'floor (decode + yuv420p)':28s} CPU {floor_cpu:7.2f} s  "
        f"{frames / floor_cpu:6.0f} frames/CPU-s  {floor_cpu / minutes:6.2f} CPU-s/min"
    )
    dv_mb = sum(dv.stat().st_size for dv, _, _ in clips) / 1e6
    print(f"{'DV source':28s} {dv_mb / minutes:6.1f} MB/min")
    with tempfile.TemporaryDirectory(prefix="proxy-bench-") as td:
        for preset in args.presets:
            settings = ProxySettings(preset=preset, crf=args.crf, keyint=args.keyint)
            runs = [_encode(clips, settings, Path(td)) for _ in range(args.repeat)]
            cpu = statistics.median(r[0] for r in runs)
            wall = statistics.median(r[1] for r in runs)
            mb = runs[0][2] / 1e6
            line = (
                f"{preset:28s} CPU {cpu:7.2f} s  {frames / cpu:6.0f} frames/CPU-s  "
                f"{cpu / minutes:6.2f} CPU-s/min  {mb / minutes:5.2f} MB/min  "
                f"{cpu / floor_cpu:4.1f}x floor  (wall {wall:.2f} s)"
            )
            if args.build_s and args.build_video_min:
                added = cpu / minutes * args.build_video_min / 2
                line += (
                    f"  build +{added:.0f} s = {(args.build_s + added) / args.build_s:.2f}x"
                )
            print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
