"""Benchmark: sync error at both ends of a take against the camera's reverberation.

Generates one read-speech source, its DAT tape (drifting clock) and, for every
direct-to-reverberant ratio of a table (0 to -18 dB within the telephone band, as
:data:`corpus_tools.sample.acoustics.HARD_CAMERA_ROOMS` defines it; RT60, band and
noise as the ``far_live`` room), a short and a long take's camera track. Each is synced
in the same run by

* ``ours``: :func:`corpus_tools.sync.estimate_sync` (dry check, then the reverberant
  first-arrival check when the dry one finds no clear match);
* ``global``: one FFT cross-correlation of the whole z-scored take against the whole
  tape (the 2004 method, as general-purpose tools do it): one lag for the whole take.

and the errors against the clock model's truth at the take's start and end are printed
(ms; "refused" with the first words of the cause). Nothing fails on a figure.

Run: ``python benchmarks/sync_reverb.py`` (``--help``: take lengths, seeds, RT60).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

RATE = 48000
DRR_TABLE_DB = (0.0, -4.0, -8.0, -10.0, -12.0, -14.0, -16.0, -18.0)


def _source(duration_s: float, seed: int) -> np.ndarray:
    from corpus_tools.sample.speech import synthesize_item

    rng = np.random.default_rng(seed)
    x = np.zeros(round(duration_s * RATE), np.float32)
    cats = ["sentence"] * 5 + ["word"] * 3 + ["syllable", "digit_alpha"]
    t = 0.5
    while True:
        item = synthesize_item(cats[int(rng.integers(len(cats)))], rng)
        i = round(t * RATE)
        if i + item.signal.shape[0] >= x.shape[0]:
            break
        x[i : i + item.signal.shape[0]] = item.signal
        t += item.duration_s + rng.uniform(0.5, 2.0)
    return x


def _global_offset(take: np.ndarray, tape: np.ndarray) -> float:
    """The lag (s) of the maximum of one whole-signal FFT cross-correlation."""
    from scipy import fft

    a = (take - take.mean()) / take.std()
    b = (tape - tape.mean()) / tape.std()
    n = fft.next_fast_len(a.shape[0] + b.shape[0], real=True)
    c = fft.irfft(fft.rfft(b, n) * np.conj(fft.rfft(a, n)), n)
    lag = int(np.argmax(c))
    return (lag - n if lag > n // 2 else lag) / RATE


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--short-s", type=float, default=8.0)
    p.add_argument("--long-s", type=float, default=60.0)
    p.add_argument("--rt60-s", type=float, default=0.5)
    p.add_argument("--seeds", type=int, default=2, help="camera renderings per cell")
    args = p.parse_args()

    from corpus_tools.sample import acoustics
    from corpus_tools.sync import SyncRefusedError, estimate_sync

    tape_s = args.long_s + 40.0
    start_s, drift_ppm = -3.217, 42.0
    src = _source(tape_s, 17)
    dat = acoustics.render_dat(
        src,
        RATE,
        np.random.default_rng(5),
        start_s=start_s,
        drift_ppm=drift_ppm,
        duration_s=tape_s + 5.0,
    )
    room = dict(acoustics.HARD_CAMERA_ROOMS["far_live"], rt60_s=args.rt60_s)
    print(
        f"sync error at the take's start / end (ms) against DRR (telephone band), RT60 "
        f"{args.rt60_s} s, band {room['band_hz']} Hz, SNR {room['snr_db']} dB, drift "
        f"{drift_ppm} ppm; {args.seeds} camera renderings per cell; "
        f"load average {os.getloadavg()[0]:.1f} (shared machine)"
    )
    print(
        f"{'DRR dB':>7} {'take s':>6} | {'ours start/end (ms)':<40} | global start/end (ms)"
    )
    for drr in DRR_TABLE_DB:
        for dur in (args.short_s, args.long_s):
            t0 = 20.0
            ours, glob = [], []
            for seed in range(args.seeds):
                kw = dict(room, drr_db=drr)
                cam = np.concatenate(
                    list(
                        acoustics.iter_camera_mic(
                            src,
                            RATE,
                            np.random.default_rng(100 + seed),
                            start_s=t0,
                            duration_s=dur,
                            **kw,
                        )
                    )
                )
                truth0 = acoustics.dat_offset_s(t0, start_s, drift_ppm)
                truth1 = truth0 + (1 + drift_ppm * 1e-6) * dur
                tic = time.perf_counter()
                try:
                    r = estimate_sync(cam, dat, RATE)
                    e0 = (r.offset_s - truth0) * 1e3
                    e1 = (r.dat_time_s(dur) - truth1) * 1e3
                    ours.append(f"{e0:+.3f}/{e1:+.3f}")
                except SyncRefusedError as err:
                    ours.append("refused")
                    last = err.message
                _ = time.perf_counter() - tic
                g = _global_offset(cam, dat[:, 0])
                glob.append(f"{(g - truth0) * 1e3:+.2f}/{(g + dur - truth1) * 1e3:+.2f}")
            print(f"{drr:7.1f} {dur:6.0f} | {', '.join(ours):<40} | {', '.join(glob)}")
            if "refused" in ours:
                print(f"{'':16}refused: {last[:110]}...")


if __name__ == "__main__":
    main()
