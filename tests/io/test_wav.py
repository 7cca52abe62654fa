"""Tests of corpus_tools.io.wav: probing refuses the wrong files, ranges read exactly."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf

from corpus_tools.errors import CorpusError
from corpus_tools.io.wav import WavInfo, iter_blocks, probe_wav, read_range


def _write(path, n=4800, rate=48000, channels=2, subtype="PCM_16", fmt="WAV"):
    data = (np.arange(n * channels).reshape(n, channels) % 2000 - 1000).astype(np.int16)
    sf.write(path, data, rate, subtype=subtype, format=fmt)
    return data


def test_probe_accepts_a_dat_capture(tmp_path):
    path = tmp_path / "tape.wav"
    _write(path, n=96000)
    assert probe_wav(path) == WavInfo(
        rate_hz=48000, channels=2, subtype="PCM_16", n_samples=96000, duration_s=2.0
    )


@pytest.mark.parametrize(
    ("kwargs", "expect"),
    [
        ({"rate": 44100}, "44100 Hz, expected 48000"),
        ({"subtype": "PCM_24"}, "PCM_24), expected PCM_16"),
        ({"channels": 1}, "1 channel(s), expected 2"),
    ],
)
def test_probe_refuses_wrong_format(tmp_path, kwargs, expect):
    path = tmp_path / "bad.wav"
    _write(path, **kwargs)
    with pytest.raises(CorpusError, match=r"bad\.wav") as err:
        probe_wav(path)
    assert expect in str(err.value)


def test_probe_expectations_are_parameters(tmp_path):
    path = tmp_path / "mono.wav"
    _write(path, channels=1, rate=44100)
    info = probe_wav(path, rate_hz=44100, channels=1)
    assert (info.rate_hz, info.channels) == (44100, 1)
    assert probe_wav(path, rate_hz=None, channels=None).n_samples == 4800


def test_probe_refuses_a_file_that_is_not_a_wav(tmp_path):
    flac = tmp_path / "tape.wav"
    _write(flac, fmt="FLAC")  # a FLAC stream with a .wav name
    with pytest.raises(CorpusError, match=r"tape\.wav: not a WAV file"):
        probe_wav(flac)
    text = tmp_path / "notes.wav"
    text.write_text("this is not audio\n")
    with pytest.raises(CorpusError, match=r"notes\.wav: not a readable WAV"):
        probe_wav(text)
    with pytest.raises(CorpusError, match=r"missing\.wav"):
        probe_wav(tmp_path / "missing.wav")


def test_blocks_and_ranges_read_the_exact_samples(tmp_path):
    path = tmp_path / "tape.wav"
    data = _write(path, n=10007)
    blocks = list(iter_blocks(path, 1000, start=3, stop=9999, dtype="int16"))
    assert [b.shape[0] for b in blocks[:-1]] == [1000] * 9
    assert blocks[-1].shape == (996, 2)
    np.testing.assert_array_equal(np.concatenate(blocks), data[3:9999])
    np.testing.assert_array_equal(read_range(path, 500, 700, dtype="int16"), data[500:700])
    f = read_range(path, 0, 10)
    np.testing.assert_allclose(f, data[:10] / 32768.0)
    with pytest.raises(CorpusError, match=r"\[10000, 10010\) is outside the file's 10007"):
        read_range(path, 10000, 10010)
    with pytest.raises(CorpusError, match="outside"):
        list(iter_blocks(path, 100, start=-1))


def test_truncated_file_is_refused(tmp_path):
    path = tmp_path / "cut.wav"
    _write(path, n=48000)
    raw = path.read_bytes()
    path.write_bytes(raw[: 44 + 4 * 24000])  # header still announces 48000 frames
    with pytest.raises(
        CorpusError, match=r"cut\.wav: truncated: the header announces 48000"
    ):
        probe_wav(path)


def _riff_with_list_chunk(path, data: np.ndarray) -> None:
    """A plain PCM16 RIFF file with a LIST chunk (odd size, padded) before its data."""
    ch = data.shape[1]
    fmt = (1).to_bytes(2, "little") + ch.to_bytes(2, "little")
    fmt += (48000).to_bytes(4, "little") + (48000 * 2 * ch).to_bytes(4, "little")
    fmt += (2 * ch).to_bytes(2, "little") + (16).to_bytes(2, "little")
    info = b"INFOISFT\x05\x00\x00\x00test\x00"  # odd LIST size: one pad byte follows
    body = b"WAVE" + b"fmt " + len(fmt).to_bytes(4, "little") + fmt
    body += b"LIST" + len(info).to_bytes(4, "little") + info + b"\x00"
    pcm = data.astype("<i2").tobytes()
    body += b"data" + len(pcm).to_bytes(4, "little") + pcm
    path.write_bytes(b"RIFF" + len(body).to_bytes(4, "little") + body)


@pytest.mark.parametrize("kind", ["WAV", "WAVEX", "RF64", "LIST", "PCM_24"])
def test_raw_int16_reads_equal_libsndfile(tmp_path, kind):
    """int16 reads of plain PCM16 RIFF files go by pread, others through libsndfile:
    the same samples either way, blocks and ranges, for every header layout here."""
    from corpus_tools.io.wav import _pcm16_layout

    path = tmp_path / f"{kind}.wav"
    if kind == "LIST":
        data = (np.arange(3 * 7001).reshape(7001, 3) % 4000 - 2000).astype(np.int16)
        _riff_with_list_chunk(path, data)
    elif kind == "PCM_24":
        data = _write(path, n=7001, subtype="PCM_24")
    else:
        data = _write(path, n=7001, fmt=kind)
    raw = _pcm16_layout(path)
    assert (raw is not None) == (kind in ("WAV", "WAVEX", "LIST"))
    with sf.SoundFile(path) as f:
        ref = f.read(dtype="int16", always_2d=True)
    if kind != "PCM_24":
        np.testing.assert_array_equal(ref, data)
    got = np.concatenate(list(iter_blocks(path, 1000, start=5, dtype="int16")))
    np.testing.assert_array_equal(got, ref[5:])
    np.testing.assert_array_equal(read_range(path, 123, 4567, dtype="int16"), ref[123:4567])
    with pytest.raises(CorpusError, match="outside"):
        read_range(path, 7000, 7002, dtype="int16")
