"""From speech spans to cuts: pre- and post-roll, video frames, neighbours, take limits.

A cut of an utterance whose speech spans ``[onset, offset]`` (video clock, s) holds the
DV frames ``[floor((onset - pre_roll) / F), ceil((offset + post_roll) / F))`` with
``F = 1001/30000`` s, then:

* **neighbours**: where two cuts (or a cut and another utterance of the take: a false
  start, a repeated reading) would share frames, the boundary is put between the two
  speech spans, at the frame nearest the middle of the silence between them; both are
  flagged ``neighbour_close``. Cuts never overlap;
* **limits**: a cut stays inside the DV frames of one timecode run that the mocap trial
  fully covers (:meth:`corpus_tools.propose.clock.TakeClock.cut_span`) and inside the
  DAT's lag-line segment (a cut across a jump of the sync is refused by the plan). A
  cut clamped so far that its speech no longer fits is flagged ``low_confidence``.

Timecodes are the drop-frame labels of the DV frames' own timeline frames, ``tc_out``
exclusive (the cut list's convention, :mod:`corpus_tools.session.cutlist`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from corpus_tools.propose.clock import FRAME_S, TakeClock
from corpus_tools.timecode import format_timecode


@dataclass
class Span:
    """A speech span to cut (``cut`` True) or to keep clear of (``cut`` False)."""

    onset_s: float
    offset_s: float
    cut: bool
    key: Any = None
    k_in: int = 0
    k_out: int = 0
    flags: set[str] = field(default_factory=set)


def _jump_limits(sync: Mapping[str, Any]) -> list[tuple[float, float]]:
    out = []
    for j in sync.get("jumps") or ():
        t, w = float(j["t_video_s"]), float(j["located_within_s"])
        out.append((t - w, t + w))
    return out


def place_cuts(
    spans: Sequence[Span],
    clock: TakeClock,
    sync: Mapping[str, Any],
    *,
    pre_roll_s: float,
    post_roll_s: float,
) -> list[Span]:
    """Set ``k_in``/``k_out`` (DV frames, exclusive end) and flags of the cut spans.

    Returns the cut spans (``cut`` True) in time order.
    """
    ordered = sorted(spans, key=lambda s: s.onset_s)
    for s in ordered:  # a span kept clear of is its speech alone
        s.k_in = math.floor((s.onset_s - (pre_roll_s if s.cut else 0.0)) / FRAME_S)
        s.k_out = math.ceil((s.offset_s + (post_roll_s if s.cut else 0.0)) / FRAME_S)
    cuts = [s for s in ordered if s.cut]
    for a, b in itertools.pairwise(ordered):
        if not (a.cut or b.cut) or a.k_out <= b.k_in:
            continue
        lo = math.ceil(a.offset_s / FRAME_S)
        hi = math.floor(b.onset_s / FRAME_S)
        mid = round((a.offset_s + b.onset_s) / 2.0 / FRAME_S)
        m = min(max(mid, lo), hi) if lo <= hi else mid
        if a.cut:
            a.k_out = min(a.k_out, m)
            a.flags.add("neighbour_close")
        if b.cut:
            b.k_in = max(b.k_in, m)
            b.flags.add("neighbour_close")
        if lo > hi:
            for s in (a, b):
                if s.cut:
                    s.flags.add("low_confidence")
    jumps = _jump_limits(sync)
    for s in cuts:
        centre = min(max(0, math.floor(s.onset_s / FRAME_S)), clock.n_dv_frames - 1)
        lo, hi = clock.cut_span(centre)
        for j_lo, j_hi in jumps:
            if j_hi <= s.onset_s:
                lo = max(lo, math.ceil(j_hi / FRAME_S))
            elif j_lo >= s.offset_s:
                hi = min(hi, math.floor(j_lo / FRAME_S))
        k_in, k_out = max(s.k_in, lo), min(s.k_out, hi)
        if k_in > math.floor(s.onset_s / FRAME_S) or k_out < math.ceil(
            s.offset_s / FRAME_S
        ):
            s.flags.add("low_confidence")
        s.k_in, s.k_out = k_in, max(k_out, k_in)
    return cuts


def timecodes(span: Span, clock: TakeClock) -> tuple[str, str] | None:
    """``(tc_in, tc_out)`` labels of a placed cut, or None for an empty one."""
    if span.k_out <= span.k_in:
        return None
    return (
        format_timecode(clock.tc_of_dv(span.k_in)),
        format_timecode(clock.tc_of_dv(span.k_out - 1) + 1),
    )
