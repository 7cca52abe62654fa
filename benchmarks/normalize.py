"""Benchmark the normalize stage on a take-sized batch of generated utterances.

Generates ``--n-utterances`` (default 875: one pattern's inventory, about 50 minutes of
119.88 Hz data) clips of the ``full`` pattern (137 markers) as C3D segments, builds the
reference from a generated take, then runs ``corpus-tools normalize`` on all clips in
one process, as a take job does, and prints wall time, mocap frames per second and the
job's peak RSS. A second, in-process pass over a subset splits the time into C3D
reading, the numerics and the Parquet writing.

Usage: ``python benchmarks/normalize.py [--n-utterances N] [--method rigid|affine]
[--workdir DIR]`` (default: a temporary directory, removed afterwards).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from corpus_tools.headmotion import rigid
from corpus_tools.headmotion.build_reference import build_reference
from corpus_tools.headmotion.normalize import (
    NormalizeConfig,
    normalize_points,
    write_products,
)
from corpus_tools.headmotion.reference import (
    load_reference,
    save_reference,
)
from corpus_tools.io.c3d import read_c3d, write_c3d
from corpus_tools.session.layout import read_layout
from corpus_tools.timecode import MOCAP_FRAME_PERIOD_S

# the job as a child process that reports its own peak RSS (VmHWM: getrusage of a forked
# child would include the parent's pages at fork time)
_CHILD = (
    "import sys\n"
    "from corpus_tools.cli import main\n"
    "code = main()\n"
    "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]\n"
    "print('child peak RSS', int(hwm.split()[1]) // 1024, 'MB', file=sys.stderr)\n"
    "sys.exit(code)\n"
)
REPO = Path(__file__).resolve().parents[1]
LAYOUT_PATH = REPO / "config" / "layouts" / "atr137.tsv"


def _sines(rng: np.random.Generator, t: np.ndarray, freqs, amp: float) -> np.ndarray:
    out = np.zeros((t.size, 3))
    for f in freqs:
        out += rng.normal(0, amp, 3) * np.sin(
            2 * np.pi * f * t[:, None] + rng.uniform(0, 6, 3)
        )
    return out


def generate(
    n_frames: int, seed: int, placed: np.ndarray, roles: np.ndarray, gaps: bool = True
) -> np.ndarray:
    """Lab markers ``(n_frames, 137, 3)`` mm: moving head and torso, speech, noise, gaps."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) * MOCAP_FRAME_PERIOD_S
    moving = np.isin(roles, ("face", "neck"))
    modes = (
        np.random.default_rng(0).normal(0, 1.5, (3, roles.size, 3)) * moving[None, :, None]
    )
    drive = np.stack([_sines(rng, t, (1.3, 2.9, 4.7), 0.5)[:, i] for i in range(3)], 1)
    own = placed[None] + np.einsum("fk,kmi->fmi", drive, modes)
    base = Rotation.from_euler("xyz", [90.0, 0.0, 160.0], degrees=True).as_matrix()
    origin = np.array([250.0, -400.0, 1450.0])
    head = (
        base
        @ Rotation.from_rotvec(np.radians(_sines(rng, t, (0.3, 0.9, 1.6), 1.5))).as_matrix()
    )
    neck = base @ Rotation.from_rotvec(np.radians(_sines(rng, t, (0.2,), 0.5))).as_matrix()
    is_neck = np.isin(roles, ("neck_ref", "neck"))
    lab = rigid.apply_transform(head, origin + _sines(rng, t, (0.4, 1.1), 6.0), own)
    lab[:, is_neck] = rigid.apply_transform(
        neck, origin + _sines(rng, t, (0.3,), 2.0), own[:, is_neck]
    )
    lab += rng.normal(0, 0.2, lab.shape)
    if gaps:
        hide = rng.random((n_frames, roles.size)) < 0.002
        for f, m in zip(*np.nonzero(hide), strict=True):
            lab[f : f + int(rng.integers(1, 30)), m] = np.nan
    return lab


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n-utterances", type=int, default=875)
    parser.add_argument("--method", choices=("rigid", "affine"), default="rigid")
    parser.add_argument("--workdir", type=Path)
    parser.add_argument("--profile-clips", type=int, default=100)
    args = parser.parse_args()

    layout = read_layout(LAYOUT_PATH)
    lay = layout.for_pattern("full")
    roles = np.array([m.role for m in lay.markers])
    placed = lay.template() + np.random.default_rng(1).normal(0, 1.0, (roles.size, 3))
    rng = np.random.default_rng(2)
    # 875 items averaging ~3.4 s: 50 min; lengths in whole video frames (4 mocap frames)
    seconds = rng.uniform(1.2, 5.6, size=args.n_utterances)
    lengths = (np.round(seconds / MOCAP_FRAME_PERIOD_S / 4) * 4).astype(int)

    with tempfile.TemporaryDirectory() as tmp:
        work = args.workdir or Path(tmp)
        seg = work / "mocap"
        seg.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        take = work / "take01.c3d"
        write_c3d(
            take,
            lay.names,
            generate(7200, 99, placed, roles, gaps=False),
            start_timecode="01:00:00;00",
            subject_prefix="F01",
        )
        clips = []
        for i, n in enumerate(lengths):
            path = seg / f"u{i:04d}.c3d"
            write_c3d(
                path,
                lay.names,
                generate(int(n), 1000 + i, placed, roles),
                start_timecode="01:00:10;00",
            )
            clips.append(path)
        gen_s = time.perf_counter() - t0
        n_frames = int(lengths.sum())
        print(
            f"generated {len(clips)} clips, {n_frames} mocap frames "
            f"({n_frames * MOCAP_FRAME_PERIOD_S / 60:.1f} min), 137 markers, "
            f"in {gen_s:.1f} s"
        )

        t0 = time.perf_counter()
        ref = build_reference(
            [read_c3d(take, marker_names=lay.names)], layout, speaker="F01", pattern="full"
        )
        save_reference(ref, work / "ref.json")
        print(f"reference from a 7200-frame take: {time.perf_counter() - t0:.2f} s")

        cmd = [
            sys.executable,
            "-c",
            _CHILD,
            "normalize",
            "--layout",
            str(LAYOUT_PATH),
            "--pattern",
            "full",
            "--speaker",
            "F01",
            "--reference",
            str(work / "ref.json"),
            "--markers-dir",
            str(work / "markers"),
            "--headpose-dir",
            str(work / "headpose"),
            "--summary",
            str(work / "summary.json"),
            "--method",
            args.method,
            *map(str, clips),
        ]
        t0 = time.perf_counter()
        done = subprocess.run(cmd, check=True, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if "child peak RSS" not in done.stderr:
            raise SystemExit(f"no RSS report from the job: {done.stderr}")
        rss_mb = float(done.stderr.split("child peak RSS")[1].split()[0])
        out_mb = sum(p.stat().st_size for p in (work / "markers").iterdir()) / 2**20
        print(
            f"normalize ({args.method}), one process: wall {wall:.1f} s, "
            f"{n_frames / wall:,.0f} mocap frames/s, {len(clips) / wall:.1f} clips/s, "
            f"peak RSS {rss_mb:.0f} MB, markers Parquet {out_mb:.0f} MB"
        )

        reference = load_reference(work / "ref.json")
        config = NormalizeConfig(method=args.method)
        split = {"read C3D": 0.0, "normalize": 0.0, "write Parquet": 0.0}
        subset = clips[: args.profile_clips]
        frames = 0
        for path in subset:
            t0 = time.perf_counter()
            trial = read_c3d(path, marker_names=lay.names)
            t1 = time.perf_counter()
            res = normalize_points(trial.points, lay, reference, config, utterance_id="x")
            t2 = time.perf_counter()
            write_products(res, work / "p" / "m.parquet", work / "p" / "h.parquet")
            t3 = time.perf_counter()
            split["read C3D"] += t1 - t0
            split["normalize"] += t2 - t1
            split["write Parquet"] += t3 - t2
            frames += trial.n_frames
        total = sum(split.values())
        parts = ", ".join(f"{k} {v / total:.0%}" for k, v in split.items())
        print(
            f"in-process split over {len(subset)} clips ({frames} frames): "
            f"{total:.2f} s = {parts}; numerics alone {frames / split['normalize']:,.0f} "
            "frames/s"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
