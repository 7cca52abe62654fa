"""Tests of corpus_tools.segment and corpus_tools.audio_cut on every sample clip.

The sample session is probed, planned (with the truth sync) and segmented; each clip is
then checked against its sources and the truth:

* video: the bytes are the source DV frames, the first frame's own timecode is ``tc_in``;
* audio: exact length, format, and alignment with the clip's own DV audio measured by
  band-limited GCC-PHAT over the first and the last 0.5 s (|lag| <= 0.5 ms); the samples
  equal the DAT interpolated (windowed sinc, independent of soxr) at the truth positions;
* mocap: the frames equal the source C3D frames at the index the truth timecodes give,
  gaps stay gaps, labels unprefixed, TIMECODE = tc_in; the file is byte for byte what
  ezc3d 1.7.2 writes for the same frames (the bytes of the released corpus);
* the three lengths agree.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from conftest import SAMPLE_PATTERNS, truth_plan_inputs
from corpus_tools.cli import main as cli_main
from corpus_tools.errors import CorpusError
from corpus_tools.io import c3d as c3d_module
from corpus_tools.io.c3d import read_c3d
from corpus_tools.io.dv import DV_FRAME_BYTES, read_dv_audio, read_frame_timecodes
from corpus_tools.segment import audio as audio_cut
from corpus_tools.segment.clips import RECORD_KEYS, clip_paths, segment_take
from corpus_tools.segment.plan import index_by_take, make_plan, plan_json_text, read_plan
from corpus_tools.session.inventory import read_inventory
from corpus_tools.timecode import audio_samples_for_frames, parse_timecode

REPO = Path(__file__).resolve().parents[2]
LAYOUT = REPO / "config" / "layouts" / "atr137.tsv"
INVENTORY = REPO / "config" / "inventory.tsv"
SPEAKER = "SAMPLE"

MAX_LAG_S = 0.5e-3
EDGE_S = 0.5

WORST: dict[str, float] = {}  # clip -> worst |lag| (s), printed at the end


@pytest.fixture(scope="module")
def truth(sample_session):
    return json.loads((sample_session / "truth" / "session.json").read_text())


@pytest.fixture(scope="module")
def built(sample_session, tmp_path_factory):
    """Plan and segment every take of every pattern; returns (plans, records, data)."""
    work = tmp_path_factory.mktemp("segment")
    inventory = read_inventory(INVENTORY)
    plans, records = {}, {}
    for pattern in SAMPLE_PATTERNS:
        probes, syncs = truth_plan_inputs(sample_session, pattern, work, LAYOUT)
        plan = make_plan(
            sample_session / pattern,
            speaker=SPEAKER,
            pattern=pattern,
            inventory=inventory,
            probes=index_by_take(probes, "probe", ("pattern", "dv", "c3d", "dat")),
            syncs=index_by_take(syncs, "sync", ("offset_s", "drift_ppm")),
        )
        path = work / f"{pattern}.plan.json"
        path.write_text(plan_json_text(plan))
        plans[pattern] = read_plan(path)
        for take in plans[pattern]["takes"]:
            records[(pattern, take["take"])] = segment_take(
                plans[pattern],
                take["take"],
                sample_session / pattern,
                work / "data" / SPEAKER / pattern,
            )
    return plans, records, work / "data" / SPEAKER


def _clips(built):
    plans, _, data = built
    for pattern, plan in plans.items():
        for take in plan["takes"]:
            for item in take["items"]:
                yield pattern, take, item, clip_paths(data / pattern, item["item_id"])


# --------------------------------------------------------------------- lengths + files


def test_every_item_has_three_clips_of_agreeing_length(built, truth):
    data = built[2]
    n = 0
    for _, _, item, paths in _clips(built):
        n += 1
        frames = item["n_video_frames"]
        assert frames == parse_timecode(item["tc_out"]) - parse_timecode(item["tc_in"])
        assert paths["video"].stat().st_size == frames * DV_FRAME_BYTES
        info = sf.info(paths["audio"])
        assert (info.samplerate, info.channels, info.subtype) == (48000, 2, "PCM_16")
        assert (
            info.frames
            == audio_samples_for_frames(frames)
            == math.floor(frames * 8008 / 5 + 0.5)
        )
        mocap = read_c3d(paths["mocap"])
        assert mocap.n_frames == 4 * frames == item["n_mocap_frames"]
    assert n == sum(len(t["items"]) for t in truth["takes"]) == 18
    # no temp files left behind
    assert not [p for p in data.rglob("*") if p.name.startswith(".")]


def test_records_describe_the_clips(built):
    plans, records, _ = built
    for (pattern, take), recs in records.items():
        items = next(t for t in plans[pattern]["takes"] if t["take"] == take)["items"]
        assert [r["item_id"] for r in recs] == [i["item_id"] for i in items]
        for rec, item in zip(recs, items, strict=True):
            assert tuple(rec) == RECORD_KEYS
            assert rec["utterance_id"] == f"{SPEAKER}-{pattern}-{item['item_id']}"
            assert (rec["speaker"], rec["pattern"], rec["take"]) == (SPEAKER, pattern, take)
            for key in ("n_video_frames", "n_mocap_frames", "n_audio_samples", "tc_in"):
                assert rec[key] == item[key]


# -------------------------------------------------------------------------------- video


def test_video_is_the_source_frames_byte_for_byte(built, sample_session, truth):
    starts = {t["take"]: t["dv_start_frame"] for t in truth["takes"]}
    for pattern, take, item, paths in _clips(built):
        src = sample_session / pattern / take["dv"]
        first = parse_timecode(item["tc_in"]) - starts[take["take"]]  # from the truth
        n = item["n_video_frames"]
        with src.open("rb") as f:
            f.seek(first * DV_FRAME_BYTES)
            want = f.read(n * DV_FRAME_BYTES)
        assert paths["video"].read_bytes() == want
        tc = read_frame_timecodes(paths["video"])
        assert tc[0] == parse_timecode(item["tc_in"])
        assert np.array_equal(tc, tc[0] + np.arange(n))


# -------------------------------------------------------------------------------- audio


def gcc_phat_lag_s(
    ref: np.ndarray, sig: np.ndarray, rate_hz: int = 48000, band_hz=(200.0, 4000.0)
) -> float:
    """Delay (s) of ``sig`` behind ``ref``: band-limited GCC-PHAT, parabolic peak.

    The band keeps what both microphones hear (the camera capsule passes 150-5000 Hz);
    the search is limited to +-10 ms.
    """
    n = 1 << int(np.ceil(np.log2(ref.shape[0] + sig.shape[0])))
    cross = np.fft.rfft(sig, n) * np.conj(np.fft.rfft(ref, n))
    f = np.fft.rfftfreq(n, 1.0 / rate_hz)
    keep = (f >= band_hz[0]) & (f <= band_hz[1])
    cross = np.where(keep, cross / np.maximum(np.abs(cross), 1e-30), 0.0)
    cc = np.fft.irfft(cross, n)
    m = int(0.01 * rate_hz)
    cc = np.concatenate([cc[-m:], cc[: m + 1]])
    k = int(np.argmax(cc))
    y0, y1, y2 = cc[k - 1], cc[k], cc[k + 1]
    frac = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
    return (k - m + frac) / rate_hz


def _edge_lags(clip: np.ndarray, dv_audio: np.ndarray) -> tuple[float, float]:
    w = int(EDGE_S * 48000)
    a, v = clip[:, 0].astype(float), dv_audio.astype(float).mean(axis=1)
    return gcc_phat_lag_s(a[:w], v[:w]), gcc_phat_lag_s(a[-w:], v[-w:])


def test_audio_lines_up_with_the_clips_own_dv_audio(built):
    for pattern, _, item, paths in _clips(built):
        clip, _ = sf.read(paths["audio"], dtype="int16")
        dv_audio = read_dv_audio(paths["video"])
        assert dv_audio.shape == clip.shape
        first, last = _edge_lags(clip, dv_audio)
        WORST[f"{pattern}/{item['item_id']}"] = max(abs(first), abs(last))
        assert abs(first) <= MAX_LAG_S, (pattern, item["item_id"], "start", first)
        assert abs(last) <= MAX_LAG_S, (pattern, item["item_id"], "end", last)
    worst = max(WORST, key=WORST.get)
    print(
        f"\nworst audio misalignment over {len(WORST)} sample clips: "
        f"{WORST[worst] * 1e3:.4f} ms ({worst})"
    )


def test_the_alignment_measure_sees_a_one_ms_error(built):
    """The measure is not vacuous: a clip shifted by 48 samples reads as 1 ms."""
    paths = next(iter(_clips(built)))[3]
    clip, _ = sf.read(paths["audio"], dtype="int16")
    dv_audio = read_dv_audio(paths["video"])
    late = np.concatenate([np.zeros((48, 2), np.int16), clip[:-48]])
    first, last = _edge_lags(late, dv_audio)
    assert abs(first + 1e-3) < 0.05e-3 and abs(last + 1e-3) < 0.05e-3


def _sinc_at(x: np.ndarray, x_start: int, positions: np.ndarray, half: int = 96):
    """Band-limited value of ``x`` at fractional positions: Kaiser-windowed sinc."""
    out = np.zeros((positions.shape[0], x.shape[1]))
    base = np.floor(positions).astype(np.int64)
    for d in range(-half + 1, half + 1):
        k = base + d
        t = positions - k
        w = np.sinc(t) * np.i0(14.0 * np.sqrt(np.clip(1 - (t / half) ** 2, 0, 1)))
        out += x[k - x_start] * (w / np.i0(14.0))[:, None]
    return out


def test_audio_is_the_dat_at_the_truth_positions(built, sample_session, truth):
    """Independent of soxr: 2000 samples at the start, middle and end of each clip
    against a direct windowed-sinc evaluation of the DAT at the truth positions
    ``(t - tape.start_s) * 48000 * (1 + drift)``.

    Both are low-passed at 18 kHz by one linear-phase FIR before comparing: soxr rolls off
    the top of the band (the DAT's noise floor reaches 24 kHz), the reference sinc does not,
    and that difference is not a timing error. The bound is absolute (int16 units):
    rounding to 16 bits alone gives an RMS of 1/sqrt(12) = 0.29 before the low-pass; the
    clip edges are quiet (DAT noise floor, 7-20 units RMS). Where speech is loud (~100-4000
    units RMS) an RMS error below 0.4 bounds a timing error to well under 1 us.
    """
    from scipy import signal

    lowpass = signal.firwin(255, 18000.0, fs=48000)
    half = (lowpass.shape[0] - 1) // 2
    tapes = {t["pattern"]: t for t in truth["tapes"]}
    worst = 0.0
    for pattern, take, item, paths in _clips(built):
        tape = tapes[pattern]
        ratio = 1 + tape["drift_ppm"] * 1e-6
        t0 = parse_timecode(item["tc_in"]) * 1001 / 30000 - tape["start_s"]
        clip, _ = sf.read(paths["audio"], dtype="int16")
        n = clip.shape[0]
        for a in (0, n // 2 - 1000, n - 2000 - 2 * half):
            i = np.arange(a, a + 2000 + 2 * half)
            pos = (t0 + i / 48000) * 48000 * ratio  # DAT sample positions of the truth
            lo = int(pos[0]) - 200
            x, _ = sf.read(
                sample_session / pattern / take["dat"],
                start=lo,
                stop=int(pos[-1]) + 200,
                dtype="int16",
            )
            diff = clip[i].astype(float) - _sinc_at(x.astype(float), lo, pos)
            err = np.stack([np.convolve(diff[:, c], lowpass, "valid") for c in (0, 1)])
            rms_err = float(np.sqrt(np.mean(err**2)))
            worst = max(worst, rms_err)
            assert rms_err < 0.4, (pattern, item["item_id"], a, rms_err)
    print(f"\nworst RMS difference from the sinc-interpolated DAT: {worst:.3f} int16 units")


def test_resample_span_on_an_analytic_signal():
    """Sub-sample timing of the resampler itself: sum of sines known at any instant."""
    rng = np.random.default_rng(7)
    f = rng.uniform(60, 16000, 30)
    ph = rng.uniform(0, 2 * np.pi, 30)
    amp = rng.uniform(100, 1000, 30)

    def signal_at(pos):
        return (amp * np.sin(2 * np.pi * f * pos[:, None] / 48000 + ph)).sum(axis=1)

    for first, ppm in ((123456.789, 51.4), (1000.25, -37.6), (5000.5, 0.0)):
        ratio = audio_cut.ratio_from_ppm(ppm)
        n = 30000
        start, stop, _ = audio_cut.read_window(first, ratio, n)
        x = signal_at(np.arange(start, stop, dtype=float))[:, None]
        y = audio_cut.resample_span(x, start, first, ratio, n)[:, 0]
        want = signal_at(first + ratio * np.arange(n))
        # an error of 1 us at 16 kHz would be 0.1 of the amplitude; this is 1e-5
        assert np.sqrt(np.mean((y - want) ** 2)) / np.std(want) < 2e-5


def test_cut_near_the_tape_start_reads_silence_before_it(tmp_path):
    tape = tmp_path / "tape.wav"
    x = np.full((48000, 2), 1000, np.int16)
    sf.write(tape, x, 48000, subtype="PCM_16")
    y = audio_cut.cut_dat_audio(tape, 10.0, 0.0, 4800)  # margins overhang sample 0
    assert y.shape == (4800, 2) and y.dtype == np.int16
    assert np.abs(y[200:-200].astype(int) - 1000).max() <= 1


# ------------------------------------------------------------------------------- mocap


def test_mocap_frames_are_the_source_frames_at_the_truth_index(
    built, sample_session, truth
):
    starts = {t["take"]: t["c3d_start_frame"] for t in truth["takes"]}
    gaps = 0
    for pattern, take, item, paths in _clips(built):
        src = read_c3d(sample_session / pattern / take["c3d"])
        first = 4 * (parse_timecode(item["tc_in"]) - starts[take["take"]])  # truth
        n = 4 * item["n_video_frames"]
        clip = read_c3d(paths["mocap"])
        assert clip.labels == src.labels and clip.subject is None
        assert clip.start_tc_frame == parse_timecode(item["tc_in"])
        assert (clip.start_subframe, clip.subframes_per_frame) == (0, 4)
        assert clip.rate_hz == src.rate_hz
        np.testing.assert_array_equal(clip.points, src.points[first : first + n])
        np.testing.assert_array_equal(clip.residuals, src.residuals[first : first + n])
        gaps += int((clip.residuals < 0).sum())
        assert np.array_equal(clip.residuals < 0, np.isnan(clip.points).any(axis=2))
    assert gaps > 0  # the sample has occlusions: gaps were carried over as residual -1


def test_mocap_clips_are_the_bytes_ezc3d_writes(built, sample_session, tmp_path):
    """Segment writes clips with the numpy writer; ezc3d (the writer of the released
    corpus) writes the same source frames to the same bytes."""
    n = 0
    for pattern, take, item, paths in _clips(built):
        first, count = item["mocap_first_index"], item["n_mocap_frames"]
        window = read_c3d(
            sample_session / pattern / take["c3d"], frames=(first, first + count)
        )
        points = np.asarray(window.points)
        stored = np.asarray(window.residuals, dtype=np.float64)
        ref = tmp_path / f"{pattern}-{item['item_id']}.c3d"
        c3d_module._write(
            ref,
            window.labels,
            points,
            c3d_module._quantized_residuals(points, stored, ref),
            rate_hz=window.rate_hz,
            start_tc_frame=parse_timecode(item["tc_in"]),
            start_subframe=0,
            subframes_per_frame=4,
            subject_prefix=None,
            first_frame=0,
            engine="ezc3d",
        )
        assert ref.read_bytes() == paths["mocap"].read_bytes(), (pattern, item["item_id"])
        n += 1
    assert n == 18


# ---------------------------------------------------------------- determinism, failures


def test_segment_is_deterministic_and_the_cli_writes_records(
    built, sample_session, tmp_path
):
    plans, records, data = built
    plan_path = tmp_path / "plan.json"
    plan_path.write_text(json.dumps(plans["half"]))
    out = tmp_path / "data"
    argv = ["segment", "--plan", str(plan_path), "--take", "half_t2"]
    argv += ["--raw-dir", str(sample_session / "half"), "--out-dir", str(out)]
    argv += ["--records", str(tmp_path / "rec.json")]
    assert cli_main(argv) == 0
    assert json.loads((tmp_path / "rec.json").read_text()) == records[("half", "half_t2")]
    for item in next(t for t in plans["half"]["takes"] if t["take"] == "half_t2")["items"]:
        again, first = (
            clip_paths(out, item["item_id"]),
            clip_paths(data / "half", item["item_id"]),
        )
        for kind in ("video", "audio", "mocap"):
            assert again[kind].read_bytes() == first[kind].read_bytes(), kind


def test_a_failing_item_leaves_no_partial_file(built, sample_session, tmp_path):
    plans, _, _ = built
    plan = json.loads(json.dumps(plans["forehead"]))
    take = plan["takes"][0]
    take["items"][-1]["mocap_first_index"] += 4  # disagrees with the trial's timecode
    out = tmp_path / "data"
    with pytest.raises(CorpusError, match="is not the first mocap frame of video frame"):
        segment_take(plan, take["take"], sample_session / "forehead", out)
    assert not [p for p in out.rglob("*") if p.name.startswith(".")]
    failed = clip_paths(out, take["items"][-1]["item_id"])
    assert not any(p.exists() for p in failed.values())  # all three or none
    for item in take["items"][:-1]:  # the items before it are complete
        assert all(p.is_file() for p in clip_paths(out, item["item_id"]).values())


def test_plan_that_disagrees_with_the_dv_is_refused(built, sample_session, tmp_path):
    plans, _, _ = built
    plan = json.loads(json.dumps(plans["full"]))
    take = plan["takes"][1]
    take["items"][0]["dv_first_frame"] += 1
    with pytest.raises(CorpusError, match="plan and DV disagree") as exc:
        segment_take(plan, take["take"], sample_session / "full", tmp_path / "data")
    assert exc.value.item == take["items"][0]["item_id"]
    assert not (tmp_path / "data").exists()  # refused before writing anything
    with pytest.raises(CorpusError, match="take 'nope' is not in the plan"):
        segment_take(plan, "nope", sample_session / "full", tmp_path / "data")
