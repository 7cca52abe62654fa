"""Sound events in a take: where the level rises out of the room's noise, and for how long.

Method (:func:`find_events`):

1. **Noise floor**, adaptive: the 10th percentile of the 5 ms level (dB) in sliding
   windows of :data:`FLOOR_WINDOW_S` (hop a tenth of that), interpolated to every frame,
   so a floor that drifts over a 9-minute take (air conditioning, a door) is followed.
2. **Hysteresis**: an event is a run of frames above ``floor + LOW_DB`` that reaches
   ``floor + HIGH_DB`` somewhere; runs closer than :data:`BRIDGE_S` are one run (the
   level dips between the clicks of a smack or the glottal pulses of a creak).
3. Per event: its extent, its loudest 5 ms, and its **span**: the first and last frame
   whose 5 ms level is within :data:`SPAN_DB` (-30 dB) of that loudest frame. The span
   is what an onset and offset mean here: a sound begins where its envelope first comes
   within 30 dB of its peak and ends where it last does.

Classification (speech or which noise) is :mod:`.classify`; grouping speech events into
utterances is :mod:`.utterances`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from corpus_tools.propose.audio import AudioFeatures

FLOOR_WINDOW_S = 20.0
FLOOR_PERCENTILE = 10.0
LOW_DB = 6.0
"""An event's extent: frames this far above the noise floor."""
HIGH_DB = 15.0
"""An event must reach this far above the noise floor."""
BRIDGE_S = 0.02
"""Runs above the low threshold closer than this are one event."""
SPAN_DB = -30.0
"""A sound spans the frames within this of its loudest 5 ms."""


@dataclass
class Event:
    """One sound of the take (video clock, s).

    Attributes
    ----------
    start_s, end_s
        Extent above the low threshold.
    onset_s, offset_s
        Span: centres of the first and last frame within :data:`SPAN_DB` of the peak.
    peak_db, floor_db
        Loudest 5 ms level and the noise floor there (dB full scale).
    i0, i1
        Fine-frame indices of the extent ``[i0, i1)``.
    kind
        ``speech`` or a noise kind (set by :mod:`.classify`).
    features
        Measures the classifier used (for the log and the figure).
    """

    start_s: float
    end_s: float
    onset_s: float
    offset_s: float
    peak_db: float
    floor_db: float
    i0: int
    i1: int
    kind: str = "unknown"
    score: float = 0.0
    features: dict[str, float] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        """Length of the span (s)."""
        return self.offset_s - self.onset_s


def noise_floor(level_db: np.ndarray, dt_s: float) -> np.ndarray:
    """Adaptive noise floor (dB) at every frame (method step 1)."""
    n = level_db.shape[0]
    win = max(1, round(FLOOR_WINDOW_S / dt_s))
    if n <= win:
        return np.full(n, float(np.percentile(level_db, FLOOR_PERCENTILE)))
    hop = max(1, win // 10)
    starts = np.arange(0, n - win + 1, hop)
    if starts[-1] != n - win:
        starts = np.append(starts, n - win)
    values = np.array(
        [np.percentile(level_db[s : s + win], FLOOR_PERCENTILE) for s in starts]
    )
    return np.interp(np.arange(n), starts + win / 2.0, values)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` of the runs of True."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def span_of(level_db: np.ndarray, i0: int, i1: int) -> tuple[int, int, float]:
    """First and last frame (inclusive) in ``[i0, i1)`` within :data:`SPAN_DB` of the
    loudest, and that loudest level."""
    seg = level_db[i0:i1]
    peak = float(seg.max())
    above = np.flatnonzero(seg >= peak + SPAN_DB)
    return i0 + int(above[0]), i0 + int(above[-1]), peak


def find_events(feat: AudioFeatures) -> tuple[list[Event], np.ndarray]:
    """The take's sound events in time order, and the noise floor at every fine frame."""
    level = feat.level_db
    if level.size == 0:
        return [], level
    t = feat.t_fine
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1e-3
    floor = noise_floor(level[feat.covered] if feat.covered.any() else level, dt)
    if floor.shape != level.shape:
        floor = np.interp(t, t[feat.covered], floor)
    above = (level > floor + LOW_DB) & feat.covered
    runs = _runs(above)
    bridge = max(1, round(BRIDGE_S / dt))
    merged: list[list[int]] = []
    for a, b in runs:
        if merged and a - merged[-1][1] < bridge:
            merged[-1][1] = b
        else:
            merged.append([int(a), int(b)])
    events = []
    for a, b in merged:
        if not np.any(level[a:b] > floor[a:b] + HIGH_DB):
            continue
        on, off, peak = span_of(level, a, b)
        events.append(
            Event(
                start_s=float(t[a]),
                end_s=float(t[b - 1] + dt),
                onset_s=float(t[on]),
                offset_s=float(t[off]),
                peak_db=peak,
                floor_db=float(np.median(floor[a:b])),
                i0=a,
                i1=b,
            )
        )
    return events, floor
