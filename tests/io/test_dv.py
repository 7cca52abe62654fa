"""Tests of corpus_tools.io.dv: every claim is checked by reading the written DV back."""

from __future__ import annotations

import errno
import os
import subprocess
from datetime import datetime
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from conftest import render_test_pattern
from corpus_tools.errors import CorpusError
from corpus_tools.io import dv
from corpus_tools.io.dv_dif import subcode_pack_offsets_all_sequences
from corpus_tools.timecode import audio_samples_for_frames, format_timecode, parse_timecode

N = 40
START = "00:59:59;20"


def _audio(n_frames: int, seed: int) -> np.ndarray:
    """Full-scale white noise, every int16 value possible (including -32768)."""
    rng = np.random.default_rng(seed)
    m = audio_samples_for_frames(n_frames)
    return rng.integers(-32768, 32767, (m, 2), endpoint=True).astype(np.int16)


def _write(path: Path, start: str, n: int, seed: int = 0, **kw) -> np.ndarray:
    audio = _audio(n, seed)
    frames = (render_test_pattern(k) for k in range(n))
    dv.write_dv(path, frames, audio, start, n_frames=n, **kw)
    return audio


@pytest.fixture(scope="module")
def take(tmp_path_factory) -> tuple[Path, np.ndarray]:
    path = tmp_path_factory.mktemp("dv") / "take.dv"
    return path, _write(path, START, N)


def _labels(path: Path) -> list[str]:
    return [format_timecode(int(f)) for f in dv.read_frame_timecodes(path)]


# ------------------------------------------------------------------------ write + probe


def test_probe_fields(take):
    path, _ = take
    info = dv.probe_dv(path)
    assert info.system == "NTSC"
    assert (info.width, info.height) == (720, 480)
    assert info.frame_rate == Fraction(30000, 1001)
    assert info.n_frames == N
    assert path.stat().st_size == N * dv.DV_FRAME_BYTES
    assert info.first_timecode == START
    assert info.last_timecode == "01:00:00;29"
    assert info.first_tc_frame == parse_timecode(START)
    assert info.discontinuities == ()
    assert (info.audio_rate_hz, info.audio_channels, info.audio_bits) == (48000, 2, 16)
    # ffmpeg's fixed default, no wall clock.
    assert info.recording_date == "1970-01-01T00:00:00"
    assert info.duration_s == pytest.approx(N * 1001 / 30000, abs=1e-12)


def test_ffmpeg_reports_the_same_first_timecode(take):
    path, _ = take
    out = subprocess.run(
        [dv._ffmpeg(), "-hide_banner", "-i", str(path), "-f", "ffmetadata", "-"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "timecode=00:59:59\\;20" in out


@pytest.mark.parametrize(
    ("start", "n", "boundary"),
    [
        # hour and ten-minute boundary: no labels dropped
        (START, N, {9: "00:59:59;29", 10: "01:00:00;00", 11: "01:00:00;01"}),
        # ten-minute boundary (minute 70): no labels dropped
        ("01:09:59;25", 12, {4: "01:09:59;29", 5: "01:10:00;00", 6: "01:10:00;01"}),
        # ordinary minute boundary: ;00 and ;01 are dropped
        ("01:00:59;20", 14, {9: "01:00:59;29", 10: "01:01:00;02", 11: "01:01:00;03"}),
        # midnight wraps to frame 0
        ("23:59:59;27", 5, {2: "23:59:59;29", 3: "00:00:00;00", 4: "00:00:00;01"}),
    ],
)
def test_per_frame_drop_frame_timecodes(tmp_path, take, start, n, boundary):
    path = take[0] if start == START else tmp_path / "tc.dv"
    if start != START:
        _write(path, start, n)
    labels = _labels(path)
    assert len(labels) == n
    for k, label in boundary.items():
        assert labels[k] == label
    first = parse_timecode(start)
    assert labels == [format_timecode((first + k) % 2589408) for k in range(n)]


def test_timecode_packs_consistent_in_all_sequences(take):
    """Every 0x13 pack of a frame (in each of the ten sequences) carries the same label."""
    path, _ = take
    data = np.fromfile(path, np.uint8).reshape(N, dv.DV_FRAME_BYTES)
    offs = subcode_pack_offsets_all_sequences()
    packs = data[:, offs[:, None] + np.arange(5)]  # (N, 120, 5)
    is_tc = packs[:, :, 0] == 0x13
    assert is_tc.reshape(N, 10, 12).any(axis=2).all()
    same = (packs == packs[:, :1, :]).all(axis=2)
    assert same[is_tc].all()


def test_timecode_found_outside_sequence_0(tmp_path, take):
    """Cameras may place the pack elsewhere: blank sequence 0's packs, still read."""
    src, _ = take
    path = tmp_path / "moved.dv"
    data = np.fromfile(src, np.uint8).reshape(N, dv.DV_FRAME_BYTES)
    offs = subcode_pack_offsets_all_sequences()[:12]
    data[:5, offs] = 0xFF
    data.tofile(path)
    np.testing.assert_array_equal(
        dv.read_frame_timecodes(path), dv.read_frame_timecodes(src)
    )


def test_picture_round_trip(take):
    """DV is lossy; the decoded picture stays within 25 dB PSNR of the RGB input."""
    path, _ = take
    cmd = [dv._ffmpeg(), "-loglevel", "error", "-i", str(path)]
    cmd += ["-f", "rawvideo", "-pix_fmt", "rgb24", "-"]
    out = subprocess.run(cmd, capture_output=True, check=True).stdout
    video = np.frombuffer(out, np.uint8).reshape(-1, 480, 720, 3)
    assert video.shape[0] == N
    for k in (0, 17, N - 1):
        err = video[k].astype(float) - render_test_pattern(k)
        psnr = 10 * np.log10(255**2 / np.mean(err**2))
        assert psnr > 25.0
        assert np.abs(err.mean(axis=(0, 1))).max() < 3.0  # no colour cast


def test_deterministic_and_recording_date(tmp_path):
    when = datetime(2004, 3, 15, 10, 20, 30)
    a, b = tmp_path / "a.dv", tmp_path / "b.dv"
    _write(a, "01:00:00;00", 8, seed=3, recorded_at=when)
    _write(b, "01:00:00;00", 8, seed=3, recorded_at=when)
    assert a.read_bytes() == b.read_bytes()
    assert dv.probe_dv(a).recording_date == "2004-03-15T10:20:30"


def test_write_refuses_bad_input(tmp_path):
    audio = _audio(5, 0)
    with pytest.raises(ValueError, match="yielded 3 pictures"):
        dv.write_dv(
            tmp_path / "x.dv",
            (render_test_pattern(k) for k in range(3)),
            audio,
            START,
            n_frames=5,
        )
    with pytest.raises(ValueError, match=r"frame 0 must be \(480, 720, 3\) uint8"):
        dv.write_dv(tmp_path / "x.dv", [np.zeros((480, 720), np.uint8)], _audio(1, 0),
                    START, n_frames=1)  # fmt: skip
    with pytest.raises(CorpusError, match="does not exist in drop-frame"):
        dv.write_dv(tmp_path / "x.dv", [], audio, "01:01:00;00", n_frames=5)
    assert not list(tmp_path.iterdir())  # nothing partial left behind


# ------------------------------------------------------------------------------- audio


def test_audio_sample_counts(take):
    path, _ = take
    counts = dv.read_frame_audio_samples(path)
    np.testing.assert_array_equal(counts[:5], [1600, 1602, 1602, 1602, 1602])
    assert counts.sum() == dv.muxer_audio_samples(N) == 8008 * N // 5


def test_audio_round_trip_exact(take):
    path, audio = take
    expected = np.maximum(audio, -32767)  # -32768 is DV's error code
    got = dv.read_dv_audio(path)
    assert got.shape == (audio_samples_for_frames(N), 2)
    m = dv.muxer_audio_samples(N)
    np.testing.assert_array_equal(got[:m], expected[:m])
    assert (got[m:] == 0).all() and got.shape[0] - m <= 2


@pytest.mark.parametrize(("first", "n"), [(0, 1), (1, 3), (7, 10), (33, 7)])
def test_audio_sub_range(take, first, n):
    path, audio = take
    expected = np.maximum(audio, -32767)
    got = dv.read_dv_audio(path, first, n)
    s0, m = audio_samples_for_frames(first), audio_samples_for_frames(n)
    assert got.shape == (m, 2)
    stored = dv.muxer_audio_samples(N)
    real = min(s0 + m, stored) - s0
    np.testing.assert_array_equal(got[:real], expected[s0 : s0 + real])
    assert (got[real:] == 0).all() and m - real <= 2


def test_iter_audio_matches_read(take):
    path, _ = take
    blocks = list(dv.iter_dv_audio(path, 5000))
    assert all(b.shape == (5000, 2) for b in blocks[:-1])
    np.testing.assert_array_equal(np.concatenate(blocks), dv.read_dv_audio(path))


# -------------------------------------------------------------------------------- cut


def test_cut_is_byte_exact(tmp_path, take):
    src, audio = take
    dst = tmp_path / "clip.dv"
    dv.cut_dv(src, dst, 12, 9)
    raw = src.read_bytes()
    assert dst.read_bytes() == raw[12 * dv.DV_FRAME_BYTES : 21 * dv.DV_FRAME_BYTES]
    src_tc = dv.read_frame_timecodes(src)
    np.testing.assert_array_equal(dv.read_frame_timecodes(dst), src_tc[12:21])
    info = dv.probe_dv(dst)
    assert info.first_timecode == format_timecode(int(src_tc[12])) == "01:00:00;02"
    # The clip keeps its frames' audio: it starts at the muxer's boundary of frame 12,
    # which is within 2 samples of the project rule's start of frame 12.
    s_mux = dv.muxer_audio_samples(12)
    assert abs(s_mux - audio_samples_for_frames(12)) <= 2
    clip = dv.read_dv_audio(dst)
    stored = int(dv.read_frame_audio_samples(dst).sum())
    np.testing.assert_array_equal(
        clip[:stored], np.maximum(audio[s_mux : s_mux + stored], -32767)
    )


def test_discontinuity_reported(tmp_path, take):
    src, _ = take
    path = tmp_path / "jump.dv"
    path.write_bytes(src.read_bytes())
    tc = dv.read_frame_timecodes(path)
    tc[20:] += 300
    dv.set_frame_timecodes(path, tc)
    np.testing.assert_array_equal(dv.read_frame_timecodes(path), tc)
    assert dv.probe_dv(path).discontinuities == (20,)
    info, read = dv.probe_dv_timecodes(path)  # the description and the timecodes written
    assert info == dv.probe_dv(path)
    np.testing.assert_array_equal(read, tc)


# --------------------------------------------------------------------------- refusals


def test_refuses_truncated(tmp_path, take):
    path = tmp_path / "short.dv"
    path.write_bytes(take[0].read_bytes()[:-1000])
    with pytest.raises(CorpusError, match=r"cut mid-frame: 119000 bytes after the last"):
        dv.probe_dv(path)
    path.write_bytes(take[0].read_bytes()[:5000])
    with pytest.raises(CorpusError, match="less than one whole"):
        dv.read_frame_timecodes(path)


def test_refuses_pal(tmp_path):
    path = tmp_path / "pal.dv"
    subprocess.run(
        [dv._ffmpeg(), "-loglevel", "error", "-f", "lavfi", "-i",
         "testsrc=size=720x576:rate=25", "-f", "lavfi", "-i", "sine=r=48000",
         "-frames:v", "3", "-target", "pal-dv", str(path)],
        check=True,
    )  # fmt: skip
    assert path.stat().st_size % 144_000 == 0
    with pytest.raises(CorpusError, match="PAL DV, expected NTSC") as exc:
        dv.probe_dv(path)
    assert exc.value.path == str(path)


def test_refuses_wav_renamed(tmp_path):
    import soundfile as sf

    path = tmp_path / "audio.wav"
    sf.write(path, np.zeros((48000, 2), np.int16), 48000, subtype="PCM_16")
    renamed = path.rename(tmp_path / "take.dv")
    with pytest.raises(CorpusError, match="not a DV file: it is a WAV"):
        dv.probe_dv(renamed)
    junk = tmp_path / "junk.dv"
    junk.write_bytes(bytes(range(256)) * 1000)
    with pytest.raises(CorpusError, match="not a DV file: no DIF header"):
        dv.probe_dv(junk)


def test_refuses_wrong_frame_size(tmp_path, take):
    raw = take[0].read_bytes()[: 3 * dv.DV_FRAME_BYTES]
    path = tmp_path / "shifted.dv"
    # 80 bytes missing from frame 0: frame 1 onwards misaligned by one DIF block
    path.write_bytes(raw[: dv.DV_FRAME_BYTES - 80] + raw[dv.DV_FRAME_BYTES :] + bytes(80))
    with pytest.raises(CorpusError, match="wrong frame size: no DIF header at frame 1"):
        dv.probe_dv(path)


def test_refuses_missing_and_non_drop_timecode(tmp_path, take):
    data = np.fromfile(take[0], np.uint8).reshape(N, dv.DV_FRAME_BYTES)
    offs = subcode_pack_offsets_all_sequences()
    blank = data.copy()
    blank[5, offs[:, None] + np.arange(1, 5)] = 0xFF  # unset timecode in frame 5
    blank.tofile(tmp_path / "blank.dv")
    with pytest.raises(CorpusError, match=r"frames without timecode: 1 of 40 .* frame 5"):
        dv.probe_dv(tmp_path / "blank.dv")
    gone = data.copy()
    gone[7:9, offs] = 0xFF  # no 0x13 pack at all in frames 7-8
    gone.tofile(tmp_path / "gone.dv")
    with pytest.raises(CorpusError, match=r"frames without timecode: 2 of 40 .* frame 7"):
        dv.read_frame_timecodes(tmp_path / "gone.dv")
    ndf = data.copy()
    ndf[3, offs + 1] &= 0xBF  # clear the drop-frame flag
    ndf.tofile(tmp_path / "ndf.dv")
    with pytest.raises(CorpusError, match="non-drop-frame timecode at frame 3"):
        dv.probe_dv(tmp_path / "ndf.dv")


@pytest.mark.parametrize(
    "refused", [(), ("copy_file_range",), ("copy_file_range", "sendfile")]
)
def test_cut_same_bytes_by_every_copy_method(tmp_path, take, monkeypatch, refused):
    """Kernel copy, sendfile and the buffered loop give the source's bytes.

    A refused method raises as the kernel does when it lacks the call (ENOSYS) or the
    file systems differ (EXDEV); the cut then goes on with the next method.
    """
    src, _ = take
    calls = []

    def refuse(err):
        def method(*args):
            calls.append(err)
            raise OSError(err, os.strerror(err))

        return method

    if "copy_file_range" in refused:
        monkeypatch.setattr(dv, "_copy_file_range", refuse(errno.ENOSYS))
    if "sendfile" in refused:
        monkeypatch.setattr(dv, "_sendfile", refuse(errno.EXDEV))
    monkeypatch.setattr(dv, "_COPY_CHUNK", 3 * dv.DV_FRAME_BYTES + 7)  # several chunks
    dst = tmp_path / "clip.dv"
    dv.cut_dv(src, dst, 5, 31)
    raw = src.read_bytes()
    assert dst.read_bytes() == raw[5 * dv.DV_FRAME_BYTES : 36 * dv.DV_FRAME_BYTES]
    assert len(calls) == len(refused)


def test_copy_byte_range_stops_at_end_of_source(tmp_path):
    src, dst = tmp_path / "src.bin", tmp_path / "dst.bin"
    src.write_bytes(bytes(range(256)) * 10)
    with open(src, "rb") as fin, open(dst, "wb") as fout:
        fout.write(b"head")
        fout.flush()  # the copy writes at the descriptor's offset, past Python's buffer
        assert dv.copy_byte_range(fin.fileno(), fout.fileno(), 2500, 500) == 60
    assert dst.read_bytes() == b"head" + src.read_bytes()[2500:]


def test_refuses_range_outside_file(tmp_path, take):
    src, _ = take
    for first, n in [(35, 6), (-1, 3), (0, 0), (40, 1)]:
        with pytest.raises(CorpusError, match="outside the file's 40 frames"):
            dv.cut_dv(src, tmp_path / "clip.dv", first, n)
        with pytest.raises(CorpusError, match="outside the file's 40 frames"):
            dv.read_dv_audio(src, first, n)
    assert not (tmp_path / "clip.dv").exists()


def test_avi_refused_and_extracted(tmp_path, take):
    src, _ = take
    avi = tmp_path / "take.avi"
    subprocess.run(
        [dv._ffmpeg(), "-loglevel", "error", "-i", str(src), "-c", "copy", str(avi)],
        check=True,
    )
    with pytest.raises(CorpusError, match="DV in an AVI container"):
        dv.probe_dv(avi)
    out = tmp_path / "extracted.dv"
    dv.extract_dv_from_avi(avi, out)
    assert out.read_bytes() == src.read_bytes()


# ------------------------------------------------------------------- longer, edge cases


def test_take_longer_than_40_s(tmp_path):
    """ffmpeg's DV muxer aborted at frame 1,199 with 4096-sample audio packets."""
    n = 1300
    path = tmp_path / "long.dv"
    rng = np.random.default_rng(7)
    audio = rng.integers(-32767, 32767, (audio_samples_for_frames(n), 2), endpoint=True)
    audio = audio.astype(np.int16)
    picture = render_test_pattern(0)
    dv.write_dv(path, (picture for _ in range(n)), audio, "00:09:59;00", n_frames=n)
    info = dv.probe_dv(path)
    assert info.n_frames == n and info.discontinuities == ()
    assert info.last_timecode == format_timecode(parse_timecode("00:09:59;00") + n - 1)
    tail = dv.read_dv_audio(path, n - 40, 40)
    s0 = audio_samples_for_frames(n - 40)
    stored = dv.muxer_audio_samples(n) - s0
    np.testing.assert_array_equal(tail[:stored], audio[s0 : s0 + stored])
    total = sum(b.shape[0] for b in dv.iter_dv_audio(path, 48000))
    assert total == audio_samples_for_frames(n)


def test_cut_starting_mid_cycle_has_more_samples_than_the_rule(tmp_path, take):
    """Frames 1-4 carry 4 x 1602 = 6408 samples; the rule gives 4 frames 6406."""
    src, audio = take
    dst = tmp_path / "clip.dv"
    dv.cut_dv(src, dst, 1, 4)
    assert dv.read_frame_audio_samples(dst).tolist() == [1602] * 4
    got = dv.read_dv_audio(dst)
    assert got.shape == (audio_samples_for_frames(4), 2) == (6406, 2)
    np.testing.assert_array_equal(got, np.maximum(audio[1600 : 1600 + 6406], -32767))
    blocks = list(dv.iter_dv_audio(dst, 1000))
    np.testing.assert_array_equal(np.concatenate(blocks), got)


def test_iter_audio_can_stop_early(take):
    path, _ = take
    it = dv.iter_dv_audio(path, 1000)
    first = next(it)
    it.close()  # kills ffmpeg; must not hang
    np.testing.assert_array_equal(first, dv.read_dv_audio(path)[:1000])


def test_refuses_audio_other_than_48k(tmp_path, take):
    """ffmpeg writes only 48 kHz NTSC DV: mark the audio as 32 kHz in the AAUX packs."""
    data = np.fromfile(take[0], np.uint8).reshape(N, dv.DV_FRAME_BYTES)
    seq = np.arange(10)[:, None] * 12_000
    offs = (seq + (6 + 16 * np.arange(9))[None, :] * 80 + 3).ravel()
    is_as = data[:, offs] == 0x50
    assert is_as.sum(axis=1).min() >= 1
    rows, cols = np.nonzero(is_as)
    at = offs[cols] + 4
    data[rows, at] = (data[rows, at] & 0xC7) | (2 << 3)  # SMP = 2: 32 kHz
    path = tmp_path / "32k.dv"
    data.tofile(path)
    assert dv.probe_dv(path).audio_rate_hz == 32000
    with pytest.raises(CorpusError, match="DV audio is 32000 Hz"):
        dv.read_dv_audio(path)


def _ffmpeg_audio(path: Path, first: int, stop: int) -> np.ndarray:
    """The reference: ffmpeg's DV demuxer on frames [first, stop)."""
    cmd = dv._decode_cmd(str(path), first * dv.DV_FRAME_BYTES, stop * dv.DV_FRAME_BYTES)
    out = subprocess.run(cmd, capture_output=True, check=True).stdout
    return np.frombuffer(out, "<i2").reshape(-1, 2)


def test_audio_decoder_equals_ffmpeg(tmp_path, take):
    """The numpy unshuffle gives ffmpeg's samples, also for DV's error code 0x8000
    (decoded as 0) planted in a few audio blocks."""
    src, _ = take
    for first, stop in ((0, N), (7, 19), (N - 1, N)):
        np.testing.assert_array_equal(
            dv._decode_range(str(src), first, stop), _ffmpeg_audio(src, first, stop)
        )
    data = np.fromfile(src, np.uint8).reshape(N, dv.DV_FRAME_BYTES)
    for k, (seq, blk, byte) in enumerate([(0, 0, 8), (3, 4, 40), (9, 8, 60), (5, 2, 10)]):
        at = seq * 12_000 + (6 + 16 * blk) * 80 + byte
        data[2 * k + 1, at : at + 2] = (0x80, 0x00)
    path = tmp_path / "errors.dv"
    data.tofile(path)
    ours = dv._decode_range(str(path), 0, N)
    np.testing.assert_array_equal(ours, _ffmpeg_audio(path, 0, N))
    assert (ours != dv._decode_range(str(src), 0, N)).any(axis=1).sum() == 4


def test_refuses_audio_format_change_mid_file(tmp_path, take):
    """A frame whose AAUX source pack says 12-bit (quantisation 1) is refused by name."""
    data = np.fromfile(take[0], np.uint8).reshape(N, dv.DV_FRAME_BYTES)
    at = (6 + 16 * 3) * 80 + 3 + 4  # byte 4 of the usual AAUX source pack
    assert data[:, at - 4].tolist() == [0x50] * N
    data[11, at] = (data[11, at] & 0xF8) | 1
    path = tmp_path / "mixed.dv"
    data.tofile(path)
    with pytest.raises(CorpusError, match="frame 11 changes the audio format"):
        dv.read_dv_audio(path)


def _long_copy(tmp_path: Path, take, name: str) -> tuple[Path, np.ndarray]:
    """The take's frames three times over (120 frames: two decode chunks of 64 and more)."""
    data = np.tile(np.fromfile(take[0], np.uint8).reshape(N, dv.DV_FRAME_BYTES), (3, 1))
    return tmp_path / name, data


def test_iter_audio_over_chunks_matches_read(tmp_path, take):
    path, data = _long_copy(tmp_path, take, "long.dv")
    data.tofile(path)
    blocks = list(dv.iter_dv_audio(path, 7000))
    np.testing.assert_array_equal(np.concatenate(blocks), dv.read_dv_audio(path))


@pytest.mark.parametrize(
    "fault, message",
    [
        ("head", "wrong frame size: no DIF header at frame 100"),
        ("format", "frame 100 changes the audio format"),
        ("no_pack", "frame 70 has no audio source pack"),
    ],
)
def test_iter_audio_refuses_a_bad_frame_past_the_first_chunk(
    tmp_path, take, fault, message
):
    """The stream checks each chunk's frames as it reads them, naming the frame."""
    path, data = _long_copy(tmp_path, take, f"{fault}.dv")
    if fault == "head":
        data[100, 0] = 0x9F  # section type 4 (video) where the header block belongs
    elif fault == "format":
        at = (6 + 16 * 3) * 80 + 3 + 4  # byte 4 of the usual AAUX source pack
        data[100, at] = (data[100, at] & 0xF8) | 1
    else:
        seq = np.arange(10)[:, None] * 12_000
        offs = (seq + (6 + 16 * np.arange(9))[None, :] * 80 + 3).ravel()
        data[70, offs] = 0x51  # every audio block's pack: not a source pack
    data.tofile(path)
    with pytest.raises(CorpusError, match=message):
        list(dv.iter_dv_audio(path, 5000))
    with pytest.raises(CorpusError, match=message):  # the range reader: the same words
        dv.read_dv_audio(path)
