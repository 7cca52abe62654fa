"""A take's audio as frame features on the video clock: what the detector listens to.

The DAT is read through the take's sync model (:mod:`corpus_tools.sync`)::

    t_dat = offset_s + (1 + drift_ppm * 1e-6) * t_video

with one ``offset_s`` per lag-line segment when the tape jumps (the sync result's
``jumps``). Frames are computed on the DAT's own samples (no resampling: the model is
inverted for each frame's centre, ``t_video = (t_dat - offset_s) / (1 + drift)``), so the
video time of a frame is exact to the sync model and a 60 ppm drift costs nothing.

Two frame rates (:func:`frame_features`):

* **fine**, every 1 ms: the power of a centred 5 ms window (the envelope whose -30 dB
  crossings of a sound's loudest 5 ms are its onset and offset);
* **coarse**, every 10 ms: over a 32 ms Hann window, the power in four bands (below
  300 Hz, 300-1500, 1500-4000, 4000-12000 Hz), the spectral flatness over 300-8000 Hz
  (geometric over arithmetic mean of the power spectrum: 1 for white noise, near 0 for
  lines), the voicing (largest normalised autocorrelation, window-corrected, of the part
  below 1 kHz at lags of 2.5-12.5 ms, i.e. a 80-400 Hz pitch) and the cepstral peak
  prominence in that quefrency range (dB; Hillenbrand et al. 1994, *J. Speech Hear.
  Res.* 37: a harmonic series of a pitch gives a peak, noise and isolated resonances
  do not).

The tape is streamed in blocks of :data:`BLOCK_SAMPLES`, so memory does not grow with
the take. A signal already on the video clock goes through :func:`array_features`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from corpus_tools.io.wav import probe_wav, read_range

RATE_HZ = 48000
FINE_HOP = 48
"""Fine frame hop (samples): 1 ms."""
FINE_WIN = 240
"""Fine window (samples): 5 ms, centred."""
COARSE_EVERY = 10
"""A coarse frame every this many fine frames (10 ms)."""
COARSE_WIN = 1536
"""Coarse window (samples): 32 ms, centred."""
NFFT = 2048
BANDS_HZ = ((0.0, 300.0), (300.0, 1500.0), (1500.0, 4000.0), (4000.0, 12000.0))
BLOCK_SAMPLES = 1 << 20
_MARGIN = NFFT
_LAG_MIN, _LAG_MAX = 120, 600  # 2.5-12.5 ms at 48 kHz
_TINY = 1e-14


@dataclass(frozen=True)
class AudioFeatures:
    """Frame features of a take's audio on its video clock.

    Attributes
    ----------
    t_fine
        ``(n,)`` video time (s) of each fine frame's centre (1 ms apart).
    power
        ``(n,)`` power of the 5 ms window (full scale = 1).
    covered
        ``(n,)`` bool: the frame lies on the recording (False beyond the tape's ends).
    t_coarse
        ``(m,)`` video time (s) of the coarse frames (every 10th fine frame).
    bands
        ``(m, 4)`` band powers (:data:`BANDS_HZ`).
    flatness, voicing, cpp_db
        ``(m,)`` spectral flatness, voicing (0..1), cepstral peak prominence (dB).
    """

    t_fine: np.ndarray
    power: np.ndarray
    covered: np.ndarray
    t_coarse: np.ndarray
    bands: np.ndarray
    flatness: np.ndarray
    voicing: np.ndarray
    cpp_db: np.ndarray

    @property
    def level_db(self) -> np.ndarray:
        """Fine envelope in dB (full scale)."""
        return 10.0 * np.log10(self.power + _TINY)

    @staticmethod
    def concatenate(parts: Sequence[AudioFeatures]) -> AudioFeatures:
        """Join the features of consecutive spans (in time order)."""
        fields = AudioFeatures.__dataclass_fields__
        return AudioFeatures(
            **{k: np.concatenate([getattr(p, k) for p in parts]) for k in fields}
        )


def _coarse_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Hann window, its autocorrelation, band masks and the <1 kHz mask."""
    win = np.hanning(COARSE_WIN)
    wac = np.fft.irfft(np.abs(np.fft.rfft(win, NFFT)) ** 2, NFFT)[: _LAG_MAX + 1]
    freqs = np.fft.rfftfreq(NFFT, 1.0 / RATE_HZ)
    masks = np.stack([(freqs >= lo) & (freqs < hi) for lo, hi in BANDS_HZ])
    return win, wac / wac[0], masks, freqs


def _cpp(spec: np.ndarray, freqs: np.ndarray) -> np.ndarray:
    """Cepstral peak prominence (dB) of power spectra ``(m, bins)``, pitch 80-400 Hz.

    The cepstrum of the dB spectrum below 4 kHz (a DCT-II over those bins: coefficient
    ``n`` is a ripple of ``n / 2`` periods over the band, i.e. a harmonic spacing of
    ``2 * 4000 / n`` Hz), its largest value over the spacings 80-400 Hz above the
    straight line fitted through that range (Hillenbrand's prominence).
    """
    from scipy.fft import dct

    band = freqs < 4000.0
    k = int(band.sum())
    log_s = 10.0 * np.log10(spec[:, band] + _TINY)
    ceps = np.abs(dct(log_s - log_s.mean(axis=1, keepdims=True), type=2, axis=1))
    ceps /= k
    df = freqs[1]
    n_lo = int(np.floor(2 * k * df / 400.0))
    n_hi = int(np.ceil(2 * k * df / 80.0))
    q = np.arange(n_lo, min(n_hi, k - 1) + 1)
    part = ceps[:, q]
    slope, icept = np.polyfit(q, part.T, 1)
    trend = icept[:, None] + slope[:, None] * q[None, :]
    return (part - trend).max(axis=1)


def frame_features(
    x: np.ndarray, centres: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Fine power at ``centres`` and the coarse features at every 10th centre.

    Parameters
    ----------
    x
        ``(n,)`` float64 samples (full scale 1); every window around ``centres`` must
        lie inside it (``COARSE_WIN // 2`` samples of margin).
    centres
        ``(k,)`` int sample indices into ``x`` of the fine frames.

    Returns
    -------
    power, bands, flatness, voicing, cpp_db
        ``(k,)`` and, for ``centres[::COARSE_EVERY]``, ``(k', 4)``, ``(k',)`` x 3.
    """
    c2 = np.concatenate([[0.0], np.cumsum(x * x)])
    half = FINE_WIN // 2
    power = (c2[centres + half] - c2[centres - half]) / FINE_WIN
    cc = centres[::COARSE_EVERY]
    win, wac, masks, freqs = _coarse_tables()
    if cc.size == 0:
        empty = np.zeros(0)
        return power, np.zeros((0, len(BANDS_HZ))), empty, empty, empty
    idx = cc[:, None] - COARSE_WIN // 2 + np.arange(COARSE_WIN)[None, :]
    frames = x[idx] * win
    spec = np.abs(np.fft.rfft(frames, NFFT, axis=1)) ** 2
    bands = spec @ masks.T.astype(np.float64) / (COARSE_WIN * win.mean() ** 2) / NFFT
    sel = (freqs >= 300.0) & (freqs < 8000.0)
    ps = spec[:, sel] + _TINY
    flatness = np.exp(np.mean(np.log(ps), axis=1)) / np.mean(ps, axis=1)
    low = spec * (freqs < 1000.0)
    ac = np.fft.irfft(low, NFFT, axis=1)[:, : _LAG_MAX + 1]
    ac = ac / np.maximum(ac[:, :1], _TINY) / np.maximum(wac, 1e-3)
    voicing = np.clip(ac[:, _LAG_MIN : _LAG_MAX + 1].max(axis=1), 0.0, 1.0)
    cpp_db = _cpp(spec, freqs)
    return power, bands, flatness, voicing, cpp_db


def _features_of_span(
    read: Any, first: float, step: float, n_fine: int, t0: float, dt: float, n_total: int
) -> AudioFeatures:
    """Features of ``n_fine`` frames centred at positions ``first + k * step``.

    ``read(lo, hi)`` returns samples ``[lo, hi)`` (zeros off the recording) and
    ``n_total`` is the recording's length; frame ``k``'s video time is ``t0 + k * dt``.
    """
    parts: list[tuple[np.ndarray, ...]] = []
    per_block = max(
        COARSE_EVERY, (BLOCK_SAMPLES // FINE_HOP) // COARSE_EVERY * COARSE_EVERY
    )
    for k0 in range(0, n_fine, per_block):
        k1 = min(n_fine, k0 + per_block)
        pos = first + np.arange(k0, k1) * step
        centres = np.rint(pos).astype(np.int64)
        lo = int(centres[0]) - _MARGIN
        hi = int(centres[-1]) + _MARGIN
        x = read(lo, hi)
        power, bands, flat, voicing, cpp = frame_features(x, centres - lo)
        covered = (centres >= 0) & (centres < n_total)
        parts.append((power, covered, bands, flat, voicing, cpp))
    k = np.arange(n_fine)
    return AudioFeatures(
        t_fine=t0 + k * dt,
        power=np.concatenate([p[0] for p in parts]),
        covered=np.concatenate([p[1] for p in parts]),
        t_coarse=t0 + k[::COARSE_EVERY] * dt,
        bands=np.concatenate([p[2] for p in parts]),
        flatness=np.concatenate([p[3] for p in parts]),
        voicing=np.concatenate([p[4] for p in parts]),
        cpp_db=np.concatenate([p[5] for p in parts]),
    )


def _segments(
    sync: Mapping[str, Any], duration_s: float
) -> list[tuple[float, float, float]]:
    """``(t_start, t_end, offset_s)`` video spans of one lag-line segment each."""
    bounds = [0.0]
    offsets = [float(sync["offset_s"])]
    for j in sync.get("jumps") or ():
        t = float(j["t_video_s"])
        if 0.0 < t < duration_s:
            bounds.append(t)
            offsets.append(float(j["offset_s"]))
    bounds.append(duration_s)
    return [(bounds[i], bounds[i + 1], offsets[i]) for i in range(len(offsets))]


def _reader(path: str | os.PathLike[str], channel: int, n_total: int) -> Any:
    def read(lo: int, hi: int) -> np.ndarray:
        out = np.zeros(hi - lo)
        a, b = max(lo, 0), min(hi, n_total)
        if b > a:
            block = read_range(path, a, b, dtype="int16")
            out[a - lo : b - lo] = block[:, channel] / 32768.0
        return out

    return read


def dat_features(
    dat_path: str | os.PathLike[str],
    sync: Mapping[str, Any],
    duration_s: float,
    *,
    channel: int = 0,
) -> AudioFeatures:
    """Features of the DAT over video times ``[0, duration_s)`` of a take.

    Parameters
    ----------
    dat_path
        The tape (48 kHz 16-bit WAV).
    sync
        The take's sync result (``offset_s``, ``drift_ppm``, optional ``jumps``).
    duration_s
        The take's DV length (s).
    channel
        DAT channel (0: the overhead cardioid, the quieter one).
    """
    info = probe_wav(dat_path)
    ratio = 1.0 + float(sync["drift_ppm"]) * 1e-6
    read = _reader(dat_path, channel, info.n_samples)
    parts = []
    for t_a, t_b, offset in _segments(sync, duration_s):
        k_a = math.ceil(t_a * 1000.0 * ratio)  # fine frames ~1 ms of DAT apart
        k_b = math.ceil(t_b * 1000.0 * ratio)
        if k_b <= k_a:
            continue
        dt = 1e-3 / ratio  # video seconds per fine frame
        first = (offset + ratio * (k_a * dt)) * RATE_HZ
        parts.append(
            _features_of_span(
                read, first, float(FINE_HOP), k_b - k_a, k_a * dt, dt, info.n_samples
            )
        )
    return AudioFeatures.concatenate(parts)


def array_features(x: np.ndarray, duration_s: float) -> AudioFeatures:
    """Features of a mono signal already on the video clock (sample 0 at time 0)."""
    x = np.asarray(x, np.float64)
    n = x.shape[0]

    def read(lo: int, hi: int) -> np.ndarray:
        out = np.zeros(hi - lo)
        a, b = max(lo, 0), min(hi, n)
        if b > a:
            out[a - lo : b - lo] = x[a:b]
        return out

    n_fine = math.ceil(duration_s * 1000.0)
    return _features_of_span(read, 0.0, float(FINE_HOP), n_fine, 0.0, 1e-3, n)
