"""The sync driver: :func:`estimate_sync` runs coarse search, two window passes and fits.

The method is in its docstring; the parts live in ``_stream`` (envelopes, windows),
``_coarse`` (position on the tape), ``_gcc`` (window lags) and ``_fit`` (line fit).
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from corpus_tools.sync._audio import ArrayAudio, AudioSource, WavAudio
from corpus_tools.sync._coarse import _Coarse, _coarse
from corpus_tools.sync._fit import _check_fit, _Fit, _robust_fit
from corpus_tools.sync._gcc import _measure_windows, _WindowLag
from corpus_tools.sync._jumps import _joint_fit, _locate_jump, _Piece, _pieces
from corpus_tools.sync._params import (
    _PASS1_WINDOWS,
    SyncParams,
    SyncRefusedError,
    SyncResult,
    _Model,
    _refuse,
)
from corpus_tools.sync._stream import _read_video, _source_envelope, _Video


def estimate_sync(
    video_audio: np.ndarray | Iterable[np.ndarray],
    dat: np.ndarray | str | os.PathLike[str] | AudioSource,
    rate_hz: int = 48000,
    *,
    params: SyncParams | None = None,
    take: str = "take",
    dat_name: str | None = None,
) -> SyncResult:
    """Estimate the DAT tape's offset and drift against one take's video clock.

    The DAT has no timecode and its crystal runs free, so the DAT time of a video
    instant is modelled as ``t_dat = offset_s + (1 + drift) * t_video`` with
    ``drift = drift_ppm * 1e-6`` (``t_video`` = 0 at the take's first DV frame, DV audio
    sample 0; ``t_dat`` from the tape's first sample).

    Method
    ------
    1. **Coarse position.** While streaming, both signals are band-passed, squared,
       low-passed and decimated to a speech envelope (``coarse_rate_hz``). Up to three
       20-s segments of the take (the loudest in each third) are correlated (normalized,
       slow on/off pattern removed) against every position of the *whole* tape, so a
       take may start anywhere in it; an envelope is blind to the microphones' colour
       and phase and survives the drift's smear over 20 s. Its best few peaks per
       segment are candidates, each checked on the waveform: GCC-PHAT of the segment's
       loudest windows cut into sub-windows, summed coherently along every drift
       hypothesis up to ``max_drift_ppm``. The right position stands out (peak-to-
       sidelobe ratio ``min_verify_psr``, ``min_coarse_psr`` times the runner-up) and
       gives a lag to a sample and a first drift; the segments must agree on one clock
       line.
    2. **Window lags.** In windows along the take (``window_s`` long every ``hop_s``),
       the DAT around the predicted position is resampled onto the video clock at the
       current drift estimate (soxr, so the peak does not smear) and correlated with the
       camera window by band-limited GCC-PHAT, which whitens away the two microphones'
       different colour; the peak is interpolated to a fraction of a sample (parabola).
       A window is *confident* when its peak is ``min_window_psr`` times the highest
       correlation elsewhere within +-(search + 10 ms). The first, wide pass (+-10 ms or
       more around the coarse line) measures about 64 windows spread over the take (all
       of them when that subset cannot support a fit); the second measures all windows
       within +-max(1 ms, 6 RMS) of the first pass's line, at its drift.
    3. **Robust fit.** Theil-Sen on the confident windows, then iterated least squares
       on the windows within ``outlier_k`` robust standard deviations (MAD) of the line.
       Standard errors come from the residual scatter, inflated by
       ``sqrt(window_s / hop)`` when windows overlap (their errors are correlated) and
       widened for few windows (Student's t) so that +-3 of them is a 99.7 % interval.
       Takes of one tape share its clock: :func:`fit_tape_drift` refits them with one
       drift.
    4. **Refusal.** Too few confident windows, too few of them on one line, a residual
       RMS above ``max_residual_ms``, an implausible drift, or a take that runs off the
       tape raise :class:`SyncRefusedError` naming the take and the tape.
    5. **Reverberant camera audio.** A far on-camera mic hears the room: at a
       direct-to-reverberant ratio of -10 dB or less, single reflections of the
       room's tail correlate as strongly as the direct sound, so the highest peak is
       not the lag and the dry checks find "no clear match". When the dry sync is
       refused for that (or for want of confident windows), it is run again with
       ``room_tail_s = room_retry_s``: the coarse check sums twice as many windows and
       takes the *first arrival* (the latest-lag peak that stands ``min_arrival_ratio``
       above the noise at larger lags and the 1-2 ms behind it; reflections arrive
       later, at smaller lags ``t_dat - t_video``), the position on the tape must
       beat the runner-up by ``min_coarse_psr``, the window searches are +-1 ms around
       that line, and a window's sidelobes exclude the room's tail behind its peak.
       If both refuse, the message gives both measured causes.
    6. **Jumps.** A DAT dropout or a pause of the deck makes the lag line jump. The
       windows the fit left out are measured again within +-``max_jump_s``; confident
       ones on another line of the same drift (at least ``min_windows``, not
       interleaved with the fitted line) make another segment. All segments are then
       measured around their own lines and fitted with one drift and an offset each;
       each jump is located between the segments (to a sample when the tape holds
       its gap as digital silence) and reported in ``SyncResult.jumps``. Coarse
       segments of the take that lie off the main line must be explained by a found
       segment, else the match is refused as ambiguous.

    Parameters
    ----------
    video_audio
        The take's DV audio, sample 0 at its first frame: an ``(n,)`` or ``(n, 2)``
        array (int16 or float), or an iterable of such blocks (streamed once, e.g.
        :func:`corpus_tools.io.dv.iter_dv_audio`). Channels are averaged.
    dat
        The whole tape: an ``(m,)``/``(m, 2)`` array (a memmap is fine), a WAV path
        (probed as a DAT capture: 48 kHz, 16-bit, 2 channels), or an :class:`AudioSource`.
    rate_hz
        Nominal sample rate of both (Hz).
    params
        Tuning and refusal bounds (:class:`SyncParams`).
    take, dat_name
        Names used in the result and in refusal messages (default tape name: the file
        stem, or ``"dat"``).

    Returns
    -------
    SyncResult

    Raises
    ------
    SyncRefusedError
        (a :class:`CorpusError`) when the tape does not contain the take, the match is
        ambiguous, or the fit is poor; the message names take and tape.

    Notes
    -----
    The ATR 2004 corpus (Yotsukura, Morishima and Nakamura) synchronised DAT and DV
    audio at the maximum of one cross-correlation; with tens of ppm of drift that single
    lag is wrong by tens of milliseconds at the far end of a long take, hence the
    windowed lags and the fitted drift here.

    Cost: everything the correlations use lies in ``band_hz``, so the audio is
    decimated once, streaming, to a mid rate (12 kHz for 48 kHz audio); the band-limited
    cross-spectrum of a window is evaluated on the full-rate lag grid at just the lags
    searched (a chirp transform over the band's bins), so the peak, its parabola and the
    sidelobes are those of a full-rate correlation. Memory: the take is streamed once;
    its envelope (4 kB per second) and at most ``max_windows`` mid-rate windows are kept
    (the hop doubles beyond that); the tape is streamed once for its envelope, then only
    the windows are read. Measured times are in ``benchmarks/README.md``.

    Channels: DV audio is the mean of its two channels (both are the camera mic); the
    DAT's channel 0 (overhead cardioid, which hears the room like the camera does) is
    used by default (``dat_channel``; ``None`` mixes both).

    Acoustic delay: the camera mic hears the speaker ``acoustic_delay_s`` later than the
    DAT mics (about 2.9 ms per metre of path difference). The windows measure
    camera-against-DAT; the reported model refers to the picture:
    ``offset_s = offset_measured + (1 + drift) * acoustic_delay_s``. The window lags and
    ``coarse_lag_s`` in the result stay the measured (camera) ones.

    References
    ----------
    C. H. Knapp and G. C. Carter, "The generalized correlation method for estimation of
    time delay", IEEE Trans. Acoustics, Speech, and Signal Processing 24(4), 320-327,
    1976 (GCC-PHAT).

    P. K. Sen, "Estimates of the regression coefficient based on Kendall's tau", J.
    American Statistical Association 63, 1379-1389, 1968; H. Theil, "A rank-invariant
    method of linear and polynomial regression analysis", Proc. KNAW 53, 1950 (the
    robust line).

    T. Yotsukura, S. Morishima and S. Nakamura, "Construction of audio-visual speech
    corpus using motion capture system", ATR, 2004
    (``shared/reference/atr-2004-av-corpus-paper.txt``).
    """
    params = params or SyncParams()
    source, dat_name = _open_tape(dat, rate_hz, params, dat_name)
    video = _read_video(video_audio, rate_hz, params)
    _check_windows(video, rate_hz, params, take, dat_name)
    dd = _source_envelope(source, rate_hz, params)
    return _sync_with_retry(video, dd, source, rate_hz, params, take, dat_name)


def _open_tape(
    dat: np.ndarray | str | os.PathLike[str] | AudioSource,
    rate_hz: int,
    params: SyncParams,
    dat_name: str | None,
) -> tuple[AudioSource, str]:
    """The tape as an :class:`AudioSource` and its name (a WAV path's stem, or "dat")."""
    if rate_hz % params.coarse_rate_hz:
        raise ValueError(f"coarse_rate_hz {params.coarse_rate_hz} must divide {rate_hz}")
    if isinstance(dat, str | os.PathLike):
        return WavAudio.open(dat), dat_name or Path(dat).stem
    if isinstance(dat, np.ndarray):
        return ArrayAudio(dat), dat_name or "dat"
    return dat, dat_name or "dat"


def _check_windows(
    video: _Video, rate_hz: int, params: SyncParams, take: str, dat_name: str
) -> None:
    if not video.windows:
        raise _refuse(
            f"take too short for one {params.window_s} s window "
            f"({video.n_samples / rate_hz:.2f} s)",
            take,
            dat_name,
        )


def _sync_with_retry(
    video: _Video,
    dd: np.ndarray,
    source: AudioSource,
    rate_hz: int,
    params: SyncParams,
    take: str,
    dat_name: str,
) -> SyncResult:
    """:func:`_sync`, and again with a room tail when the dry sync is refused for it."""
    try:
        return _sync(video, dd, source, rate_hz, params, take, dat_name)
    except SyncRefusedError as dry:
        if params.room_tail_s > 0 or params.room_retry_s <= 0 or not dry.retry:
            raise
        room = replace(params, room_tail_s=params.room_retry_s)
        try:
            return _sync(video, dd, source, rate_hz, room, take, dat_name)
        except SyncRefusedError as wet:
            if wet.message == dry.message:
                raise
            raise _refuse(
                f"dry: {dry.message}; reverberant (first arrival, "
                f"{room.room_tail_s * 1e3:g} ms tail): {wet.message}",
                take,
                dat_name,
            ) from None


def _piecewise(
    video: _Video,
    source: AudioSource,
    rate_hz: int,
    params: SyncParams,
    coarse: _Coarse,
    fit: _Fit,
    wl: list[_WindowLag],
    keys: list[int],
    pieces: list[_Piece],
    polarity: int,
    overlap: float,
    start: _Model,
    take: str,
    dat_name: str,
) -> SyncResult:
    """The take as segments of one drift, each with its own offset (see ``_jumps``)."""
    h2 = max(1e-3, 6.0 * fit.rms)
    wl = list(wl)
    piece_of = np.full(len(keys), -1)
    for p_i, p in enumerate(pieces):
        ks = list(range(p.first, p.last + 1))
        line = _Model(p.offset, fit.model.drift)
        got = _measure_windows(
            video, source, rate_hz, line, [keys[i] for i in ks], [h2] * len(ks),
            params, polarity,
        )  # fmt: skip
        for i, w in zip(ks, got, strict=True):
            wl[i] = w
            piece_of[i] = p_i
    offsets, drift, used, off_se, drift_se, rms = _joint_fit(
        wl, piece_of, len(pieces), params, overlap
    )
    for p_i, p in enumerate(pieces):
        n_p = int(np.sum(used & (piece_of == p_i)))
        if n_p < params.min_windows:
            raise _refuse(
                f"the lag line jumps, but its segment from "
                f"{wl[p.first].t_s:.1f} s to {wl[p.last].t_s:.1f} s has only {n_p} "
                f"confident windows on one line, need {params.min_windows}",
                take,
                dat_name,
            )
    if rms * 1e3 > params.max_residual_ms:
        raise _refuse(
            f"poor piecewise fit: residual RMS {rms * 1e3:.3f} ms over "
            f"{int(used.sum())} windows exceeds {params.max_residual_ms} ms",
            take,
            dat_name,
        )
    lines = [_Model(float(o), drift) for o in offsets]
    _check_explained(coarse, lines, take, dat_name)
    ratio = 1.0 + drift
    half = params.window_s / 2
    jumps: list[dict[str, Any]] = []
    for p_i in range(len(pieces) - 1):
        a, b = pieces[p_i], pieces[p_i + 1]
        # sound in the last window of ``a`` follows ``a``: the jump is after its start
        lo, hi = wl[a.last].t_s - half, wl[b.first].t_s + half
        t_j, within = _locate_jump(
            source, rate_hz, params, lines[p_i], lines[p_i + 1], lo, hi
        )
        jumps.append(
            {
                "t_video_s": t_j,
                "located_within_s": within,
                "size_s": float(offsets[p_i + 1] - offsets[p_i]),
                "offset_s": float(offsets[p_i + 1]) + ratio * params.acoustic_delay_s,
                "offset_se_s": float(off_se[p_i + 1]),
                "cause": "dat",
            }
        )
    duration = video.n_samples / rate_hz
    dat_duration = source.n_frames / rate_hz
    before = -lines[0].offset
    after = float(lines[-1].dat_time(duration)) - dat_duration
    if max(before, after) > params.max_outside_s:
        raise _refuse(
            f"the take runs off the tape ({before:.3f} s before its start or "
            f"{after:.3f} s after its end): the tape does not contain the whole take",
            take,
            dat_name,
            retry=False,
        )
    return _result(
        _Model(lines[0].offset, drift), float(off_se[0]), float(drift_se), rms, used,
        wl, coarse, start, duration, dat_duration, params, polarity, take, dat_name,
        tuple(jumps),
    )  # fmt: skip


def _check_explained(
    coarse: _Coarse, lines: list[_Model], take: str, dat_name: str
) -> None:
    """Refuse when a coarse segment off the main line lies on none of ``lines``."""
    for t, lag in coarse.others:
        if not any(abs(m.offset + m.drift * t - lag) <= coarse.tolerance_s for m in lines):
            raise _refuse(
                f"ambiguous match: the part of the take at {t:.1f} s lies at DAT lag "
                f"{lag:.4f} s, off the fitted clock line by "
                f"{(lag - lines[0].offset - lines[0].drift * t) * 1e3:.1f} ms, and on no "
                "other segment of it",
                take,
                dat_name,
            )


def _sync(
    video: _Video,
    dd: np.ndarray,
    source: AudioSource,
    rate_hz: int,
    params: SyncParams,
    take: str,
    dat_name: str,
) -> SyncResult:
    """:func:`estimate_sync` on a read take and the tape's envelope ``dd``."""
    coarse = _coarse(video, dd, source, rate_hz, params, take, dat_name)

    # Pass 1: around the coarse line, wide enough for the coarse uncertainty.
    i_best = coarse.best
    t_ref = float(coarse.times_s[i_best])
    lag_ref = float(coarse.lags_s[i_best])
    start = _Model(lag_ref - coarse.drift * t_ref, coarse.drift)
    keys = sorted(video.windows)
    n_win = round(params.window_s * rate_hz)
    t_centres = [(k * video.hop + (n_win - 1) / 2) / rate_hz for k in keys]
    overlap = params.window_s / (params.hop_s * video.step)
    h1 = [
        min(0.25, 2 * coarse.tolerance_s + coarse.drift_uncertainty * abs(t - t_ref))
        for t in t_centres
    ]
    # The wide pass only has to bring the line within a millisecond or so of the truth:
    # on a long take, every s-th window (about _PASS1_WINDOWS, spread over the whole
    # take) does that as well as all of them, at a fraction of the cost. Should that
    # subset not support a fit, all windows are measured, as for a short take.
    s = max(1, -(-len(keys) // _PASS1_WINDOWS))
    fit = None
    if s > 1:
        sub = list(range(0, len(keys), s))
        wl = _measure_windows(
            video,
            source,
            rate_hz,
            start,
            [keys[i] for i in sub],
            [h1[i] for i in sub],
            params,
            0,
        )
        try:
            fit = _check_fit(
                _robust_fit(wl, params, start, overlap / s),
                len(wl),
                params,
                take,
                dat_name,
            )
        except SyncRefusedError:
            fit = None
    if fit is None:
        wl = _measure_windows(video, source, rate_hz, start, keys, h1, params, 0)
        fit = _check_fit(
            _robust_fit(wl, params, start, overlap), len(wl), params, take, dat_name
        )
    polarity = 1 if sum(w.sign for w, u in zip(wl, fit.used, strict=True) if u) >= 0 else -1

    # Pass 2: narrow search around the fitted line, DAT resampled at the fitted drift.
    h2 = max(1e-3, 6.0 * fit.rms)
    wl = _measure_windows(
        video, source, rate_hz, fit.model, keys, [h2] * len(keys), params, polarity
    )
    fit = _check_fit(
        _robust_fit(wl, params, fit.model, overlap), len(wl), params, take, dat_name
    )

    pieces = _pieces(video, source, rate_hz, fit, wl, keys, params, polarity)
    if pieces:
        return _piecewise(
            video, source, rate_hz, params, coarse, fit, wl, keys, pieces, polarity,
            overlap, start, take, dat_name,
        )  # fmt: skip
    model = fit.model
    _check_explained(coarse, [model], take, dat_name)
    duration = video.n_samples / rate_hz
    dat_duration = source.n_frames / rate_hz
    before = -model.offset
    after = float(model.dat_time(duration)) - dat_duration
    if max(before, after) > params.max_outside_s:
        where = (
            f"starts {before:.3f} s before the tape"
            if before > params.max_outside_s
            else f"ends {after:.3f} s after the tape ends"
        )
        raise _refuse(
            f"the take {where} (offset {model.offset:.3f} s, take {duration:.1f} s, "
            f"tape {dat_duration:.1f} s): the tape does not contain the whole take",
            take,
            dat_name,
            retry=False,
        )
    return _result(
        model, fit.offset_se, fit.drift_se, fit.rms, fit.used, wl, coarse, start,
        duration, dat_duration, params, polarity, take, dat_name,
    )  # fmt: skip


def _result(
    line: _Model,
    offset_se: float,
    drift_se: float,
    rms: float,
    used: np.ndarray,
    wl: list[_WindowLag],
    coarse: _Coarse,
    start: _Model,
    duration: float,
    dat_duration: float,
    params: SyncParams,
    polarity: int,
    take: str,
    dat_name: str,
    jumps: tuple[dict[str, Any], ...] = (),
) -> SyncResult:
    """The :class:`SyncResult` of a fitted (first-segment) line and its windows.

    ``line`` is in measured camera lags; the reported offset refers to the picture
    (the acoustic delay added at the line's rate).
    """
    psr = np.array([w.psr for w in wl])
    return SyncResult(
        take=take,
        dat=dat_name,
        offset_s=line.offset + (1.0 + line.drift) * params.acoustic_delay_s,
        drift_ppm=line.drift * 1e6,
        offset_se_s=offset_se,
        drift_se_ppm=drift_se * 1e6,
        residual_rms_ms=rms * 1e3,
        windows_used=int(used.sum()),
        windows_rejected=len(wl) - int(used.sum()),
        confidence=float(np.median(psr[used])),
        coarse_psr=coarse.psr,
        coarse_lag_s=float(start.offset),
        window_times_s=tuple(float(w.t_s) for w in wl),
        window_lags_s=tuple(float(w.lag_s) for w in wl),
        window_psr=tuple(float(p) for p in psr),
        window_used=tuple(bool(u) for u in used),
        video_duration_s=duration,
        dat_duration_s=dat_duration,
        acoustic_delay_s=params.acoustic_delay_s,
        polarity=polarity,
        jumps=jumps,
    )
