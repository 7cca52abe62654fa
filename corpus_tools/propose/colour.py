"""Vowel colour: what a reading's spectrum says about its text, beyond its length.

Two prompts of the same length can only be told apart by what is said. The cheapest
robust cue is the front vowels: /i/ and /e/ have a second formant above 1.5 kHz
(about 2.3 and 1.9 kHz), /a/, /o/ and /u/ below it (Peterson & Barney 1952; for
Japanese vowels, Keating & Huffman 1984). So the *colour* of an utterance, its voiced
energy in 1.5-4 kHz over 0.3-1.5 kHz (dB, :func:`utterance_colour`), rises with the
share of front-vowel morae in its text (:func:`front_share`, read from kana). The
relation's slope and offset depend on the speaker and the microphone, so
:func:`fit_colour` measures them on the take from the rows an alignment is sure of;
:func:`colour_costs` then prices every utterance-row pair by its residual. A text
without kana (kanji, romaji) has no share and adds nothing.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from corpus_tools.propose.audio import AudioFeatures
from corpus_tools.propose.match import Alignment, robust_cost
from corpus_tools.propose.utterances import Utterance

MIN_ROWS = 12
"""Confident rows with a share :func:`fit_colour` needs."""
MIN_CORRELATION = 0.5
"""Below this correlation of colour and share the cue is not used on the take."""
MIN_SIGMA_DB = 1.0
"""The least residual spread :func:`fit_colour` gives (dB)."""
VOICED = 0.6
"""Frames at or above this voicing count (as in :mod:`.classify`)."""

_ROWS = {
    "a": "あかがさざただなはばぱまやらわ",
    "i": "いきぎしじちぢにひびぴみり",
    "u": "うくぐすずつづぬふぶぷむゆる",
    "e": "えけげせぜてでねへべぺめれ",
    "o": "おこごそぞとどのほぼぽもよろを",
}
_VOWEL = {c: v for v, cs in _ROWS.items() for c in cs}
_SMALL = {
    "ゃ": "a",
    "ゅ": "u",
    "ょ": "o",
    "ぁ": "a",
    "ぃ": "i",
    "ぅ": "u",
    "ぇ": "e",
    "ぉ": "o",
}


def _hiragana(c: str) -> str:
    return chr(ord(c) - 0x60) if "ァ" <= c <= "ヶ" else c


def front_share(text: str | None) -> float | None:
    """Share (0..1) of a kana text's vowel morae that are front vowels (i, e).

    A kana gives its vowel, a small ゃゅょ replaces the vowel of the kana before, ``ー``
    repeats the last vowel, ん and っ have none. None when there is no text, or when a
    fifth or more of its characters are not kana (kanji, latin).
    """
    if not text:
        return None
    chars = [_hiragana(c) for c in text if not c.isspace()]
    vowels: list[str] = []
    unknown = 0
    for c in chars:
        if c in _VOWEL:
            vowels.append(_VOWEL[c])
        elif c in _SMALL and vowels:
            vowels[-1] = _SMALL[c]
        elif c == "ー" and vowels:
            vowels.append(vowels[-1])
        elif c not in "んっ":
            unknown += 1
    if not vowels or unknown >= 0.2 * len(chars):
        return None
    return sum(v in "ie" for v in vowels) / len(vowels)


def utterance_colour(feat: AudioFeatures, utt: Utterance) -> float | None:
    """Voiced energy 1.5-4 kHz over 0.3-1.5 kHz of an utterance (dB); None when no
    frame of it is voiced."""
    sel = (feat.t_coarse >= utt.onset_s) & (feat.t_coarse < utt.offset_s)
    sel &= feat.voicing >= VOICED
    if not sel.any():
        return None
    b = feat.bands[sel]
    low, high = float(b[:, 1].sum()), float(b[:, 2].sum())
    if low <= 0 or high <= 0:
        return None
    return 10.0 * float(np.log10(high / low))


@dataclass(frozen=True)
class ColourFit:
    """Colour (dB) = ``slope * share + offset``, residual spread ``sigma_db``."""

    slope: float
    offset: float
    sigma_db: float


def fit_colour(
    alignment: Alignment,
    colours: Sequence[float | None],
    shares: Sequence[float | None],
    min_posterior: float = 0.9,
) -> ColourFit | None:
    """The take's colour-share line, or None when the take does not show one.

    Method: least squares over the rows read with a posterior of at least
    ``min_posterior`` (no earlier attempt) whose utterance has a colour and whose text
    a share; the spread is ``1.4826 * MAD`` of the residuals (at least
    :data:`MIN_SIGMA_DB`). None with fewer than :data:`MIN_ROWS` rows, a share that
    does not vary, or a correlation below :data:`MIN_CORRELATION`.
    """
    xs, ys = [], []
    for r in alignment.readings:
        if r.utterance is None or r.attempts or r.posterior < min_posterior:
            continue
        c, s = colours[r.utterance], shares[r.row]
        if c is not None and s is not None:
            xs.append(s)
            ys.append(c)
    if len(xs) < MIN_ROWS:
        return None
    x, y = np.asarray(xs), np.asarray(ys)
    if x.std() < 0.05 or y.std() == 0 or np.corrcoef(x, y)[0, 1] < MIN_CORRELATION:
        return None
    slope, offset = np.polyfit(x, y, 1)
    resid = y - (slope * x + offset)
    sigma = max(MIN_SIGMA_DB, 1.4826 * float(np.median(np.abs(resid - np.median(resid)))))
    return ColourFit(float(slope), float(offset), sigma)


def colour_costs(
    colours: Sequence[float | None], shares: Sequence[float | None], fit: ColourFit
) -> np.ndarray:
    """``(utterances, rows)`` added read costs (nats): the robust cost
    (:func:`corpus_tools.propose.match.robust_cost`) of each colour's residual from the
    row's share; 0 where either is unknown."""
    out = np.zeros((len(colours), len(shares)))
    for i, c in enumerate(colours):
        if c is None:
            continue
        for j, s in enumerate(shares):
            if s is not None:
                out[i, j] = robust_cost(c - (fit.slope * s + fit.offset), fit.sigma_db)
    return out
