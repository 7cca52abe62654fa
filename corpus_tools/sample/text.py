"""What the synthetic speaker says, written as the teleprompter would show it (kana).

The speech synthesizer (:mod:`.speech`) draws each item's syllables: an onset kind
(none, stop, fricative, nasal), a vowel and a length. This module writes them as kana,
one character per mora, so that the text predicts the length the way a Japanese text
does in real speech (morae are roughly isochronous, ~0.1 s each at a reading pace):

* a syllable gets one kana of its onset's row and its vowel (stops take the k, t and p
  rows in turn, fricatives s and h, nasals n and m; no onset: the vowel alone);
* the item's morae are ``max(syllables, round(speech / MORA_S))`` (speech: the summed
  syllable lengths, pauses excluded); the morae beyond one per syllable lengthen the
  longest syllables, written as the long-vowel mark ``ー``;
* a pause between words is a space (it is not a mora).

Writing draws nothing at random: the text is a function of the drawn syllables, so the
generator's random streams (and every byte it wrote before texts existed) are unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

MORA_S = 0.1
"""Seconds of speech per mora of the written text."""

_KANA: dict[str, str] = {
    "": "あいうえお",
    "k": "かきくけこ",
    "t": "たちつてと",
    "p": "ぱぴぷぺぽ",
    "s": "さしすせそ",
    "h": "はひふへほ",
    "n": "なにぬねの",
    "m": "まみむめも",
}
_ROWS = {
    "none": ("",),
    "stop": ("k", "t", "p"),
    "fricative": ("s", "h"),
    "nasal": ("n", "m"),
}
_VOWELS = "aiueo"
LONG_MARK = "ー"


@dataclass(frozen=True)
class Spoken:
    """One syllable as said: onset kind, vowel, length (s), and a pause before it."""

    onset: str
    vowel: str
    length_s: float
    pause_before: bool = False


def write_kana(syllables: Sequence[Spoken]) -> str:
    """The kana text of an item's syllables (see the module for the rules)."""
    if not syllables:
        return ""
    lengths = [s.length_s for s in syllables]
    morae = [1] * len(syllables)
    extra = max(0, round(sum(lengths) / MORA_S) - len(syllables))
    for _ in range(extra):  # the next mora goes to the syllable longest per mora
        k = max(range(len(syllables)), key=lambda i: (lengths[i] / morae[i], -i))
        morae[k] += 1
    out = []
    for k, s in enumerate(syllables):
        if s.pause_before and k > 0:
            out.append(" ")
        rows = _ROWS[s.onset]
        out.append(_KANA[rows[k % len(rows)]][_VOWELS.index(s.vowel)])
        out.append(LONG_MARK * (morae[k] - 1))
    return "".join(out)
