"""Cut a clip's audio out of a DAT tape and put it on the video clock.

The DAT has no timecode and runs on its own crystal; the sync stage measured where a take
sits on it (:mod:`corpus_tools.sync`)::

    t_dat = offset_s + (1 + drift_ppm * 1e-6) * t_video

with ``t_video`` the seconds from the take's first DV frame and ``t_dat`` seconds on the
DAT's own clock (DAT sample ``j`` at ``j / 48000``). A clip whose first frame is at video
time ``t0`` therefore wants, for its output sample ``i`` (at ``t0 + i / 48000`` on the
video clock), the DAT signal at the fractional DAT sample position::

    q(i) = p0 + r * i,   p0 = (offset_s + r * t0) * 48000,   r = 1 + drift_ppm * 1e-6

Method (:func:`resample_span`):

1. Choose ``K`` output samples of margin (:data:`MARGIN_SAMPLES`) and the real DAT position
   ``s' = p0 - r * K`` where output sample ``-K`` would lie; split it into an integer
   ``s = floor(s')`` and a fraction ``f = s' - s`` in ``[0, 1)``.
2. Shift the DAT samples by ``f`` with a windowed-sinc fractional delay (Kaiser,
   :data:`FRAC_HALF_TAPS` taps either side, beta :data:`FRAC_BETA`): ``x'[k] = x(s' + k)``.
   Its error is below 4e-7 of the signal RMS up to 0.9 of Nyquist (measured on band-limited
   noise against an exact FFT shift), far below the 16-bit quantum.
3. Resample ``x'`` with soxr (VHQ) from ``48000 * r`` to ``48000`` Hz. soxr compensates its
   own filter delay: output ``j`` of :func:`soxr.resample` is the input at position
   ``r * j`` exactly (checked against a windowed-sinc reference: relative error 3e-6;
   :func:`tests.test_segment` checks it again). So output ``j`` is the DAT at
   ``s' + r * j = p0 + r * (j - K)``.
4. Drop the first ``K`` outputs and keep exactly ``n`` samples: output ``i`` is ``q(i)``.
   The margins are read from the tape too (zeros beyond its ends), so soxr's start-up and
   flush transients (about 70 samples to 1e-4) fall outside the clip.

Both steps are linear-phase and delay-compensated, so the timing error is set only by the
sync model: there is no half-sample rounding of the start (the residual start offset is 0
up to the interpolator's accuracy).

Quantisation: the result is rounded to the nearest integer (no dither), clipped to the
int16 range and written as 16-bit PCM WAV by soundfile from the int16 array itself, so the
bytes depend only on the inputs. Memory per clip is the clip plus ``2 * K`` samples and
the filters: the DAT range is read by seeking (:func:`read_dat_range`).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import soundfile as sf
import soxr

from corpus_tools.atomic import atomic_path
from corpus_tools.io.wav import probe_wav, read_range

RATE_HZ = 48000
"""Sample rate of the DAT and of every clip (Hz)."""

MARGIN_SAMPLES = 1024
"""Output samples resampled before and after a clip and dropped (soxr transients)."""

FRAC_HALF_TAPS = 64
"""Half-length of the windowed-sinc fractional-delay kernel (taps)."""

FRAC_BETA = 12.0
"""Kaiser window parameter of that kernel."""

SOXR_QUALITY = "VHQ"


def ratio_from_ppm(drift_ppm: float) -> float:
    """DAT samples per video-clock sample, ``1 + drift_ppm * 1e-6``."""
    return 1.0 + float(drift_ppm) * 1e-6


def dat_position(
    offset_s: float, drift_ppm: float, t_video_s: float, rate_hz: int = RATE_HZ
) -> float:
    """Fractional DAT sample position of video time ``t_video_s`` (s from the take start).

    ``(offset_s + (1 + drift_ppm * 1e-6) * t_video_s) * rate_hz``, in DAT samples.
    """
    return (float(offset_s) + ratio_from_ppm(drift_ppm) * float(t_video_s)) * rate_hz


def fractional_delay_kernel(frac: float) -> np.ndarray:
    """Windowed-sinc kernel ``g``: ``sum_l x[i + l] g[l] = x(i + H - 1 + frac)``.

    ``2 * FRAC_HALF_TAPS`` taps.

    ``H = FRAC_HALF_TAPS``; ``g[l] = sinc(frac - m) * kaiser(frac - m)`` with
    ``m = l - H + 1``, i.e. taps at integer offsets ``m = -H + 1 .. H`` around the wanted
    instant.
    """
    h = FRAC_HALF_TAPS
    m = np.arange(-h + 1, h + 1)
    t = float(frac) - m
    window = np.i0(FRAC_BETA * np.sqrt(np.clip(1.0 - (t / h) ** 2, 0.0, 1.0)))
    return np.sinc(t) * window / np.i0(FRAC_BETA)


def read_window(first_position: float, ratio: float, n_out: int) -> tuple[int, int, float]:
    """DAT samples ``[start, stop)`` that :func:`resample_span` needs, and the fraction.

    Returns
    -------
    start, stop
        Integer DAT sample range to read (may extend beyond the tape; read zeros there).
    frac
        ``s' - floor(s')`` of step 1 of the method (module docstring).
    """
    s_real = first_position - ratio * MARGIN_SAMPLES
    s = math.floor(s_real)
    frac = s_real - s
    n_shifted = math.ceil(ratio * (n_out + 2 * MARGIN_SAMPLES)) + 2
    start = s - FRAC_HALF_TAPS + 1
    stop = s + n_shifted + FRAC_HALF_TAPS
    return start, stop, frac


def resample_span(
    x: np.ndarray, x_start: int, first_position: float, ratio: float, n_out: int
) -> np.ndarray:
    """Evaluate a DAT signal at positions ``first_position + ratio * i``, ``i < n_out``.

    Parameters
    ----------
    x
        ``(m, channels)`` float64 DAT samples ``[x_start, x_start + m)``; must cover
        :func:`read_window` ``(first_position, ratio, n_out)``.
    x_start
        DAT sample index of ``x[0]``.
    first_position
        Fractional DAT sample position of output sample 0.
    ratio
        DAT samples per output sample (``1 + drift_ppm * 1e-6``).
    n_out
        Output samples.

    Returns
    -------
    numpy.ndarray
        ``(n_out, channels)`` float64 on the output (video) clock at 48 kHz.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    start, stop, frac = read_window(first_position, ratio, n_out)
    lo, hi = start - x_start, stop - x_start
    if lo < 0 or hi > x.shape[0]:
        raise ValueError(
            f"x covers DAT samples [{x_start}, {x_start + x.shape[0]}), "
            f"need [{start}, {stop})"
        )
    window = x[lo:hi]
    g_rev = fractional_delay_kernel(frac)[::-1]
    # shifted[k] = x(s' + k): the "valid" convolution starts at s - H + 1 = start.
    shifted = np.stack(
        [np.convolve(window[:, c], g_rev, mode="valid") for c in range(window.shape[1])],
        axis=1,
    )
    y = soxr.resample(shifted, RATE_HZ * ratio, RATE_HZ, quality=SOXR_QUALITY)
    if y.shape[0] < MARGIN_SAMPLES + n_out:
        raise RuntimeError(
            f"soxr returned {y.shape[0]} samples, need {MARGIN_SAMPLES + n_out}"
        )
    return np.ascontiguousarray(y[MARGIN_SAMPLES : MARGIN_SAMPLES + n_out])


def read_dat_range(path: str | os.PathLike[str], start: int, stop: int) -> np.ndarray:
    """DAT samples ``[start, stop)`` as ``(stop - start, channels)`` float64 int16 units.

    Seeks in the file (memory grows with the range, not the tape); samples before 0 or
    past the end of the tape are zeros (silence), so a margin may overhang the tape.
    """
    info = probe_wav(path)
    out = np.zeros((stop - start, info.channels), dtype=np.float64)
    lo, hi = max(start, 0), min(stop, info.n_samples)
    if hi > lo:
        out[lo - start : hi - start] = read_range(path, lo, hi, dtype="int16")
    return out


def to_int16(y: np.ndarray) -> np.ndarray:
    """Round to nearest (no dither) and clip to the int16 range."""
    return np.clip(np.rint(y), -32768, 32767).astype(np.int16)


def cut_dat_audio(
    path: str | os.PathLike[str], first_position: float, drift_ppm: float, n_samples: int
) -> np.ndarray:
    """The clip's audio from the DAT tape ``path``, on the video clock.

    Parameters
    ----------
    path
        The DAT WAV (48 kHz, 16-bit stereo; anything else is refused by
        :func:`corpus_tools.io.wav.probe_wav`).
    first_position
        Fractional DAT sample position of the clip's first frame (``dat_first_sample``
        of the plan).
    drift_ppm
        The sync model's drift.
    n_samples
        Output length (``audio_samples_for_frames(n_frames)``).

    Returns
    -------
    numpy.ndarray
        ``(n_samples, channels)`` int16 at 48 kHz: sample ``i`` is the DAT at
        ``first_position + (1 + drift_ppm * 1e-6) * i``.
    """
    ratio = ratio_from_ppm(drift_ppm)
    start, stop, _ = read_window(first_position, ratio, n_samples)
    x = read_dat_range(path, start, stop)
    return to_int16(resample_span(x, start, first_position, ratio, n_samples))


def write_clip_wav(path: str | os.PathLike[str], audio: np.ndarray) -> None:
    """Write ``(n, channels)`` int16 as a 48 kHz 16-bit PCM WAV, atomically."""
    audio = np.asarray(audio)
    if audio.dtype != np.int16 or audio.ndim != 2:
        raise ValueError(
            f"audio must be (n, channels) int16, got {audio.shape} {audio.dtype}"
        )
    with atomic_path(path) as tmp:
        sf.write(Path(tmp), audio, RATE_HZ, subtype="PCM_16", format="WAV")
