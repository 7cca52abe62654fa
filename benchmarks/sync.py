"""Benchmark of the sync stage on a generated long take, against the 2004 method.

Generates (in a work directory) a read-speech source on the session timeline, a DAT tape
(70 min by default, drifting clock) and one long take's camera-mic track (60 min), both
written as 16-bit WAV like the raw session. Then, each in its own process so that peak
memory is its own:

* ``ours``: ``corpus-tools sync TAKE.wav TAPE.wav`` (streaming; the real command);
* ``global``: one FFT cross-correlation of the whole z-scored take against the whole
  tape (what the paper did and what tools such as syncstart do), one lag for the take.

Prints wall time, peak RSS and the errors against the clock model's truth at the take's
start and end (and the drift error for ours). Run: ``python benchmarks/sync.py``
(``--help`` for the knobs; ``--baseline-rate-hz 8000`` if 6 GB for the global
correlation at 48 kHz is more than the machine has).
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import soundfile as sf

RATE = 48000
BLOCK = 1 << 18


def _make_source(path: Path, duration_s: float, seed: int) -> np.ndarray:
    """Read speech (items of all categories, 0.5-2.5 s pauses) into a float32 memmap."""
    from corpus_tools.sample.speech import synthesize_item

    rng = np.random.default_rng(seed)
    n = round(duration_s * RATE)
    src = np.lib.format.open_memmap(path, mode="w+", dtype=np.float32, shape=(n,))
    cats = ["sentence"] * 5 + ["word"] * 3 + ["syllable", "digit_alpha"]
    t = 1.0
    while True:
        item = synthesize_item(cats[int(rng.integers(len(cats)))], rng)
        i = round(t * RATE)
        if i + item.signal.shape[0] >= n:
            break
        src[i : i + item.signal.shape[0]] = item.signal
        t += item.duration_s + rng.uniform(0.5, 2.5)
    src.flush()
    return src


def _write_wav(path: Path, blocks, channels: int) -> None:
    with sf.SoundFile(path, "w", RATE, channels, "PCM_16", format="WAV") as f:
        for b in blocks:
            b = np.asarray(b, np.float64)
            if b.ndim == 1:
                b = np.repeat(b[:, None], channels, axis=1)
            f.write(np.clip(np.rint(b * 32767), -32767, 32767).astype(np.int16))


def generate(work: Path, args: argparse.Namespace) -> dict[str, float]:
    """Source, tape and take on disk; returns the truth."""
    from corpus_tools.sample import acoustics

    tape_s = args.tape_min * 60.0
    take_s = args.take_min * 60.0
    start_s, take_start_s = 2.5, args.take_start_s
    t0 = time.perf_counter()
    src = _make_source(work / "source.npy", tape_s + 10.0, args.seed)
    level = acoustics.active_rms(src, RATE)
    _write_wav(
        work / "tape.wav",
        acoustics.iter_dat(
            src,
            RATE,
            np.random.default_rng(args.seed + 1),
            start_s=start_s,
            drift_ppm=args.drift_ppm,
            duration_s=tape_s,
            reference_rms=level,
        ),
        2,
    )
    _write_wav(
        work / "take.wav",
        acoustics.iter_camera_mic(
            src,
            RATE,
            np.random.default_rng(args.seed + 2),
            start_s=take_start_s,
            duration_s=take_s,
            snr_db=args.camera_snr_db,
            rt60_s=args.rt60_s,
            reference_rms=level,
        ),
        2,
    )
    print(
        f"generated {args.take_min:g} min take, {args.tape_min:g} min tape in "
        f"{time.perf_counter() - t0:.0f} s ({work})",
        flush=True,
    )
    return {
        "offset_s": acoustics.dat_offset_s(take_start_s, start_s, args.drift_ppm),
        "drift_ppm": args.drift_ppm,
        "duration_s": take_s,
        "tape_min": args.tape_min,
        "camera_snr_db": args.camera_snr_db,
        "rt60_s": args.rt60_s,
    }


# --------------------------------------------------------------------------- children


def child_ours(work: Path) -> dict[str, float]:
    from corpus_tools import cli

    out = work / "ours.json"
    argv = [
        "sync",
        str(work / "take.wav"),
        str(work / "tape.wav"),
        "--out",
        str(out),
        "--figure",
        str(work / "ours.png"),
    ]
    rc = cli.main(argv)
    if rc != 0:
        return {"refused": 1.0}
    r = json.loads(out.read_text())
    return {
        "offset_s": r["offset_s"],
        "drift_ppm": r["drift_ppm"],
        "drift_se_ppm": r["drift_se_ppm"],
        "residual_rms_ms": r["residual_rms_ms"],
        "windows_used": r["windows_used"],
    }


def _read_mono(path: Path, rate_hz: int) -> np.ndarray:
    """Whole file, channel mean, z-scored, float32 (as syncstart reads its clips)."""
    from scipy import signal

    with sf.SoundFile(path) as f:
        x = np.empty(f.frames, np.float32)
        pos = 0
        for b in f.blocks(BLOCK, dtype="float32", always_2d=True):
            x[pos : pos + b.shape[0]] = b.mean(axis=1)
            pos += b.shape[0]
    if rate_hz != RATE:
        x = signal.resample_poly(x, rate_hz, RATE).astype(np.float32)
    x -= x.mean()
    x /= x.std()
    return x


def child_global(work: Path, rate_hz: int) -> dict[str, float]:
    """One FFT cross-correlation of whole signals; the peak is the take's one lag."""
    from scipy import fft

    take = _read_mono(work / "take.wav", rate_hz)
    tape = _read_mono(work / "tape.wav", rate_hz)
    n = fft.next_fast_len(take.shape[0] + tape.shape[0], real=True)
    spec = fft.rfft(tape, n)
    del tape
    spec *= np.conj(fft.rfft(take, n))
    del take
    corr = fft.irfft(spec, n, overwrite_x=True)
    del spec
    lag = int(np.argmax(corr))
    if lag > n // 2:
        lag -= n
    return {"offset_s": lag / rate_hz}


def _peak_rss_mb() -> float:
    """This process's peak resident set (MB): VmHWM of its own address space.

    Not ``ru_maxrss``: Linux carries that over ``exec`` from the parent's address space,
    so a child started by a parent holding the generated data would report the parent's.
    """
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run_child(mode: str, work: Path, args: argparse.Namespace) -> dict[str, float]:
    cmd = [
        sys.executable,
        __file__,
        "--child",
        mode,
        "--work",
        str(work),
        "--baseline-rate-hz",
        str(args.baseline_rate_hz),
    ]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr)
        raise SystemExit(f"{mode} failed")
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    res["wall_s"] = wall
    return res


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--take-min", type=float, default=60.0)
    p.add_argument("--tape-min", type=float, default=70.0)
    p.add_argument("--take-start-s", type=float, default=301.2345)
    p.add_argument("--drift-ppm", type=float, default=40.0)
    p.add_argument("--camera-snr-db", type=float, default=10.0)
    p.add_argument("--rt60-s", type=float, default=0.3)
    p.add_argument("--seed", type=int, default=2004)
    p.add_argument("--baseline-rate-hz", type=int, default=48000)
    p.add_argument("--skip-baseline", action="store_true")
    p.add_argument("--work", help="work directory (default: a temporary one, removed)")
    p.add_argument(
        "--reuse", action="store_true", help="reuse the take and tape already in --work"
    )
    p.add_argument("--child", choices=("ours", "global"), help=argparse.SUPPRESS)
    args = p.parse_args()

    if args.child:
        work = Path(args.work)
        if args.child == "ours":
            res = child_ours(work)
        else:
            res = child_global(work, args.baseline_rate_hz)
        use = resource.getrusage(resource.RUSAGE_SELF)
        res["peak_rss_mb"] = _peak_rss_mb()
        res["cpu_s"] = use.ru_utime + use.ru_stime
        print(json.dumps(res))
        return

    tmp = None
    if args.work:
        work = Path(args.work)
        work.mkdir(parents=True, exist_ok=True)
    else:
        tmp = tempfile.mkdtemp(prefix="sync-bench-")
        work = Path(tmp)
    try:
        stored = work / "truth.json"
        if args.reuse and stored.exists():
            truth = json.loads(stored.read_text())
        else:
            truth = generate(work, args)
            stored.write_text(json.dumps(truth))
        results = {"ours": run_child("ours", work, args)}
        if not args.skip_baseline:
            results["global"] = run_child("global", work, args)
    finally:
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)

    d = truth["drift_ppm"] * 1e-6
    t_end = truth["duration_s"]
    end_truth = truth["offset_s"] + (1 + d) * t_end
    print(
        f"\ntake {t_end / 60:g} min on a {truth['tape_min']:g} min tape, drift "
        f"{truth['drift_ppm']:g} ppm, camera SNR {truth['camera_snr_db']:g} dB, RT60 "
        f"{truth['rt60_s']:g} s"
    )
    print(
        f"{'method':<28}{'wall s':>8}{'CPU s':>8}{'peak RSS MB':>13}{'err start ms':>14}"
        f"{'err end ms':>12}{'err drift ppm':>15}"
    )
    for name, r in results.items():
        label = (
            "windows + robust fit"
            if name == "ours"
            else (f"global FFT xcorr @{args.baseline_rate_hz // 1000} kHz")
        )
        if "refused" in r:
            print(
                f"{label:<28}{r['wall_s']:>8.1f}{r['cpu_s']:>8.1f}{r['peak_rss_mb']:>13.0f}"
                "   refused"
            )
            continue
        drift = r.get("drift_ppm", 0.0) * 1e-6
        e0 = (r["offset_s"] - truth["offset_s"]) * 1e3
        e1 = (r["offset_s"] + (1 + drift) * t_end - end_truth) * 1e3
        ed = f"{(drift - d) * 1e6:>15.4f}" if name == "ours" else f"{'(none)':>15}"
        print(
            f"{label:<28}{r['wall_s']:>8.1f}{r['cpu_s']:>8.1f}{r['peak_rss_mb']:>13.0f}"
            f"{e0:>14.4f}"
            f"{e1:>12.4f}{ed}"
        )
    if "drift_se_ppm" in results["ours"]:
        o = results["ours"]
        print(
            f"ours: drift SE {o['drift_se_ppm']:.4f} ppm, residual RMS "
            f"{o['residual_rms_ms']:.4f} ms, {o['windows_used']} windows used"
        )


if __name__ == "__main__":
    main()
