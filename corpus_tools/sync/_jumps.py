"""Piecewise sync: a lag line that jumps (DAT dropout, deck paused and resumed).

Read :func:`_pieces` first: it looks for windows off the fitted line that lie on another
line of the same drift, and :func:`_joint_fit` fits all the segments with one drift and
an offset each; :func:`_locate_jump` finds where, between two segments, the jump lies.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from corpus_tools.sync._audio import AudioSource, _mono
from corpus_tools.sync._fit import _Fit, _small_sample_factor
from corpus_tools.sync._gcc import _measure_windows, _WindowLag
from corpus_tools.sync._params import SyncParams, _Model
from corpus_tools.sync._stream import _Video

_MIN_JUMP_S = 2e-3  # a window this far off the line is on another segment, not noise
_GROUP_S = 1e-3  # windows of one segment agree on the jump to this


@dataclass(frozen=True)
class _Piece:
    first: int  # index (into the take's windows) of the segment's first window
    last: int  # and of its last one
    offset: float  # measured lag at t_video = 0 of the segment's line (s)


def _pieces(
    video: _Video,
    source: AudioSource,
    rate_hz: int,
    fit: _Fit,
    wl: Sequence[_WindowLag],
    keys: Sequence[int],
    params: SyncParams,
    polarity: int,
) -> list[_Piece]:
    """The segments of the take's lag line, in time order; ``[]`` when it does not jump.

    The windows the fit left out are measured again within +-``max_jump_s`` of the
    fitted line; confident ones more than 2 ms off it that agree (within 1 ms) on one
    jump, at least ``min_windows`` of them, with no window of the fitted line among
    them, make a segment. The fitted line's own windows make the other segment(s).
    """
    n = len(keys)
    left = [i for i in range(n) if not fit.used[i] and wl[i].inside]
    if params.max_jump_s <= 0 or len(left) < params.min_windows:
        return []
    wide = _measure_windows(
        video,
        source,
        rate_hz,
        fit.model,
        [keys[i] for i in left],
        [params.max_jump_s] * len(left),
        params,
        polarity,
    )
    m = fit.model
    idx, res = [], []
    for i, w in zip(left, wide, strict=True):
        r = w.lag_s - (m.offset + m.drift * w.t_s)
        if w.inside and w.psr >= params.min_window_psr and abs(r) > _MIN_JUMP_S:
            idx.append(i)
            res.append(r)
    if len(idx) < params.min_windows:
        return []
    order = np.argsort(res)
    groups: list[list[int]] = []
    for o in order:
        if groups and res[o] - res[groups[-1][0]] <= 2 * _GROUP_S:
            groups[-1].append(int(o))
        else:
            groups.append([int(o)])
    used = np.flatnonzero(fit.used)
    pieces = []
    for g in groups:
        if len(g) < params.min_windows:
            continue
        members = sorted(idx[o] for o in g)
        lo, hi = members[0], members[-1]
        if np.any((used > lo) & (used < hi)):
            continue  # interleaved with the fitted line: not a segment
        pieces.append(_Piece(lo, hi, m.offset + float(np.median([res[o] for o in g]))))
    if not pieces:
        return []
    # the fitted line's windows, split around the other segments
    bounds = sorted(pieces, key=lambda p: p.first)
    rest, start = [], 0
    for p in [*bounds, None]:
        stop = n if p is None else p.first
        own = [int(i) for i in used if start <= i < stop]
        if own:
            rest.append(_Piece(own[0], own[-1], m.offset))
        if p is not None:
            start = p.last + 1
    out = sorted(bounds + rest, key=lambda p: p.first)
    for a, b in itertools.pairwise(out):
        if b.first <= a.last or abs(a.offset - b.offset) <= _MIN_JUMP_S:
            return []  # overlapping, or two pieces of one line: not a clean jump
    return out


def _joint_fit(
    wl: Sequence[_WindowLag],
    piece_of: np.ndarray,
    n_pieces: int,
    params: SyncParams,
    overlap: float,
) -> tuple[np.ndarray, float, np.ndarray, np.ndarray, float, float]:
    """One drift, an offset per segment: ``(offsets, drift, used, offset_se, drift_se,
    rms)``.

    Least squares on the confident windows of every segment (``piece_of`` >= 0), then
    again on those within ``outlier_k`` robust standard deviations (MAD) of the lines;
    standard errors as in the per-take fit (overlap inflation, Student's t).
    """
    t = np.array([w.t_s for w in wl])
    y = np.array([w.lag_s for w in wl])
    conf = np.array([w.inside and w.psr >= params.min_window_psr for w in wl])
    conf &= np.isfinite(y) & (piece_of >= 0)
    use = conf.copy()
    floor = params.outlier_floor_ms * 1e-3
    for _ in range(5):
        x = np.zeros((t.shape[0], n_pieces + 1))
        x[use, piece_of[use]] = 1.0
        x[:, n_pieces] = t
        coef, *_ = np.linalg.lstsq(x[use], y[use], rcond=None)
        xa = np.zeros_like(x)
        xa[conf, piece_of[conf]] = 1.0
        xa[:, n_pieces] = t
        r = y - xa @ coef
        mad = 1.4826 * float(np.median(np.abs(r[use] - np.median(r[use]))))
        new = conf & (np.abs(r) <= max(params.outlier_k * mad, floor))
        if np.array_equal(new, use):
            break
        use = new
    x = np.zeros((t.shape[0], n_pieces + 1))
    x[use, piece_of[use]] = 1.0
    x[:, n_pieces] = t
    xu = x[use]
    r = y[use] - xu @ coef
    dof = max(1, int(use.sum()) - n_pieces - 1)
    cov = float(np.sum(r**2) / dof) * np.linalg.inv(xu.T @ xu) * max(1.0, overlap)
    widen = _small_sample_factor(dof)
    se = np.sqrt(np.diag(cov)) * widen
    rms = float(np.sqrt(np.mean(r**2))) if r.size else math.inf
    return coef[:n_pieces], float(coef[n_pieces]), use, se[:n_pieces], se[-1], rms


def _locate_jump(
    source: AudioSource,
    rate_hz: int,
    params: SyncParams,
    a: _Model,
    b: _Model,
    t_lo: float,
    t_hi: float,
) -> tuple[float, float]:
    """Video time (s) of the jump from line ``a`` to ``b`` in ``[t_lo, t_hi]``, and the
    half-width (s) of the interval it is known to lie in.

    A DAT dropout or an inserted gap is digital silence: when the tape holds exactly one
    run of zero samples about as long as the jump (half to twice its size) between the
    two lines' positions, the jump is where line ``a`` reaches its first zero (to a
    sample). Otherwise (a pause of the deck leaves no gap on the tape) it lies somewhere
    between the two segments' windows: the middle is returned with half their distance.
    """
    size = b.offset - a.offset
    j0 = max(0, math.floor(float(a.dat_time(t_lo)) * rate_hz))
    j1 = min(source.n_frames, math.ceil(float(b.dat_time(t_hi)) * rate_hz))
    mid = (t_lo + t_hi) / 2
    half = max(0.0, (t_hi - t_lo) / 2)
    if size <= 0 or j1 - j0 < 2:
        return mid, half
    x = _mono(source.read(j0, j1), None)
    zero = np.concatenate([[False], x == 0.0, [False]])
    edges = np.flatnonzero(np.diff(zero.astype(np.int8)))
    starts, stops = edges[0::2], edges[1::2]
    length = (stops - starts) / rate_hz
    fit = (length >= 0.5 * size) & (length <= 2.0 * size)
    if int(fit.sum()) != 1:
        return mid, half
    s0 = (j0 + int(starts[fit][0])) / rate_hz
    return (s0 - a.offset) / (1.0 + a.drift), 1.0 / rate_hz
