"""Sync of DV takes whose timecode breaks, against the sample generator's truth.

The faulty takes are made from the sample's own DV (tests/tapefaults.py): ten frames
dropped between two items (the timecode jumps forward, the audio skips them), and the
timecode restarted on a new origin part-way through (picture and audio untouched). The
truth is the generator's: the DAT time of the take's original frame ``k`` is
``offset_s + (1 + drift_ppm 1e-6) k 1001/30000``.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from tapefaults import drop_dv_frames, restart_dv_timecode

from corpus_tools.io.dv import iter_dv_audio_range, read_frame_timecodes, timecode_runs
from corpus_tools.sync import SyncParams, SyncRefusedError, estimate_sync_runs
from corpus_tools.timecode import frame_to_seconds, parse_timecode

BOUND_S = 1e-4  # issue 15: every clip's audio within 0.1 ms
DROP = 10  # frames lost in capture


def truth(sample: Path, take: str) -> dict:
    doc = json.loads((sample / "truth" / "session.json").read_text())
    row = next(t for t in doc["takes"] if t["take"] == take)
    tape = next(t for t in doc["tapes"] if t["tape"] == row["tape"])
    return {**row, "drift_ppm": tape["drift_ppm"]}


def true_dat_s(t: dict, original_frame: int) -> float:
    """DAT time (s) of the take's original DV frame (from its first)."""
    return t["offset_s"] + (1 + t["drift_ppm"] * 1e-6) * frame_to_seconds(original_frame)


def drop_point(t: dict) -> int:
    """Four frames after the take's first item ends: the gap before the next one."""
    return parse_timecode(t["items"][0]["tc_out"]) - t["dv_start_frame"] + 4


def sync_runs(dv: Path, dat: Path, params: SyncParams | None = None):
    runs = timecode_runs(read_frame_timecodes(dv))
    result = estimate_sync_runs(
        lambda i: iter_dv_audio_range(dv, runs[i].dv_first_frame, runs[i].n_frames),
        runs,
        dat,
        params=params,
        take="t",
    )
    return runs, result


@pytest.fixture(scope="module")
def full_t1(sample_session: Path) -> tuple[Path, Path, dict]:
    t = truth(sample_session, "full_t1")
    return (
        sample_session / "full" / "dv" / "full_t1.dv",
        sample_session / "full" / "dat" / f"{t['tape']}.wav",
        t,
    )


def test_frames_dropped_in_capture_sync_on_one_timecode_line(full_t1, tmp_path):
    """The runs of a take that lost ten frames lie on one line through their timecode:
    both runs' starts and ends within 0.1 ms of the truth, the break exact."""
    src, dat, t = full_t1
    k = drop_point(t)
    dv = tmp_path / "drop.dv"
    drop_dv_frames(src, dv, k, DROP)
    runs, res = sync_runs(dv, dat)
    assert [(r.dv_first_frame, r.n_frames) for r in runs] == [
        (0, k),
        (k, t["n_video_frames"] - k - DROP),
    ]
    assert res.runs_fit == "one_line"
    (jump,) = res.jumps
    assert jump["cause"] == "timecode" and jump["located_within_s"] == 0.0
    assert jump["t_video_s"] == frame_to_seconds(k)
    for run, original in zip(res.runs, (0, k + DROP), strict=True):
        for step in (0, run.n_frames - 1):  # the run's first and last frames
            t_file = frame_to_seconds(run.dv_first_frame + step)
            err = res.dat_time_s(t_file) - true_dat_s(t, original + step)
            assert abs(err) <= BOUND_S, (run, step, err)
        assert abs(run.timecode_error_ms) <= 0.1
    assert abs(res.drift_ppm - t["drift_ppm"]) <= 3 * res.drift_se_ppm + 0.5


def test_timecode_restarted_on_a_new_origin_is_synced_run_by_run(full_t1, tmp_path):
    """Frames from the middle on count from 00:00:33;10: the timecode says nothing of
    the tape's time there, so each run is placed by its own audio (1 s windows: the
    runs are under 4 s) on one drift; both within 0.1 ms of the truth at both ends, and
    the timecode's error is what the restart moved it by."""
    src, dat, t = full_t1
    k = drop_point(t)
    dv = tmp_path / "restart.dv"
    new_origin = 1000
    restart_dv_timecode(src, dv, k, new_origin)
    runs, res = sync_runs(dv, dat, SyncParams(window_s=1.0, hop_s=0.5))
    assert [r.tc_first_frame for r in runs] == [t["dv_start_frame"], new_origin]
    assert res.runs_fit == "run_by_run"
    for run in res.runs:
        for step in (0, run.n_frames - 1):
            frame = run.dv_first_frame + step  # the audio is the original's
            err = res.dat_time_s(frame_to_seconds(frame)) - true_dat_s(t, frame)
            assert abs(err) <= BOUND_S, (run, step, err)
    moved = frame_to_seconds(new_origin - (t["dv_start_frame"] + k))
    ratio = 1 + t["drift_ppm"] * 1e-6
    # the previous run's line carried over the restart's distance: the drift's error
    # grows with it (5,274 s here)
    bound = BOUND_S + 3 * res.drift_se_ppm * 1e-6 * abs(moved)
    assert abs(res.runs[1].timecode_error_ms * 1e-3 + ratio * moved) <= bound


def test_a_run_too_short_for_any_fit_is_refused_by_name(full_t1, tmp_path):
    """A restart two frames before the end: the last run (2 frames) cannot be placed
    on the tape; the refusal names it by its DV frames and timecodes."""
    src, dat, t = full_t1
    n = t["n_video_frames"]
    dv = tmp_path / "short.dv"
    restart_dv_timecode(src, dv, n - 2, 1000)
    with pytest.raises(
        SyncRefusedError, match=rf"timecode run 2 of 2 \(DV frames {n - 2}-{n - 1}"
    ):
        sync_runs(dv, dat)
