"""MP4 proxies against the clip they were made from.

The clip is made here: a DV file of a test picture that moves every frame (so frame 0 is
told apart from frame 1) and a WAV of noise bursts whose samples the test knows. What the
proxy holds is read back by ffmpeg's own decoders (H.264, AAC, applying the edit lists as
players do), independently of the code under test, and compared with that truth.
"""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
import soundfile

from conftest import render_test_pattern
from corpus_tools.errors import CorpusError
from corpus_tools.io import dv
from corpus_tools.proxy.encode import ProxySettings, encode_proxy, ffmpeg_exe
from corpus_tools.proxy.mp4 import read_tracks
from corpus_tools.timecode import audio_samples_for_frames

N = 47  # not a multiple of the keyframe interval, nor of AAC's 1024-sample frames
SAMPLES = audio_samples_for_frames(N)


def _speechlike(n: int, seed: int) -> np.ndarray:
    """(n, 2) int16: noise bursts of random length and level (channels differ)."""
    rng = np.random.default_rng(seed)
    env = np.repeat(rng.uniform(0.02, 0.5, n // 480 + 1), 480)[:n]
    noise = rng.standard_normal((n, 2))
    kernel = np.hanning(25) / np.hanning(25).sum()  # low-pass, under ~4 kHz like speech
    noise = np.stack([np.convolve(noise[:, c], kernel, "same") for c in range(2)], 1)
    return np.clip(noise * env[:, None] * 12000, -32767, 32767).astype(np.int16)


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    d = tmp_path_factory.mktemp("proxy")
    frames = (render_test_pattern(k) for k in range(N))
    silence = np.zeros((SAMPLES, 2), np.int16)
    dv.write_dv(d / "c.dv", frames, silence, "00:10:00;00", n_frames=N)
    wav = _speechlike(SAMPLES, 7)
    soundfile.write(d / "c.wav", wav, 48000, subtype="PCM_16")
    check = encode_proxy(d / "c.dv", d / "c.wav", d / "c.mp4", n_frames=N)
    return d, wav, check


def _ffmpeg(*args: str) -> bytes:
    cmd = [ffmpeg_exe(), "-nostdin", "-loglevel", "error", *args]
    return subprocess.run(cmd, capture_output=True, check=True).stdout


def _luma(path, n: int | None = None) -> np.ndarray:
    """(frames, 480, 720) uint8 luma as ffmpeg decodes the file."""
    extra = [] if n is None else ["-frames:v", str(n)]
    raw = _ffmpeg("-i", str(path), "-map", "0:v", *extra, "-f", "rawvideo",
                  "-pix_fmt", "gray", "-")  # fmt: skip
    return np.frombuffer(raw, np.uint8).reshape(-1, 480, 720)


def _decoded_audio(path) -> np.ndarray:
    raw = _ffmpeg("-i", str(path), "-map", "0:a", "-f", "f32le", "-")
    return np.frombuffer(raw, "<f4").reshape(-1, 2).astype(np.float64)


def _lag(ref: np.ndarray, other: np.ndarray) -> float:
    """Delay of ``other`` behind ``ref`` in samples (cross-correlation, parabolic peak)."""
    size = 1 << int(np.ceil(np.log2(len(ref) + len(other))))
    c = np.fft.irfft(np.fft.rfft(other, size) * np.conj(np.fft.rfft(ref, size)), size)
    k = int(np.argmax(c))
    y0, y1, y2 = c[k - 1], c[k], c[(k + 1) % size]
    frac = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
    return (k if k < size // 2 else k - size) + frac


def test_the_tables_say_n_frames_at_29_97_and_the_wav_length(clip):
    d, _, check = clip
    movie = read_tracks(d / "c.mp4")
    video, audio = movie.track("vide"), movie.track("soun")
    assert (video.sample_count, video.timescale, video.sample_deltas) == (
        N, 30000, ((N, 1001),)
    )  # fmt: skip
    assert check.n_audio_samples == SAMPLES
    # the audio edit starts after AAC's 1024 priming samples and lasts the WAV exactly
    assert audio.edits[0].media_time == check.audio_priming_samples == 1024
    assert audio.edits[0].duration * 48000 == SAMPLES * movie.timescale


def test_decoded_frames_are_the_dv_frames_in_order(clip):
    d, _, _ = clip
    mp4 = _luma(d / "c.mp4")
    src = _luma(d / "c.dv")
    assert len(mp4) == len(src) == N
    err = [np.abs(mp4[0].astype(float) - src[k]).mean() for k in range(3)]
    # codec error against the same DV frame: under 2 grey levels on average
    assert err[0] < 2.0, err
    # the moving bar makes a neighbour frame far worse: frame 0 is the clip's first
    assert err[1] > 5 * err[0] and err[2] > 5 * err[0], err
    last = [np.abs(mp4[-1].astype(float) - src[k]).mean() for k in (N - 2, N - 1)]
    assert last[1] < 2.0 and last[0] > 5 * last[1], last


def test_decoded_audio_lines_up_with_the_wav_within_a_sample(clip):
    d, wav, _ = clip
    ref = wav.astype(np.float64) / 32768
    got = _decoded_audio(d / "c.mp4")
    assert len(got) == SAMPLES  # the edit list trims the priming and the padding
    for ch in range(2):
        lag = _lag(ref[:, ch], got[:, ch])
        assert abs(lag) < 0.5, lag
    # the same measure sees a one-sample shift (it could not miss a wrong delay)
    assert abs(_lag(ref[:, 0], np.roll(got[:, 0], 1)) - 1) < 0.2
    # and the decoded sound is the WAV's, not just aligned noise: SNR over 20 dB
    snr = 10 * np.log10((ref**2).sum() / ((ref - got) ** 2).sum())
    assert snr > 20, snr


def test_encoding_twice_gives_the_same_bytes(clip, tmp_path):
    d, _, _ = clip
    again = tmp_path / "again.mp4"
    encode_proxy(d / "c.dv", d / "c.wav", again, n_frames=N)
    assert again.read_bytes() == (d / "c.mp4").read_bytes()
    data = again.read_bytes()
    assert b"Lavf" not in data  # no muxer version string (bitexact)


def test_a_wrong_frame_count_is_refused_and_leaves_no_file(clip, tmp_path):
    d, _, _ = clip
    out = tmp_path / "x.mp4"
    with pytest.raises(CorpusError, match=f"expected {N + 1} x 1001"):
        encode_proxy(d / "c.dv", d / "c.wav", out, n_frames=N + 1)
    assert list(tmp_path.iterdir()) == []


def test_a_mono_or_44k_wav_is_refused_by_name(clip, tmp_path):
    d, wav, _ = clip
    bad = tmp_path / "mono.wav"
    soundfile.write(bad, wav[:, 0], 44100, subtype="PCM_16")
    with pytest.raises(CorpusError, match=r"mono\.wav: WAV is 44100 Hz, 1 channels"):
        encode_proxy(d / "c.dv", bad, tmp_path / "x.mp4", n_frames=N)
    with pytest.raises(CorpusError, match="x264 preset 'warp' is not one of ultrafast, "):
        ProxySettings(preset="warp")


def test_the_command_encodes_a_take_from_its_segment_records(clip, tmp_path):
    from corpus_tools.cli import main

    d, _, _ = clip
    data = tmp_path / "data"
    for sub, ext in (("video", "dv"), ("audio", "wav")):
        (data / sub).mkdir(parents=True)
        (data / sub / f"a01.{ext}").symlink_to(d / f"c.{ext}")
    seg = tmp_path / "t.segment.json"
    uid = "S-full-a01"
    seg.write_text(
        json.dumps([{"utterance_id": uid, "item_id": "a01", "n_video_frames": N}])
    )
    rec = tmp_path / "t.proxy.json"
    argv = ["proxy", "--segment-records", str(seg), "--data-dir", str(data)]
    assert main([*argv, "--records", str(rec)]) == 0
    assert (data / "video_mp4" / "a01.mp4").read_bytes() == (d / "c.mp4").read_bytes()
    assert json.loads(rec.read_text()) == [{"utterance_id": uid}]
