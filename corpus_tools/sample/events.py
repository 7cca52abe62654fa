"""Non-speech sounds of a real session, false starts, and where a sound begins and ends.

Between prompts a speaker breathes, smacks the lips, coughs now and then, and the chair
creaks; sometimes a reading stops after a syllable or two and starts again. Each maker
here returns a :class:`Sound`: the source signal (48 kHz, the level of the speech items,
whose peak is 0.5) and the mouth opening and lip rounding that go with it, sample by
sample, so that the audio and the lip markers tell the same story:

* **breath** (inhale): 0.25-0.5 s of band-passed noise through a neutral vocal tract,
  22-30 dB below the speech's active level; the mouth opens a little (0.03-0.1) for
  half of them (mouth breathing), not at all for the rest (nose);
* **smack** (lip click): the lips part briefly (opening 0.05-0.12 over 50-90 ms) and two
  or three clicks of 1-3 ms sound as they separate, 10-20 dB below the speech peak;
* **cough**: a broadband burst through an open tract (F1 600-800 Hz), 10 ms attack and an
  exponential decay (tau 60-120 ms), sometimes a second weaker one; as loud as speech;
  the mouth opens wide (0.45-0.75) 60 ms before and closes 100 ms after;
* **creak** (chair): stick-slip impulses 5-25 ms apart ringing three wood resonances
  (250-1400 Hz), 0.2-0.6 s, 10-20 dB below the speech peak; the mouth does not move.

:func:`sound_span` is the one definition of a sound's onset and offset that the truth
uses for readings and noises alike: the first and last sample at which the clean sound's
5 ms RMS envelope is within :data:`SPAN_FLOOR_DB` of its loudest 5 ms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from corpus_tools.sample.speech import SpeechItem

NOISE_KINDS = ("breath", "smack", "cough", "creak")
SPAN_FLOOR_DB = -30.0
"""A sound spans the samples whose 5 ms RMS envelope is within this of its loudest."""
SPEECH_ACTIVE_RMS = 0.12
"""Approximate active RMS of a speech item (peak 0.5): the reference of noise levels."""
_SPAN_WINDOW_S = 0.005


@dataclass(frozen=True)
class Sound:
    """A sound and the mouth that made it: ``(n,)`` float arrays at one rate.

    Attributes
    ----------
    signal
        Source signal (float32); silent padding around the sound is allowed.
    opening, rounding
        Mouth opening in [0, 1] and lip rounding in [-1, 1]; 0 at both ends.
    """

    signal: np.ndarray
    opening: np.ndarray
    rounding: np.ndarray


def sound_span(x: np.ndarray, rate_hz: int) -> tuple[int, int]:
    """Onset and offset (samples, offset exclusive) of the sound in ``x``.

    Method: the RMS of ``x`` over a centred 5 ms window at every sample; the span runs
    from the first to the last sample where it reaches :data:`SPAN_FLOOR_DB` (-30 dB)
    of its maximum. ``(0, 0)`` for silence.
    """
    x = np.asarray(x, np.float64)
    w = max(1, round(_SPAN_WINDOW_S * rate_hz))
    energy = signal.oaconvolve(x * x, np.ones(w) / w, mode="same")
    top = float(energy.max()) if energy.size else 0.0
    if top <= 0:
        return 0, 0
    above = np.flatnonzero(energy >= top * 10 ** (SPAN_FLOOR_DB / 10))
    return int(above[0]), int(above[-1]) + 1


def _sin_window(n: int, power: float = 2.0) -> np.ndarray:
    return np.sin(np.pi * (np.arange(n) + 0.5) / n) ** power if n > 0 else np.zeros(0)


def _resonators(
    x: np.ndarray, rate_hz: int, freqs: np.ndarray, bws: np.ndarray
) -> np.ndarray:
    """Cascade of fixed two-pole resonators, unity gain at DC."""
    y = x
    for f, bw in zip(freqs, bws, strict=True):
        r = np.exp(-np.pi * bw / rate_hz)
        c = 2 * r * np.cos(2 * np.pi * f / rate_hz)
        y = signal.lfilter([1 - c + r * r], [1, -c, r * r], y)
    return y


def _mouth(n: int, spans: list[tuple[int, int, float]]) -> np.ndarray:
    """Opening ``(n,)``: a ``sin^2`` bump of each height over each ``[a, b)``."""
    out = np.zeros(n)
    for a, b, h in spans:
        a, b = max(0, a), min(n, b)
        if b > a:
            out[a:b] = np.maximum(out[a:b], h * _sin_window(b - a))
    return out


def _finish(x: np.ndarray, opening: np.ndarray) -> Sound:
    return Sound(
        x.astype(np.float32), opening.astype(np.float32), np.zeros(x.shape[0], np.float32)
    )


def breath(rng: np.random.Generator, rate_hz: int) -> Sound:
    """An inhale: noise through a neutral tract, 22-30 dB below speech (see module)."""
    dur = rng.uniform(0.25, 0.5)
    pad = round(0.03 * rate_hz)
    n_b = round(dur * rate_hz)
    noise = rng.standard_normal(n_b)
    sos = signal.butter(2, (300.0, 3500.0), "bandpass", fs=rate_hz, output="sos")
    noise = signal.sosfilt(sos, noise)
    noise = _resonators(
        noise,
        rate_hz,
        np.array([rng.uniform(450, 650), rng.uniform(1300, 1700), 2500.0]),
        np.array([300.0, 400.0, 500.0]),
    )
    # Inhale swells and fades: fast-ish rise, longer fall.
    rise = rng.uniform(0.3, 0.45)
    u = (np.arange(n_b) + 0.5) / n_b
    env = np.where(
        u < rise,
        np.sin(0.5 * np.pi * u / rise),
        np.cos(0.5 * np.pi * (u - rise) / (1 - rise)),
    )
    body = noise * env**1.5
    rms = float(np.sqrt(np.mean(body**2))) or 1.0
    body *= SPEECH_ACTIVE_RMS * 10 ** (-rng.uniform(22.0, 30.0) / 20) / rms
    x = np.concatenate([np.zeros(pad), body, np.zeros(pad)])
    height = rng.uniform(0.03, 0.1) if rng.random() < 0.5 else 0.0
    opening = _mouth(x.shape[0], [(pad // 2, pad + n_b, height)])
    return _finish(x, opening)


def smack(rng: np.random.Generator, rate_hz: int) -> Sound:
    """A lip click: the lips part briefly and click as they separate (see module)."""
    n_open = round(rng.uniform(0.05, 0.09) * rate_hz)
    n = n_open + round(0.02 * rate_hz)
    x = np.zeros(n)
    t0 = round(0.25 * n_open)  # the lips separate a quarter into the gesture
    peak = 0.5 * 10 ** (-rng.uniform(10.0, 20.0) / 20)
    sos = signal.butter(
        2, rng.uniform(1500.0, 3000.0), "highpass", fs=rate_hz, output="sos"
    )
    for k in range(int(rng.integers(2, 4))):
        m = round(rng.uniform(0.001, 0.003) * rate_hz)
        click = signal.sosfilt(sos, rng.standard_normal(m)) * np.exp(
            -np.arange(m) / (0.0005 * rate_hz)
        )
        at = t0 + round(k * rng.uniform(0.003, 0.006) * rate_hz)
        x[at : at + m] += click[: max(0, n - at)] / (1.0 + 0.5 * k)
    x *= peak / (np.max(np.abs(x)) or 1.0)
    opening = _mouth(n, [(0, n_open, rng.uniform(0.05, 0.12))])
    return _finish(x, opening)


def cough(rng: np.random.Generator, rate_hz: int) -> Sound:
    """One or two cough bursts, as loud as speech, mouth wide open (see module)."""
    pre, post = round(0.06 * rate_hz), round(0.1 * rate_hz)
    bursts = [1.0] if rng.random() < 0.6 else [1.0, rng.uniform(0.4, 0.7)]
    pieces = []
    for amp in bursts:
        n_b = round(rng.uniform(0.2, 0.32) * rate_hz)
        t = np.arange(n_b) / rate_hz
        attack = np.minimum(1.0, t / 0.01)
        env = attack * np.exp(-t / rng.uniform(0.06, 0.12))
        env *= _sin_window(n_b, 0.2)  # ends at zero
        noise = rng.standard_normal(n_b) * env
        tract = _resonators(
            noise,
            rate_hz,
            np.array(
                [rng.uniform(600, 800), rng.uniform(1100, 1600), rng.uniform(2300, 2800)]
            ),
            np.array([200.0, 250.0, 350.0]),
        )
        hp = signal.butter(2, 250.0, "highpass", fs=rate_hz, output="sos")
        pieces.append(amp * signal.sosfilt(hp, tract + 0.3 * noise))
        pieces.append(np.zeros(round(rng.uniform(0.08, 0.15) * rate_hz)))
    body = np.concatenate(pieces[:-1])
    body *= rng.uniform(0.35, 0.5) / (np.max(np.abs(body)) or 1.0)
    x = np.concatenate([np.zeros(pre), body, np.zeros(post)])
    opening = np.zeros(x.shape[0])
    h = rng.uniform(0.45, 0.75)
    ramp = np.minimum(
        1.0, np.minimum(np.arange(x.shape[0]) / pre, np.arange(x.shape[0])[::-1] / post)
    )
    opening = h * (0.5 - 0.5 * np.cos(np.pi * ramp))
    return _finish(x, opening)


def creak(rng: np.random.Generator, rate_hz: int) -> Sound:
    """A chair creak: stick-slip impulses ringing wood resonances (see module)."""
    n_c = round(rng.uniform(0.2, 0.6) * rate_hz)
    pad = round(0.02 * rate_hz)
    imp = np.zeros(n_c)
    t = rng.uniform(0.0, 0.005) * rate_hz
    while t < n_c:
        imp[int(t)] = rng.uniform(0.5, 1.0) * (1 if rng.random() < 0.5 else -1)
        t += rng.uniform(0.005, 0.025) * rate_hz
    imp *= _sin_window(n_c, 1.0)
    freqs = np.sort(rng.uniform(250.0, 1400.0, 3))
    rings = sum(
        _resonators(imp, rate_hz, np.array([f]), np.array([rng.uniform(20.0, 60.0)]))
        for f in freqs
    )
    body = np.asarray(rings) * _sin_window(n_c, 0.3)
    body *= 0.5 * 10 ** (-rng.uniform(10.0, 20.0) / 20) / (np.max(np.abs(body)) or 1.0)
    x = np.concatenate([np.zeros(pad), body, np.zeros(pad)])
    return _finish(x, np.zeros(x.shape[0]))


MAKERS = {"breath": breath, "smack": smack, "cough": cough, "creak": creak}


def false_start(item: SpeechItem, rng: np.random.Generator) -> Sound:
    """The first part of a reading, broken off: the speaker stops and closes the mouth.

    The reading stops after ``0.25 s`` to ``min(1.0 s, 60 %)`` of the item's length with
    a 30 ms fade; the mouth closes over the next 60-100 ms.
    """
    rate = item.rate_hz
    n = item.signal.shape[0]
    length = rng.uniform(0.25, max(0.26, min(1.0, 0.6 * n / rate)))
    cut = min(n, round(length * rate))
    fade = min(cut, round(0.03 * rate))
    x = np.asarray(item.signal[:cut], np.float64).copy()
    x[cut - fade :] *= np.cos(0.5 * np.pi * (np.arange(fade) + 1) / fade)
    close = round(rng.uniform(0.06, 0.1) * rate)
    down = 0.5 + 0.5 * np.cos(np.pi * (np.arange(close) + 1) / close)
    o = np.concatenate([item.opening[:cut], item.opening[cut - 1] * down])
    r = np.concatenate([item.rounding[:cut], item.rounding[cut - 1] * down])
    x = np.concatenate([x, np.zeros(close)])
    return Sound(x.astype(np.float32), o.astype(np.float32), r.astype(np.float32))
