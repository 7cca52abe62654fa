"""Sync of a take whose DV timecode breaks: the take as its continuous timecode runs.

Read :func:`estimate_sync_runs` first. A DV take with a timecode break (frames dropped in
capture, a camera stopped and restarted) is several recordings in one file: its audio
is not one signal on one clock line, and a window across a break mixes two of them. So
each run is placed on the DAT by its own audio, and the breaks become segments of the
take's lag line (``SyncResult.jumps`` with ``cause`` ``"timecode"``) at the DV frames
where they lie, exactly (``located_within_s`` 0): the rest of the pipeline reads one
model, in DV-file time, whatever the take.
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from corpus_tools.io.dv import TimecodeRun, timecode_step
from corpus_tools.sync._audio import AudioSource
from corpus_tools.sync._driver import (
    _check_windows,
    _open_tape,
    _sync_with_retry,
)
from corpus_tools.sync._fit import _group_fit
from corpus_tools.sync._params import (
    BLOCK_FRAMES,
    RunSync,
    SyncParams,
    SyncRefusedError,
    SyncResult,
    _refuse,
)
from corpus_tools.sync._stream import _read_video, _source_envelope
from corpus_tools.timecode import (
    FRAMES_PER_DAY,
    audio_samples_for_frames,
    format_timecode,
    frame_to_seconds,
)

MAX_FILL_S = 120.0
"""Longest timecode gap (s, all breaks together) bridged with silence to test whether the
runs lie on one clock line; a take with longer gaps (or a timecode that goes back) is
synced run by run."""

_MIN_RUN_WINDOWS = 2  # windows of the one line a run must hold for the line to be its


@dataclass(frozen=True)
class _Take:
    """A take given as its timecode runs, against its tape: what every step needs."""

    run_audio: Callable[[int], Iterable[np.ndarray]]
    runs: Sequence[TimecodeRun]
    dd: np.ndarray  # the tape's envelope
    source: AudioSource
    rate_hz: int
    params: SyncParams
    take: str
    dat_name: str

    def sync(self, audio: Iterable[np.ndarray]) -> SyncResult:
        """:func:`estimate_sync` of ``audio`` against the tape (its envelope reused)."""
        video = _read_video(audio, self.rate_hz, self.params)
        _check_windows(video, self.rate_hz, self.params, self.take, self.dat_name)
        return _sync_with_retry(
            video, self.dd, self.source, self.rate_hz, self.params, self.take,
            self.dat_name,
        )  # fmt: skip

    def refuse(self, message: str) -> SyncRefusedError:
        return _refuse(message, self.take, self.dat_name)


def _label(run: TimecodeRun) -> str:
    return (
        f"DV frames {run.dv_first_frame}-{run.dv_first_frame + run.n_frames - 1}, "
        f"{format_timecode(run.tc_first_frame)}-{format_timecode(run.tc_end_frame)}"
    )


def estimate_sync_runs(
    run_audio: Callable[[int], Iterable[np.ndarray]],
    runs: Sequence[TimecodeRun],
    dat: np.ndarray | str | os.PathLike[str] | AudioSource,
    rate_hz: int = 48000,
    *,
    params: SyncParams | None = None,
    take: str = "take",
    dat_name: str | None = None,
) -> SyncResult:
    """Sync a take given as its DV timecode runs; one run is :func:`estimate_sync`.

    Method
    ------
    1. **One line.** When every break jumps forward and the gaps add up to at most
       :data:`MAX_FILL_S`, the timecode may have kept real time (frames dropped in
       capture, a camera stopped on free-run timecode). The runs' audio is laid on the
       timecode timeline, the gaps filled with silence, and synced as one take
       (:func:`estimate_sync`: a break whose timecode did not keep time shows as a jump
       of the lag line and becomes a segment of its own). Each run must hold at least
       two windows of the fit (by their centres), else the line is not shown to be
       that run's.
    2. **Run by run.** Otherwise (or when that is refused) each run is synced alone
       against the whole tape, and all runs are fitted together with one drift (the
       camera's crystal does not change when its timecode restarts) and an offset per
       run (and per DAT segment of a run).

    Either way the result is in DV-file time (``t_video`` from the file's first frame,
    frame ``k`` at ``k * 1001 / 30000`` s): a break is a segment boundary at the first
    frame of its run, with that run's offset (``jumps`` with ``cause`` ``"timecode"``;
    DAT jumps have ``cause`` ``"dat"``), and ``runs`` (:class:`RunSync`) says where each
    run lies on the tape and how far its timecode was off.

    Parameters
    ----------
    run_audio
        ``run_audio(i)``: the DV audio of run ``i`` (as :func:`estimate_sync` takes it;
        e.g. :func:`corpus_tools.io.dv.iter_dv_audio_range` of its frames).
    runs
        The take's timecode runs (:func:`corpus_tools.io.dv.timecode_runs`).
    dat, rate_hz, params, take, dat_name
        As for :func:`estimate_sync`.

    Raises
    ------
    SyncRefusedError
        A run that cannot be placed on the tape (too short to sync alone and not on
        the line of the others, no match), or runs that disagree on the tape's clock;
        the message names the run by its DV frames and timecodes.
    """
    params = params or SyncParams()
    source, dat_name = _open_tape(dat, rate_hz, params, dat_name)
    dd = _source_envelope(source, rate_hz, params)
    tk = _Take(run_audio, runs, dd, source, rate_hz, params, take, dat_name)
    if len(runs) == 1:
        return tk.sync(run_audio(0))
    steps = [
        timecode_step(a.tc_end_frame - 1, b.tc_first_frame)
        for a, b in itertools.pairwise(runs)
    ]
    gap_s = frame_to_seconds(sum(s - 1 for s in steps))
    first_reason = ""
    if all(s > 1 for s in steps) and gap_s <= MAX_FILL_S:
        try:
            return _on_one_line(tk)
        except SyncRefusedError as exc:
            first_reason = f"as one timecode line: {exc.message}; "
    try:
        return _run_by_run(tk)
    except SyncRefusedError as exc:
        if not first_reason:
            raise
        raise tk.refuse(f"{first_reason}run by run: {exc.message}") from None


def _timeline_starts(runs: Sequence[TimecodeRun]) -> list[int]:
    """Timeline frames from the first run's first frame to each run's first frame."""
    tc0 = runs[0].tc_first_frame
    return [(r.tc_first_frame - tc0) % FRAMES_PER_DAY for r in runs]


def _timeline_audio(
    run_audio: Callable[[int], Iterable[np.ndarray]],
    runs: Sequence[TimecodeRun],
    rate_hz: int,
) -> Iterator[np.ndarray]:
    """The runs' audio on the timecode timeline, gaps as silence, streamed."""
    pos = 0
    for i, start in enumerate(_timeline_starts(runs)):
        want = audio_samples_for_frames(start, rate_hz)
        while pos < want:
            n = min(want - pos, BLOCK_FRAMES)
            yield np.zeros((n, 2), np.int16)
            pos += n
        for block in run_audio(i):
            block = np.asarray(block)
            yield block
            pos += block.shape[0]


def _run_of(t: float, starts_s: Sequence[float]) -> int:
    """Index of the run that holds time ``t`` (the last one starting at or before it)."""
    return max(0, int(np.searchsorted(np.asarray(starts_s), t, side="right")) - 1)


def _on_one_line(tk: _Take) -> SyncResult:
    """Method step 1: the runs laid on the timecode timeline and synced as one take."""
    runs = tk.runs
    res = tk.sync(_timeline_audio(tk.run_audio, runs, tk.rate_hz))
    tl = [frame_to_seconds(f) for f in _timeline_starts(runs)]
    file_s = [frame_to_seconds(r.dv_first_frame) for r in runs]
    shift = [a - b for a, b in zip(tl, file_s, strict=True)]  # timeline - file time
    times = np.array(res.window_times_s)
    used = np.array(res.window_used, dtype=bool)
    of_window = np.array([_run_of(t, tl) for t in times], dtype=np.int64)
    for i, run in enumerate(runs):
        end = tl[i] + frame_to_seconds(run.n_frames)
        n_used = int(np.sum(used & (times >= tl[i]) & (times < end)))
        if n_used < _MIN_RUN_WINDOWS:
            raise tk.refuse(
                f"timecode run {i + 1} of {len(runs)} ({_label(run)}) has {n_used} "
                f"windows on the take's clock line, need {_MIN_RUN_WINDOWS}"
            )
    ratio = 1.0 + res.drift_ppm * 1e-6
    ends = [tl[i] + frame_to_seconds(r.n_frames) for i, r in enumerate(runs)]
    # A DAT jump whose interval reaches into a gap between runs is that break's own:
    # it moves to the first frame of the run after the gap.
    segments = []  # (timeline time from which it holds, offset, jump or None)
    for j in res.jumps:
        t, w = float(j["t_video_s"]), float(j["located_within_s"])
        at_break = next(
            (i for i in range(1, len(runs)) if t - w <= tl[i] and t + w >= ends[i - 1]),
            None,
        )
        segments.append((t if at_break is None else tl[at_break], j, at_break is None))
    segments.sort(key=lambda seg: seg[0])

    def offset_at(t: float, *, strict: bool = False) -> float:
        offset = res.offset_s
        for t_seg, j, _ in segments:
            if t_seg < t or (t_seg == t and not strict):
                offset = float(j["offset_s"])
        return offset

    jumps: list[dict[str, Any]] = []
    for t_seg, j, is_dat in segments:
        if is_dat:
            i = _run_of(t_seg, tl)
            jumps.append(
                {
                    **j,
                    "t_video_s": t_seg - shift[i],
                    "offset_s": float(j["offset_s"]) + ratio * shift[i],
                    "cause": "dat",
                }
            )
    run_info = []
    for i, run in enumerate(runs):
        offset_tl = offset_at(tl[i])
        error = 0.0
        if i:
            before = offset_at(tl[i], strict=True)
            error = (offset_tl - before) * 1e3
            jumps.append(
                {
                    "t_video_s": file_s[i],
                    "located_within_s": 0.0,
                    "size_s": offset_tl
                    + ratio * shift[i]
                    - (before + ratio * shift[i - 1]),
                    "offset_s": offset_tl + ratio * shift[i],
                    "offset_se_s": res.offset_se_s,
                    "cause": "timecode",
                }
            )
        run_info.append(
            RunSync(
                dv_first_frame=run.dv_first_frame,
                n_frames=run.n_frames,
                tc_first=format_timecode(run.tc_first_frame),
                tc_end=format_timecode(run.tc_end_frame),
                t_video_s=file_s[i],
                offset_s=offset_tl + ratio * tl[i],
                offset_se_s=res.offset_se_s,
                windows_used=int(np.sum(used & (of_window == i))),
                timecode_error_ms=error,
            )
        )
    jumps.sort(key=lambda j: float(j["t_video_s"]))
    shifts = np.array(shift)[of_window]
    n_frames = sum(r.n_frames for r in runs)
    return replace(
        res,
        window_times_s=tuple(float(t) for t in times - shifts),
        window_lags_s=tuple(float(y) for y in np.array(res.window_lags_s) + shifts),
        video_duration_s=audio_samples_for_frames(n_frames, tk.rate_hz) / tk.rate_hz,
        jumps=tuple(jumps),
        runs=tuple(run_info),
        runs_fit="one_line",
    )


def _run_by_run(tk: _Take) -> SyncResult:
    """Method step 2: each run synced alone, then one drift and an offset per segment."""
    runs, params, rate_hz = tk.runs, tk.params, tk.rate_hz
    results = []
    for i, run in enumerate(runs):
        where = f"timecode run {i + 1} of {len(runs)} ({_label(run)})"
        try:
            results.append(tk.sync(tk.run_audio(i)))
        except SyncRefusedError as exc:
            raise tk.refuse(f"{where}: {exc.message}") from None
    # groups: (run, DAT segment of the run), in time order
    rows_t, rows_y, rows_g, first_group = [], [], [], []
    n_groups = 0
    for r in results:
        first_group.append(n_groups)
        cuts = [float(j["t_video_s"]) for j in r.jumps]
        for t, y, u in zip(r.window_times_s, r.window_lags_s, r.window_used, strict=True):
            if u:
                rows_t.append(t)
                rows_y.append(y)
                rows_g.append(n_groups + int(np.searchsorted(cuts, t, side="right")))
        n_groups += len(cuts) + 1
    hops = [
        float(np.median(np.diff(r.window_times_s))) for r in results if r.windows_used > 1
    ]
    inflate = max([1.0] + [params.window_s / h for h in hops if h > 0])
    group = np.array(rows_g, dtype=np.int64)
    coef, cov, resid = _group_fit(
        np.array(rows_t), np.array(rows_y), group, n_groups, inflate
    )
    drift = float(coef[n_groups])
    ratio = 1.0 + drift
    delay = ratio * params.acoustic_delay_s
    file_s = [frame_to_seconds(r.dv_first_frame) for r in runs]
    for i, run in enumerate(runs):
        rk = resid[
            (group >= first_group[i]) & (group < first_group[i] + len(results[i].jumps) + 1)
        ]
        rms_ms = float(np.sqrt(np.mean(rk**2))) * 1e3 if rk.size else math.nan
        if not rms_ms <= params.max_residual_ms:
            raise tk.refuse(
                f"timecode run {i + 1} of {len(runs)} ({_label(run)}): residual RMS "
                f"{rms_ms:.3f} ms on the runs' shared clock exceeds "
                f"{params.max_residual_ms} ms; the runs disagree on the tape's clock"
            )

    def file_offset(g: int, i: int) -> float:  # picture offset of group g, file time
        return float(coef[g]) + delay - ratio * file_s[i]

    se = np.sqrt(np.diag(cov))
    jumps: list[dict[str, Any]] = []
    run_info = []
    times, lags = [], []
    for i, (run, r) in enumerate(zip(runs, results, strict=True)):
        g0 = first_group[i]
        error = 0.0
        if i:
            prev = runs[i - 1]
            g_last = g0 - 1
            step = (
                prev.n_frames - 1 + timecode_step(prev.tc_end_frame - 1, run.tc_first_frame)
            )
            # the DAT time of the run's first frame by the previous run's line, carried
            # over the timecode's distance between the runs' first frames
            predicted = float(coef[g_last]) + ratio * frame_to_seconds(step)
            error = (float(coef[g0]) - predicted) * 1e3
            jumps.append(
                {
                    "t_video_s": file_s[i],
                    "located_within_s": 0.0,
                    "size_s": file_offset(g0, i) - file_offset(g_last, i - 1),
                    "offset_s": file_offset(g0, i),
                    "offset_se_s": float(se[g0]),
                    "cause": "timecode",
                }
            )
        for k, j in enumerate(r.jumps):
            jumps.append(
                {
                    "t_video_s": float(j["t_video_s"]) + file_s[i],
                    "located_within_s": float(j["located_within_s"]),
                    "size_s": float(coef[g0 + k + 1] - coef[g0 + k]),
                    "offset_s": file_offset(g0 + k + 1, i),
                    "offset_se_s": float(se[g0 + k + 1]),
                    "cause": "dat",
                }
            )
        times += [t + file_s[i] for t in r.window_times_s]
        lags += [y - file_s[i] for y in r.window_lags_s]
        run_info.append(
            RunSync(
                dv_first_frame=run.dv_first_frame,
                n_frames=run.n_frames,
                tc_first=format_timecode(run.tc_first_frame),
                tc_end=format_timecode(run.tc_end_frame),
                t_video_s=file_s[i],
                offset_s=float(coef[g0]) + delay,
                offset_se_s=float(se[g0]),
                windows_used=r.windows_used,
                timecode_error_ms=error,
            )
        )
    used = [u for r in results for u in r.window_used]
    psr = [p for r in results for p in r.window_psr]
    n_frames = sum(r.n_frames for r in runs)
    first = results[0]
    return replace(
        first,
        offset_s=file_offset(0, 0),
        drift_ppm=drift * 1e6,
        offset_se_s=float(se[0]),
        drift_se_ppm=float(se[n_groups]) * 1e6,
        residual_rms_ms=float(np.sqrt(np.mean(resid**2))) * 1e3,
        windows_used=int(sum(used)),
        windows_rejected=len(used) - int(sum(used)),
        confidence=float(np.median([p for p, u in zip(psr, used, strict=True) if u])),
        coarse_psr=min(r.coarse_psr for r in results),
        window_times_s=tuple(times),
        window_lags_s=tuple(lags),
        window_psr=tuple(psr),
        window_used=tuple(used),
        video_duration_s=audio_samples_for_frames(n_frames, rate_hz) / rate_hz,
        jumps=tuple(jumps),
        runs=tuple(run_info),
        runs_fit="run_by_run",
    )
