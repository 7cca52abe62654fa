"""Coarse search: where on the whole tape the take lies, to a sample and a first drift.

Read :func:`_coarse` first: envelope correlation of a few segments of the take against
every position of the tape (:func:`_coarse_candidates`), each candidate checked on the
waveform by drift-scanned coherent GCC-PHAT (:func:`_check_candidate`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import fft as sfft

from corpus_tools.sync._audio import AudioSource
from corpus_tools.sync._gcc import (
    _band_bins,
    _band_weight,
    _band_xcorr,
    _dat_segment,
    _parabolic,
)
from corpus_tools.sync._params import (
    _COARSE_TOL_S,
    _ROOM_COARSE_TOL_S,
    _SUBWINDOWS,
    SyncParams,
    _refuse,
)
from corpus_tools.sync._stream import _Video


@dataclass(frozen=True)
class _Coarse:
    times_s: np.ndarray  # video time of each confident segment's centre
    lags_s: np.ndarray  # t_dat - t_video there
    best: int  # index (in times_s) of the segment with the clearest match
    psr: float  # its check's peak-to-sidelobe ratio
    drift: float  # rough drift from the segments (0 with one segment)
    drift_uncertainty: float  # bound on |drift - true drift|
    tolerance_s: float = 5e-3  # assumed accuracy of the segments' lags
    others: tuple[tuple[float, float], ...] = ()  # (time, lag) of segments off the line


def _local_std(d: np.ndarray, ls: int) -> np.ndarray:
    """Standard deviation (times sqrt(ls)) of every ``ls``-long stretch of ``d``.

    ``out[tau]`` is the norm of ``d[tau : tau + ls]`` minus its mean, the normaliser of a
    correlation coefficient; float64 cumulative sums, computed in place to spare memory.
    """
    d64 = d.astype(np.float64)
    s1 = np.concatenate([[0.0], np.cumsum(d64)])
    d64 *= d64
    s2 = np.concatenate([[0.0], np.cumsum(d64)])
    del d64
    e2 = s2[ls:] - s2[:-ls]
    del s2
    e1 = s1[ls:] - s1[:-ls]
    del s1
    e1 *= e1
    e1 /= ls
    e2 -= e1
    del e1
    np.maximum(e2, 0.0, out=e2)
    return np.sqrt(e2, out=e2)


def _ncc(dspec: np.ndarray, local_std: np.ndarray, v: np.ndarray, n_fft: int) -> np.ndarray:
    """Normalized cross-correlation of ``v`` against every full overlap with the tape.

    ``out[tau]`` is the correlation coefficient of ``v`` and ``d[tau : tau + len(v)]``
    for ``tau`` in ``[0, nd - len(v)]`` (``dspec``: the tape's rfft, ``local_std`` from
    :func:`_local_std`).
    """
    v = v.astype(np.float64) - v.mean()
    vn = float(np.sqrt(np.sum(v * v)))
    c = sfft.irfft(dspec * np.conj(sfft.rfft(v.astype(np.float32), n_fft)), n_fft)
    c = c[: local_std.shape[0]].astype(np.float64)
    ok = local_std > 1e-9 * max(float(local_std.max()), 1e-300)
    np.divide(c, vn * local_std, out=c, where=ok)
    c[~ok] = 0.0
    return c


def _coarse_candidates(
    vd: np.ndarray, dd: np.ndarray, params: SyncParams, take: str, dat_name: str
) -> list[tuple[int, list[float]]]:
    """Per coarse segment: its start (envelope samples) and candidate lags (s).

    Each segment (the loudest ``coarse_segment_s`` in each of up to ``coarse_segments``
    equal parts of the take) is correlated (normalized, on the envelopes) with
    every position on the whole tape; the ``coarse_candidates`` best-separated peaks are
    returned, best first, for the waveform check in :func:`_check_candidate`.
    """
    rc = params.coarse_rate_hz
    nv, nd = vd.shape[0], dd.shape[0]
    ls = min(round(params.coarse_segment_s * rc), nv)
    if ls < rc or nd < ls + 1:
        raise _refuse(
            f"too short to sync: take {nv / rc:.2f} s, tape {nd / rc:.2f} s (need at least "
            "1 s, and a tape longer than the coarse segment)",
            take,
            dat_name,
            retry=False,
        )
    n_seg = max(1, min(params.coarse_segments, nv // ls))
    energy = np.concatenate([[0.0], np.cumsum(vd.astype(np.float64) ** 2)])
    starts = []
    for p in range(n_seg):
        lo = p * (nv - ls) // n_seg
        hi = max(lo, (p + 1) * (nv - ls) // n_seg - (1 if n_seg > 1 else 0))
        cand = np.arange(lo, hi + 1, max(1, rc // 2))
        e = energy[cand + ls] - energy[cand]
        starts.append(int(cand[int(np.argmax(e))]))
    n_fft = sfft.next_fast_len(nd + ls, real=True)
    dspec = sfft.rfft(dd, n_fft)
    local_std = _local_std(dd, ls)
    excl = round(0.1 * rc)
    out = []
    for s0 in starts:
        c = _ncc(dspec, local_std, vd[s0 : s0 + ls], n_fft)
        lags = []
        for _ in range(params.coarse_candidates):
            i = int(np.argmax(c))
            if not c[i] > 0:
                break
            lags.append((_parabolic(c, i) - s0) / rc)  # t_dat - t_video, segment mean
            c[max(0, i - excl) : i + excl + 1] = -np.inf
        out.append((s0, lags))
    return out


@dataclass(frozen=True)
class _Check:
    lag_s: float  # refined lag t_dat - t_video at the reference time
    drift: float  # drift of the best hypothesis
    psr: float  # peak-to-sidelobe ratio of the drift-scanned coherent sum
    arrival: float = math.inf  # first arrival over the later lags (reverberant check)


def _pick_windows(
    video: _Video, rate_hz: int, span_s: tuple[float, float], n: int, n_win: int
) -> list[int]:
    """The ``n`` loudest windows inside the video span ``span_s`` (s).

    When the span holds fewer than ``n`` kept windows (a long take's thinned windows),
    the ``n`` loudest of the ``2 n`` nearest to its centre.
    """
    keys = sorted(video.windows)
    lo, hi = span_s
    inside = [
        k
        for k in keys
        if k * video.hop >= lo * rate_hz and k * video.hop + n_win <= hi * rate_hz
    ]
    if len(inside) < n:
        t_c = (lo + hi) / 2
        near = sorted(keys, key=lambda k: abs((k * video.hop + n_win / 2) / rate_hz - t_c))
        inside = near[: 2 * n]
    loud = sorted(inside, key=lambda k: -float(np.dot(video.windows[k], video.windows[k])))
    return sorted(loud[:n])


@dataclass(frozen=True)
class _SubWindows:
    """The video side of :func:`_check_candidate`, shared by a segment's candidates."""

    keys: tuple[int, ...]  # the windows checked
    t_rel: np.ndarray  # video time of each sub-window's centre minus t_c (s)
    h: int  # half-width of the lag search (samples)
    n_fft: int
    weight: np.ndarray  # band weight over the rfft bins
    band: slice  # the bins where it is not zero
    spectra: tuple[np.ndarray, ...]  # conj(rfft(sub-window)) per sub-window, in order


def _sub_windows(
    video: _Video, rate_hz: int, params: SyncParams, keys: Sequence[int], t_c: float
) -> _SubWindows:
    """Cut the windows ``keys`` into sub-windows and transform them once."""
    n_win = round(params.window_s * rate_hz)
    n_sub = n_win // _SUBWINDOWS
    d = video.factor
    m_sub = n_sub // d  # at the windows' rate
    maxd = params.max_drift_ppm * 1e-6
    t_subs = [
        (k * video.hop + m * n_sub + n_sub / 2) / rate_hz
        for k in keys
        for m in range(_SUBWINDOWS)
    ]
    t_rel = np.array(t_subs) - t_c
    span = float(np.max(np.abs(t_rel))) if t_rel.size else 0.0
    h = round((0.05 + maxd * span) * rate_hz)
    n_fft_mid = sfft.next_fast_len(-(-(n_win + 2 * h + 3) // d), real=True)
    n_fft = d * n_fft_mid
    band = _band_bins(n_fft, rate_hz, params.band_hz)
    hann = np.hanning(m_sub)
    spectra = []
    for k in keys:
        v = video.windows[k].astype(np.float64)
        for m in range(_SUBWINDOWS):
            sub = np.zeros(n_fft_mid)
            sub[m * m_sub : (m + 1) * m_sub] = v[m * m_sub : (m + 1) * m_sub] * hann
            spectra.append(np.conj(sfft.rfft(sub, n_fft_mid)[band]))
    weight = _band_weight(n_fft, rate_hz, params.band_hz)
    return _SubWindows(tuple(keys), t_rel, h, n_fft, weight, band, tuple(spectra))


def _check_candidate(
    video: _Video,
    dat: AudioSource,
    rate_hz: int,
    params: SyncParams,
    subs: _SubWindows,
    lag_s: float,
) -> _Check:
    """Test a candidate lag ``lag_s`` (at the video time of ``subs``) by waveform GCC-PHAT.

    Each window of ``subs`` is cut into ``_SUBWINDOWS`` sub-windows, each correlated
    (GCC-PHAT) with the DAT around the candidate, +-(50 ms + the largest drift over the
    distance). For every drift hypothesis on a grid fine enough that no sub-window is more
    than 1.5 samples off, the sub-window correlations are shifted by the drift and summed:
    a coherent integration over all the windows that a drift would otherwise smear (a
    100 ppm drift moves the lag 0.2 ms within one 2 s window). The best (lag, drift)
    pair is returned with the peak-to-sidelobe ratio of the sum over lags (maximised
    over drift): about 1 for a wrong candidate, clearly more for the right one.
    """
    n_win = round(params.window_s * rate_hz)
    factor = video.factor
    maxd = params.max_drift_ppm * 1e-6
    t_rel, h, n_fft = subs.t_rel, subs.h, subs.n_fft
    span = float(np.max(np.abs(t_rel))) if t_rel.size else 0.0
    corr = np.zeros((t_rel.shape[0], 2 * h + 1))
    row = 0
    for k in subs.keys:
        v0 = k * video.hop
        j_nom = (v0 / rate_hz + lag_s) * rate_hz  # DAT sample of v0 at the candidate
        j0 = math.floor(j_nom) - h - 1
        j1 = j0 + n_win + 2 * h + 3
        # at the windows' rate: seg[m] = tape(j0 + m factor)
        seg, _ = _dat_segment(dat, j0, j1, 1.0, factor, rate_hz, params.dat_channel)
        spec = sfft.rfft(seg, n_fft // factor)[subs.band]
        base = round(j_nom) - j0  # lag index of "exactly the candidate" for sample 0
        for _ in range(_SUBWINDOWS):
            c = _band_xcorr(
                spec,
                subs.spectra[row],
                n_fft,
                subs.weight,
                subs.band,
                params.phat_beta,
                base + h + 1,
            )
            corr[row] = c[base - h : base + h + 1]
            row += 1
    step = 3.0 / (rate_hz * max(span, 1e-3))  # 1.5 samples at the farthest sub-window
    n_d = int(np.ceil(maxd / step))
    drifts = np.arange(-n_d, n_d + 1) * step
    max_shift = int(np.max(np.abs(np.round(drifts[-1] * t_rel * rate_hz)))) if span else 0
    lim = h - max_shift
    best = np.full(2 * lim + 1, -np.inf)
    best_d = np.zeros(2 * lim + 1)
    for d in drifts:
        shifts = np.round(d * t_rel * rate_hz).astype(int)
        total = np.zeros(2 * lim + 1)
        for r, sh in enumerate(shifts):
            total += corr[r, h + sh - lim : h + sh + lim + 1]
        total = np.abs(total)  # either polarity (it is common to all sub-windows)
        better = total > best
        best[better] = total[better]
        best_d[better] = d
    i = int(np.argmax(best))
    excl = round(1e-3 * rate_hz)
    if params.room_tail_s > 0:
        j, score, arrival = _first_arrival(best, i, excl, rate_hz, params)
        return _Check(lag_s + (j - lim) / rate_hz, float(best_d[j]), score, arrival)
    side = best.copy()
    side[max(0, i - excl) : i + excl + 1] = -np.inf
    psr = float(best[i] / side.max()) if np.isfinite(side).any() and side.max() > 0 else 0.0
    return _Check(lag_s + (i - lim) / rate_hz, float(best_d[i]), psr)


_ROOM_GAP_S = 2e-3  # the direct sound stands clear of what follows it this soon


def _first_arrival(
    best: np.ndarray, i: int, excl: int, rate_hz: int, params: SyncParams
) -> tuple[int, float, float]:
    """The direct sound in a reverberant coherent sum: ``(index, score, arrival)``.

    The camera hears the room's reflections after the direct sound, so they lie at
    *smaller* lags ``t_dat - t_video`` than it, up to ``room_tail_s`` behind; at larger
    lags there is only noise. Among the local maxima from the highest peak ``i`` up to
    ``room_tail_s`` above it that reach a quarter of it, the direct sound is the
    latest-lag one that stands ``min_arrival_ratio`` times above everything at still
    larger lags and over the 1-2 ms behind it (``arrival``; 0 when fewer than 5 ms of
    later lags were searched): a direct sound is followed by a short gap before the
    first reflection (a camera a few metres away: 2 ms or more), the onset of a dense
    tail is not. When none does, the direct sound may be hidden in the noise and a
    reflection taken for it: the best ratio is returned, and the check fails.
    ``score`` is the highest peak over the sum's median; a wrong place on the tape
    gives a noise-like sum, whose highest peak is about 4-6 times its median.
    """
    score = float(best[i] / max(float(np.median(best)), 1e-30))
    tail = round(params.room_tail_s * rate_hz)
    seg = best[i : min(best.shape[0], i + tail + 1)]
    inner = (seg[1:-1] >= seg[:-2]) & (seg[1:-1] >= seg[2:]) & (seg[1:-1] >= 0.25 * seg[0])
    peaks = [i + int(k) + 1 for k in np.flatnonzero(inner)[::-1]] + [i]
    need = round(5e-3 * rate_hz)
    got = (i, 0.0)
    gap = round(_ROOM_GAP_S * rate_hz)
    for j in peaks:
        later = best[j + excl + 1 :]
        if later.shape[0] < need or not later.max() > 0 or j - gap < 0:
            continue
        behind = best[j - gap : max(j - excl, j - gap + 1)]
        arrival = float(best[j] / max(later.max(), behind.max()))
        if arrival >= params.min_arrival_ratio:
            return j, score, arrival
        if arrival > got[1]:
            got = (j, arrival)
    return got[0], score, got[1]


def _coarse(
    video: _Video,
    dd: np.ndarray,
    dat: AudioSource,
    rate_hz: int,
    params: SyncParams,
    take: str,
    dat_name: str,
) -> _Coarse:
    """Locate the take on the whole tape (see the module docstring) or refuse."""
    rc = params.coarse_rate_hz
    ls = min(round(params.coarse_segment_s * rc), video.envelope.shape[0])
    n_win = round(params.window_s * rate_hz)
    t_seg, checks, ratio = [], [], []
    for s0, lags in _coarse_candidates(video.envelope, dd, params, take, dat_name):
        if not lags:
            continue
        t_c = (s0 + ls / 2) / rc
        segment = (s0 / rc, (s0 + ls) / rc)
        n_check = params.verify_windows * (2 if params.room_tail_s > 0 else 1)
        keys = _pick_windows(video, rate_hz, segment, n_check, n_win)
        subs = _sub_windows(video, rate_hz, params, keys, t_c)
        found = [_check_candidate(video, dat, rate_hz, params, subs, g) for g in lags]
        order = sorted(range(len(found)), key=lambda i: -found[i].psr)
        first = found[order[0]]
        second = found[order[1]].psr if len(order) > 1 else 1.0
        t_seg.append(t_c)
        checks.append(first)
        ratio.append(first.psr / max(second, 1.0))
    t_a = np.array(t_seg)
    lags_a = np.array([c.lag_s for c in checks])
    score_a = np.array([c.psr for c in checks])
    ratio_a = np.array(ratio)
    arrival_a = np.array([c.arrival for c in checks])
    room = params.room_tail_s > 0
    need = params.min_room_score if room else params.min_verify_psr
    ok = (score_a >= need) & (ratio_a >= params.min_coarse_psr)
    if room:
        ok &= arrival_a >= params.min_arrival_ratio
    if not ok.any():
        i = int(np.argmax(score_a)) if score_a.size else -1
        got = f"{score_a[i]:.2f} ({ratio_a[i]:.2f}x the runner-up)" if i >= 0 else "none"
        if room:
            arr = f"{arrival_a[i]:.2f}" if i >= 0 else "none"
            raise _refuse(
                "no clear match on the tape, dry or reverberant: the best position's "
                f"peak-to-noise ratio is {got}, need {need} and "
                f"{params.min_coarse_psr}x, and its first arrival stands {arr}x above "
                f"the later lags, need {params.min_arrival_ratio}x (the tape does not "
                "hold the take, or the camera audio is too reverberant or noisy)",
                take,
                dat_name,
            )
        why = "" if params.room_retry_s > 0 else "; the tape does not seem to contain it"
        raise _refuse(
            "no clear match anywhere on the tape: the best position's waveform "
            f"peak-to-sidelobe ratio is {got}, need {params.min_verify_psr} and "
            f"{params.min_coarse_psr}x{why}",
            take,
            dat_name,
        )
    best = int(np.argmax(np.where(ok, score_a, -np.inf)))
    maxd = params.max_drift_ppm * 1e-6
    tol_s = _ROOM_COARSE_TOL_S if room else _COARSE_TOL_S
    tol = maxd * np.abs(t_a - t_a[best]) + tol_s
    agree = np.abs(lags_a - lags_a[best]) <= tol
    off = ok & ~agree
    near = np.abs(lags_a - lags_a[best]) <= tol + params.max_jump_s
    others = tuple((float(t), float(g)) for t, g in zip(t_a[off], lags_a[off], strict=True))
    if np.any(off) and params.max_jump_s > 0 and np.all(near[off]):
        ok &= agree  # a jump in the lag line? the piecewise stage must explain it
    elif np.any(off):
        raise _refuse(
            "ambiguous match: parts of the take at "
            + ", ".join(f"{t:.1f} s" for t in t_a[ok])
            + " lie at DAT lags "
            + ", ".join(f"{x:.4f} s" for x in lags_a[ok])
            + ", which no plausible clock drift explains",
            take,
            dat_name,
        )
    t_ok, lag_ok = t_a[ok], lags_a[ok]
    span = float(t_ok.max() - t_ok.min()) if t_ok.shape[0] > 1 else 0.0
    if span >= 10.0:
        drift = float(np.clip(np.polyfit(t_ok, lag_ok, 1)[0], -maxd, maxd))
        unc = min(maxd, 2 * tol_s / span)
    else:  # one place: the drift hypothesis that summed best, to a grid step or so
        drift = checks[best].drift
        unc = min(maxd, 20e-6)
    best_ok = int(np.flatnonzero(ok).tolist().index(best))
    return _Coarse(t_ok, lag_ok, best_ok, float(score_a[best]), drift, unc, tol_s, others)
