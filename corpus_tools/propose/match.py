"""Which utterance is which prompt: an alignment of the take's readings to its script.

The speaker reads the script in order, but a real session also holds false starts, a
prompt read again, a prompt skipped and now and then a sound that got past the noise
classifier. The alignment is a path through the lattice of states ``(i, j)``: the first
``i`` utterances and the first ``j`` script rows explained. From a state, one of:

* **read**: row ``j`` is utterance ``i``; cost :func:`duration_cost` of its length for
  the row's category (or its text);
* **retake**: row ``j`` is utterance ``i + 1``, and ``i`` was an earlier attempt at it
  (a false start, or a complete reading the speaker repeated); cost :data:`RETAKE` plus
  the duration cost of ``i + 1``, plus a penalty when the attempt is not shorter than
  the reading, minus a bonus for how well the attempt's envelope matches the start of
  the reading (a false start repeats the same words);
* **skip**: row ``j`` was not read; cost :data:`SKIP`;
* **extra**: utterance ``i`` belongs to no row; cost :data:`EXTRA`.

Costs are negative log-likelihoods (nats), so the same lattice gives the best path
(Viterbi) and, by the forward-backward algorithm, the posterior probability of each
row's assignment: the match confidence. A skip whose place the durations cannot tell
(a word skipped in a run of words) shows as a low posterior on the rows around it.

Expected durations of the speech span (onset to offset, s) are log-normal per category
(:data:`EXPECTED_S`: median and log-standard deviation), after the ATR inventory
(sentences 2-5 s, words ~0.5-1 s, syllables a few hundred ms). With a prompt text the
median is :data:`S_PER_CHAR` per mora (:func:`morae`): Japanese morae are roughly
isochronous, so a text tells the length far better than its category does, and that
is what places a skip in a run of same-category prompts. A speaker's pace is not
:data:`S_PER_CHAR`: :func:`fit_pace` scales it to the take from a first alignment.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

EXPECTED_S: dict[str, tuple[float, float]] = {
    "sentence": (2.8, 0.3),
    "word": (0.7, 0.35),
    "syllable": (0.3, 0.35),
    "digit_alpha": (0.45, 0.4),
}
"""Per category: median speech span (s) and log-standard deviation."""
S_PER_CHAR = 0.13
"""Median speech per mora of a prompt text (s), before :func:`fit_pace`."""
TEXT_SIGMA = 0.3
"""Log-standard deviation of a text's speech span around its pace (before the fit)."""
PACE_SIGMA_MIN = 0.05
"""The least log-spread :func:`fit_pace` gives (durations are measured to ~10 ms)."""
PACE_MIN_ROWS = 8
"""Confident text rows :func:`fit_pace` needs (fewer: the first guess is kept)."""
FIRST_PACE_MIN_ROWS = 3
"""Text rows :func:`first_pace` needs (fewer: :data:`S_PER_CHAR`)."""
OUTLIER_P = 0.05
"""Share of readings whose span a text's pace does not predict (:func:`duration_cost`)."""
OUTLIER_SIGMA = 0.45
"""Log-sigma of those readings' spans."""
_SMALL_KANA = frozenset("ぁぃぅぇぉゃゅょゎァィゥェォャュョヮ")
SKIP = 5.0
EXTRA = 7.0
RETAKE = 3.9
SIMILARITY_BONUS = 3.0
"""Bonus (nats) for an attempt whose envelope matches the reading's start exactly."""


@dataclass(frozen=True)
class Reading:
    """What the alignment says a script row is.

    Attributes
    ----------
    row
        Index into the script.
    utterance
        Index of the utterance cut for the row, or None (skipped).
    attempts
        Indices of earlier attempts at the row (false starts, repeated readings).
    posterior
        Probability of this assignment given the lattice (0..1).
    """

    row: int
    utterance: int | None
    attempts: tuple[int, ...]
    posterior: float


@dataclass(frozen=True)
class Alignment:
    """The best path: one :class:`Reading` per script row, and the unexplained
    utterances (with their posterior of being extra)."""

    readings: tuple[Reading, ...]
    extra: tuple[tuple[int, float], ...]
    cost: float


def duration_cost(duration_s: float, median_s: float, sigma: float) -> float:
    """Negative log-likelihood of a speech span (nats, 0 at the median).

    Method: a log-normal of log-sigma ``sigma`` around ``median_s``, mixed with a wide
    one (:data:`OUTLIER_SIGMA`, weight :data:`OUTLIER_P`) for the readings a text does
    not predict (an unusually fast or slow reading): ``-ln((1 - p) exp(-z**2 / 2) +
    p (sigma / sigma_w) exp(-z_w**2 / 2))`` with ``z = ln(d / median) / sigma``,
    minus its value at the median. Without the wide part one such reading costs more
    than skipping its row and calling its utterance extra, and the skip lands there.
    """
    return robust_cost(math.log(max(duration_s, 1e-3) / median_s), sigma, OUTLIER_SIGMA)


def robust_cost(x: float, sigma: float, wide_sigma: float | None = None) -> float:
    """``-ln`` of a Gaussian of ``sigma`` mixed with a wide one (weight
    :data:`OUTLIER_P`, ``wide_sigma``, default ``5 * sigma``) at residual ``x``, minus
    its value at 0 (see :func:`duration_cost`)."""
    wide = max(wide_sigma if wide_sigma is not None else 5.0 * sigma, sigma)
    z, z_w = x / sigma, x / wide
    ratio = sigma / wide
    like = (1 - OUTLIER_P) * math.exp(-0.5 * z * z) + OUTLIER_P * ratio * math.exp(
        -0.5 * z_w * z_w
    )
    return -math.log(like) + math.log(1 - OUTLIER_P + OUTLIER_P * ratio)


def morae(text: str) -> int:
    """Morae of a kana text: its characters but spaces and punctuation, small kana
    (ゃ, ぁ, ...: one mora with the kana before) not counted; ``ー``, ``っ`` and ``ん``
    count (each is a mora). Kanji count one each (a crude floor for mixed texts)."""
    return sum(
        1
        for c in text
        if not c.isspace() and c not in _SMALL_KANA and c not in "、。，．,.!?！？「」"
    )


@dataclass(frozen=True)
class Pace:
    """A speaker's pace on a take: seconds per mora and the log-spread of text rows'
    spans around it, per category (the pooled figures where a category has too few)."""

    s_per_mora: float
    sigma: float
    by_category: Mapping[str, tuple[float, float]]

    def of(self, category: str) -> tuple[float, float]:
        """``(s_per_mora, sigma)`` of a category."""
        return self.by_category.get(category, (self.s_per_mora, self.sigma))


def expected(
    category: str, text: str | None = None, pace: Pace | None = None
) -> tuple[float, float]:
    """Median (s) and log-sigma of a prompt's speech span: from the text's
    :func:`morae` at the take's ``pace`` (:data:`S_PER_CHAR` and :data:`TEXT_SIGMA`
    before it is known) when there is a text, else the category's."""
    if text:
        n = morae(text)
        if n:
            s_per_mora, sigma = pace.of(category) if pace else (S_PER_CHAR, TEXT_SIGMA)
            return max(0.1, s_per_mora * n), sigma
    return EXPECTED_S[category]


def _pace_of(logs: Sequence[float]) -> tuple[float, float]:
    med = float(np.median(logs))
    mad = float(np.median(np.abs(np.asarray(logs) - med)))
    return math.exp(med), min(TEXT_SIGMA, max(PACE_SIGMA_MIN, 1.4826 * mad))


def first_pace(durations: Sequence[float], texts: Sequence[str | None]) -> Pace | None:
    """A first guess of the speaker's pace, before any alignment (or None).

    Method: the take's utterances are mostly its rows, so the median log span of the
    utterances less the median log :func:`morae` of the rows is the log pace (quantile
    matching; robust to the few skips, attempts and extras). Only when at least
    :data:`FIRST_PACE_MIN_ROWS` rows, and nine in ten of them, have a text; the spread is
    :data:`TEXT_SIGMA` (not yet measured).
    """
    n = [morae(t) for t in texts if t]
    n = [k for k in n if k]
    if len(n) < FIRST_PACE_MIN_ROWS or len(n) < 0.9 * len(texts) or not durations:
        return None
    log_d = np.log(np.maximum(np.asarray(durations, float), 1e-3))
    s = math.exp(float(np.median(log_d)) - float(np.median(np.log(n))))
    return Pace(s, TEXT_SIGMA, {})


def fit_pace(
    alignment: Alignment,
    durations: Sequence[float],
    texts: Sequence[str | None],
    categories: Sequence[str],
    min_posterior: float = 0.9,
) -> Pace | None:
    """The speaker's pace on this take (:class:`Pace`), or None when too few rows tell.

    Method: over the rows the alignment reads with a posterior of at least
    ``min_posterior``, with a text and no earlier attempt (a re-read may be paced
    differently), ``ln(duration / morae)``; the pace is ``exp`` of its median and the
    spread ``1.4826 * MAD`` (a robust standard deviation, kept within
    :data:`PACE_SIGMA_MIN`..:data:`TEXT_SIGMA`), pooled and per category with at least
    :data:`PACE_MIN_ROWS` rows; None when the pool has fewer. Median and MAD ignore the
    few rows a first alignment got wrong.
    """
    logs: dict[str, list[float]] = {}
    for r in alignment.readings:
        text = texts[r.row]
        if r.utterance is None or r.attempts or not text or r.posterior < min_posterior:
            continue
        n = morae(text)
        if n:
            logs.setdefault(categories[r.row], []).append(
                math.log(max(durations[r.utterance], 1e-3) / n)
            )
    pooled = [v for vs in logs.values() for v in vs]
    if len(pooled) < PACE_MIN_ROWS:
        return None
    s_per_mora, sigma = _pace_of(pooled)
    by_category = {c: _pace_of(vs) for c, vs in logs.items() if len(vs) >= PACE_MIN_ROWS}
    return Pace(s_per_mora, sigma, by_category)


def _logsumexp(values: list[float]) -> float:
    if not values:
        return -math.inf
    top = max(values)
    if top == -math.inf:
        return top
    return top + math.log(sum(math.exp(v - top) for v in values))


def align(
    durations: Sequence[float],
    rows: Sequence[tuple[float, float]],
    similarity: Mapping[int, float] | None = None,
    extra_read: np.ndarray | None = None,
) -> Alignment:
    """Align utterances (their durations, s, in time order) to script rows.

    Parameters
    ----------
    durations
        Speech span of each utterance.
    rows
        ``(median_s, sigma)`` of each script row (:func:`expected`).
    similarity
        ``i -> r``: how well utterance ``i`` matches the start of utterance ``i + 1``
        (0..1); missing pairs count 0.
    extra_read
        ``(utterances, rows)`` costs (nats) added to reading utterance ``i`` as row
        ``j`` (e.g. :func:`corpus_tools.propose.colour.colour_costs`).

    Returns
    -------
    Alignment
        The Viterbi path and per-row posteriors (see the module).
    """
    m, n = len(durations), len(rows)
    sim = similarity or {}
    read = [[duration_cost(d, *r) for r in rows] for d in durations]
    if extra_read is not None:
        read = [
            [c + float(extra_read[i, j]) for j, c in enumerate(cs)]
            for i, cs in enumerate(read)
        ]

    def retake_cost(i: int, j: int) -> float:
        d0, d1 = durations[i], durations[i + 1]
        longer = max(0.0, math.log(d0 / d1)) * 6.0
        return RETAKE + read[i + 1][j] + longer - SIMILARITY_BONUS * sim.get(i, 0.0)

    # edges from state (i, j): (di, dj, cost, kind)
    def edges(i: int, j: int) -> list[tuple[int, int, float, str]]:
        out = []
        if j < n:
            out.append((0, 1, SKIP, "skip"))
        if i < m:
            out.append((1, 0, EXTRA, "extra"))
        if i < m and j < n:
            out.append((1, 1, read[i][j], "read"))
        if i + 1 < m and j < n:
            out.append((2, 1, retake_cost(i, j), "retake"))
        return out

    inf = math.inf
    best = np.full((m + 1, n + 1), inf)
    back: dict[tuple[int, int], tuple[int, int, str]] = {}
    alpha = np.full((m + 1, n + 1), -inf)
    best[0, 0] = 0.0
    alpha[0, 0] = 0.0
    cache: dict[tuple[int, int], list[tuple[int, int, float, str]]] = {}
    for i in range(m + 1):
        for j in range(n + 1):
            es = cache[(i, j)] = edges(i, j)
            if best[i, j] == inf:
                continue
            for di, dj, c, kind in es:
                a, b = i + di, j + dj
                if best[i, j] + c < best[a, b]:
                    best[a, b] = best[i, j] + c
                    back[(a, b)] = (i, j, kind)
                alpha[a, b] = _logsumexp([alpha[a, b], alpha[i, j] - c])
    beta = np.full((m + 1, n + 1), -inf)
    beta[m, n] = 0.0
    for i in range(m, -1, -1):
        for j in range(n, -1, -1):
            if (i, j) == (m, n):
                continue
            beta[i, j] = _logsumexp(
                [-c + beta[i + di, j + dj] for di, dj, c, _ in cache[(i, j)]]
            )
    z = alpha[m, n]

    def posterior(i: int, j: int, di: int, dj: int, c: float) -> float:
        return float(math.exp(alpha[i, j] - c + beta[i + di, j + dj] - z))

    path = []
    state = (m, n)
    while state != (0, 0):
        i, j, kind = back[state]
        path.append((i, j, kind))
        state = (i, j)
    path.reverse()
    readings: list[Reading] = []
    extra: list[tuple[int, float]] = []
    for i, j, kind in path:
        for di, dj, c, k in cache[(i, j)]:
            if k == kind:
                p = posterior(i, j, di, dj, c)
                break
        if kind == "skip":
            readings.append(Reading(j, None, (), p))
        elif kind == "extra":
            extra.append((i, p))
        elif kind == "read":
            readings.append(Reading(j, i, (), p))
        else:
            readings.append(Reading(j, i + 1, (i,), p))
    return Alignment(tuple(readings), tuple(extra), float(best[m, n]))
