"""The tape's clock: one drift over every take of a DAT tape, and the takes checked on it.

Read :func:`fit_tape` first. Takes recorded on one tape share its crystal, so their
window lags constrain one drift far better than a short take's own few seconds do; each
take's own fit stays the check: a take whose drift disagrees with the tape's beyond its
own uncertainty (3 of its standard errors, a 99.7 % interval) is flagged and left out of
the tape's fit (a deck that changed speed, a wrong match), so one bad take cannot pull
the others.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from corpus_tools.sync._fit import _group_fit
from corpus_tools.sync._params import SyncParams, SyncResult

DISAGREE_SE = 3.0
"""A take disagrees with the tape when its drift is more than this many of its own
standard errors from the tape's (the per-take SE is widened so that 3 of them is a
99.7 % interval)."""


@dataclass(frozen=True)
class TakeOnTape:
    """One take checked against its tape's drift (units in the names).

    Attributes
    ----------
    take
        The take.
    drift_ppm, drift_se_ppm
        The take's own drift and standard error (its per-take fit).
    disagreement_se
        ``(drift_ppm - tape drift) / drift_se_ppm``: how many of its own standard
        errors the take's drift lies from the tape's.
    flagged
        ``|disagreement_se| > DISAGREE_SE``: left out of the tape's fit, a QC warning.
    offset_s, offset_se_s
        The take's offset refitted on the tape's drift (picture instant; first
        segment), and its standard error; the take's own when it is flagged.
    residual_rms_ms
        RMS of the take's used windows about its lines on the tape's drift, ms.
    """

    take: str
    drift_ppm: float
    drift_se_ppm: float
    disagreement_se: float
    flagged: bool
    offset_s: float
    offset_se_s: float
    residual_rms_ms: float


@dataclass(frozen=True)
class TapeFit:
    """One DAT tape's drift from all its takes (:func:`fit_tape`).

    Attributes
    ----------
    dat
        The tape.
    drift_ppm, drift_se_ppm
        The tape's drift against the video clock and its standard error (ppm), from the
        takes not flagged.
    takes
        Every take, in the order given, checked on that drift.
    """

    dat: str
    drift_ppm: float
    drift_se_ppm: float
    takes: tuple[TakeOnTape, ...]

    @property
    def n_flagged(self) -> int:
        """Takes whose own drift disagrees with the tape's."""
        return sum(t.flagged for t in self.takes)


def _segments_of(r: SyncResult) -> list[float]:
    """Video times (s) where a take's lag line jumps (DAT jumps, timecode breaks)."""
    return sorted(float(j["t_video_s"]) for j in r.jumps)


def fit_tape(results: Sequence[SyncResult], params: SyncParams | None = None) -> TapeFit:
    """One drift for the takes of a DAT tape, robustly, with every take checked on it.

    Method: the used windows of every take (a take whose lag line jumps contributes
    one offset per segment) are fitted by least squares with one shared drift and an
    offset per segment (covariance inflated for overlapping windows, widened for the
    degrees of freedom, as in the per-take fit). Takes whose own drift lies more than
    :data:`DISAGREE_SE` of their own standard errors from the tape's are flagged and
    the fit is repeated without them, until the set of flagged takes is stable (at
    most once per take; a take is never left out when it is the only one left).

    Parameters
    ----------
    results
        The per-take sync results of one tape (:func:`estimate_sync`).
    params
        For the window length (the overlap inflation).

    Raises
    ------
    ValueError
        No results, or results of several tapes (a programming error).
    """
    params = params or SyncParams()
    if not results:
        raise ValueError("fit_tape needs at least one take")
    tapes = {r.dat for r in results}
    if len(tapes) != 1:
        raise ValueError(f"fit_tape needs takes of one tape, got {sorted(tapes)}")
    flagged = np.zeros(len(results), dtype=bool)
    for _ in range(len(results)):
        drift, drift_se, offsets = _fit_drift(results, ~flagged, params)
        z = np.array(
            [
                (r.drift_ppm - drift * 1e6) / r.drift_se_ppm if r.drift_se_ppm > 0 else 0.0
                for r in results
            ]
        )
        new = np.abs(z) > DISAGREE_SE
        if new.all():  # nothing agrees: keep the most certain take as the tape's
            new[int(np.argmin([r.drift_se_ppm for r in results]))] = False
        if np.array_equal(new, flagged):
            break
        flagged = new
    takes = []
    for k, r in enumerate(results):
        if flagged[k]:
            offset, offset_se, rms = r.offset_s, r.offset_se_s, r.residual_rms_ms
        else:
            offset, offset_se, rms = offsets[k]
        takes.append(
            TakeOnTape(
                take=r.take,
                drift_ppm=r.drift_ppm,
                drift_se_ppm=r.drift_se_ppm,
                disagreement_se=float(z[k]),
                flagged=bool(flagged[k]),
                offset_s=offset,
                offset_se_s=offset_se,
                residual_rms_ms=rms,
            )
        )
    return TapeFit(
        dat=results[0].dat,
        drift_ppm=drift * 1e6,
        drift_se_ppm=drift_se * 1e6,
        takes=tuple(takes),
    )


def _fit_drift(
    results: Sequence[SyncResult], use: np.ndarray, params: SyncParams
) -> tuple[float, float, dict[int, tuple[float, float, float]]]:
    """Shared drift of the takes ``use``: (drift, drift_se, take -> (offset, se, rms))."""
    rows_t, rows_y, rows_g, take_of, first_group = [], [], [], [], {}
    n_groups = 0
    for k, r in enumerate(results):
        if not use[k]:
            continue
        first_group[k] = n_groups
        cuts = _segments_of(r)
        for t, y, u in zip(r.window_times_s, r.window_lags_s, r.window_used, strict=True):
            if u:
                rows_t.append(t)
                rows_y.append(y)
                rows_g.append(n_groups + int(np.searchsorted(cuts, t, side="right")))
                take_of.append(k)
        n_groups += len(cuts) + 1
    hops = [
        float(np.median(np.diff(r.window_times_s)))
        for k, r in enumerate(results)
        if use[k] and len(r.window_times_s) > 1
    ]
    inflate = max([1.0] + [params.window_s / h for h in hops if h > 0])
    group = np.array(rows_g, dtype=np.int64)
    coef, cov, resid = _group_fit(
        np.array(rows_t), np.array(rows_y), group, n_groups, inflate
    )
    drift = float(coef[n_groups])
    owner = np.array(take_of)
    out = {}
    for k, g in first_group.items():
        rk = resid[owner == k]
        rms_ms = float(np.sqrt(np.mean(rk**2))) * 1e3 if rk.size else math.nan
        offset = float(coef[g]) + (1.0 + drift) * results[k].acoustic_delay_s
        out[k] = (offset, float(np.sqrt(cov[g, g])), rms_ms)
    return drift, float(np.sqrt(cov[n_groups, n_groups])), out
