"""Sync a take's DV audio to its DAT tape: offset and clock drift, robust, bounded memory.

The DAT has no timecode and its crystal runs free, so the DAT time of a video instant is
modelled as ``t_dat = offset_s + (1 + drift) * t_video`` with ``drift = drift_ppm * 1e-6``
(``t_video`` = 0 at the take's first DV frame, DV audio sample 0). The paper took the
maximum of one cross-correlation; with tens of ppm of drift that single lag is wrong by
tens of milliseconds at the far end of a long take. Here:

1. **Coarse position.** While streaming, both signals are band-passed, squared, low-passed
   and decimated to a speech envelope (``coarse_rate_hz``, 1 kHz). Up to three 20-s
   segments of the take (the loudest in each third) are correlated (normalized, slow
   on/off pattern removed) against every position of the *whole* tape, so a take may
   start anywhere in it; an envelope is blind to the microphones' colour and phase and
   survives the drift's smear over 20 s. Its best few peaks per segment are candidates,
   each checked on the waveform: GCC-PHAT of the segment's loudest windows cut into
   sub-windows, summed coherently along every drift hypothesis up to ``max_drift_ppm``
   (so a 100 ppm drift does not smear it). The right position stands out (peak-to-
   sidelobe ratio ``min_verify_psr``, ``min_coarse_psr`` times the runner-up) and gives
   a lag to a sample and a first drift; the segments must agree on one clock line. Else
   the take is refused: the tape does not contain it, or the match is ambiguous.
2. **Window lags.** In windows along the take (``window_s`` long every ``hop_s``), the DAT
   around the predicted position is read at full rate, resampled onto the video clock at
   the current drift estimate (soxr, so the peak does not smear) and correlated with the
   camera window by band-limited GCC-PHAT, which whitens away the two microphones'
   different colour; the peak is interpolated to a fraction of a sample (parabola).
   A window is *confident* when its peak is ``min_window_psr`` times the highest
   correlation elsewhere within +-(search + 10 ms): silence, clicks and noise are not.
   The first, wide pass (search +-10 ms or more around the coarse line) measures every
   s-th window, about 64 spread over the take (all of them when that subset cannot
   support a fit); the second measures all windows within +-max(1 ms, 6 RMS) of the
   first pass's line.
3. **Robust fit.** Theil-Sen on the confident windows, then iterated least squares on the
   windows within ``outlier_k`` robust standard deviations (MAD) of the line. The windows
   are then measured again around the fitted line with the fitted drift (pass 2) and fitted
   once more. Standard errors come from the residual scatter, inflated by
   ``sqrt(window_s / hop)`` when windows overlap (their errors are correlated) and
   widened for few windows (Student's t) so that +-3 of them is a 99.7 % interval.
   Takes of one tape share its clock: :func:`fit_tape_drift` refits them with one drift.
4. **Refusal.** Too few confident windows, too few of them on one line, a residual RMS
   above ``max_residual_ms``, an implausible drift, or a take that runs off the tape raise
   :class:`SyncRefusedError` naming the take and the tape: never a silent wrong answer.

Cost. Everything the correlations use lies in the band (``band_hz``, at most 4.4 kHz
with its taper), so the audio is decimated once, streaming, to a mid rate (12 kHz for
48 kHz audio, :func:`_mid_rate`): the envelopes' filters run there, the video windows
are kept there, and each DAT segment is resampled straight from 48 kHz onto the video
clock at the mid rate. The band-limited cross-spectrum of a window is then evaluated on
the full-rate lag grid at just the lags searched (a chirp transform over the band's
bins, :func:`_zoom_irfft`), so the peak, its sub-sample parabola and the sidelobes are
those of a full-rate correlation (the per-window lags differ from correlating full-rate
windows by about 0.02 samples RMS, well inside their scatter). On an 8.5-minute take
against a 45-minute tape this takes about 4 s of CPU, a third of it the tape's envelope.

Memory. The video is streamed once: its envelope (4 kB per second) and the mid-rate
windows are kept; when there would be more than ``max_windows`` windows the hop doubles
and every other window is dropped, so any take keeps at most ``max_windows * window_s``
seconds of mid-rate audio (about 50 MB). The DAT is streamed once for its envelope and
then only the windows are read. The coarse correlation against the whole tape works on
the envelopes (a 70-minute tape is 4.2 M samples).

Channels. DV audio is the mean of its two channels (both are the camera mic); the DAT's
channel 0 (overhead cardioid, the one that hears the room like the camera does) is used
by default (``dat_channel``; ``None`` mixes both).

Acoustic delay. The camera mic hears the speaker ``acoustic_delay_s`` later than the DAT
mics (difference of the distances, about 2.9 ms per metre; a per-speaker constant). The
windows measure camera-against-DAT; the picture of a sound heard by the camera at video
time ``t`` was taken at ``t - acoustic_delay_s``, so the reported model refers to the
picture: ``offset_s = offset_measured + (1 + drift) * acoustic_delay_s``. The window lags
and ``coarse_lag_s`` in the result stay the measured (camera) ones.
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Protocol

import numpy as np
import soxr
from scipy import fft as sfft
from scipy import signal, stats

from corpus_tools.errors import CorpusError
from corpus_tools.io import wav

__all__ = [
    "ArrayAudio",
    "AudioSource",
    "SyncParams",
    "SyncRefusedError",
    "SyncResult",
    "WavAudio",
    "estimate_sync",
    "fit_tape_drift",
]

BLOCK_FRAMES = 1 << 18
_COARSE_TOL_S = 5e-3  # assumed accuracy of a checked coarse segment lag (s)
_SUBWINDOWS = 4  # sub-windows per window in the drift-scanned candidate check
_PASS1_WINDOWS = 64  # windows (spread along the take) measured by the wide first pass
# soxr quality of the windows' drift correction: HQ is 20-bit, far below the noise of
# any window, and 1.5x faster than VHQ (28-bit)
_RESAMPLE_QUALITY = "HQ"


# --------------------------------------------------------------------------- types


@dataclass(frozen=True)
class SyncParams:
    """Parameters of :func:`estimate_sync` (units in the names).

    Attributes
    ----------
    window_s, hop_s
        Length of the correlation windows and their initial spacing (s). The hop doubles
        (dropping every other window) whenever a take would need more than
        ``max_windows`` windows, which bounds memory for any take length.
    max_windows
        Most windows kept for one take.
    band_hz
        Band (Hz) the GCC-PHAT weighting keeps; outside it the camera mic hears little
        but noise. Edges are raised-cosine tapered.
    phat_beta
        Exponent of the PHAT whitening (1 = full PHAT; lower keeps some of the spectrum).
    coarse_rate_hz, coarse_cutoff_hz
        Rate (Hz) of the decimated envelope of the coarse pass (must divide the audio
        rate) and its low-pass cut-off (Hz).
    coarse_segment_s, coarse_segments
        Length (s) and most number of the take's segments located on the whole tape.
    coarse_candidates, verify_windows
        Envelope-correlation peaks per segment checked by waveform correlation, and the
        number of (loudest nearby) windows that check them.
    min_verify_psr
        Least peak-to-sidelobe ratio of that check (coherent over the windows, scanned
        over drift) for a candidate position on the tape to count.
    min_coarse_psr
        Least ratio of the best coarse candidate's verification score to the runner-up's
        (below it the position on the tape is ambiguous).
    max_drift_ppm
        Largest plausible clock drift (ppm); a fit beyond it is refused.
    min_window_psr
        Least ratio of a window's peak to its highest sidelobe (1 ms away or more) for the
        window to count as confident.
    outlier_k, outlier_floor_ms
        A confident window is an outlier when its residual exceeds ``outlier_k`` robust
        standard deviations and ``outlier_floor_ms``.
    min_windows
        Fewest windows the fit must use.
    min_inlier_fraction
        Fewest fraction of the confident windows that must lie on the fitted line.
    max_residual_ms
        Largest residual RMS (ms) of the used windows.
    max_outside_s
        How much of the take (s) may lie outside the tape (before its start or after its
        end) before the tape is said not to contain the take.
    acoustic_delay_s
        Camera-mic delay behind the DAT mics (s), see the module docstring for its sign.
    dat_channel
        DAT channel used (0 = overhead cardioid); ``None`` averages all channels.
    """

    window_s: float = 2.0
    hop_s: float = 1.0
    max_windows: int = 512
    band_hz: tuple[float, float] = (200.0, 4000.0)
    phat_beta: float = 1.0
    coarse_rate_hz: int = 1000
    coarse_cutoff_hz: float = 80.0
    coarse_segment_s: float = 20.0
    coarse_segments: int = 3
    coarse_candidates: int = 5
    verify_windows: int = 6
    min_verify_psr: float = 1.6
    min_coarse_psr: float = 1.5
    max_drift_ppm: float = 300.0
    min_window_psr: float = 2.0
    outlier_k: float = 4.0
    outlier_floor_ms: float = 0.05
    min_windows: int = 4
    min_inlier_fraction: float = 0.5
    max_residual_ms: float = 0.5
    max_outside_s: float = 0.0
    acoustic_delay_s: float = 0.0
    dat_channel: int | None = 0

    def __post_init__(self) -> None:
        if not (self.window_s > 0 and self.hop_s > 0):
            raise ValueError("window_s and hop_s must be positive")
        if not 0 < self.band_hz[0] < self.band_hz[1]:
            raise ValueError(f"band_hz must be increasing and positive, got {self.band_hz}")
        if self.min_windows < 2 or self.max_windows < self.min_windows:
            raise ValueError("need 2 <= min_windows <= max_windows")


@dataclass(frozen=True)
class SyncResult:
    """Offset and drift of a DAT tape against one take's video clock.

    ``t_dat = offset_s + (1 + drift_ppm * 1e-6) * t_video`` (s), ``t_video`` from the
    take's first frame, ``t_dat`` from the tape's first sample.

    Attributes
    ----------
    take, dat
        Names of the take and the tape.
    offset_s, offset_se_s
        DAT time of the take's first DV frame (picture instant) and its standard error.
    drift_ppm, drift_se_ppm
        DAT clock rate error against the video clock and its standard error (ppm).
        Standard errors come from the used windows' scatter, allow for overlapping
        windows, and are widened for few windows (Student's t) so that +-3 of them is a
        99.7 % interval.
    residual_rms_ms
        RMS of the used windows' lags about the fitted line (ms).
    windows_used, windows_rejected
        Windows in the fit, and windows left out (not confident, outliers, off the tape).
    confidence
        Median peak-to-sidelobe ratio of the used windows.
    coarse_psr
        Peak-to-sidelobe ratio of the waveform check of the take's position on the tape
        (best coarse segment).
    coarse_lag_s
        Coarse lag ``t_dat - t_video`` (s) at the take's start, from the coarse pass.
    window_times_s, window_lags_s, window_psr, window_used
        Per window: video time of its centre (s), measured lag ``t_dat - t_video`` (s),
        peak-to-sidelobe ratio, and whether the fit used it.
    video_duration_s, dat_duration_s
        Lengths of the take's audio and of the tape (s).
    acoustic_delay_s
        The acoustic delay that was applied to ``offset_s``.
    polarity
        +1, or -1 when one recorder's polarity is inverted.
    """

    take: str
    dat: str
    offset_s: float
    drift_ppm: float
    offset_se_s: float
    drift_se_ppm: float
    residual_rms_ms: float
    windows_used: int
    windows_rejected: int
    confidence: float
    coarse_psr: float
    coarse_lag_s: float
    window_times_s: tuple[float, ...]
    window_lags_s: tuple[float, ...]
    window_psr: tuple[float, ...]
    window_used: tuple[bool, ...]
    video_duration_s: float
    dat_duration_s: float
    acoustic_delay_s: float = 0.0
    polarity: int = 1

    def dat_time_s(self, t_video_s: float) -> float:
        """DAT time (s) of video time ``t_video_s`` (s from the take's first frame)."""
        return self.offset_s + (1.0 + self.drift_ppm * 1e-6) * t_video_s

    def to_json_dict(self) -> dict[str, object]:
        """A JSON-ready dict: tuples as lists, non-finite floats (unmeasured) as None."""

        def clean(v: object) -> object:
            if isinstance(v, float) and not math.isfinite(v):
                return None
            return v

        d = asdict(self)
        for k, v in d.items():
            d[k] = [clean(x) for x in v] if isinstance(v, tuple) else clean(v)
        return d


class SyncRefusedError(CorpusError):
    """The data cannot support a fit: the message says why and names take and tape."""


class AudioSource(Protocol):
    """Random-access audio: a DAT tape as a file or an array."""

    @property
    def n_frames(self) -> int:
        """Frames (samples per channel)."""
        ...

    def iter_blocks(self, block_frames: int) -> Iterator[np.ndarray]:
        """All frames as ``(k, channels)`` blocks in order: float, or int16 (2**15 = 1)."""
        ...

    def read(self, start: int, stop: int) -> np.ndarray:
        """Frames ``[start, stop)`` (inside the source): ``(k, channels)``, as above."""
        ...


@dataclass(frozen=True)
class ArrayAudio:
    """An in-memory (or memory-mapped) ``(n,)`` or ``(n, channels)`` signal."""

    data: np.ndarray

    @property
    def n_frames(self) -> int:
        return int(self.data.shape[0])

    def iter_blocks(self, block_frames: int) -> Iterator[np.ndarray]:
        for a in range(0, self.n_frames, block_frames):
            yield _as_float(self.data[a : a + block_frames])

    def read(self, start: int, stop: int) -> np.ndarray:
        return _as_float(self.data[start:stop])


@dataclass(frozen=True)
class WavAudio:
    """A WAV file, read in blocks or ranges through :mod:`corpus_tools.io.wav`."""

    path: Path
    frames: int

    @classmethod
    def open(cls, path: str | os.PathLike[str], **expect: object) -> WavAudio:
        """Probe ``path`` (a DAT capture by default, see :func:`~wav.probe_wav`)."""
        info = wav.probe_wav(path, **expect)  # type: ignore[arg-type]
        return cls(Path(path), info.n_samples)

    @property
    def n_frames(self) -> int:
        return self.frames

    def iter_blocks(self, block_frames: int) -> Iterator[np.ndarray]:
        # int16 as stored: converting only the channel used is 3x cheaper than floats
        yield from wav.iter_blocks(self.path, block_frames, dtype="int16")

    def read(self, start: int, stop: int) -> np.ndarray:
        return wav.read_range(self.path, start, stop, dtype="int16")


def _as_float(x: np.ndarray) -> np.ndarray:
    """Samples as float32 in [-1, 1): int16 is scaled by 1/32768."""
    x = np.asarray(x)
    if x.dtype == np.int16:
        y = x.astype(np.float32)
        y *= np.float32(1.0 / 32768.0)  # exact: a power of two
        return y
    return x.astype(np.float32, copy=False)


def _mono(block: np.ndarray, channel: int | None) -> np.ndarray:
    """``(k,)`` float32 from a ``(k,)`` or ``(k, c)`` block: one channel or the mean.

    The mean is float32 ``(x0 + x1) / 2`` for two channels; of int16 samples it is
    formed exactly in integers first (the same float32 values, 5x cheaper than a
    float ``mean`` over the channel axis).
    """
    x = np.asarray(block)
    if x.ndim == 2 and channel is not None:
        x = x[:, min(channel, x.shape[1] - 1)]  # pick before converting
    if x.ndim == 1:
        return np.ascontiguousarray(_as_float(x))
    if x.shape[1] == 2 and x.dtype == np.int16:
        y = (x[:, 0].astype(np.int32) + x[:, 1]).astype(np.float32)
        y *= np.float32(0.5 / 32768.0)  # exact: a power of two
        return y
    x = _as_float(x)
    if x.shape[1] == 2:
        y = x[:, 0] + x[:, 1]
        y *= np.float32(0.5)
        return y
    return x.mean(axis=1, dtype=np.float32)


# --------------------------------------------------------------------------- streaming


@functools.lru_cache(maxsize=16)
def _ols_plan(h_bytes: bytes, n_taps: int) -> tuple[int, np.ndarray]:
    """FFT size and filter spectrum (complex64) for :func:`_conv_valid`."""
    h = np.frombuffer(h_bytes, dtype=np.float32)
    n = max(4096, 1 << (8 * n_taps - 1).bit_length())
    return n, sfft.rfft(h, n).astype(np.complex64)


def _conv_valid(u: np.ndarray, h: np.ndarray) -> np.ndarray:
    """``np.convolve(u, h, "valid")`` in float32 by overlap-save with batched FFTs.

    ``out[v] = sum_k h[k] u[v + len(h) - 1 - k]``. All blocks of one call go through one
    2-D ``rfft``/``irfft`` pair, about twice as fast here as ``scipy.signal.oaconvolve``
    on the long streams of the envelope.
    """
    n_taps = h.shape[0]
    n_out = u.shape[0] - n_taps + 1
    if n_out <= 0:
        return np.zeros(0, np.float32)
    n, spec = _ols_plan(h.astype(np.float32).tobytes(), n_taps)
    hop = n - n_taps + 1
    n_blocks = -(-n_out // hop)
    padded = np.zeros((n_blocks - 1) * hop + n, np.float32)
    padded[: u.shape[0]] = u
    frames = np.lib.stride_tricks.as_strided(
        padded, shape=(n_blocks, n), strides=(hop * 4, 4), writeable=False
    )
    y = sfft.irfft(sfft.rfft(frames, axis=1) * spec, n, axis=1)
    return np.ascontiguousarray(y[:, n_taps - 1 :]).ravel()[:n_out]


class _StreamFIR:
    """Linear-phase FIR ``h`` (centred, so no delay) and decimation by ``q``, block-wise.

    Output ``m`` is ``sum_k h[k] x[m q + c - k]`` with ``c`` the centre tap, for every
    ``m * q`` inside the input; the input before sample 0 and after the end is zero.
    """

    def __init__(self, h: np.ndarray, q: int = 1) -> None:
        self.q = q
        self.h = h.astype(np.float32)
        self.c = (self.h.shape[0] - 1) // 2
        self.tail = np.zeros(self.h.shape[0] - 1, np.float32)
        self.pos = 0  # absolute index of the next input sample
        self.n_in = 0
        self.m_next = 0  # next output index

    def feed(self, x: np.ndarray, *, flush: bool = False) -> np.ndarray:
        """Filter the next block; returns the outputs that became computable."""
        u = np.concatenate([self.tail, x.astype(np.float32, copy=False)])
        self.tail = u[u.shape[0] - (self.h.shape[0] - 1) :]
        if not flush:
            self.n_in += x.shape[0]
        conv = _conv_valid(u, self.h)  # conv[v] = (h*x)[pos + v]
        self.pos += x.shape[0]
        m_stop = -(-self.n_in // self.q)  # outputs m with m q < n_in
        # available: m q + c < pos
        m_avail = min(m_stop, max(0, -(-(self.pos - self.c) // self.q)))
        if m_avail <= self.m_next:
            return np.zeros(0, np.float32)
        v0 = self.m_next * self.q + self.c - (self.pos - x.shape[0])
        out = conv[v0 : v0 + (m_avail - self.m_next - 1) * self.q + 1 : self.q]
        self.m_next = m_avail
        return np.array(out, dtype=np.float32)  # a copy: a view would pin the block

    def finish(self) -> np.ndarray:
        """The outputs that needed samples past the end (zeros there)."""
        return self.feed(np.zeros(self.c + self.q, np.float32), flush=True)


def _mid_rate(rate_hz: int, params: SyncParams) -> int:
    """Rate (Hz) at which the envelope's band-pass runs.

    The smallest rate that divides ``rate_hz``, is a multiple of ``coarse_rate_hz`` and
    puts the band's top edge below 0.4 of it (inside the decimator's flat pass band);
    ``rate_hz`` itself when no rate does.
    """
    hi = min(params.band_hz[1], 0.45 * rate_hz)
    rc = params.coarse_rate_hz
    for r in range(rc, rate_hz, rc):
        if rate_hz % r == 0 and hi <= 0.4 * r:
            return r
    return rate_hz


class _Envelope:
    """Speech envelope for the coarse pass, computed block by block.

    Band-pass (``band_hz``), square, low-pass at ``coarse_cutoff_hz`` and decimate to
    ``coarse_rate_hz``, take the square root (amplitude: loud syllables should not
    dominate), and high-pass at 3 Hz: items and pauses alternate in much the same way
    everywhere on a tape, the syllables and finer detail tell one place from another.
    The coarse pass correlates these rather than waveforms: an envelope does not care about
    the two microphones' colour or phase, and it stays coherent over a 20 s segment even
    when the lag drifts by milliseconds across it, where a waveform correlation would
    cancel itself. All filters are linear-phase and centred (no delay).

    Cost. Nothing above the band's top edge is needed, so the audio is first decimated
    (soxr, streaming, linear phase) to the mid rate of :func:`_mid_rate` (12 kHz for
    48 kHz audio and a 4 kHz band) and the FIRs run there: a 50-minute tape's envelope
    takes about 1 s instead of 3 s at the full rate. Squaring at the mid rate aliases
    only sum frequencies (up to twice the band's top edge), folded to at least
    ``mid rate - 2 * top edge`` (4 kHz here), far from the 80 Hz the low-pass keeps.
    """

    def __init__(self, rate_hz: int, params: SyncParams) -> None:
        lo, hi = params.band_hz
        rm = _mid_rate(rate_hz, params)
        self.down = (
            soxr.ResampleStream(rate_hz, rm, 1, dtype="float32", quality="HQ")
            if rm != rate_hz
            else None
        )
        taps = int(4 * rm / lo) | 1
        bp = signal.firwin(taps, [lo, min(hi, 0.45 * rm)], fs=rm, pass_zero=False)
        q = rm // params.coarse_rate_hz
        lp = signal.firwin(
            8 * q + 1, params.coarse_cutoff_hz, fs=rm, window=("kaiser", 8.0)
        )
        rc = params.coarse_rate_hz
        hp = signal.firwin(int(2 * rc) | 1, 3.0, fs=rc, pass_zero=False)
        self.band = _StreamFIR(bp)
        self.low = _StreamFIR(lp, q)
        self.high = _StreamFIR(hp)
        self.out: list[np.ndarray] = []

    def _stage2(self, energy: np.ndarray, *, last: bool = False) -> None:
        amp = np.sqrt(np.maximum(energy, 0.0))
        self.out.append(self.high.feed(amp))
        if last:
            self.out.append(self.high.finish())

    def _mid(self, x: np.ndarray, *, last: bool = False) -> np.ndarray:
        if self.down is None:
            return x
        return self.down.resample_chunk(np.ascontiguousarray(x, np.float32), last=last)

    def feed(self, x: np.ndarray) -> np.ndarray:
        """Take the next full-rate block; returns the mid-rate samples it completed."""
        m = self._mid(x)
        y = self.band.feed(m)
        self._stage2(self.low.feed(y * y))
        return m

    def finish(self) -> tuple[np.ndarray, np.ndarray]:
        """The envelope, and the last mid-rate samples (held back by the decimator)."""
        m = self._mid(np.zeros(0, np.float32), last=True)
        y = self.band.feed(m)
        self._stage2(self.low.feed(y * y))
        y = self.band.finish()
        self._stage2(self.low.feed(y * y))
        self._stage2(self.low.finish(), last=True)
        return np.concatenate(self.out), m


class _Windows:
    """Collect full-rate windows ``[k*hop, k*hop + n)`` of a stream, at most ``cap``.

    When more would be needed the kept indices thin to multiples of a doubled ``step``,
    so memory is bounded whatever the length of the stream.
    """

    def __init__(self, hop: int, n: int, cap: int) -> None:
        self.hop, self.n, self.cap = hop, n, cap
        self.step = 1  # window indices kept are multiples of step
        self.done: dict[int, np.ndarray] = {}
        self.open: dict[int, np.ndarray] = {}
        self.next_k = 0

    def feed(self, x: np.ndarray, p0: int) -> None:
        p1 = p0 + x.shape[0]
        while self.next_k * self.hop < p1:
            if self.next_k % self.step == 0:
                self.open[self.next_k] = np.zeros(self.n, np.float32)
            self.next_k += 1
        for k in list(self.open):
            s = k * self.hop
            lo, hi = max(s, p0), min(s + self.n, p1)
            if hi > lo:
                self.open[k][lo - s : hi - s] = x[lo - p0 : hi - p0]
            if s + self.n <= p1:
                self.done[k] = self.open.pop(k)
        while len(self.done) + len(self.open) > self.cap:
            self.step *= 2
            for d in (self.done, self.open):
                for k in [k for k in d if k % self.step]:
                    del d[k]


@dataclass(frozen=True)
class _Video:
    envelope: np.ndarray  # (n / q,) float32, see _Envelope
    windows: dict[int, np.ndarray]  # window index -> (window / factor,) float32
    hop: int  # full-rate samples between window indices
    step: int  # window indices kept are multiples of this
    n_samples: int
    factor: int = 1  # the windows are kept at rate_hz / factor, see _window_factor


def _window_factor(rate_hz: int, params: SyncParams) -> int:
    """Decimation factor of the kept video windows: the envelope's mid rate, or 1.

    The windows' correlations only use the band (``band_hz``, 4.4 kHz at most with its
    taper), so the windows are kept, and transformed, at the envelope's mid rate (a
    quarter of the samples at 48 kHz: a quarter of the memory and of the FFT work)
    and their band-limited cross-spectra are inverse-transformed at the full rate: the
    same correlation, on the same full-rate lag grid, as from full-rate windows. Window,
    hop and sub-window lengths must be whole numbers of mid-rate samples, else 1.
    """
    d = rate_hz // _mid_rate(rate_hz, params)
    n_win = round(params.window_s * rate_hz)
    hop = round(params.hop_s * rate_hz)
    if d > 1 and n_win % d == 0 and hop % d == 0 and (n_win // _SUBWINDOWS) % d == 0:
        return d
    return 1


def _read_video(
    video: np.ndarray | Iterable[np.ndarray], rate_hz: int, params: SyncParams
) -> _Video:
    env = _Envelope(rate_hz, params)
    d = _window_factor(rate_hz, params)
    win = _Windows(
        round(params.hop_s * rate_hz) // d,
        round(params.window_s * rate_hz) // d,
        params.max_windows,
    )
    blocks: Iterable[np.ndarray]
    if isinstance(video, np.ndarray):
        blocks = (
            video[a : a + BLOCK_FRAMES] for a in range(0, video.shape[0], BLOCK_FRAMES)
        )
    else:
        blocks = video
    pos = 0  # full-rate samples read
    pos_win = 0  # samples given to the windows (full or mid rate)
    for block in blocks:
        x = _mono(block, None)
        m = env.feed(x)
        w = x if d == 1 else m
        win.feed(w, pos_win)
        pos += x.shape[0]
        pos_win += w.shape[0]
    envelope, m = env.finish()
    if d > 1:
        win.feed(m, pos_win)
    return _Video(envelope, win.done, win.hop * d, win.step, pos, d)


def _source_envelope(source: AudioSource, rate_hz: int, params: SyncParams) -> np.ndarray:
    env = _Envelope(rate_hz, params)
    for block in source.iter_blocks(BLOCK_FRAMES):
        env.feed(_mono(block, params.dat_channel))
    return env.finish()[0]


# --------------------------------------------------------------------------- correlation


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
    this is 3-5x cheaper than the full inverse transform, to rounding (1e-15 of the
    peak). For many lags the full inverse transform is used.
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
class _Model:
    offset: float  # measured lag t_dat - t_video at t_video = 0 (s)
    drift: float  # dimensionless

    def dat_time(self, t: float | np.ndarray) -> float | np.ndarray:
        return self.offset + (1.0 + self.drift) * t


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
    taper = signal.windows.tukey(n_win // d, 0.1)
    guard = 0.01
    ratio = 1.0 + model.drift
    excl = max(1, round(1e-3 * rate_hz))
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
        side[max(0, i - excl) : i + excl + 1] = 0.0
        psr = float(c[i] / max(side.max(), 1e-30)) if c[i] > 0 else 0.0
        if i in (a, b - 1):  # on the edge of the search range: not a real peak
            psr = min(psr, 1.0)
        tau = _parabolic(c, i)
        centre = (n_win - 1) / 2
        dat_t = (start + ratio * (centre + tau)) / rate_hz
        out.append(_WindowLag(t_c, dat_t - t_c, psr, inside, sign))
    return out


@dataclass(frozen=True)
class _Coarse:
    times_s: np.ndarray  # video time of each confident segment's centre
    lags_s: np.ndarray  # t_dat - t_video there
    best: int  # index (in times_s) of the segment with the clearest match
    psr: float  # its check's peak-to-sidelobe ratio
    drift: float  # rough drift from the segments (0 with one segment)
    drift_uncertainty: float  # bound on |drift - true drift|


def _refuse(msg: str, take: str, dat_name: str) -> SyncRefusedError:
    return SyncRefusedError(msg, item=f"take {take!r} against DAT tape {dat_name!r}")


def _local_std(d: np.ndarray, ls: int) -> np.ndarray:
    """Standard deviation (times sqrt(ls)) of every ``ls``-long stretch of ``d``.

    ``out[tau]`` is the norm of ``d[tau : tau + ls]`` minus its mean, the normaliser of a
    correlation coefficient; float64 cumulative sums, computed in place to spare memory.
    """
    d64 = d.astype(np.float64)
    s1 = np.concatenate([[0.0], np.cumsum(d64)])
    d64 *= d64
    s2 = np.concatenate([[0.0], np.cumsum(d64)])
    del d64
    e2 = s2[ls:] - s2[:-ls]
    del s2
    e1 = s1[ls:] - s1[:-ls]
    del s1
    e1 *= e1
    e1 /= ls
    e2 -= e1
    del e1
    np.maximum(e2, 0.0, out=e2)
    return np.sqrt(e2, out=e2)


def _ncc(dspec: np.ndarray, local_std: np.ndarray, v: np.ndarray, n_fft: int) -> np.ndarray:
    """Normalized cross-correlation of ``v`` against every full overlap with the tape.

    ``out[tau]`` is the correlation coefficient of ``v`` and ``d[tau : tau + len(v)]``
    for ``tau`` in ``[0, nd - len(v)]`` (``dspec``: the tape's rfft, ``local_std`` from
    :func:`_local_std`).
    """
    v = v.astype(np.float64) - v.mean()
    vn = float(np.sqrt(np.sum(v * v)))
    c = sfft.irfft(dspec * np.conj(sfft.rfft(v.astype(np.float32), n_fft)), n_fft)
    c = c[: local_std.shape[0]].astype(np.float64)
    ok = local_std > 1e-9 * max(float(local_std.max()), 1e-300)
    np.divide(c, vn * local_std, out=c, where=ok)
    c[~ok] = 0.0
    return c


def _coarse_candidates(
    vd: np.ndarray, dd: np.ndarray, params: SyncParams, take: str, dat_name: str
) -> list[tuple[int, list[float]]]:
    """Per coarse segment: its start (envelope samples) and candidate lags (s).

    Each segment (the loudest ``coarse_segment_s`` in each of up to ``coarse_segments``
    equal parts of the take) is correlated (normalized, on the envelopes) with
    every position on the whole tape; the ``coarse_candidates`` best-separated peaks are
    returned, best first, for the waveform check in :func:`_check_candidate`.
    """
    rc = params.coarse_rate_hz
    nv, nd = vd.shape[0], dd.shape[0]
    ls = min(round(params.coarse_segment_s * rc), nv)
    if ls < rc or nd < ls + 1:
        raise _refuse(
            f"too short to sync: take {nv / rc:.2f} s, tape {nd / rc:.2f} s (need at least "
            "1 s, and a tape longer than the coarse segment)",
            take,
            dat_name,
        )
    n_seg = max(1, min(params.coarse_segments, nv // ls))
    energy = np.concatenate([[0.0], np.cumsum(vd.astype(np.float64) ** 2)])
    starts = []
    for p in range(n_seg):
        lo = p * (nv - ls) // n_seg
        hi = max(lo, (p + 1) * (nv - ls) // n_seg - (1 if n_seg > 1 else 0))
        cand = np.arange(lo, hi + 1, max(1, rc // 2))
        e = energy[cand + ls] - energy[cand]
        starts.append(int(cand[int(np.argmax(e))]))
    n_fft = sfft.next_fast_len(nd + ls, real=True)
    dspec = sfft.rfft(dd, n_fft)
    local_std = _local_std(dd, ls)
    excl = round(0.1 * rc)
    out = []
    for s0 in starts:
        c = _ncc(dspec, local_std, vd[s0 : s0 + ls], n_fft)
        lags = []
        for _ in range(params.coarse_candidates):
            i = int(np.argmax(c))
            if not c[i] > 0:
                break
            lags.append((_parabolic(c, i) - s0) / rc)  # t_dat - t_video, segment mean
            c[max(0, i - excl) : i + excl + 1] = -np.inf
        out.append((s0, lags))
    return out


@dataclass(frozen=True)
class _Check:
    lag_s: float  # refined lag t_dat - t_video at the reference time
    drift: float  # drift of the best hypothesis
    psr: float  # peak-to-sidelobe ratio of the drift-scanned coherent sum


def _pick_windows(
    video: _Video, rate_hz: int, span_s: tuple[float, float], n: int, n_win: int
) -> list[int]:
    """The ``n`` loudest windows inside the video span ``span_s`` (s).

    When the span holds fewer than ``n`` kept windows (a long take's thinned windows),
    the ``n`` loudest of the ``2 n`` nearest to its centre.
    """
    keys = sorted(video.windows)
    lo, hi = span_s
    inside = [
        k
        for k in keys
        if k * video.hop >= lo * rate_hz and k * video.hop + n_win <= hi * rate_hz
    ]
    if len(inside) < n:
        t_c = (lo + hi) / 2
        near = sorted(keys, key=lambda k: abs((k * video.hop + n_win / 2) / rate_hz - t_c))
        inside = near[: 2 * n]
    loud = sorted(inside, key=lambda k: -float(np.dot(video.windows[k], video.windows[k])))
    return sorted(loud[:n])


@dataclass(frozen=True)
class _SubWindows:
    """The video side of :func:`_check_candidate`, shared by a segment's candidates."""

    keys: tuple[int, ...]  # the windows checked
    t_rel: np.ndarray  # video time of each sub-window's centre minus t_c (s)
    h: int  # half-width of the lag search (samples)
    n_fft: int
    weight: np.ndarray  # band weight over the rfft bins
    band: slice  # the bins where it is not zero
    spectra: tuple[np.ndarray, ...]  # conj(rfft(sub-window)) per sub-window, in order


def _sub_windows(
    video: _Video, rate_hz: int, params: SyncParams, keys: Sequence[int], t_c: float
) -> _SubWindows:
    """Cut the windows ``keys`` into sub-windows and transform them once."""
    n_win = round(params.window_s * rate_hz)
    n_sub = n_win // _SUBWINDOWS
    d = video.factor
    m_sub = n_sub // d  # at the windows' rate
    maxd = params.max_drift_ppm * 1e-6
    t_subs = [
        (k * video.hop + m * n_sub + n_sub / 2) / rate_hz
        for k in keys
        for m in range(_SUBWINDOWS)
    ]
    t_rel = np.array(t_subs) - t_c
    span = float(np.max(np.abs(t_rel))) if t_rel.size else 0.0
    h = round((0.05 + maxd * span) * rate_hz)
    n_fft_mid = sfft.next_fast_len(-(-(n_win + 2 * h + 3) // d), real=True)
    n_fft = d * n_fft_mid
    band = _band_bins(n_fft, rate_hz, params.band_hz)
    hann = np.hanning(m_sub)
    spectra = []
    for k in keys:
        v = video.windows[k].astype(np.float64)
        for m in range(_SUBWINDOWS):
            sub = np.zeros(n_fft_mid)
            sub[m * m_sub : (m + 1) * m_sub] = v[m * m_sub : (m + 1) * m_sub] * hann
            spectra.append(np.conj(sfft.rfft(sub, n_fft_mid)[band]))
    weight = _band_weight(n_fft, rate_hz, params.band_hz)
    return _SubWindows(tuple(keys), t_rel, h, n_fft, weight, band, tuple(spectra))


def _check_candidate(
    video: _Video,
    dat: AudioSource,
    rate_hz: int,
    params: SyncParams,
    subs: _SubWindows,
    lag_s: float,
) -> _Check:
    """Test a candidate lag ``lag_s`` (at the video time of ``subs``) by waveform GCC-PHAT.

    Each window of ``subs`` is cut into ``_SUBWINDOWS`` sub-windows, each correlated
    (GCC-PHAT) with the DAT around the candidate, +-(50 ms + the largest drift over the
    distance). For every drift hypothesis on a grid fine enough that no sub-window is more
    than 1.5 samples off, the sub-window correlations are shifted by the drift and summed:
    a coherent integration over all the windows that a drift would otherwise smear (a
    100 ppm drift moves the lag 0.2 ms within one 2 s window). The best (lag, drift)
    pair is returned with the peak-to-sidelobe ratio of the sum over lags (maximised
    over drift): about 1 for a wrong candidate, clearly more for the right one.
    """
    n_win = round(params.window_s * rate_hz)
    factor = video.factor
    maxd = params.max_drift_ppm * 1e-6
    t_rel, h, n_fft = subs.t_rel, subs.h, subs.n_fft
    span = float(np.max(np.abs(t_rel))) if t_rel.size else 0.0
    corr = np.zeros((t_rel.shape[0], 2 * h + 1))
    row = 0
    for k in subs.keys:
        v0 = k * video.hop
        j_nom = (v0 / rate_hz + lag_s) * rate_hz  # DAT sample of v0 at the candidate
        j0 = math.floor(j_nom) - h - 1
        j1 = j0 + n_win + 2 * h + 3
        # at the windows' rate: seg[m] = tape(j0 + m factor)
        seg, _ = _dat_segment(dat, j0, j1, 1.0, factor, rate_hz, params.dat_channel)
        spec = sfft.rfft(seg, n_fft // factor)[subs.band]
        base = round(j_nom) - j0  # lag index of "exactly the candidate" for sample 0
        for _ in range(_SUBWINDOWS):
            c = _band_xcorr(
                spec,
                subs.spectra[row],
                n_fft,
                subs.weight,
                subs.band,
                params.phat_beta,
                base + h + 1,
            )
            corr[row] = c[base - h : base + h + 1]
            row += 1
    step = 3.0 / (rate_hz * max(span, 1e-3))  # 1.5 samples at the farthest sub-window
    n_d = int(np.ceil(maxd / step))
    drifts = np.arange(-n_d, n_d + 1) * step
    max_shift = int(np.max(np.abs(np.round(drifts[-1] * t_rel * rate_hz)))) if span else 0
    lim = h - max_shift
    best = np.full(2 * lim + 1, -np.inf)
    best_d = np.zeros(2 * lim + 1)
    for d in drifts:
        shifts = np.round(d * t_rel * rate_hz).astype(int)
        total = np.zeros(2 * lim + 1)
        for r, sh in enumerate(shifts):
            total += corr[r, h + sh - lim : h + sh + lim + 1]
        total = np.abs(total)  # either polarity (it is common to all sub-windows)
        better = total > best
        best[better] = total[better]
        best_d[better] = d
    i = int(np.argmax(best))
    excl = round(1e-3 * rate_hz)
    side = best.copy()
    side[max(0, i - excl) : i + excl + 1] = -np.inf
    psr = float(best[i] / side.max()) if np.isfinite(side).any() and side.max() > 0 else 0.0
    return _Check(lag_s + (i - lim) / rate_hz, float(best_d[i]), psr)


def _coarse(
    video: _Video,
    dd: np.ndarray,
    dat: AudioSource,
    rate_hz: int,
    params: SyncParams,
    take: str,
    dat_name: str,
) -> _Coarse:
    """Locate the take on the whole tape (see the module docstring) or refuse."""
    rc = params.coarse_rate_hz
    ls = min(round(params.coarse_segment_s * rc), video.envelope.shape[0])
    n_win = round(params.window_s * rate_hz)
    t_seg, checks, ratio = [], [], []
    for s0, lags in _coarse_candidates(video.envelope, dd, params, take, dat_name):
        t_c = (s0 + ls / 2) / rc
        span = (s0 / rc, (s0 + ls) / rc)
        keys = _pick_windows(video, rate_hz, span, params.verify_windows, n_win)
        subs = _sub_windows(video, rate_hz, params, keys, t_c) if lags else None
        found = [_check_candidate(video, dat, rate_hz, params, subs, g) for g in lags]
        if not found:
            continue
        order = sorted(range(len(found)), key=lambda i: -found[i].psr)
        first = found[order[0]]
        second = found[order[1]].psr if len(order) > 1 else 1.0
        t_seg.append(t_c)
        checks.append(first)
        ratio.append(first.psr / max(second, 1.0))
    t_a = np.array(t_seg)
    lags_a = np.array([c.lag_s for c in checks])
    score_a = np.array([c.psr for c in checks])
    ratio_a = np.array(ratio)
    ok = (score_a >= params.min_verify_psr) & (ratio_a >= params.min_coarse_psr)
    if not ok.any():
        i = int(np.argmax(score_a)) if score_a.size else -1
        got = f"{score_a[i]:.2f} ({ratio_a[i]:.2f}x the runner-up)" if i >= 0 else "none"
        raise _refuse(
            "no clear match anywhere on the tape: the best position's waveform "
            f"peak-to-sidelobe ratio is {got}, need {params.min_verify_psr} and "
            f"{params.min_coarse_psr}x; the tape does not seem to contain this take",
            take,
            dat_name,
        )
    best = int(np.argmax(np.where(ok, score_a, -np.inf)))
    maxd = params.max_drift_ppm * 1e-6
    tol = maxd * np.abs(t_a - t_a[best]) + _COARSE_TOL_S
    agree = np.abs(lags_a - lags_a[best]) <= tol
    if np.any(ok & ~agree):
        raise _refuse(
            "ambiguous match: parts of the take at "
            + ", ".join(f"{t:.1f} s" for t in t_a[ok])
            + " lie at DAT lags "
            + ", ".join(f"{x:.4f} s" for x in lags_a[ok])
            + ", which no plausible clock drift explains",
            take,
            dat_name,
        )
    t_ok, lag_ok = t_a[ok], lags_a[ok]
    span = float(t_ok.max() - t_ok.min()) if t_ok.shape[0] > 1 else 0.0
    if span >= 10.0:
        drift = float(np.clip(np.polyfit(t_ok, lag_ok, 1)[0], -maxd, maxd))
        unc = min(maxd, 2 * _COARSE_TOL_S / span)
    else:  # one place: the drift hypothesis that summed best, to a grid step or so
        drift = checks[best].drift
        unc = min(maxd, 20e-6)
    best_ok = int(np.flatnonzero(ok).tolist().index(best))
    return _Coarse(t_ok, lag_ok, best_ok, float(score_a[best]), drift, unc)


@dataclass(frozen=True)
class _Fit:
    model: _Model
    used: np.ndarray  # bool per window
    offset_se: float
    drift_se: float
    rms: float  # s
    n_confident: int


def _small_sample_factor(dof: int) -> float:
    """Widening of a standard error estimated with ``dof`` degrees of freedom.

    With few windows the residual scatter itself is uncertain, so +-3 naive standard
    errors cover the truth less often than 99.7 % (with 6 windows, about 96 %). The
    reported errors are widened by ``t(0.99865, dof) / z(0.99865)`` so that +-3 of them
    is a 99.7 % interval under Student's t; the factor is 2.2 for 6 windows, 1.15 for
    22 and tends to 1.
    """
    q = 0.99865
    return float(stats.t.ppf(q, max(dof, 1)) / stats.norm.ppf(q))


def _robust_fit(
    wl: Sequence[_WindowLag], params: SyncParams, start: _Model | None, overlap: float
) -> _Fit | None:
    """Theil-Sen start, then least squares on the windows within the MAD bound.

    ``overlap`` (window length over effective hop, >= 1) inflates the covariance: the
    errors of overlapping windows are correlated, so they count as fewer windows.
    """
    t = np.array([w.t_s for w in wl])
    y = np.array([w.lag_s for w in wl])
    conf = np.array([w.inside and w.psr >= params.min_window_psr for w in wl])
    conf &= np.isfinite(y)
    n_conf = int(conf.sum())
    if n_conf < 2:
        return None
    tc, yc = t[conf], y[conf]
    if n_conf >= 3:
        slope, icpt, _, _ = stats.theilslopes(yc, tc)
    elif start is not None:
        slope, icpt = start.drift, start.offset
    else:
        slope, icpt = 0.0, float(np.median(yc))
    floor = params.outlier_floor_ms * 1e-3
    inl = np.zeros_like(conf)
    for _ in range(10):
        r = y - (icpt + slope * t)
        base = conf & (np.abs(r) <= max(8 * floor, 1e-3)) if not inl.any() else inl
        if base.sum() < 2:
            base = conf
        mad = 1.4826 * float(np.median(np.abs(r[base] - np.median(r[base]))))
        thr = max(params.outlier_k * mad, floor)
        new = conf & (np.abs(r) <= thr)
        if new.sum() < 2:
            break
        slope, icpt = np.polyfit(t[new], y[new], 1)
        if np.array_equal(new, inl):
            break
        inl = new
    if inl.sum() < 2:
        return None
    n = int(inl.sum())
    ti, yi = t[inl], y[inl]
    r = yi - (icpt + slope * ti)
    rms = float(np.sqrt(np.mean(r**2)))
    if n > 2:
        sigma2 = float(np.sum(r**2) / (n - 2))
        x = np.stack([np.ones(n), ti], axis=1)
        cov = sigma2 * np.linalg.inv(x.T @ x) * max(1.0, overlap)
        widen = _small_sample_factor(n - 2)
        off_se = float(np.sqrt(cov[0, 0])) * widen
        drift_se = float(np.sqrt(cov[1, 1])) * widen
    else:
        off_se = drift_se = math.inf
    return _Fit(_Model(float(icpt), float(slope)), inl, off_se, drift_se, rms, n_conf)


def _check_fit(
    fit: _Fit | None, n_windows: int, params: SyncParams, take: str, dat_name: str
) -> _Fit:
    n_used = 0 if fit is None else int(fit.used.sum())
    if fit is None or n_used < params.min_windows:
        raise _refuse(
            f"only {n_used} of {n_windows} windows give a confident lag on one line, "
            f"need {params.min_windows} (silence, noise, or a tape that does not hold "
            "this take)",
            take,
            dat_name,
        )
    if n_used < params.min_inlier_fraction * fit.n_confident:
        raise _refuse(
            f"ambiguous fit: only {n_used} of {fit.n_confident} confident windows lie on "
            f"one clock line (need {params.min_inlier_fraction:.0%})",
            take,
            dat_name,
        )
    if fit.rms * 1e3 > params.max_residual_ms:
        raise _refuse(
            f"poor fit: residual RMS {fit.rms * 1e3:.3f} ms over {n_used} windows exceeds "
            f"{params.max_residual_ms} ms",
            take,
            dat_name,
        )
    if abs(fit.model.drift) * 1e6 > params.max_drift_ppm:
        raise _refuse(
            f"implausible clock drift {fit.model.drift * 1e6:.1f} ppm "
            f"(bound {params.max_drift_ppm} ppm)",
            take,
            dat_name,
        )
    return fit


def estimate_sync(
    video_audio: np.ndarray | Iterable[np.ndarray],
    dat: np.ndarray | str | os.PathLike[str] | AudioSource,
    rate_hz: int = 48000,
    *,
    params: SyncParams | None = None,
    take: str = "take",
    dat_name: str | None = None,
) -> SyncResult:
    """Estimate the DAT tape's offset and drift against one take's video clock.

    Parameters
    ----------
    video_audio
        The take's DV audio, sample 0 at its first frame: an ``(n,)`` or ``(n, 2)``
        array (int16 or float), or an iterable of such blocks (streamed once, e.g.
        :func:`corpus_tools.io.dv.iter_dv_audio`). Channels are averaged.
    dat
        The whole tape: an ``(m,)``/``(m, 2)`` array (a memmap is fine), a WAV path
        (probed as a DAT capture: 48 kHz, 16-bit, 2 channels), or an :class:`AudioSource`.
    rate_hz
        Nominal sample rate of both (Hz).
    params
        Tuning and refusal bounds (:class:`SyncParams`).
    take, dat_name
        Names used in the result and in refusal messages (default tape name: the file
        stem, or ``"dat"``).

    Returns
    -------
    SyncResult

    Raises
    ------
    SyncRefusedError
        (a :class:`CorpusError`) when the tape does not contain the take, the match is
        ambiguous, or the fit is poor; the message names take and tape.
    """
    params = params or SyncParams()
    if rate_hz % params.coarse_rate_hz:
        raise ValueError(f"coarse_rate_hz {params.coarse_rate_hz} must divide {rate_hz}")
    if isinstance(dat, str | os.PathLike):
        dat_name = dat_name or Path(dat).stem
        source: AudioSource = WavAudio.open(dat)
    elif isinstance(dat, np.ndarray):
        source = ArrayAudio(dat)
    else:
        source = dat
    dat_name = dat_name or "dat"
    video = _read_video(video_audio, rate_hz, params)
    if not video.windows:
        raise _refuse(
            f"take too short for one {params.window_s} s window "
            f"({video.n_samples / rate_hz:.2f} s)",
            take,
            dat_name,
        )
    dd = _source_envelope(source, rate_hz, params)
    coarse = _coarse(video, dd, source, rate_hz, params, take, dat_name)
    del dd

    # Pass 1: around the coarse line, wide enough for the coarse uncertainty.
    i_best = coarse.best
    t_ref = float(coarse.times_s[i_best])
    lag_ref = float(coarse.lags_s[i_best])
    start = _Model(lag_ref - coarse.drift * t_ref, coarse.drift)
    keys = sorted(video.windows)
    n_win = round(params.window_s * rate_hz)
    t_centres = [(k * video.hop + (n_win - 1) / 2) / rate_hz for k in keys]
    overlap = params.window_s / (params.hop_s * video.step)
    h1 = [
        min(0.25, 2 * _COARSE_TOL_S + coarse.drift_uncertainty * abs(t - t_ref))
        for t in t_centres
    ]
    # The wide pass only has to bring the line within a millisecond or so of the truth:
    # on a long take, every s-th window (about _PASS1_WINDOWS, spread over the whole
    # take) does that as well as all of them, at a fraction of the cost. Should that
    # subset not support a fit, all windows are measured, as for a short take.
    s = max(1, -(-len(keys) // _PASS1_WINDOWS))
    fit = None
    if s > 1:
        sub = list(range(0, len(keys), s))
        wl = _measure_windows(
            video,
            source,
            rate_hz,
            start,
            [keys[i] for i in sub],
            [h1[i] for i in sub],
            params,
            0,
        )
        try:
            fit = _check_fit(
                _robust_fit(wl, params, start, overlap / s),
                len(wl),
                params,
                take,
                dat_name,
            )
        except SyncRefusedError:
            fit = None
    if fit is None:
        wl = _measure_windows(video, source, rate_hz, start, keys, h1, params, 0)
        fit = _check_fit(
            _robust_fit(wl, params, start, overlap), len(wl), params, take, dat_name
        )
    polarity = 1 if sum(w.sign for w, u in zip(wl, fit.used, strict=True) if u) >= 0 else -1

    # Pass 2: narrow search around the fitted line, DAT resampled at the fitted drift.
    h2 = max(1e-3, 6.0 * fit.rms)
    wl = _measure_windows(
        video, source, rate_hz, fit.model, keys, [h2] * len(keys), params, polarity
    )
    fit = _check_fit(
        _robust_fit(wl, params, fit.model, overlap), len(wl), params, take, dat_name
    )

    model = fit.model
    duration = video.n_samples / rate_hz
    dat_duration = source.n_frames / rate_hz
    before = -model.offset
    after = float(model.dat_time(duration)) - dat_duration
    if max(before, after) > params.max_outside_s:
        where = (
            f"starts {before:.3f} s before the tape"
            if before > params.max_outside_s
            else f"ends {after:.3f} s after the tape ends"
        )
        raise _refuse(
            f"the take {where} (offset {model.offset:.3f} s, take {duration:.1f} s, "
            f"tape {dat_duration:.1f} s): the tape does not contain the whole take",
            take,
            dat_name,
        )
    used = fit.used
    psr = np.array([w.psr for w in wl])
    ratio = 1.0 + model.drift
    return SyncResult(
        take=take,
        dat=dat_name,
        offset_s=model.offset + ratio * params.acoustic_delay_s,
        drift_ppm=model.drift * 1e6,
        offset_se_s=fit.offset_se,
        drift_se_ppm=fit.drift_se * 1e6,
        residual_rms_ms=fit.rms * 1e3,
        windows_used=int(used.sum()),
        windows_rejected=len(wl) - int(used.sum()),
        confidence=float(np.median(psr[used])),
        coarse_psr=coarse.psr,
        coarse_lag_s=float(start.offset),
        window_times_s=tuple(float(w.t_s) for w in wl),
        window_lags_s=tuple(float(w.lag_s) for w in wl),
        window_psr=tuple(float(p) for p in psr),
        window_used=tuple(bool(u) for u in used),
        video_duration_s=duration,
        dat_duration_s=dat_duration,
        acoustic_delay_s=params.acoustic_delay_s,
        polarity=polarity,
    )


def fit_tape_drift(
    results: Sequence[SyncResult], params: SyncParams | None = None
) -> tuple[SyncResult, ...]:
    """Refit takes of one DAT tape with one shared drift and an offset per take.

    Takes recorded on one tape share its clock, so their window lags constrain one drift;
    a short take (whose own drift is poorly determined) then gets its offset at the end
    of the take as accurately as the long ones. Uses each take's windows that its own fit
    used; residuals, standard errors and the end-point model are recomputed.

    Raises
    ------
    ValueError
        When the results are not all of one tape (a programming error).
    SyncRefusedError
        When the joint residual RMS of a take exceeds ``params.max_residual_ms``
        (the takes disagree on the tape's clock).
    """
    params = params or SyncParams()
    if not results:
        return ()
    tapes = {r.dat for r in results}
    if len(tapes) != 1:
        raise ValueError(f"fit_tape_drift needs takes of one tape, got {sorted(tapes)}")
    n_take = len(results)
    rows_t, rows_y, rows_k = [], [], []
    for k, r in enumerate(results):
        for t, y, u in zip(r.window_times_s, r.window_lags_s, r.window_used, strict=True):
            if u:
                rows_t.append(t)
                rows_y.append(y)
                rows_k.append(k)
    t = np.array(rows_t)
    y = np.array(rows_y)
    kk = np.array(rows_k)
    x = np.zeros((t.shape[0], n_take + 1))
    x[np.arange(t.shape[0]), kk] = 1.0
    x[:, n_take] = t
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    resid = y - x @ coef
    dof = max(1, t.shape[0] - n_take - 1)
    sigma2 = float(np.sum(resid**2) / dof)
    hops = [
        float(np.median(np.diff(r.window_times_s)))
        for r in results
        if len(r.window_times_s) > 1
    ]
    inflate = max([1.0] + [params.window_s / h for h in hops if h > 0])
    cov = sigma2 * np.linalg.inv(x.T @ x) * inflate * _small_sample_factor(dof) ** 2
    drift = float(coef[n_take])
    out = []
    for k, r in enumerate(results):
        rk = resid[kk == k]
        rms_ms = float(np.sqrt(np.mean(rk**2))) * 1e3 if rk.shape[0] else math.nan
        if rms_ms > params.max_residual_ms:
            raise _refuse(
                f"joint tape fit: residual RMS {rms_ms:.3f} ms exceeds "
                f"{params.max_residual_ms} ms; the takes disagree on the tape's clock",
                r.take,
                r.dat,
            )
        offset = float(coef[k]) + (1.0 + drift) * r.acoustic_delay_s
        out.append(
            replace(
                r,
                offset_s=offset,
                drift_ppm=drift * 1e6,
                offset_se_s=float(np.sqrt(cov[k, k])),
                drift_se_ppm=float(np.sqrt(cov[n_take, n_take])) * 1e6,
                residual_rms_ms=rms_ms,
            )
        )
    return tuple(out)
