"""How the camera microphone and the DAT recorder hear a source, and on which clock.

The sample session puts its source speech on the session timeline (timecode/video time):
source sample ``i`` sounds at timeline time ``i / rate_hz``. Two recorders hear it:

* the **camera mic** is on the video clock (the DV audio is locked to the frames), far from
  the speaker: band-limited, quieter, noisier, optionally reverberant and late;
* the **DAT** runs on its own free-running crystal. Its sample ``j`` lies at timeline time
  ``start_s + j / (rate_hz * (1 + drift_ppm * 1e-6))``. Its two channels are an overhead
  cardioid (ch0) and a chest omni (ch1), with different colour and noise.

From that clock model a take whose first DV frame is at timeline time ``t_k`` sits at DAT
time ``offset_s = (t_k - start_s) * (1 + drift)`` (:func:`dat_offset_s`), and a video time
``t_video`` of that take maps to DAT time ``offset_s + (1 + drift) * t_video``. This is the
ground truth the sync stage is tested against, so the renderer must keep time far better
than the 0.25 ms / 0.5 ppm the sync is held to:

* the fractional start and every fixed delay are windowed-sinc fractional delays;
* the drift is rendered by soxr at the exact non-integer rate ratio (its timing error,
  measured in the tests, is below 1e-3 samples over minutes);
* all colouring (band limits, chest/overhead response) is linear-phase FIR with its delay
  compensated, so it changes the spectrum but not the timing. Only the reverberant tail and
  an explicit ``delay_s`` arrive late, as in a room; the direct sound keeps the timing.

Everything streams: ``iter_camera_mic`` and ``iter_dat`` read the source by slices (a
``numpy.memmap`` of a 60-minute source is fine) and yield blocks, so rendering a long
session holds a few blocks in memory, not copies of the recording. ``render_camera_mic``
and ``render_dat`` are the whole-array conveniences and give exactly the same samples.

Noise levels are set against the *active* level of the source (:func:`active_rms`: RMS over
20 ms frames within 40 dB of the loudest), times the channel gain: an ``snr_db`` of 0 means
noise as loud as the speech while the speaker talks, whatever the pauses between items.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import soxr
from scipy import signal

DEFAULT_BLOCK_FRAMES = 1 << 18
_FRAC_HALF = 32  # half-length (taps) of the windowed-sinc fractional delay
_FRAC_BETA = 9.0  # Kaiser window parameter of that sinc
_DAT_GAINS = (0.9, 0.6)  # overhead cardioid, chest omni
_DAT_CH1_EXTRA_NOISE_DB = 6.0  # the chest omni is the noisier channel

HARD_CAMERA_ROOMS: dict[str, dict[str, object]] = {
    name: {
        "snr_db": snr,
        "band_hz": (300.0, 3400.0),
        "rt60_s": rt60,
        "drr_db": drr,
        "drr_band_hz": (300.0, 3400.0),
    }
    for name, (drr, rt60, snr) in {
        "near": (-8.0, 0.3, 20.0),
        "far": (-14.0, 0.2, 15.0),
        "far_live": (-14.0, 0.5, 15.0),
        "too_far": (-26.0, 0.5, 15.0),
    }.items()
}
"""Keyword sets of :func:`iter_camera_mic` for the sync's hard cases: an on-camera mic a
few metres from the speaker in an ordinary room (direct-to-reverberant ratio within the
telephone band, RT60 0.2-0.5 s, a band-limited capsule and 15-20 dB of noise). ``far``
and ``far_live`` are the worst the sync must handle (-14 dB); ``too_far`` lies beyond it
and must be refused with its measured cause."""


def dat_offset_s(take_start_s: float, start_s: float, drift_ppm: float) -> float:
    """DAT time (s, on the DAT's own clock) of a take's first DV frame.

    Parameters
    ----------
    take_start_s
        Timeline time of the take's first DV frame (s).
    start_s
        Timeline time of DAT sample 0 (s).
    drift_ppm
        DAT clock rate error (ppm): the DAT counts ``1 + drift_ppm * 1e-6`` of its
        seconds per timeline second.
    """
    return (take_start_s - start_s) * (1.0 + drift_ppm * 1e-6)


def _read(source: np.ndarray, start: int, stop: int) -> np.ndarray:
    """``source[start:stop]`` as float64, zeros outside the source (silence)."""
    n = source.shape[0]
    out = np.zeros(stop - start)
    lo, hi = max(start, 0), min(stop, n)
    if hi > lo:
        out[lo - start : hi - start] = source[lo:hi]
    return out


def _frac_kernel(frac: float) -> tuple[np.ndarray, int]:
    """Kernel ``h`` and centre ``c`` with ``sum_k h[k] x[i + c - k] = x(i + frac)``."""
    h = _FRAC_HALF
    k = np.arange(2 * h)
    t = h - k - frac  # offset of tap k from the wanted instant, in samples
    w = np.i0(_FRAC_BETA * np.sqrt(np.clip(1.0 - (t / h) ** 2, 0.0, 1.0))) / np.i0(
        _FRAC_BETA
    )
    return np.sinc(t) * w, h


def _fir_stream(
    source: np.ndarray,
    kernel: np.ndarray,
    centre: int,
    shift_samples: float,
    n_out: int,
    block_frames: int,
) -> Iterator[np.ndarray]:
    """Yield ``y[i] = (kernel * x)(i + shift_samples)`` for ``i < n_out`` in blocks.

    ``kernel[centre]`` is the tap at lag 0. The fractional part of the shift is folded
    into the kernel as a windowed-sinc delay, so the output is exact to the sinc's accuracy.
    """
    n0 = math.floor(shift_samples)
    frac_k, frac_c = _frac_kernel(shift_samples - n0)
    h = np.convolve(frac_k, kernel)
    c = frac_c + centre
    taps = h.shape[0]
    for a in range(0, n_out, block_frames):
        b = min(a + block_frames, n_out)
        first = a + n0 + c - (taps - 1)
        u = _read(source, first, b + n0 + c)
        yield signal.oaconvolve(u, h, mode="valid")


def active_rms(
    source: np.ndarray,
    rate_hz: int,
    *,
    frame_s: float = 0.02,
    floor_db: float = -40.0,
    block_frames: int = DEFAULT_BLOCK_FRAMES,
) -> float:
    """RMS of a source while it is active (the speech level, pauses excluded).

    The source is cut into ``frame_s`` frames; frames within ``floor_db`` of the loudest
    frame count as active. Reads the source in blocks (a memmap is fine).
    """
    frame = max(1, round(frame_s * rate_hz))
    block = max(frame, block_frames // frame * frame)
    energies = []
    for a in range(0, source.shape[0], block):
        x = np.asarray(source[a : a + block], dtype=np.float64)
        m = x.shape[0] // frame
        if m:
            energies.append(np.mean(x[: m * frame].reshape(m, frame) ** 2, axis=1))
    if not energies:
        return 0.0
    e = np.concatenate(energies)
    top = e.max()
    if top <= 0:
        return 0.0
    return float(np.sqrt(np.mean(e[e >= top * 10 ** (floor_db / 10)])))


def _noise_filter(rate_hz: int, kind: str) -> tuple[np.ndarray, float]:
    """Colouring filter (sos) for a noise kind and its RMS gain on white noise."""
    if kind == "white":
        sos = signal.butter(1, 0.45 * rate_hz, "lowpass", fs=rate_hz, output="sos")
    elif kind == "pink":  # -6 dB/octave above 300 Hz: rumble-heavy body/room noise
        sos = signal.butter(1, 300.0, "lowpass", fs=rate_hz, output="sos")
    elif kind == "camera":  # hiss plus camera mechanism hum around 1 kHz
        sos = signal.butter(1, 3000.0, "lowpass", fs=rate_hz, output="sos")
    else:
        raise ValueError(kind)
    imp = np.zeros(rate_hz)
    imp[0] = 1.0
    gain = float(np.sqrt(np.sum(signal.sosfilt(sos, imp) ** 2)))
    return sos, gain


class _Noise:
    """Coloured Gaussian noise of a given RMS, drawn block by block from one generator."""

    def __init__(self, rng: np.random.Generator, rate_hz: int, kind: str, rms: float):
        self.rng = rng
        self.sos, g = _noise_filter(rate_hz, kind)
        self.scale = rms / g if g > 0 else 0.0
        self.zi = np.zeros((self.sos.shape[0], 2))

    def draw(self, n: int) -> np.ndarray:
        w = self.rng.standard_normal(n)
        y, self.zi = signal.sosfilt(self.sos, w, zi=self.zi)
        return y * self.scale


def _bandpass_kernel(rate_hz: int, band_hz: tuple[float, float]) -> np.ndarray:
    """Linear-phase band-pass FIR (odd length, centre in the middle)."""
    lo, hi = band_hz
    taps = int(8 * rate_hz / max(lo, 20.0)) | 1  # transition about lo/2 wide
    return signal.firwin(taps, [lo, hi], pass_zero=False, fs=rate_hz, window="hann")


def _reverb_kernel(
    rate_hz: int,
    rng: np.random.Generator,
    rt60_s: float,
    drr_db: float,
    drr_band_hz: tuple[float, float] | None = None,
) -> np.ndarray:
    """Room impulse response: the direct sound at lag 0, then a decaying noise tail.

    The tail starts 3 ms after the direct sound, decays by 60 dB in ``rt60_s`` and carries
    ``-drr_db`` dB of the direct sound's energy; it is low-passed (air, walls) so the room
    darkens the sound as a real one does. Without ``drr_band_hz`` the energies are
    full-band; since the tail is dark and the direct sound is a flat impulse, the ratio
    within the speech band is then about 5 dB lower than ``drr_db``. With
    ``drr_band_hz`` both energies are measured within that band (the ratio a listener
    or a band-limited correlation sees; the usual definition for a real room, whose
    direct and reverberant sound have similar spectra).
    """
    n = max(2, round(rt60_s * rate_hz))
    t = np.arange(n) / rate_hz
    tail = rng.standard_normal(n) * np.exp(-3.0 * np.log(10.0) * t / rt60_s)
    tail[: round(0.003 * rate_hz)] = 0.0
    tail = signal.sosfilt(signal.butter(1, 4000.0, fs=rate_hz, output="sos"), tail)
    if drr_band_hz is None:
        energy, direct = np.sum(tail**2), 1.0
    else:  # Parseval over the band's bins: the unit impulse has |X_k| = 1
        f = np.fft.rfftfreq(n, 1.0 / rate_hz)
        inband = (f >= drr_band_hz[0]) & (f <= drr_band_hz[1])
        energy = float(np.sum(np.abs(np.fft.rfft(tail)[inband]) ** 2))
        direct = float(np.count_nonzero(inband))
    tail *= np.sqrt(direct * 10 ** (-drr_db / 10) / energy) if energy > 0 else 0.0
    tail[0] = 1.0
    return tail


def iter_camera_mic(
    source: np.ndarray,
    rate_hz: int,
    rng: np.random.Generator,
    *,
    start_s: float = 0.0,
    duration_s: float | None = None,
    snr_db: float = 20.0,
    band_hz: tuple[float, float] = (150.0, 5000.0),
    gain: float = 0.25,
    rt60_s: float = 0.0,
    drr_db: float = 0.0,
    delay_s: float = 0.0,
    reference_rms: float | None = None,
    block_frames: int = DEFAULT_BLOCK_FRAMES,
    drr_band_hz: tuple[float, float] | None = None,
) -> Iterator[np.ndarray]:
    """Yield the camera mic's recording of ``source`` in ``(block_frames,)`` float32 blocks.

    Output sample ``i`` is at timeline time ``start_s + i / rate_hz`` (the video clock),
    so a DV audio track that starts at a frame at ``t_k`` is ``start_s=t_k``.

    Parameters
    ----------
    source
        ``(n,)`` source on the timeline (array or memmap), sample ``i`` at ``i / rate_hz``.
    rate_hz
        Sample rate of source and output (Hz).
    rng
        Draws the room's tail, then the noise (sequentially: the recording does not
        depend on ``block_frames``).
    start_s, duration_s
        Timeline span of the output (s); ``duration_s=None`` runs to the end of the source.
    snr_db
        Active speech level (times ``gain``) over the noise RMS (dB).
    band_hz
        Pass band (Hz) of the linear-phase FIR that models the small camera capsule.
    gain
        Level of the camera mic relative to the source (it is far away).
    rt60_s, drr_db
        Reverberation time (s; 0 = none) and direct-to-reverberant energy ratio (dB).
    drr_band_hz
        Band (Hz) within which ``drr_db`` holds (``None``: full band, the sample
        session's historical definition); see :data:`HARD_CAMERA_ROOMS`.
    delay_s
        Extra constant acoustic delay (s), e.g. 2.9 ms per metre of extra distance.
    reference_rms
        Active RMS of the source if already known (skips one pass of :func:`active_rms`).
    block_frames
        Samples per yielded block (the last one is shorter).
    """
    if duration_s is None:
        duration_s = source.shape[0] / rate_hz - start_s
    n_out = max(0, round(duration_s * rate_hz))
    if reference_rms is None:
        reference_rms = active_rms(source, rate_hz)
    kernel = _bandpass_kernel(rate_hz, band_hz)
    centre = (kernel.shape[0] - 1) // 2
    if rt60_s > 0:
        room = _reverb_kernel(rate_hz, rng, rt60_s, drr_db, drr_band_hz)
        kernel = np.convolve(room, kernel)
    noise = _Noise(rng, rate_hz, "camera", gain * reference_rms * 10 ** (-snr_db / 20))
    shift = (start_s - delay_s) * rate_hz
    for block in _fir_stream(source, kernel, centre, shift, n_out, block_frames):
        yield (gain * block + noise.draw(block.shape[0])).astype(np.float32)


def render_camera_mic(
    source: np.ndarray,
    rate_hz: int,
    rng: np.random.Generator,
    *,
    snr_db: float = 20.0,
    band_hz: tuple[float, float] = (150.0, 5000.0),
    gain: float = 0.25,
    rt60_s: float = 0.0,
    delay_s: float = 0.0,
    drr_db: float = 0.0,
) -> np.ndarray:
    """The camera mic's recording of the whole source: ``(n,)`` float32 on the video clock.

    Same samples as :func:`iter_camera_mic` with ``start_s=0`` over the source's length;
    see there for the parameters.
    """
    blocks = list(
        iter_camera_mic(
            source,
            rate_hz,
            rng,
            snr_db=snr_db,
            band_hz=band_hz,
            gain=gain,
            rt60_s=rt60_s,
            drr_db=drr_db,
            delay_s=delay_s,
        )
    )
    return np.concatenate(blocks) if blocks else np.zeros(0, np.float32)


def _dat_kernels(rate_hz: int) -> tuple[np.ndarray, int]:
    """Linear-phase colouring of the two DAT channels: ``(2, taps)`` and the centre tap.

    ch0, overhead cardioid: flat with a 90 Hz high-pass. ch1, chest omni: body-shadowed,
    bright frequencies rolled off (-10 dB at 4 kHz, -20 dB at 10 kHz), 60 Hz high-pass.
    """
    taps = 2047
    nyq = rate_hz / 2
    f = np.array([0, 40, 90, 140, nyq])
    ch0 = signal.firwin2(taps, f, [0, 0, 0.7, 1, 1], fs=rate_hz)
    f1 = np.array([0, 30, 60, 100, 1000, 4000, 10000, nyq])
    ch1 = signal.firwin2(taps, f1, [0, 0, 0.7, 1, 1, 0.32, 0.1, 0.05], fs=rate_hz)
    return np.stack([ch0, ch1]), (taps - 1) // 2


def iter_dat(
    source: np.ndarray,
    rate_hz: int,
    rng: np.random.Generator,
    *,
    start_s: float,
    drift_ppm: float,
    duration_s: float,
    snr_db: float = 40.0,
    reference_rms: float | None = None,
    block_frames: int = DEFAULT_BLOCK_FRAMES,
) -> Iterator[np.ndarray]:
    """Yield the DAT recording of ``source`` in ``(block_frames, 2)`` float32 blocks.

    DAT sample ``j`` is at timeline time ``start_s + j / (rate_hz * (1 + drift_ppm*1e-6))``:
    the source is coloured per channel (linear phase), advanced by the fractional start
    with a windowed sinc, then resampled by soxr (VHQ) at the exact ratio
    ``1 + drift_ppm*1e-6``; noise is added on the DAT clock.

    Parameters
    ----------
    source
        ``(n,)`` source on the timeline (array or memmap); silence outside it.
    rate_hz
        Nominal rate of source and DAT (Hz).
    rng
        Draws the noise (through one child generator per channel, so the recording does
        not depend on ``block_frames``).
    start_s
        Timeline time of DAT sample 0 (s); may be negative.
    drift_ppm
        DAT clock error (ppm), positive when the DAT runs fast.
    duration_s
        Length of the tape in DAT seconds: ``round(duration_s * rate_hz)`` samples.
    snr_db
        Active speech level (times the channel gain) over the noise RMS (dB) on ch0; the
        chest omni ch1 has 6 dB more, low-pitched noise.
    reference_rms
        Active RMS of the source if already known.
    block_frames
        Frames per yielded block (the last one is shorter).
    """
    m = max(0, round(duration_s * rate_hz))
    if reference_rms is None:
        reference_rms = active_rms(source, rate_hz)
    ratio = 1.0 + drift_ppm * 1e-6
    kernels, centre = _dat_kernels(rate_hz)
    level = [g * reference_rms * 10 ** (-snr_db / 20) for g in _DAT_GAINS]
    # One child generator per channel: the noise does not depend on the block size.
    rng0, rng1 = rng.spawn(2)
    noises = (
        _Noise(rng0, rate_hz, "white", level[0]),
        _Noise(rng1, rate_hz, "pink", level[1] * 10 ** (_DAT_CH1_EXTRA_NOISE_DB / 20)),
    )
    gains = np.array(_DAT_GAINS)
    # Source samples needed: m DAT samples span m / ratio timeline samples, plus a margin
    # beyond the resampler's filter length so the last samples are not faded by its flush.
    n_in = math.ceil(m / ratio) + 8192
    shift = start_s * rate_hz
    streams = [
        _fir_stream(source, kernels[c], centre, shift, n_in, block_frames) for c in (0, 1)
    ]
    resampler = soxr.ResampleStream(
        float(rate_hz), rate_hz * ratio, 2, dtype="float64", quality="VHQ"
    )
    buf = np.zeros((0, 2))
    n_done = 0

    def emit(y: np.ndarray) -> np.ndarray:
        y = y * gains
        y[:, 0] += noises[0].draw(y.shape[0])
        y[:, 1] += noises[1].draw(y.shape[0])
        return y.astype(np.float32)

    for b0, b1 in zip(*streams, strict=True):
        out = resampler.resample_chunk(np.stack([b0, b1], axis=1), last=False)
        buf = np.concatenate([buf, out]) if buf.shape[0] else out
        while buf.shape[0] >= block_frames and n_done < m:
            take = min(block_frames, m - n_done)
            yield emit(buf[:take])
            buf = buf[take:]
            n_done += take
        if n_done >= m:
            return
    buf = np.concatenate([buf, resampler.resample_chunk(np.zeros((0, 2)), last=True)])
    while n_done < m:
        take = min(block_frames, m - n_done)
        y = buf[:take]
        if y.shape[0] < take:  # the tape ran on past the source: silence
            y = np.concatenate([y, np.zeros((take - y.shape[0], 2))])
        yield emit(y)
        buf = buf[take:]
        n_done += take


def render_dat(
    source: np.ndarray,
    rate_hz: int,
    rng: np.random.Generator,
    *,
    start_s: float,
    drift_ppm: float,
    duration_s: float,
    snr_db: float = 40.0,
) -> np.ndarray:
    """The whole DAT recording: ``(m, 2)`` float32 (ch0 overhead cardioid, ch1 chest omni).

    Same samples as :func:`iter_dat`; see there for the parameters and the clock model.
    """
    blocks = list(
        iter_dat(
            source,
            rate_hz,
            rng,
            start_s=start_s,
            drift_ppm=drift_ppm,
            duration_s=duration_s,
            snr_db=snr_db,
        )
    )
    return np.concatenate(blocks) if blocks else np.zeros((0, 2), np.float32)
