"""Robust straight-line fit of the window lags, its checks, and the joint tape fit.

Read :func:`_robust_fit` first (Theil-Sen, then least squares on the inliers); then
:func:`_check_fit` (the refusals) and :func:`fit_tape_drift` (takes of one tape share
one drift).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from corpus_tools.sync._design import t_over_z, theil_sen
from corpus_tools.sync._gcc import _WindowLag
from corpus_tools.sync._params import SyncParams, SyncResult, _Model, _refuse


@dataclass(frozen=True)
class _Fit:
    model: _Model
    used: np.ndarray  # bool per window
    offset_se: float
    drift_se: float
    rms: float  # s
    n_confident: int


def _small_sample_factor(dof: int) -> float:
    """Widening of a standard error estimated with ``dof`` degrees of freedom.

    With few windows the residual scatter itself is uncertain, so +-3 naive standard
    errors cover the truth less often than 99.7 % (with 6 windows, about 96 %). The
    reported errors are widened by ``t(0.99865, dof) / z(0.99865)`` so that +-3 of them
    is a 99.7 % interval under Student's t; the factor is 2.2 for 6 windows, 1.15 for
    22 and tends to 1.
    """
    q = 0.99865
    return t_over_z(q, max(dof, 1))


def _robust_fit(
    wl: Sequence[_WindowLag], params: SyncParams, start: _Model | None, overlap: float
) -> _Fit | None:
    """Theil-Sen start, then least squares on the windows within the MAD bound.

    ``overlap`` (window length over effective hop, >= 1) inflates the covariance: the
    errors of overlapping windows are correlated, so they count as fewer windows.
    The Theil-Sen line (the median of pairwise slopes; Theil 1950, Sen 1968, through
    ``_design.theil_sen``) tolerates up to 29 % of wild windows; the least squares
    on its inliers then gives the efficient estimate and a covariance.
    """
    t = np.array([w.t_s for w in wl])
    y = np.array([w.lag_s for w in wl])
    conf = np.array([w.inside and w.psr >= params.min_window_psr for w in wl])
    conf &= np.isfinite(y)
    n_conf = int(conf.sum())
    if n_conf < 2:
        return None
    tc, yc = t[conf], y[conf]
    if n_conf >= 3:
        slope, icpt = theil_sen(yc, tc)
    elif start is not None:
        slope, icpt = start.drift, start.offset
    else:
        slope, icpt = 0.0, float(np.median(yc))
    floor = params.outlier_floor_ms * 1e-3
    inl = np.zeros_like(conf)
    for _ in range(10):
        r = y - (icpt + slope * t)
        base = conf & (np.abs(r) <= max(8 * floor, 1e-3)) if not inl.any() else inl
        if base.sum() < 2:
            base = conf
        mad = 1.4826 * float(np.median(np.abs(r[base] - np.median(r[base]))))
        thr = max(params.outlier_k * mad, floor)
        new = conf & (np.abs(r) <= thr)
        if new.sum() < 2:
            break
        slope, icpt = np.polyfit(t[new], y[new], 1)
        if np.array_equal(new, inl):
            break
        inl = new
    if inl.sum() < 2:
        return None
    n = int(inl.sum())
    ti, yi = t[inl], y[inl]
    r = yi - (icpt + slope * ti)
    rms = float(np.sqrt(np.mean(r**2)))
    if n > 2:
        sigma2 = float(np.sum(r**2) / (n - 2))
        x = np.stack([np.ones(n), ti], axis=1)
        cov = sigma2 * np.linalg.inv(x.T @ x) * max(1.0, overlap)
        widen = _small_sample_factor(n - 2)
        off_se = float(np.sqrt(cov[0, 0])) * widen
        drift_se = float(np.sqrt(cov[1, 1])) * widen
    else:
        off_se = drift_se = math.inf
    return _Fit(_Model(float(icpt), float(slope)), inl, off_se, drift_se, rms, n_conf)


def _check_fit(
    fit: _Fit | None, n_windows: int, params: SyncParams, take: str, dat_name: str
) -> _Fit:
    n_used = 0 if fit is None else int(fit.used.sum())
    if fit is None or n_used < params.min_windows:
        raise _refuse(
            f"only {n_used} of {n_windows} windows give a confident lag on one line, "
            f"need {params.min_windows} (silence, noise, or a tape that does not hold "
            "this take)",
            take,
            dat_name,
        )
    if n_used < params.min_inlier_fraction * fit.n_confident:
        raise _refuse(
            f"ambiguous fit: only {n_used} of {fit.n_confident} confident windows lie on "
            f"one clock line (need {params.min_inlier_fraction:.0%})",
            take,
            dat_name,
        )
    if fit.rms * 1e3 > params.max_residual_ms:
        raise _refuse(
            f"poor fit: residual RMS {fit.rms * 1e3:.3f} ms over {n_used} windows exceeds "
            f"{params.max_residual_ms} ms",
            take,
            dat_name,
        )
    if abs(fit.model.drift) * 1e6 > params.max_drift_ppm:
        raise _refuse(
            f"implausible clock drift {fit.model.drift * 1e6:.1f} ppm "
            f"(bound {params.max_drift_ppm} ppm)",
            take,
            dat_name,
        )
    return fit


def _group_fit(
    t: np.ndarray, y: np.ndarray, group: np.ndarray, n_groups: int, inflate: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lines of one slope and an intercept per group: ``(coef, cov, resid)``.

    Least squares of ``y = coef[group] + coef[n_groups] * t``; the covariance is the
    residual scatter's, inflated by ``inflate`` (overlapping windows) and widened for
    the degrees of freedom (Student's t, :func:`_small_sample_factor`).
    """
    x = np.zeros((t.shape[0], n_groups + 1))
    x[np.arange(t.shape[0]), group] = 1.0
    x[:, n_groups] = t
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    resid = y - x @ coef
    dof = max(1, t.shape[0] - n_groups - 1)
    sigma2 = float(np.sum(resid**2) / dof)
    cov = sigma2 * np.linalg.inv(x.T @ x) * inflate * _small_sample_factor(dof) ** 2
    return coef, cov, resid


def fit_tape_drift(
    results: Sequence[SyncResult], params: SyncParams | None = None
) -> tuple[SyncResult, ...]:
    """Refit takes of one DAT tape with one shared drift and an offset per take.

    Takes recorded on one tape share its clock, so their window lags constrain one drift;
    a short take (whose own drift is poorly determined) then gets its offset at the end
    of the take as accurately as the long ones. Uses each take's windows that its own fit
    used; residuals, standard errors and the end-point model are recomputed.

    Method: one least-squares problem with a column per take (its offset) and one
    shared column of video times (the drift); its covariance is inflated for
    overlapping windows and widened for the degrees of freedom (Student's t) as in the
    per-take fit.

    Raises
    ------
    ValueError
        When the results are not all of one tape (a programming error).
    SyncRefusedError
        When the joint residual RMS of a take exceeds ``params.max_residual_ms``
        (the takes disagree on the tape's clock).
    """
    params = params or SyncParams()
    if not results:
        return ()
    tapes = {r.dat for r in results}
    if len(tapes) != 1:
        raise ValueError(f"fit_tape_drift needs takes of one tape, got {sorted(tapes)}")
    n_take = len(results)
    rows_t, rows_y, rows_k = [], [], []
    for k, r in enumerate(results):
        for ti, yi, ui in zip(
            r.window_times_s, r.window_lags_s, r.window_used, strict=True
        ):
            if ui:
                rows_t.append(ti)
                rows_y.append(yi)
                rows_k.append(k)
    kk = np.array(rows_k)
    hops = [
        float(np.median(np.diff(r.window_times_s)))
        for r in results
        if len(r.window_times_s) > 1
    ]
    inflate = max([1.0] + [params.window_s / h for h in hops if h > 0])
    coef, cov, resid = _group_fit(np.array(rows_t), np.array(rows_y), kk, n_take, inflate)
    drift = float(coef[n_take])
    out = []
    for k, r in enumerate(results):
        rk = resid[kk == k]
        rms_ms = float(np.sqrt(np.mean(rk**2))) * 1e3 if rk.shape[0] else math.nan
        if rms_ms > params.max_residual_ms:
            raise _refuse(
                f"joint tape fit: residual RMS {rms_ms:.3f} ms exceeds "
                f"{params.max_residual_ms} ms; the takes disagree on the tape's clock",
                r.take,
                r.dat,
            )
        offset = float(coef[k]) + (1.0 + drift) * r.acoustic_delay_s
        out.append(
            replace(
                r,
                offset_s=offset,
                drift_ppm=drift * 1e6,
                offset_se_s=float(np.sqrt(cov[k, k])),
                drift_se_ppm=float(np.sqrt(cov[n_take, n_take])) * 1e6,
                residual_rms_ms=rms_ms,
            )
        )
    return tuple(out)
