"""Propose one take's cuts: listen, look at the lips, align to the script, place the cuts.

Read :func:`propose_take` first. The steps and their modules:

1. the DAT through the take's sync model, as frame features on the video clock
   (:mod:`.audio`); the lip opening from the raw C3D where the pattern has lip markers
   (:mod:`.lips`);
2. sound events above the adaptive noise floor (:mod:`.detect`), each classified as
   speech or a noise (:mod:`.classify`), speech grouped into utterances
   (:mod:`.utterances`);
3. the utterances aligned to the take's script (:mod:`.match`), with the similarity of
   each utterance's envelope to the start of the next (a false start repeats the words
   that follow it);
4. per item: the last complete reading is the cut, earlier ones are flagged ``retake``,
   an unread item is ``skipped``; cuts get their rolls, frames and limits
   (:mod:`.bounds`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from corpus_tools.propose.audio import AudioFeatures, dat_features
from corpus_tools.propose.bounds import Span, place_cuts, timecodes
from corpus_tools.propose.classify import classify_events
from corpus_tools.propose.clock import TakeClock
from corpus_tools.propose.colour import (
    colour_costs,
    fit_colour,
    front_share,
    utterance_colour,
)
from corpus_tools.propose.detect import Event, find_events
from corpus_tools.propose.lips import LipTrack, lip_pairs, read_lip_track
from corpus_tools.propose.match import Alignment, align, expected, first_pace, fit_pace
from corpus_tools.propose.script import ScriptRow
from corpus_tools.propose.table import ProposedCut
from corpus_tools.propose.utterances import Utterance, group_utterances
from corpus_tools.session.layout import Layout

LOW_CONFIDENCE = 0.5
"""Rows below this confidence are flagged ``low_confidence``."""
ALIGN_SURE = 0.9
"""Rows whose alignment posterior is below this are flagged ``low_confidence`` too:
another assignment is plausible (a skip between neighbours of equal length)."""
CLEAR_DB = 30.0
"""A peak this far above the noise floor has boundaries as clear as they get."""
_MAX_LAG = 20  # fine frames (ms) searched when comparing envelopes


@dataclass(frozen=True)
class TakeProposal:
    """Everything the proposer found in a take (the table rows and what the review
    figure shows)."""

    take: str
    rows: tuple[ProposedCut, ...]
    features: AudioFeatures
    floor_db: np.ndarray
    lips: LipTrack | None
    events: tuple[Event, ...]
    utterances: tuple[Utterance, ...]
    alignment: Alignment
    roles: tuple[str, ...]
    """Per utterance: the item id it was cut for, ``retake:<item>``, or ``extra``."""


def envelope_similarity(feat: AudioFeatures, a: Utterance, b: Utterance) -> float:
    """Correlation (0..1) of ``a``'s 5 ms level with the start of ``b``'s, best lag.

    Both envelopes are taken over ``a``'s length from each onset (dB, clipped 40 dB
    below each peak), compared at lags up to +-20 ms; 0 when ``a`` is not shorter.
    """
    if a.duration_s >= b.duration_s:
        return 0.0
    t = feat.t_fine
    level = feat.level_db
    i_a = int(np.searchsorted(t, a.onset_s))
    i_b = int(np.searchsorted(t, b.onset_s))
    n = int(np.searchsorted(t, a.offset_s)) - i_a
    if n < 20:
        return 0.0
    x = np.maximum(level[i_a : i_a + n], a.peak_db - 40.0)
    best = 0.0
    for lag in range(-_MAX_LAG, _MAX_LAG + 1, 2):
        lo = i_b + lag
        if lo < 0 or lo + n > level.shape[0]:
            continue
        y = np.maximum(level[lo : lo + n], b.peak_db - 40.0)
        if x.std() > 0 and y.std() > 0:
            best = max(best, float(np.corrcoef(x, y)[0, 1]))
    return max(0.0, best)


def _clarity(u: Utterance) -> float:
    floor = float(np.median([e.floor_db for e in u.events]))
    return float(min(1.0, max(0.0, (u.peak_db - floor) / CLEAR_DB)))


def propose_take(
    *,
    take: str,
    pattern: str,
    script: Sequence[ScriptRow],
    probe: Mapping[str, Any],
    sync: Mapping[str, Any],
    dat_path: str | os.PathLike[str],
    c3d_path: str | os.PathLike[str],
    layout: Layout,
    pre_roll_s: float,
    post_roll_s: float,
    texts: Mapping[str, str] | None = None,
    probe_path: Any = None,
) -> TakeProposal:
    """The proposed cuts of one take (see the module for the steps).

    Parameters
    ----------
    take, pattern
        The take and its marker pattern (``forehead`` has no lip markers).
    script
        The take's rows of ``script.tsv`` in reading order.
    probe, sync
        The take's probe and sync documents.
    dat_path, c3d_path
        The take's tape and C3D trial.
    layout
        The marker layout (lip markers are found in it by name).
    pre_roll_s, post_roll_s
        Seconds before the speech onset and after its offset that a cut holds.
    texts
        Optional prompt texts (item id -> text) for the expected durations, for the
        rows whose script row has no text of its own.
    """
    clock = TakeClock.from_probe(probe, probe_path)
    feat = dat_features(dat_path, sync, clock.duration_s)
    lips = read_lip_track(c3d_path, lip_pairs(layout, pattern), clock)
    events, floor = find_events(feat)
    classify_events(events, feat, lips)
    utts = group_utterances(events, feat, lips)
    sim = {i: envelope_similarity(feat, utts[i], utts[i + 1]) for i in range(len(utts) - 1)}
    row_texts = [r.text or (texts or {}).get(r.item_id) for r in script]
    durations = [u.duration_s for u in utts]
    guess = first_pace(durations, row_texts)
    rows_model = [
        expected(r.category, t, guess) for r, t in zip(script, row_texts, strict=True)
    ]
    alignment = align(durations, rows_model, sim)
    categories = [r.category for r in script]
    pace = fit_pace(alignment, durations, row_texts, categories)
    if pace is not None:  # again, at the speaker's pace on this take
        rows_model = [
            expected(r.category, t, pace) for r, t in zip(script, row_texts, strict=True)
        ]
        alignment = align(durations, rows_model, sim)
    shares = [front_share(t) for t in row_texts]
    colours = [utterance_colour(feat, u) for u in utts]
    colour_fit = fit_colour(alignment, colours, shares)
    if colour_fit is not None:  # and with what the readings' vowels say
        costs = colour_costs(colours, shares, colour_fit)
        alignment = align(durations, rows_model, sim, costs)

    # per item: readings in script order; the last one is the cut
    by_item: dict[str, list[tuple[int, float, tuple[int, ...]]]] = {}
    order: list[str] = []
    post: dict[str, list[float]] = {}
    for reading in alignment.readings:
        item = script[reading.row].item_id
        if item not in by_item:
            by_item[item] = []
            order.append(item)
        post.setdefault(item, []).append(reading.posterior)
        if reading.utterance is not None:
            by_item[item].append((reading.utterance, reading.posterior, reading.attempts))
    roles = ["extra"] * len(utts)
    spans: list[Span] = []
    for item in order:
        found = by_item[item]
        if not found:
            continue
        cut_u, _, _ = found[-1]
        others = [a for _, _, atts in found for a in atts] + [u for u, _, _ in found[:-1]]
        for u in others:
            roles[u] = f"retake:{item}"
        roles[cut_u] = item
        span = Span(utts[cut_u].onset_s, utts[cut_u].offset_s, True, key=item)
        if others:
            span.flags.add("retake")
        spans.append(span)
    for i, role in enumerate(roles):
        if role != "extra" and not role.startswith("retake:"):
            continue
        spans.append(Span(utts[i].onset_s, utts[i].offset_s, False, key=i))
    placed = {
        s.key: s
        for s in place_cuts(
            spans, clock, sync, pre_roll_s=pre_roll_s, post_roll_s=post_roll_s
        )
    }
    rows = []
    for item in order:
        found = by_item[item]
        if not found:
            conf = float(min(post[item]))
            skip_flags = (
                ("skipped", "low_confidence") if conf < ALIGN_SURE else ("skipped",)
            )
            rows.append(ProposedCut(item, take, None, None, None, None, conf, skip_flags))
            continue
        cut_u, p, _ = found[-1]
        utt = utts[cut_u]
        span = placed[item]
        conf = float(p * utt.score * _clarity(utt))
        flags = set(span.flags)
        tcs = timecodes(span, clock)
        if conf < LOW_CONFIDENCE or p < ALIGN_SURE or tcs is None:
            flags.add("low_confidence")
        tc_in, tc_out = tcs if tcs is not None else (None, None)
        if tcs is None:
            flags.add("skipped")
        rows.append(
            ProposedCut(
                item,
                take,
                tc_in,
                tc_out,
                round(utt.onset_s, 4),
                round(utt.offset_s, 4),
                round(conf, 3),
                tuple(
                    f
                    for f in ("retake", "skipped", "low_confidence", "neighbour_close")
                    if f in flags
                ),
            )
        )
    return TakeProposal(
        take,
        tuple(rows),
        feat,
        floor,
        lips,
        tuple(events),
        tuple(utts),
        alignment,
        tuple(roles),
    )
