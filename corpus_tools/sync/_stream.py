"""Streaming filters: the take's and the tape's speech envelopes and the kept windows.

Read :func:`_read_video` first: it streams the take once into its envelope
(:class:`_Envelope`) and the correlation windows (:class:`_Windows`) at the mid rate
(:func:`_mid_rate`); :func:`_source_envelope` does the envelope of a whole tape. All
filters are linear-phase and centred (no delay).
"""

from __future__ import annotations

import functools
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import soxr
from scipy import fft as sfft

from corpus_tools.sync._audio import AudioSource, _mono
from corpus_tools.sync._design import firwin
from corpus_tools.sync._params import _SUBWINDOWS, BLOCK_FRAMES, SyncParams


@functools.lru_cache(maxsize=16)
def _ols_plan(h_bytes: bytes, n_taps: int) -> tuple[int, np.ndarray]:
    """FFT size and filter spectrum (complex64) for :func:`_conv_valid`."""
    h = np.frombuffer(h_bytes, dtype=np.float32)
    n = max(4096, 1 << (8 * n_taps - 1).bit_length())
    return n, sfft.rfft(h, n).astype(np.complex64)


def _conv_valid(u: np.ndarray, h: np.ndarray) -> np.ndarray:
    """``np.convolve(u, h, "valid")`` in float32 by overlap-save with batched FFTs.

    ``out[v] = sum_k h[k] u[v + len(h) - 1 - k]``. All blocks of one call go through one
    2-D ``rfft``/``irfft`` pair (cheaper here than ``scipy.signal.oaconvolve``
    on the long streams of the envelope).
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
    48 kHz audio and a 4 kHz band) and the FIRs run there, on a quarter of the samples.
    Squaring at the mid rate aliases only sum frequencies (up to twice the band's top
    edge), folded to at least ``mid rate - 2 * top edge`` (4 kHz here), far from the
    80 Hz the low-pass keeps.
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
        bp = firwin(taps, [lo, min(hi, 0.45 * rm)], fs=rm, pass_zero=False)
        q = rm // params.coarse_rate_hz
        lp = firwin(8 * q + 1, params.coarse_cutoff_hz, fs=rm, window=("kaiser", 8.0))
        rc = params.coarse_rate_hz
        hp = firwin(int(2 * rc) | 1, 3.0, fs=rc, pass_zero=False)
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
