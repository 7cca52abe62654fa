"""Is a sound speech, or a breath, a lip smack, a cough or a chair creak?

Two steps, because a syllable alone can look like a noise (a short vowel, a creaky
one) but a reading as a whole does not.

**Per event** (:func:`classify_events`), measured over its active frames (those
:data:`ACTIVE_DB` above the noise floor):

* **smack**: a click, unvoiced and shorter than :data:`MAX_CLICK_S` (a lip click lasts a
  few ms, a smack under ~50 ms; no syllable is that short);
* **speech** candidate: voiced, a pitch in 80-400 Hz in at least :data:`MIN_VOICED` of
  the active frames (the glottis vibrates), unless it is a **creak**: voiced with the
  lips still (below :data:`MIN_LIP_MM`), or, without lip markers, quiet (more than
  :data:`QUIET_DB` below the speech level) and without a clear cepstral peak (no
  harmonic series: ringing wood, not a voice);
* **cough**: unvoiced and loud, within :data:`COUGH_DB` of the speech level;
* **breath**: unvoiced and quiet (an inhale is 20-30 dB below speech).

**Per utterance** (:func:`check_utterance`, after :mod:`.utterances` grouped the
candidates): speech reaches the speaker's level (its loudest 5 ms within
:data:`LEVEL_DB` of the median utterance's) and, where the pattern has lip markers,
opens the mouth by at least :data:`MIN_LIP_MM`. A group that fails is a creak too.

The **speech score** (0..1) says how clearly an utterance passed: the product of
logistic margins of its level and its lip opening. It feeds the
confidence of a proposed cut.
"""

from __future__ import annotations

import math

import numpy as np

from corpus_tools.propose.audio import AudioFeatures
from corpus_tools.propose.detect import Event
from corpus_tools.propose.lips import LipTrack

MAX_CLICK_S = 0.05
"""Unvoiced events shorter than this are clicks (smacks)."""
ACTIVE_DB = 15.0
"""Frames this far above the noise floor are measured."""
VOICED = 0.6
"""A frame is voiced above this normalised autocorrelation."""
MIN_VOICED = 0.4
"""A speech candidate has at least this fraction of voiced active frames."""
COUGH_DB = 12.0
"""An unvoiced sound within this of the speech level (dB) is a cough."""
LEVEL_DB = 8.0
"""An utterance's peak is at most this far below the take's speech level (dB)."""
MIN_LIP_MM = 2.0
"""Speech opens the lips at least this far (mm above the closed mouth)."""
MIN_CPP_DB = 1.6
"""Without lips, a quiet voiced sound whose median cepstral peak prominence is below
this (dB) has no harmonic series: a creak."""
QUIET_DB = 9.0
"""A sound this far below the speech level (dB) is quiet."""
KINDS = ("speech", "breath", "smack", "cough", "creak")


def _db(x: float) -> float:
    return 10.0 * math.log10(max(x, 1e-20))


def _logistic(x: float) -> float:
    return 1.0 / (1.0 + math.exp(-max(-50.0, min(50.0, x))))


def measure(ev: Event, feat: AudioFeatures, lips: LipTrack | None) -> dict[str, float]:
    """The classifier's measures of one event (see the module)."""
    tc = feat.t_coarse
    sel = (tc >= ev.start_s) & (tc < ev.end_s)
    bands = feat.bands[sel]
    total = bands.sum(axis=1)
    active = 10.0 * np.log10(total + 1e-20) > ev.floor_db + ACTIVE_DB
    if not active.any():
        active = total >= total.max(initial=0.0)
    b = bands[active].sum(axis=0) if bands.size else np.zeros(4)
    out = {
        "duration_s": ev.duration_s,
        "peak_over_floor_db": ev.peak_db - ev.floor_db,
        "voiced": float(np.mean(feat.voicing[sel][active] >= VOICED)) if sel.any() else 0.0,
        "cpp_db": float(np.median(feat.cpp_db[sel][active])) if sel.any() else 0.0,
        "hf_db": _db(b[2] + b[3]) - _db(b[0] + b[1]),
        "n_active": float(active.sum()),
    }
    if lips is not None:
        t = np.arange(ev.onset_s - 0.05, ev.offset_s + 0.05, 1.0 / 120.0)
        o = lips.at(t)
        out["lip_mm"] = float(np.nanmax(o)) if np.isfinite(o).any() else float("nan")
    return out


def classify_events(
    events: list[Event], feat: AudioFeatures, lips: LipTrack | None
) -> float:
    """Set ``kind`` and ``features`` of every event (in place); return the speech level.

    The speech level (dB) is the median peak of the voiced events longer than 0.1 s.
    """
    for ev in events:
        ev.features = measure(ev, feat, lips)
    voiced = [
        e.peak_db
        for e in events
        if e.features["voiced"] >= MIN_VOICED and e.duration_s >= 0.1
    ]
    level = float(np.median(voiced)) if voiced else float("nan")
    for ev in events:
        f = ev.features
        lip = f.get("lip_mm", float("nan"))
        still = lips is not None and math.isfinite(lip) and lip < MIN_LIP_MM
        quiet = math.isfinite(level) and ev.peak_db < level - QUIET_DB
        if f["voiced"] >= MIN_VOICED and ev.duration_s >= MAX_CLICK_S / 2:
            creak = still or (lips is None and quiet and f["cpp_db"] < MIN_CPP_DB)
            ev.kind = "creak" if creak else "speech"
        elif ev.duration_s < MAX_CLICK_S:
            ev.kind = "smack"
        elif math.isfinite(level) and ev.peak_db > level - COUGH_DB:
            ev.kind = "cough"
        else:
            ev.kind = "breath"
    return level


def check_utterance(
    events: list[Event],
    peak_db: float,
    speech_level_db: float,
    feat: AudioFeatures,
    lips: LipTrack | None,
) -> float:
    """Speech score (0..1) of a group of speech candidates; below 0.5 it is no speech."""
    level_margin = (peak_db - (speech_level_db - LEVEL_DB)) / 1.5
    score = _logistic(level_margin)
    if lips is not None:
        lip = max((e.features.get("lip_mm", float("nan")) for e in events), default=0.0)
        if math.isfinite(lip):
            score *= _logistic((lip - MIN_LIP_MM) / 0.4)
    return float(score)
