"""Speech events grouped into utterances: one reading of a prompt, pauses and all.

A sentence has pauses between its words (up to ~0.2 s) and silent stop closures; a
speaker leaves more than half a second between readings (a false start and its re-read
included). Speech candidates closer than :data:`MAX_PAUSE_S` are therefore one
utterance. An unvoiced sound the classifier called a cough or a breath that touches a
speech candidate (less than :data:`ATTACH_S` between them) is the reading's own
consonant (a fricative or an aspirated onset, a devoiced final vowel), not a noise: a
breath or a cough needs a moment before phonation starts or after it stops; it joins
the utterance; a group that fails :func:`corpus_tools.propose.classify.check_utterance` is a
creak, not speech. An utterance's onset and offset are the span of its whole envelope:
the first and last 5 ms frame within 30 dB of its loudest
(:func:`corpus_tools.propose.detect.span_of`), so a quiet first syllable counts, the
noise before it does not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from corpus_tools.propose.audio import AudioFeatures
from corpus_tools.propose.classify import check_utterance
from corpus_tools.propose.detect import Event, span_of
from corpus_tools.propose.lips import LipTrack

MAX_PAUSE_S = 0.4
"""Speech events closer than this belong to one utterance (s)."""
ATTACH_S = 0.1
"""An unvoiced cough or breath event this close to speech is part of it (s)."""


@dataclass(frozen=True)
class Utterance:
    """One reading found in the take (video clock, s).

    Attributes
    ----------
    onset_s, offset_s
        Its span (see the module).
    peak_db
        Loudest 5 ms (dB full scale).
    score
        Speech score (:func:`corpus_tools.propose.classify.check_utterance`).
    events
        The speech events it groups.
    """

    onset_s: float
    offset_s: float
    peak_db: float
    score: float
    events: tuple[Event, ...]

    @property
    def duration_s(self) -> float:
        return self.offset_s - self.onset_s


def group_utterances(
    events: list[Event], feat: AudioFeatures, lips: LipTrack | None
) -> list[Utterance]:
    """Utterances of the speech candidates (in time order); failed groups become
    ``creak`` events; coughs and breaths touching speech become speech (see the
    module)."""
    _attach_unvoiced(events)
    speech = [e for e in events if e.kind == "speech"]
    groups: list[list[Event]] = []
    for ev in speech:
        if groups and ev.onset_s - groups[-1][-1].offset_s < MAX_PAUSE_S:
            groups[-1].append(ev)
        else:
            groups.append([ev])
    level = feat.level_db
    t = feat.t_fine
    spans = [span_of(level, g[0].i0, g[-1].i1) for g in groups]
    peaks = [p for _, _, p in spans]
    speech_level = float(np.median(peaks)) if peaks else 0.0
    out = []
    for g, (on, off, peak) in zip(groups, spans, strict=True):
        score = check_utterance(g, peak, speech_level, feat, lips)
        for e in g:
            e.score = score
        if score < 0.5:
            for e in g:
                e.kind = "creak"
            continue
        out.append(
            Utterance(
                onset_s=float(t[on]),
                offset_s=float(t[off]),
                peak_db=peak,
                score=score,
                events=tuple(g),
            )
        )
    return out


def _attach_unvoiced(events: list[Event]) -> None:
    voiced = sorted((e for e in events if e.kind == "speech"), key=lambda e: e.onset_s)
    ons = np.array([e.onset_s for e in voiced])
    offs = np.array([e.offset_s for e in voiced])
    for e in events:
        if e.kind not in ("cough", "breath") or not voiced:
            continue
        after = ons[(ons >= e.offset_s) & (ons - e.offset_s < ATTACH_S)]
        before = offs[(offs <= e.onset_s) & (e.onset_s - offs < ATTACH_S)]
        if after.size or before.size:
            e.kind = "speech"
