"""Synthetic speech for the sample session: a source signal plus its articulation drives.

The sample generator needs material that behaves like read speech for every stage that
listens to it: the sync stage cross-correlates two recordings of it (so it must have
broadband, non-periodic structure that gives one clear correlation peak), and the motion
capture generator moves the jaw and lips with it (so the mouth opening must follow the
syllables and be closed before and after each item, as the speaker does in the studio).

The synthesis is a small source-filter model, not a vocoder of real speech: a glottal pulse
train with jittered F0 (about 100-220 Hz) and aspiration noise drives a cascade of three
formant resonators whose targets move from syllable to syllable; stop bursts and fricative
noise make unvoiced onsets; the items of each category have the durations and syllable
counts of the ATR inventory's categories.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from corpus_tools.sample.text import Spoken, write_kana

CATEGORIES = ("sentence", "word", "syllable", "digit_alpha")

#: Vowel targets: F1, F2, F3 (Hz), jaw/mouth opening (0-1), lip rounding (-1 spread .. +1).
_VOWELS: dict[str, tuple[float, float, float, float, float]] = {
    "a": (800.0, 1250.0, 2600.0, 1.00, 0.0),
    "i": (300.0, 2300.0, 3000.0, 0.30, -0.8),
    "u": (350.0, 1300.0, 2400.0, 0.35, 0.4),
    "e": (500.0, 1900.0, 2650.0, 0.65, -0.4),
    "o": (500.0, 900.0, 2500.0, 0.60, 0.9),
}
_VOWEL_NAMES = tuple(_VOWELS)
#: Onset kinds: no consonant, stop (lips/tongue closed, then a burst), fricative, nasal.
_ONSETS = ("none", "stop", "fricative", "nasal")
_ONSET_P = (0.25, 0.35, 0.25, 0.15)
_ASPIRATION_DB = -18.0  # breath noise in the vowels, re the harmonic part
_F0_WANDER = 0.06  # slow random F0 wander (relative standard deviation)
_JITTER = 0.02  # relative period-to-period F0 jitter (standard deviation)
_ONSET_DB = -10.0  # stop bursts and fricatives, re the vowels
_FRAME_S = 0.005  # formant trajectories are updated every 5 ms
_PEAK = 0.5


@dataclass(frozen=True)
class SpeechItem:
    """One synthetic utterance and the articulation that produced it.

    Attributes
    ----------
    signal
        ``(n,)`` float32, the source speech at ``rate_hz``, peak 0.5.
    opening
        ``(n,)`` float32 in [0, 1], jaw/mouth opening (0 = closed); 0 at both ends.
    rounding
        ``(n,)`` float32 in [-1, 1], lip rounding (+) or spreading (-); 0 at both ends.
    rate_hz
        Sample rate of all three arrays (Hz).
    text
        What was said, in kana (:func:`corpus_tools.sample.text.write_kana`).
    """

    signal: np.ndarray
    opening: np.ndarray
    rounding: np.ndarray
    rate_hz: int
    text: str = ""

    @property
    def duration_s(self) -> float:
        """Length of the item in seconds."""
        return self.signal.shape[0] / self.rate_hz


@dataclass(frozen=True)
class _Syllable:
    start_s: float
    onset_s: float  # length of the consonant onset
    nucleus_s: float  # length of the voiced vowel
    onset: str
    vowel: str
    f0_scale: float
    f0_glide: float  # pitch at the syllable's end over its start
    pause_before: bool = False


def _plan(category: str, rng: np.random.Generator) -> tuple[float, list[_Syllable]]:
    """Choose an item's length and place its syllables (and pauses) in it."""
    if category == "sentence":
        total = rng.uniform(2.0, 4.0)
        n_syl = int(np.clip(round(total * rng.uniform(4.0, 6.0)), 8, 20))
    elif category == "word":
        total = rng.uniform(0.5, 1.2)
        n_syl = int(rng.integers(2, 6))
    elif category == "syllable":
        total = rng.uniform(0.25, 0.5)
        n_syl = 1
    elif category == "digit_alpha":
        total = rng.uniform(0.3, 0.8)
        n_syl = int(rng.integers(1, 4))
    else:
        raise ValueError(f"unknown category {category!r}; expected one of {CATEGORIES}")
    lead = rng.uniform(0.04, 0.08)
    trail = rng.uniform(0.04, 0.08)
    # Pauses between words: sentences group syllables into words of 1-4 syllables.
    pauses = np.zeros(n_syl)
    if category == "sentence":
        i = int(rng.integers(1, 5))
        while i < n_syl:
            if rng.random() < 0.4:
                pauses[i] = rng.uniform(0.05, 0.18)
            i += int(rng.integers(1, 5))
    elif n_syl > 1:
        pauses[1:] = rng.uniform(0.0, 0.03, n_syl - 1)
    speech = total - lead - trail - pauses.sum()
    if speech < 0.12 * n_syl:  # keep syllables long enough to be heard
        pauses *= 0.0
        speech = total - lead - trail
    weights = rng.uniform(0.7, 1.3, n_syl)
    lengths = speech * weights / weights.sum()
    syllables = []
    t = lead
    for k in range(n_syl):
        t += pauses[k]
        onset = _ONSETS[int(rng.choice(len(_ONSETS), p=_ONSET_P))]
        onset_frac = 0.0 if onset == "none" else rng.uniform(0.2, 0.35)
        vowel = _VOWEL_NAMES[int(rng.integers(len(_VOWEL_NAMES)))]
        syllables.append(
            _Syllable(
                start_s=t,
                onset_s=lengths[k] * onset_frac,
                nucleus_s=lengths[k] * (1.0 - onset_frac),
                onset=onset,
                vowel=vowel,
                f0_scale=rng.uniform(0.92, 1.1),
                f0_glide=rng.uniform(0.88, 1.12),
                pause_before=bool(pauses[k] > 0.04),
            )
        )
        t += lengths[k]
    return total, syllables


def _text(syllables: list[_Syllable]) -> str:
    return write_kana(
        [
            Spoken(s.onset, s.vowel, s.onset_s + s.nucleus_s, s.pause_before)
            for s in syllables
        ]
    )


def item_text(category: str, rng: np.random.Generator) -> str:
    """The text :func:`synthesize_item` would say with this generator state (kana).

    Only the item's plan is drawn (no synthesis), so this is cheap: the text of a
    skipped prompt, or the texts of an already generated session.
    """
    return _text(_plan(category, rng)[1])


def _raised_cosine_envelope(n: int, attack: int, release: int) -> np.ndarray:
    env = np.ones(n)
    attack = min(attack, n // 2)
    release = min(release, n - attack)
    if attack > 0:
        env[:attack] = 0.5 - 0.5 * np.cos(np.pi * np.arange(attack) / attack)
    if release > 0:
        env[n - release :] = 0.5 + 0.5 * np.cos(np.pi * (np.arange(release) + 1) / release)
    return env


def _pulse_train(
    n: int, rate_hz: int, f0_hz: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """Glottal impulses at jittered periods of the F0 contour ``f0_hz`` (``(n,)``)."""
    out = np.zeros(n)
    t = 0.0
    while True:
        i = int(t)
        if i >= n - 1:
            break
        period = rate_hz / f0_hz[i] * (1.0 + _JITTER * rng.standard_normal())
        amp = 1.0 + 0.08 * rng.standard_normal()  # shimmer
        frac = t - i
        out[i] += amp * (1.0 - frac)
        out[i + 1] += amp * frac
        t += max(period, rate_hz / 400.0)
    return out


def _formant_filter(
    x: np.ndarray,
    rate_hz: int,
    formants_hz: np.ndarray,
    bandwidths_hz: tuple[float, ...] = (70.0, 100.0, 160.0),
) -> np.ndarray:
    """Cascade of time-varying two-pole resonators (unity gain at DC).

    ``formants_hz`` is ``(n_frames, n_formants)``, one row per ``_FRAME_S`` frame; the
    filter state is carried from frame to frame so the trajectory glides without clicks.
    A run of frames with the same frequency is one filter call: the recursion is the
    same, sample by sample, as frame by frame with the state carried over.
    """
    frame = round(_FRAME_S * rate_hz)
    y = x.astype(np.float64)
    n_frames = min(formants_hz.shape[0], -(-y.shape[0] // frame))
    for k, bw in enumerate(bandwidths_hz):
        r = np.exp(-np.pi * bw / rate_hz)
        col = formants_hz[:n_frames, k]
        first = np.flatnonzero(np.concatenate([[True], col[1:] != col[:-1]]))
        c = 2.0 * r * np.cos(2.0 * np.pi * col[first] / rate_hz)
        bounds = (np.append(first, n_frames) * frame).tolist()
        zi = np.zeros(2)
        out = np.empty_like(y)
        for i, ci in enumerate(c.tolist()):
            seg = slice(bounds[i], min(bounds[i + 1], y.shape[0]))
            a = np.array([1.0, -ci, r * r])
            b = np.array([1.0 - ci + r * r])
            out[seg], zi = signal.lfilter(b, a, y[seg], zi=zi)
        y = out
    return y


def _rms(x: np.ndarray, where: np.ndarray) -> float:
    """RMS of ``x`` over the samples ``where`` is true (1 when there are none)."""
    v = float(np.sqrt(np.mean(x[where] ** 2))) if np.any(where) else 1.0
    return v if v > 0 else 1.0


def _db(level_db: float) -> float:
    return 10.0 ** (level_db / 20.0)


def _smooth(x: np.ndarray, rate_hz: int, width_s: float) -> np.ndarray:
    """Zero-phase Hann smoothing, used for the articulation drives."""
    w = max(3, round(width_s * rate_hz) | 1)
    win = np.hanning(w)
    win /= win.sum()
    return signal.oaconvolve(x, win, mode="same")


def synthesize_item(
    category: str, rng: np.random.Generator, rate_hz: int = 48000
) -> SpeechItem:
    """Synthesize one utterance of a prompt category.

    Parameters
    ----------
    category
        ``"sentence"`` (about 2-4 s, 8-20 syllables), ``"word"`` (0.5-1.2 s),
        ``"syllable"`` (0.25-0.5 s) or ``"digit_alpha"`` (0.3-0.8 s).
    rng
        Source of all randomness; the same generator state gives the same item.
    rate_hz
        Sample rate (Hz).

    Returns
    -------
    SpeechItem
        The source speech (peak 0.5) and its mouth opening and lip rounding drives, all
        ``(n,)`` float32. Opening and rounding are 0 at the first and last sample: the
        speaker closes the mouth before and after each item.
        Its ``text`` is what it says, in kana (:func:`item_text`).

    Raises
    ------
    ValueError
        For an unknown category (a programming error, not bad input).
    """
    total_s, syllables = _plan(category, rng)
    n = round(total_s * rate_hz)
    frame = round(_FRAME_S * rate_hz)
    n_frames = -(-n // frame)
    f0_base = rng.uniform(100.0, 220.0)

    voicing = np.zeros(n)  # amplitude of the glottal source
    noise_src = np.zeros(n)  # unvoiced onsets (already band-shaped)
    opening_target = np.zeros(n)
    rounding_target = np.zeros(n)
    formants = np.tile(np.array([500.0, 1500.0, 2500.0]), (n_frames, 1))
    f0_scale = np.ones(n)

    for syl in syllables:
        f1, f2, f3, opening, rounding = _VOWELS[syl.vowel]
        i_on = round(syl.start_s * rate_hz)
        i_v = round((syl.start_s + syl.onset_s) * rate_hz)
        i_end = min(n, round((syl.start_s + syl.onset_s + syl.nucleus_s) * rate_hz))
        nv = i_end - i_v
        if nv <= 0:
            continue
        voicing[i_v:i_end] += _raised_cosine_envelope(
            nv,
            round(rng.uniform(0.015, 0.035) * rate_hz),
            round(rng.uniform(0.03, 0.06) * rate_hz),
        )
        # each syllable's pitch glides (rise or fall) around its accent level
        f0_scale[i_on:i_end] = syl.f0_scale * np.linspace(1.0, syl.f0_glide, i_end - i_on)
        opening_target[i_v:i_end] = opening * rng.uniform(0.8, 1.0)
        rounding_target[i_on:i_end] = rounding
        # Formant glide from an onset locus to the vowel target over the first 40 %.
        fr0, fr1 = i_on // frame, max(i_on // frame + 1, -(-i_end // frame))
        target = np.array([f1, f2, f3]) * rng.uniform(0.95, 1.05, 3)
        locus = np.array([350.0, rng.uniform(1100.0, 1900.0), 2500.0])
        ramp = np.clip(np.linspace(0.0, 1.0 / 0.4, fr1 - fr0), 0.0, 1.0)[:, None]
        formants[fr0:fr1] = locus + ramp * (target - locus)

        n_on = i_v - i_on
        if syl.onset == "stop" and n_on > 0:
            # closure (silence, mouth closed), then a burst and aspiration.
            n_burst = min(n_on, round(rng.uniform(0.015, 0.03) * rate_hz))
            burst = rng.standard_normal(n_burst) * np.exp(
                -np.arange(n_burst) / (0.006 * rate_hz)
            )
            sos = signal.butter(
                2, rng.uniform(1500.0, 3500.0), "highpass", fs=rate_hz, output="sos"
            )
            noise_src[i_v - n_burst : i_v] += 0.35 * signal.sosfilt(sos, burst)
        elif syl.onset == "fricative" and n_on > 0:
            lo = rng.uniform(1800.0, 4000.0)
            sos = signal.butter(
                2, (lo, min(lo * 2.2, 0.45 * rate_hz)), "bandpass", fs=rate_hz, output="sos"
            )
            fric = signal.sosfilt(sos, rng.standard_normal(n_on))
            fric *= _raised_cosine_envelope(n_on, n_on // 3, n_on // 4)
            noise_src[i_on:i_v] += 0.25 * fric
            opening_target[i_on:i_v] = 0.15
        elif syl.onset == "nasal" and n_on > 0:
            voicing[i_on:i_v] += 0.3 * _raised_cosine_envelope(n_on, n_on // 3, n_on // 3)
            formants[i_on // frame : -(-i_v // frame)] = (250.0, 1100.0, 2300.0)

    # F0: declination over the item, per-syllable accent, slow random wander.
    t = np.arange(n) / rate_hz
    wander = _smooth(rng.standard_normal(n), rate_hz, 0.2)
    wander *= _F0_WANDER / max(np.std(wander), 1e-12)
    f0 = f0_base * (1.0 - 0.12 * t / max(total_s, 1e-9)) * _smooth(f0_scale, rate_hz, 0.06)
    f0 *= 1.0 + wander
    pulses = _pulse_train(n, rate_hz, f0, rng)
    # Glottal shaping: two real poles (-12 dB/octave); aspiration noise rides on voicing.
    glottal = signal.lfilter([1.0], np.convolve([1.0, -0.97], [1.0, -0.97]), pulses)
    glottal *= (1.0 - 0.97) ** 2 * 30.0
    aspiration = rng.standard_normal(n)
    radiate = ([1.0, -0.97], [1.0])  # lip radiation: +6 dB/octave
    harmonic = signal.lfilter(
        *radiate, _formant_filter(voicing * glottal, rate_hz, formants)
    )
    breath = signal.lfilter(
        *radiate, _formant_filter(voicing * aspiration, rate_hz, formants)
    )
    unvoiced = signal.lfilter(*radiate, noise_src)
    # Levels: aspiration _ASPIRATION_DB and unvoiced onsets _ONSET_DB below the vowels.
    vowel_rms = _rms(harmonic, voicing > 0.5)
    speech = harmonic
    speech = speech + breath * vowel_rms / _rms(breath, voicing > 0.5) * _db(_ASPIRATION_DB)
    if np.any(noise_src != 0):
        speech = speech + unvoiced * vowel_rms / _rms(unvoiced, noise_src != 0) * _db(
            _ONSET_DB
        )
    speech[: round(0.01 * rate_hz)] *= np.linspace(0.0, 1.0, round(0.01 * rate_hz))
    peak = np.max(np.abs(speech))
    speech *= _PEAK / peak if peak > 0 else 0.0

    opening = np.clip(
        _smooth(opening_target * np.minimum(voicing + 0.2, 1.0), rate_hz, 0.05), 0, 1
    )
    rounding = np.clip(_smooth(rounding_target, rate_hz, 0.08), -1, 1)
    # Closed and neutral at the ends (the smoothing kernel is shorter than the lead/trail).
    fade = np.minimum(1.0, np.minimum(np.arange(n), np.arange(n)[::-1]) / (0.03 * rate_hz))
    opening *= fade
    rounding *= fade
    return SpeechItem(
        signal=speech.astype(np.float32),
        opening=opening.astype(np.float32),
        rounding=rounding.astype(np.float32),
        rate_hz=rate_hz,
        text=_text(syllables),
    )
