"""Tests of corpus_tools.sync against ground truth rendered with the acoustics module.

Every case puts synthetic speech on a session timeline, renders the DAT tape (drifting
clock, two coloured channels) and a take's camera mic (video clock, band-limited, noisy),
runs the sync and compares with the clock model's truth:
``offset = dat_offset_s(t_k, start_s, drift)``, ``t_dat(T) = offset + (1 + drift) T``.
Bounds (from the issue): offset error <= 0.25 ms at the take's start and at its end, the
true drift within 3 standard errors (and within 0.5 ppm for the long hard case).

Channel use is the module's default: the DV track's channels are averaged (the tests'
camera track is mono), the DAT's channel 0 (overhead cardioid) is correlated.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import soundfile as sf

from corpus_tools import cli
from corpus_tools.sample import acoustics
from corpus_tools.sample.speech import synthesize_item
from corpus_tools.sync import (
    ArrayAudio,
    SyncParams,
    SyncRefusedError,
    _driver,
    _gcc,
    _stream,
    estimate_sync,
    fit_tape_drift,
)
from corpus_tools.sync._stream import _StreamFIR, _Windows

RATE = 48000
OFFSET_BOUND_S = 0.25e-3


def make_source(duration_s: float, seed: int, *, speech_until_s: float | None = None):
    """Items of all categories with 0.5-2 s pauses, like a read session; float32 (n,)."""
    rng = np.random.default_rng(seed)
    n = round(duration_s * RATE)
    end = n if speech_until_s is None else round(speech_until_s * RATE)
    x = np.zeros(n, np.float32)
    cats = ["sentence"] * 5 + ["word"] * 3 + ["syllable", "digit_alpha"]
    t = rng.uniform(0.3, 1.0)
    while True:
        item = synthesize_item(cats[int(rng.integers(len(cats)))], rng)
        i = round(t * RATE)
        if i + item.signal.shape[0] >= end:
            break
        x[i : i + item.signal.shape[0]] = item.signal
        t += item.duration_s + rng.uniform(0.5, 2.0)
    return x


def camera_take(source, take_start_s, duration_s, seed, **kw):
    rng = np.random.default_rng(seed)
    blocks = acoustics.iter_camera_mic(
        source, RATE, rng, start_s=take_start_s, duration_s=duration_s, **kw
    )
    return np.concatenate(list(blocks))


def errors(result, take_start_s, start_s, drift_ppm, duration_s):
    """Offset errors (s) at the take's start and end, and the drift error (ppm)."""
    truth = acoustics.dat_offset_s(take_start_s, start_s, drift_ppm)
    end_truth = truth + (1 + drift_ppm * 1e-6) * duration_s
    return (
        result.offset_s - truth,
        result.dat_time_s(duration_s) - end_truth,
        result.drift_ppm - drift_ppm,
    )


@pytest.fixture(scope="module")
def session():
    """A 150 s source and its DAT tape (starts 2.3 s before the source, 37.5 ppm fast)."""
    source = make_source(150.0, seed=11)
    truth = {"start_s": -2.3141, "drift_ppm": 37.5}
    dat = acoustics.render_dat(
        source, RATE, np.random.default_rng(5), duration_s=150.0, snr_db=40.0, **truth
    )
    return source, dat, truth


@pytest.mark.parametrize(
    ("take_start_s", "duration_s", "snr_db", "rt60_s"),
    [
        (12.34567, 60.0, 20.0, 0.0),
        (70.00421, 45.0, 6.0, 0.3),
        (3.5, 25.0, 12.0, 0.0),
    ],
)
def test_accuracy_on_short_takes(session, take_start_s, duration_s, snr_db, rt60_s):
    source, dat, truth = session
    cam = camera_take(source, take_start_s, duration_s, 7, snr_db=snr_db, rt60_s=rt60_s)
    r = estimate_sync(cam, dat, RATE, take="t1", dat_name="tape")
    e0, e1, ed = errors(r, take_start_s, duration_s=duration_s, **truth)
    assert abs(e0) <= OFFSET_BOUND_S
    assert abs(e1) <= OFFSET_BOUND_S
    assert abs(ed) <= 3 * r.drift_se_ppm
    assert r.windows_used >= 4
    assert r.residual_rms_ms < 0.5
    assert len(r.window_times_s) == len(r.window_lags_s) == len(r.window_used)


REVERB_BOUND_S = 0.1e-3  # issue 15: start and end error down to DRR -14 dB


@pytest.mark.parametrize(
    ("room", "take_start_s"), [("far", 40.01234), ("far_live", 91.5), ("near", 120.25)]
)
def test_reverberant_short_takes_down_to_minus_14_db(session, room, take_start_s):
    """8 s takes through the generator's hard camera rooms (DRR -8/-14 dB in the
    telephone band, RT60 0.2-0.5 s, band-limited, 15-20 dB SNR): the dry check finds no
    clear match, the reverberant one (first arrival) does; both ends within 0.1 ms."""
    source, dat, truth = session
    cam = camera_take(source, take_start_s, 8.0, 3, **acoustics.HARD_CAMERA_ROOMS[room])
    r = estimate_sync(cam, dat, RATE)
    e0, e1, ed = errors(r, take_start_s, duration_s=8.0, **truth)
    assert max(abs(e0), abs(e1)) <= REVERB_BOUND_S, (e0, e1)
    assert abs(ed) <= 3 * r.drift_se_ppm


def test_reverberant_long_take_gets_the_drift(session):
    """A 60 s take in the live far room (-14 dB, RT60 0.5 s): ends within 0.1 ms, the
    drift within 0.5 ppm."""
    source, dat, truth = session
    cam = camera_take(source, 50.5, 60.0, 4, **acoustics.HARD_CAMERA_ROOMS["far_live"])
    r = estimate_sync(cam, dat, RATE)
    e0, e1, ed = errors(r, 50.5, duration_s=60.0, **truth)
    assert max(abs(e0), abs(e1)) <= REVERB_BOUND_S, (e0, e1)
    assert abs(ed) <= 0.5


def test_too_reverberant_take_is_refused_with_the_measured_cause(session):
    """DRR -26 dB: the direct sound is lost in the room; refused, naming what was
    measured (the dry check's ratios, then the first arrival's or the windows'), and
    not claiming the tape lacks the take."""
    source, dat, _ = session
    cam = camera_take(source, 40.01234, 8.0, 3, **acoustics.HARD_CAMERA_ROOMS["too_far"])
    with pytest.raises(SyncRefusedError) as err:
        estimate_sync(cam, dat, RATE, take="t9", dat_name="tape")
    msg = str(err.value)
    assert "dry: no clear match" in msg and "peak-to-sidelobe ratio is" in msg
    assert "reverberant (first arrival" in msg
    assert "first arrival stands" in msg or "give a confident lag" in msg
    assert "does not seem to contain" not in msg


@pytest.mark.parametrize(("t_jump", "size_s"), [(17.3, 0.05), (23.71, -0.3)])
def test_dat_dropout_or_pause_is_synced_as_segments(session, tmp_path, t_jump, size_s):
    """50 ms of digital silence inserted into the tape (a dropout), or 0.3 s of it
    missing (the deck paused): two segments of one drift; on both sides of the jump the
    DAT time within 0.1 ms of the truth; the dropout located within 1 ms, the pause
    inside the interval the result gives; the QC figure draws it."""
    source, dat, truth = session
    t0, dur = 30.0, 40.0
    off0 = acoustics.dat_offset_s(t0, **truth)
    ratio = 1 + truth["drift_ppm"] * 1e-6
    g0 = round((off0 + ratio * t_jump) * RATE)
    if size_s > 0:
        gap = np.zeros((round(size_s * RATE), 2), np.float32)
        dat2 = np.concatenate([dat[:g0], gap, dat[g0:]])
    else:
        dat2 = np.concatenate([dat[:g0], dat[g0 + round(-size_s * RATE) :]])
    t_true = (g0 / RATE - off0) / ratio
    r = estimate_sync(camera_take(source, t0, dur, 6, snr_db=20.0), dat2, RATE)
    assert len(r.jumps) == 1
    j = r.jumps[0]
    assert abs(j["size_s"] - size_s) <= 0.1e-3
    if size_s > 0:
        assert abs(j["t_video_s"] - t_true) <= 1e-3
    else:
        assert abs(j["t_video_s"] - t_true) <= j["located_within_s"]
    lo, hi = j["t_video_s"] - j["located_within_s"], j["t_video_s"] + j["located_within_s"]
    for t in (0.0, lo - 0.5):
        assert abs(r.dat_time_s(t) - (off0 + ratio * t)) <= REVERB_BOUND_S
    for t in (hi + 0.5, dur):
        assert abs(r.dat_time_s(t) - (off0 + size_s + ratio * t)) <= REVERB_BOUND_S
    assert "jumps" in r.to_json_dict()
    from corpus_tools.sync.figure import save_sync_figure

    save_sync_figure(r, tmp_path / "jump.png")
    assert (tmp_path / "jump.png").stat().st_size > 1000


def test_streamed_blocks_and_wav_give_the_same_answer(session, tmp_path):
    source, dat, truth = session
    cam = camera_take(source, 30.25, 30.0, 3, snr_db=15.0)
    dat16 = np.round(np.clip(dat, -1, 1 - 2**-15) * 32767).astype(np.int16)
    path = tmp_path / "tape.wav"
    sf.write(path, dat16, RATE, subtype="PCM_16")
    from_array = estimate_sync(cam, dat16, RATE, take="t", dat_name="tape")
    blocks = (cam[a : a + 12345] for a in range(0, cam.shape[0], 12345))
    from_stream = estimate_sync(blocks, path, RATE, take="t")
    assert from_stream.dat == "tape"
    assert abs(from_stream.offset_s - from_array.offset_s) < 1e-7
    assert abs(from_stream.drift_ppm - from_array.drift_ppm) < 1e-3
    e0, e1, _ = errors(from_stream, 30.25, duration_s=30.0, **truth)
    assert max(abs(e0), abs(e1)) <= OFFSET_BOUND_S


def test_clicks_and_inverted_polarity(session):
    """Loud clicks spoil a few windows; the robust fit leaves them out."""
    source, dat, truth = session
    cam = -camera_take(source, 40.0, 40.0, 9, snr_db=15.0)
    rng = np.random.default_rng(1)
    for i in rng.integers(0, cam.shape[0] - 100, 12):
        cam[i : i + 40] += 0.9 * np.sign(rng.standard_normal(40)).astype(np.float32)
    r = estimate_sync(cam, dat, RATE, take="t", dat_name="tape")
    e0, e1, ed = errors(r, 40.0, duration_s=40.0, **truth)
    assert max(abs(e0), abs(e1)) <= OFFSET_BOUND_S
    assert abs(ed) <= 3 * r.drift_se_ppm
    assert r.polarity == -1
    assert r.windows_rejected >= 1


def test_acoustic_delay_moves_the_offset_to_the_picture(session):
    source, dat, truth = session
    delay = 0.0061  # camera 2.1 m farther than the DAT mics
    cam = camera_take(source, 20.0, 30.0, 4, snr_db=20.0, delay_s=delay)
    measured = estimate_sync(cam, dat, RATE)
    picture = estimate_sync(cam, dat, RATE, params=SyncParams(acoustic_delay_s=delay))
    truth_off = acoustics.dat_offset_s(20.0, truth["start_s"], truth["drift_ppm"])
    # camera-against-DAT lag: the camera hears late, so the measured offset is early
    assert abs(measured.offset_s - (truth_off - delay)) <= OFFSET_BOUND_S
    assert abs(picture.offset_s - truth_off) <= OFFSET_BOUND_S
    assert picture.acoustic_delay_s == delay


def test_refuses_a_tape_that_does_not_contain_the_take(session):
    source, _, _ = session
    other = make_source(70.0, seed=99)
    other_dat = acoustics.render_dat(
        other, RATE, np.random.default_rng(2), start_s=0.0, drift_ppm=10.0, duration_s=70
    )
    cam = camera_take(source, 30.0, 40.0, 5, snr_db=20.0)
    with pytest.raises(SyncRefusedError) as err:
        estimate_sync(cam, other_dat, RATE, take="F01-full-t03", dat_name="tape2")
    msg = str(err.value)
    assert "'F01-full-t03'" in msg and "'tape2'" in msg
    assert "no clear match" in msg or "confident" in msg


def test_refuses_pure_noise(session):
    source, _, _ = session
    noise = np.random.default_rng(3).standard_normal((70 * RATE, 2)).astype(np.float32)
    cam = camera_take(source, 30.0, 30.0, 5, snr_db=20.0)
    with pytest.raises(SyncRefusedError, match="take 't' against DAT tape 'noise'"):
        estimate_sync(cam, 0.1 * noise, RATE, take="t", dat_name="noise")


def test_refuses_too_few_windows():
    """Speech only in the first 6 s of a 40 s take: too few confident windows."""
    source = make_source(60.0, seed=5, speech_until_s=16.0)
    dat = acoustics.render_dat(
        source, RATE, np.random.default_rng(1), start_s=0.0, drift_ppm=20.0, duration_s=60
    )
    cam = camera_take(source, 10.0, 40.0, 2, snr_db=20.0)
    with pytest.raises(SyncRefusedError, match=r"only \d+ of \d+ windows .* need 30"):
        estimate_sync(cam, dat, RATE, params=SyncParams(min_windows=30))


def test_refuses_a_poor_fit_and_a_take_off_the_tape(session):
    source, dat, _ = session
    cam = camera_take(source, 30.0, 30.0, 5, snr_db=20.0)
    with pytest.raises(SyncRefusedError, match="poor fit: residual RMS"):
        estimate_sync(cam, dat, RATE, params=SyncParams(max_residual_ms=1e-7))
    # the tape stops 40 s into this take
    short = dat[: round(100.0 * RATE)]
    cam = camera_take(source, 60.0, 60.0, 5, snr_db=20.0)
    with pytest.raises(SyncRefusedError, match=r"ends .* after the tape ends"):
        estimate_sync(cam, short, RATE)


def test_joint_tape_fit_shares_one_drift(session):
    source, dat, truth = session
    takes = {"a": (5.0, 70.0), "b": (90.0, 12.0)}
    results = []
    for name, (t0, dur) in takes.items():
        cam = camera_take(source, t0, dur, 8, snr_db=10.0)
        results.append(estimate_sync(cam, dat, RATE, take=name, dat_name="tape"))
    joint = fit_tape_drift(results)
    assert joint[0].drift_ppm == joint[1].drift_ppm
    for r, (t0, dur) in zip(joint, takes.values(), strict=True):
        e0, e1, ed = errors(r, t0, duration_s=dur, **truth)
        assert max(abs(e0), abs(e1)) <= OFFSET_BOUND_S
        assert abs(ed) <= 3 * r.drift_se_ppm
    # the short take's drift is better determined jointly
    assert joint[1].drift_se_ppm < results[1].drift_se_ppm
    with pytest.raises(ValueError, match="one tape"):
        fit_tape_drift([results[0], dataclasses.replace(results[1], dat="x")])


def test_stream_fir_equals_one_convolution():
    rng = np.random.default_rng(0)
    x = rng.standard_normal(10007).astype(np.float32)
    h = rng.standard_normal(41)
    for q in (1, 3, 24):
        f = _StreamFIR(h, q)
        parts = [f.feed(x[a : a + 1000]) for a in range(0, x.shape[0], 1000)]
        got = np.concatenate([*parts, f.finish()])
        full = np.convolve(x.astype(np.float64), h)[20 : 20 + x.shape[0]][::q]
        assert got.shape == full.shape
        np.testing.assert_allclose(got, full, atol=1e-4)


def test_windows_thin_to_the_cap_and_keep_exact_samples():
    x = np.arange(100_000, dtype=np.float32)
    w = _Windows(hop=500, n=1000, cap=16)
    for a in range(0, x.shape[0], 777):
        w.feed(x[a : a + 777], a)
    assert len(w.done) <= 16 and w.step > 1
    assert all(k % w.step == 0 for k in w.done)
    for k, v in w.done.items():
        np.testing.assert_array_equal(v, x[k * 500 : k * 500 + 1000])


def test_array_audio_reads_int16_scaled():
    a = ArrayAudio(np.array([[16384, -32768]], np.int16))
    np.testing.assert_allclose(a.read(0, 1), [[0.5, -1.0]])


def test_command_writes_json_and_figure_and_refuses_cleanly(session, tmp_path, capsys):
    source, dat, truth = session
    cam = camera_take(source, 50.5, 30.0, 6, snr_db=20.0)
    dv = tmp_path / "take07.wav"
    sf.write(dv, np.round(np.stack([cam, cam], 1) * 32767).astype(np.int16), RATE)
    tape = tmp_path / "tapeA.wav"
    sf.write(tape, np.round(dat * 32767).astype(np.int16), RATE, subtype="PCM_16")
    out, fig = tmp_path / "res" / "take07.json", tmp_path / "res" / "take07.png"
    argv = ["sync", str(dv), str(tape), "--out", str(out), "--figure", str(fig)]
    assert cli.main(argv) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == json.loads(out.read_text())
    assert printed["take"] == "take07" and printed["dat"] == "tapeA"
    truth_off = acoustics.dat_offset_s(50.5, truth["start_s"], truth["drift_ppm"])
    assert abs(printed["offset_s"] - truth_off) <= OFFSET_BOUND_S
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # same inputs, same bytes
    first = (out.read_bytes(), fig.read_bytes())
    assert cli.main(argv) == 0
    assert (out.read_bytes(), fig.read_bytes()) == first

    noise = tmp_path / "noise.wav"
    rng = np.random.default_rng(0)
    sf.write(noise, rng.integers(-3000, 3000, (60 * RATE, 2)).astype(np.int16), RATE)
    out2, fig2 = tmp_path / "x.json", tmp_path / "x.png"
    argv = ["sync", str(dv), str(noise), "--take", "T9", "--out", str(out2)]
    assert cli.main([*argv, "--figure", str(fig2)]) == 2
    err = capsys.readouterr().err
    assert "take 'T9' against DAT tape 'noise'" in err
    assert not out2.exists() and not fig2.exists()
    assert list(tmp_path.glob(".*.part")) == []


def test_command_reads_a_real_dv_file(session, tmp_path, capsys):
    """The DV audio track (read through corpus_tools.io.dv) syncs like the array."""
    from conftest import render_test_pattern
    from corpus_tools.io.dv import write_dv
    from corpus_tools.timecode import audio_samples_for_frames

    source, dat, truth = session
    n_frames = 240  # 8 s
    take_start_s = 33.3
    cam = camera_take(source, take_start_s, audio_samples_for_frames(n_frames) / RATE, 4)
    pcm = np.round(np.clip(cam, -1, 1) * 32767).astype(np.int16)
    dv = tmp_path / "t05.dv"
    picture = render_test_pattern(0)
    write_dv(
        dv,
        (picture for _ in range(n_frames)),
        np.stack([pcm, pcm], 1),
        "01:00:00;00",
        n_frames=n_frames,
    )
    tape = tmp_path / "tapeB.wav"
    sf.write(tape, np.round(dat * 32767).astype(np.int16), RATE, subtype="PCM_16")
    assert cli.main(["sync", str(dv), str(tape)]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["take"] == "t05" and r["dat"] == "tapeB"
    truth_off = acoustics.dat_offset_s(take_start_s, truth["start_s"], truth["drift_ppm"])
    assert abs(r["offset_s"] - truth_off) <= OFFSET_BOUND_S
    assert abs(r["drift_ppm"] - truth["drift_ppm"]) <= 3 * r["drift_se_ppm"]


def test_sample_session_takes_against_its_truth(sample_session):
    """The generated sample session (the suite's shared one, its ``full`` pattern):
    every take within the bounds.

    Truth from ``<sample>/truth/sync.tsv``; each take synced alone and then jointly with
    the other takes of its tape.
    """
    import pandas as pd

    out = sample_session
    truth = pd.read_csv(out / "truth" / "sync.tsv", sep="\t")
    truth = truth[truth["pattern"] == "full"]
    takes = pd.read_csv(out / "full" / "takes.tsv", sep="\t")
    from corpus_tools.io.dv import iter_dv_audio

    results = {}
    for row in takes.itertuples():
        results[row.take] = estimate_sync(
            iter_dv_audio(out / "full" / row.dv, 1 << 16),
            out / "full" / row.dat,
            take=row.take,
        )
    by_tape: dict[str, list] = {}
    for r in results.values():
        by_tape.setdefault(r.dat, []).append(r)
    joint = {r.take: r for rs in by_tape.values() for r in fit_tape_drift(rs)}
    assert len(truth) == len(results) >= 2
    for t in truth.itertuples():
        for r in (results[t.take], joint[t.take]):
            assert r.dat == t.dat
            end = r.video_duration_s
            e_end = r.dat_time_s(end) - (t.offset_s + (1 + t.drift_ppm * 1e-6) * end)
            assert abs(r.offset_s - t.offset_s) <= OFFSET_BOUND_S
            assert abs(e_end) <= OFFSET_BOUND_S
            assert abs(r.drift_ppm - t.drift_ppm) <= 3 * r.drift_se_ppm


@pytest.mark.slow
def test_hard_case_thirty_minutes_0db_reverb_100ppm(tmp_path):
    """30-minute take at 0 dB camera SNR, reverberant, band-limited, 100 ppm drift.

    The source (32 min) lives in a memmap and the camera track is streamed, as for a
    real long take.
    """
    total_s, take_start_s, duration_s = 32 * 60.0, 61.2345, 30 * 60.0
    src = np.lib.format.open_memmap(
        tmp_path / "src.npy", mode="w+", dtype=np.float32, shape=(round(total_s * RATE),)
    )
    step = round(120 * RATE)
    for i, a in enumerate(range(0, src.shape[0], step)):
        chunk = make_source(120.0, seed=100 + i)
        src[a : a + step] = chunk[: src.shape[0] - a]
    truth = {"start_s": 3.21, "drift_ppm": 100.0}
    level = acoustics.active_rms(src, RATE)
    dat = np.concatenate(
        list(
            acoustics.iter_dat(
                src,
                RATE,
                np.random.default_rng(1),
                duration_s=total_s - 5.0,
                reference_rms=level,
                **truth,
            )
        )
    )
    cam = acoustics.iter_camera_mic(
        src,
        RATE,
        np.random.default_rng(2),
        start_s=take_start_s,
        duration_s=duration_s,
        snr_db=0.0,
        band_hz=(300.0, 3400.0),
        rt60_s=0.5,
        reference_rms=level,
    )
    r = estimate_sync(cam, dat, RATE, take="long", dat_name="tape")
    e0, e1, ed = errors(r, take_start_s, duration_s=duration_s, **truth)
    assert abs(e0) <= OFFSET_BOUND_S
    assert abs(e1) <= OFFSET_BOUND_S
    assert abs(ed) <= 0.5
    assert abs(ed) <= 3 * r.drift_se_ppm


# ------------------------------------------------------------- the fast paths' numerics


def test_overlap_save_equals_direct_convolution():
    rng = np.random.default_rng(2)
    for n_taps, n in ((97, 5000), (241, 40000), (2001, 30011), (241, 241), (97, 100)):
        u = rng.standard_normal(n).astype(np.float32)
        h = rng.standard_normal(n_taps).astype(np.float32)
        got = _stream._conv_valid(u, h)
        ref = np.convolve(u.astype(np.float64), h.astype(np.float64), "valid")
        assert got.shape == ref.shape
        # float32 FFTs: error relative to the output's scale
        assert np.abs(got - ref).max() <= 2e-5 * np.abs(ref).max()


def test_zoom_transform_equals_the_full_inverse_fft():
    """The lags the windows need, from the band's bins alone (Bluestein), to 1e-12."""
    from scipy import fft as sfft

    n_fft = 97200
    band = _gcc._band_bins(n_fft, 48000, (200.0, 4000.0))
    rng = np.random.default_rng(3)
    g = np.zeros(n_fft // 2 + 1, complex)
    k = band.stop - band.start
    g[band] = rng.standard_normal(k) + 1j * rng.standard_normal(k)
    ref = sfft.irfft(g, n_fft)
    for n_lags in (3, 1201, 5091, 30000):  # the last one takes the full-transform path
        got = _gcc._zoom_irfft(g[band], band, n_fft, n_lags)
        assert got.shape == (n_lags,)
        assert np.abs(got - ref[:n_lags]).max() <= 1e-12 * np.abs(ref).max()


def test_resampled_dat_segment_lies_on_the_tape():
    """seg[m] is the tape at start + m * factor * ratio: checked on a band-limited tone
    mix sampled analytically, for the window pass (drift, mid rate) and the coarse check
    (mid rate only); SNR of the resampled segment against the truth >= 80 dB."""
    rng = np.random.default_rng(6)
    freqs = rng.uniform(150.0, 4000.0, 12)
    phases = rng.uniform(0, 2 * np.pi, 12)

    def tone(pos):  # the tape at (fractional) DAT sample pos
        return np.sin(
            2 * np.pi * freqs[:, None] * pos[None, :] / RATE + phases[:, None]
        ).sum(0)

    tape = ArrayAudio(0.05 * tone(np.arange(20 * RATE, dtype=float)).astype(np.float32))
    for ratio, factor in ((1.0 + 43e-6, 4), (1.0, 4), (1.0 - 80e-6, 1), (1.0, 1)):
        j0, j1 = 5 * RATE + 17, 7 * RATE + 1234
        seg, start = _gcc._dat_segment(tape, j0, j1, ratio, factor, RATE, 0)
        assert j0 <= start < j0 + factor * ratio
        pos = start + np.arange(seg.shape[0]) * factor * ratio
        assert pos[-1] < j1 <= pos[-1] + factor * ratio + 1e-9
        truth = 0.05 * tone(pos)
        snr = 10 * np.log10(np.sum(truth**2) / np.sum((seg - truth) ** 2))
        assert snr >= 80.0, (ratio, factor, snr)


def test_envelope_at_the_mid_rate_equals_the_full_rate_one():
    """Decimating to 12 kHz before the envelope's filters changes it by < 0.1 % RMS and
    shifts it by no sample (1 ms) against the envelope computed at 48 kHz."""
    source = make_source(40.0, seed=21)
    cam = camera_take(source, 3.0, 30.0, 1, snr_db=20.0)

    def envelope(mid):
        env = _stream._Envelope(RATE, SyncParams())
        assert (env.down is None) == (not mid)
        for a in range(0, cam.shape[0], 50_000):
            env.feed(cam[a : a + 50_000])
        return env.finish()[0].astype(np.float64)

    fast = envelope(True)
    orig = _stream._mid_rate
    try:
        _stream._mid_rate = lambda rate_hz, params: rate_hz
        full = envelope(False)
    finally:
        _stream._mid_rate = orig
    assert fast.shape == full.shape
    assert np.sqrt(np.mean((fast - full) ** 2)) <= 1e-3 * np.sqrt(np.mean(full**2))
    c = np.correlate(fast[50:-50], full[45:-45], "valid")
    assert int(np.argmax(c)) == 5  # no delay


def test_mid_rate_windows_measure_what_full_rate_windows_do(session, monkeypatch):
    """Windows kept at 12 kHz (the default) against windows kept at 48 kHz: both within
    the bounds of the truth, and the two fits within one standard error of each other."""
    source, dat, truth = session
    cam = camera_take(source, 12.34567, 60.0, 7, snr_db=20.0)
    mid = estimate_sync(cam, dat, RATE)
    monkeypatch.setattr(_stream, "_window_factor", lambda rate_hz, params: 1)
    full = estimate_sync(cam, dat, RATE)
    for r in (mid, full):
        e0, e1, ed = errors(r, 12.34567, duration_s=60.0, **truth)
        assert max(abs(e0), abs(e1)) <= OFFSET_BOUND_S
        assert abs(ed) <= 3 * r.drift_se_ppm
    assert abs(mid.offset_s - full.offset_s) <= full.offset_se_s
    assert abs(mid.drift_ppm - full.drift_ppm) <= full.drift_se_ppm
    lags_mid, lags_full = np.array(mid.window_lags_s), np.array(full.window_lags_s)
    assert np.sqrt(np.nanmean((lags_mid - lags_full) ** 2)) * RATE <= 0.05  # samples


def test_wide_pass_falls_back_to_all_windows(monkeypatch):
    """A 140 s take with speech in its first 30 s only: the wide pass's subset (every
    3rd window) has too few confident windows for min_windows=12, so the pass measures
    all of them, as for a short take, and the take is synced within the bounds."""
    source = make_source(160.0, seed=5, speech_until_s=40.0)
    truth = {"start_s": 0.0, "drift_ppm": 20.0}
    dat = acoustics.render_dat(
        source, RATE, np.random.default_rng(1), duration_s=160.0, **truth
    )
    cam = camera_take(source, 10.0, 140.0, 2, snr_db=20.0)
    measured = []
    orig = _driver._measure_windows

    def spy(video, source, rate_hz, model, keys, *args):
        measured.append(len(keys))
        return orig(video, source, rate_hz, model, keys, *args)

    monkeypatch.setattr(_driver, "_measure_windows", spy)
    r = estimate_sync(cam, dat, RATE, params=SyncParams(min_windows=12))
    n = len(r.window_times_s)
    assert measured == [len(range(0, n, -(-n // _driver._PASS1_WINDOWS))), n, n]
    assert r.windows_used >= 12
    e0, e1, ed = errors(r, 10.0, duration_s=140.0, **truth)
    assert max(abs(e0), abs(e1)) <= OFFSET_BOUND_S
    assert abs(ed) <= 3 * r.drift_se_ppm
