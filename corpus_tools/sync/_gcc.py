"""GCC-PHAT on band-limited spectra, evaluated on the full-rate lag grid.

Read :func:`_measure_windows` first: the lag of each window of the take against the tape
around a clock line. :func:`_band_xcorr` is the weighted cross-correlation (Knapp and
Carter 1976), :func:`_zoom_irfft` its inverse transform at just the lags searched, and
:func:`_dat_segment` reads the tape resampled onto the video clock.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import soxr
from scipy import fft as sfft

from corpus_tools.sync._audio import AudioSource, _mono
from corpus_tools.sync._design import tukey
from corpus_tools.sync._params import SyncParams, _Model
from corpus_tools.sync._stream import _Video

# soxr quality of the windows' drift correction: HQ is 20-bit, far below the noise of
# any window (VHQ, 28-bit, costs more for nothing measurable)
_RESAMPLE_QUALITY = "HQ"


@functools.lru_cache(maxsize=16)
def _band_weight(n_fft: int, rate_hz: float, band_hz: tuple[float, float]) -> np.ndarray:
    """Raised-cosine band mask over the ``rfft`` bins (0 outside, 1 inside)."""
    f = np.fft.rfftfreq(n_fft, 1.0 / rate_hz)
    lo, hi = band_hz
    hi = min(hi, 0.45 * rate_hz)
    w = np.zeros(f.shape[0], np.float32)
    edge_lo, edge_hi = 0.25 * lo, 0.1 * hi
    inside = (f >= lo) & (f <= hi)
    w[inside] = 1.0
    ramp = (f > lo - edge_lo) & (f < lo)
    w[ramp] = 0.5 - 0.5 * np.cos(np.pi * (f[ramp] - (lo - edge_lo)) / edge_lo)
    ramp = (f > hi) & (f < hi + edge_hi)
    w[ramp] = 0.5 + 0.5 * np.cos(np.pi * (f[ramp] - hi) / edge_hi)
    w.setflags(write=False)
    return w


@functools.lru_cache(maxsize=16)
def _band_bins(n_fft: int, rate_hz: float, band_hz: tuple[float, float]) -> slice:
    """The ``rfft`` bins where :func:`_band_weight` is not zero, as one slice."""
    nz = np.flatnonzero(_band_weight(n_fft, rate_hz, band_hz))
    return slice(int(nz[0]), int(nz[-1]) + 1) if nz.size else slice(0, 0)


@functools.lru_cache(maxsize=64)
def _zoom_plan(
    n_fft: int, k0: int, n_bins: int, n_lags: int
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """Chirps of :func:`_zoom_irfft` (Bluestein), for one transform length and band."""
    k = np.arange(n_bins, dtype=np.int64)
    m = np.arange(n_lags, dtype=np.int64)
    two_n = 2 * n_fft
    # exp(i pi j^2 / N) with j^2 reduced modulo 2N in integers: exact phases
    pre = np.exp(1j * np.pi * ((k * k) % two_n) / n_fft)
    post = np.exp(1j * np.pi * (((m * m) % two_n) + 2 * ((k0 * m) % n_fft)) / n_fft)
    post *= 2.0 / n_fft
    size = sfft.next_fast_len(n_bins + n_lags - 1)
    j = np.arange(-(n_bins - 1), n_lags, dtype=np.int64)
    kernel = np.zeros(size, np.complex128)
    kernel[: j.shape[0]] = np.exp(-1j * np.pi * ((j * j) % two_n) / n_fft)
    return size, pre, post, sfft.fft(kernel)


def _zoom_irfft(g_band: np.ndarray, band: slice, n_fft: int, n_lags: int) -> np.ndarray:
    """``irfft(g, n_fft)[:n_lags]`` for a spectrum ``g`` that is zero outside ``band``.

    ``c[t] = (2 / N) Re sum_k g[k] exp(2 pi i k t / N)`` over the band's bins only,
    evaluated at the first ``n_lags`` lags by Bluestein's chirp transform: two FFTs of
    about (band bins + lags) points instead of one of ``n_fft``. The windows need a few
    thousand lags of a 100,000-point correlation whose band is a fifth of the bins, so
    this is much less work than the full inverse transform, and equal to it to rounding
    (1e-15 of the peak). For many lags the full inverse transform is used.
    """
    k0, n_bins = band.start, band.stop - band.start
    if 3 * (n_bins + n_lags) > n_fft:  # many lags: the full transform is cheaper
        g = np.zeros(n_fft // 2 + 1, np.complex128)
        g[band] = g_band
        return sfft.irfft(g, n_fft)[:n_lags]
    size, pre, post, kernel = _zoom_plan(n_fft, k0, n_bins, n_lags)
    u = np.zeros(size, np.complex128)
    np.multiply(g_band, pre, out=u[:n_bins])
    y = sfft.ifft(sfft.fft(u) * kernel)[n_bins - 1 : n_bins - 1 + n_lags]
    return (y * post).real


def _band_xcorr(
    spec: np.ndarray,
    ref_conj: np.ndarray,
    n_fft: int,
    weight: np.ndarray,
    band: slice,
    beta: float,
    n_lags: int,
) -> np.ndarray:
    """Full-rate GCC-PHAT from band-limited spectra (possibly of decimated signals).

    ``spec`` and ``ref_conj`` are the ``band`` bins of a segment's ``rfft`` and of the
    conjugate ``rfft`` of a (sub-)window, both of length ``n_fft / factor`` at the mid
    rate; their bin ``k`` is the frequency of bin ``k`` of a length-``n_fft`` full-rate
    transform, and the band lies below the mid rate's Nyquist frequency. The weighted
    cross-spectrum, zero outside the band, is inverse-transformed at ``n_fft`` (by
    :func:`_zoom_irfft`): the band-limited correlation on the full-rate lag grid, lags
    ``0 .. n_lags - 1``. PHAT divides each bin by its magnitude, so the transforms'
    scale (a decimated signal has ``factor`` times fewer samples) does not matter.
    """
    gb = spec * ref_conj
    mag = np.abs(gb)
    gb *= weight[band] / (mag**beta + np.float32(1e-12) * (mag.max() ** beta + 1e-30))
    return _zoom_irfft(gb, band, n_fft, n_lags)


def _parabolic(c: np.ndarray, i: int) -> float:
    """Sub-sample position of the peak at ``i`` of ``c`` (three-point parabola)."""
    if i <= 0 or i >= c.shape[0] - 1:
        return float(i)
    a, b, d = c[i - 1], c[i], c[i + 1]
    den = a - 2 * b + d
    if den >= 0:
        return float(i)
    return float(i + 0.5 * (a - d) / den)


@dataclass(frozen=True)
class _WindowLag:
    t_s: float  # video time of the window centre
    lag_s: float  # t_dat - t_video there (nan if not measured)
    psr: float
    inside: bool  # the DAT span of the window lies on the tape
    sign: int = 1  # sign of the correlation peak


_RESAMPLE_MARGIN = 512
"""Extra DAT samples read on each side of a resampled segment and cut off again (a
multiple of any window factor): soxr's filters (at most about 10 ms long here) see real
audio at the segment's edges instead of zeros, so the segment is a cut of the
continuously resampled tape, as a full-rate segment is a cut of the tape."""


def _dat_segment(
    dat: AudioSource,
    j0: int,
    j1: int,
    ratio: float,
    factor: int,
    rate_hz: int,
    channel: int | None,
) -> tuple[np.ndarray, float]:
    """The tape over ``[j0, j1)`` (zeros off the tape) on a grid of ``factor * ratio``.

    Returns ``(seg, start)``: ``seg[m]`` is the (band-limited) tape at DAT sample
    ``start + m * factor * ratio``, at the rate ``rate_hz / factor`` of the video clock;
    ``j0 <= start < j0 + factor * ratio``. Without resampling (``ratio == 1``,
    ``factor == 1``) it is the raw cut and ``start == j0``.
    """
    if ratio == 1.0 and factor == 1:
        seg = np.zeros(j1 - j0)
        lo, hi = max(j0, 0), min(j1, dat.n_frames)
        if hi > lo:
            seg[lo - j0 : hi - j0] = _mono(dat.read(lo, hi), channel)
        return seg, float(j0)
    a, b = j0 - _RESAMPLE_MARGIN, j1 + _RESAMPLE_MARGIN
    raw = np.zeros(b - a)
    lo, hi = max(a, 0), min(b, dat.n_frames)
    if hi > lo:
        raw[lo - a : hi - a] = _mono(dat.read(lo, hi), channel)
    out = soxr.resample(raw, rate_hz * ratio, rate_hz // factor, quality=_RESAMPLE_QUALITY)
    step = factor * ratio
    m0 = math.ceil(_RESAMPLE_MARGIN / step)
    m1 = min(math.ceil((j1 - a) / step), out.shape[0])
    return out[m0:m1], a + m0 * step


def _measure_windows(
    video: _Video,
    dat: AudioSource,
    rate_hz: int,
    model: _Model,
    keys: Sequence[int],
    half_width: Sequence[float],
    params: SyncParams,
    polarity: int,
) -> list[_WindowLag]:
    """GCC-PHAT lag of every kept window around ``model`` (+-``half_width[i]`` s).

    ``polarity`` +1/-1 looks for a peak of that sign; 0 takes the largest magnitude
    (before the polarity of the two recorders is known).
    """
    n_win = round(params.window_s * rate_hz)
    d = video.factor
    taper = tukey(n_win // d, 0.1)
    guard = 0.01
    ratio = 1.0 + model.drift
    excl = max(1, round(1e-3 * rate_hz))
    tail = round(params.room_tail_s * rate_hz / ratio)  # the room's, behind the peak
    out = []
    for key, h in zip(keys, half_width, strict=True):
        v = video.windows[key].astype(np.float64)
        v0 = key * video.hop  # first video sample of the window
        t_c = (v0 + (n_win - 1) / 2) / rate_hz
        p0 = float(model.dat_time(v0 / rate_hz)) * rate_hz  # predicted DAT sample of v0
        pad = round((h + guard) * rate_hz) + 64
        j0 = math.floor(p0) - pad
        j1 = math.ceil(p0 + ratio * n_win) + pad
        inside = j0 >= 0 and j1 <= dat.n_frames
        lo, hi = max(j0, 0), min(j1, dat.n_frames)
        if hi - lo < n_win // 2:
            out.append(_WindowLag(t_c, math.nan, 0.0, False))
            continue
        # onto the video clock and the windows' rate: seg[m] = tape(start + m d ratio)
        seg, start = _dat_segment(dat, j0, j1, ratio, d, rate_hz, params.dat_channel)
        tau_pred = (p0 - start) / ratio
        # Circular correlation of the segment's length: lags 0 .. len - n_win do not wrap.
        n_fft_mid = sfft.next_fast_len(seg.shape[0], real=True)
        n_fft = d * n_fft_mid
        weight = _band_weight(n_fft, rate_hz, params.band_hz)
        band = _band_bins(n_fft, rate_hz, params.band_hz)
        spec = sfft.rfft(seg, n_fft_mid)[band]
        ref = np.conj(sfft.rfft(v * taper, n_fft_mid)[band])
        n_lag = d * seg.shape[0] - n_win + 1  # lags that do not wrap
        c = _band_xcorr(spec, ref, n_fft, weight, band, params.phat_beta, n_lag)
        h_s = h * rate_hz / ratio
        a = max(1, math.floor(tau_pred - h_s))
        b = min(n_lag - 1, math.ceil(tau_pred + h_s) + 1)
        if b <= a + 1:
            out.append(_WindowLag(t_c, math.nan, 0.0, inside))
            continue
        i = a + int(np.argmax(np.abs(c[a:b]) if polarity == 0 else polarity * c[a:b]))
        sign = 1 if c[i] > 0 else -1
        c = sign * c
        side = np.abs(c)
        side[max(0, i - excl - tail) : i + excl + 1] = 0.0
        psr = float(c[i] / max(side.max(), 1e-30)) if c[i] > 0 else 0.0
        if i in (a, b - 1):  # on the edge of the search range: not a real peak
            psr = min(psr, 1.0)
        tau = _parabolic(c, i)
        centre = (n_win - 1) / 2
        dat_t = (start + ratio * (centre + tau)) / rate_hz
        out.append(_WindowLag(t_c, dat_t - t_c, psr, inside, sign))
    return out
