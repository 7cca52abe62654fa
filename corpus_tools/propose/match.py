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
(sentences 2-5 s, words ~0.5-1 s, syllables a few hundred ms); with a prompt text the
median is :data:`S_PER_CHAR` per character.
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
"""Median speech per character of a prompt text (s; Japanese kana or romaji morae)."""
TEXT_SIGMA = 0.3
SKIP = 5.0
EXTRA = 7.0
RETAKE = 2.5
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
    """``0.5 * (ln(d / median) / sigma) ** 2``: log-normal negative log-likelihood."""
    z = math.log(max(duration_s, 1e-3) / median_s) / sigma
    return 0.5 * z * z


def expected(category: str, text: str | None = None) -> tuple[float, float]:
    """Median (s) and log-sigma of a prompt's speech span."""
    if text:
        n = len("".join(text.split()))
        if n:
            return max(0.15, S_PER_CHAR * n), TEXT_SIGMA
    return EXPECTED_S[category]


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

    Returns
    -------
    Alignment
        The Viterbi path and per-row posteriors (see the module).
    """
    m, n = len(durations), len(rows)
    sim = similarity or {}
    read = [[duration_cost(d, *r) for r in rows] for d in durations]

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
