"""Every MP4 proxy of the sample release against its utterance's index row and clips.

Decoded by ffmpeg (the frames, and the audio with the edit lists applied as players do):
the frame count must be the index's ``n_video_frames``, the sample count its
``n_audio_samples``, and the decoded sound must line up with the release's WAV.
"""

from __future__ import annotations

import subprocess

import numpy as np
import pyarrow.parquet as pq
import pytest
import soundfile

from corpus_tools.proxy.encode import ffmpeg_exe

pytestmark = pytest.mark.slow


def _decode(path, *args: str) -> bytes:
    cmd = [ffmpeg_exe(), "-nostdin", "-loglevel", "error", "-i", str(path), *args, "-"]
    return subprocess.run(cmd, capture_output=True, check=True).stdout


def test_every_proxy_has_the_clips_frames_and_samples(sample_release):
    data = sample_release / "data"
    rows = pq.read_table(data / "utterances.parquet").to_pylist()
    assert rows and all(r["video_mp4_path"] for r in rows)
    for row in rows:
        mp4 = data / row["video_mp4_path"]
        luma = _decode(mp4, "-map", "0:v", "-f", "rawvideo", "-pix_fmt", "gray")
        assert len(luma) == row["n_video_frames"] * 480 * 720, row["utterance_id"]
        sound = np.frombuffer(_decode(mp4, "-map", "0:a", "-f", "f32le"), "<f4")
        got = sound.reshape(-1, 2)[:, 0].astype(np.float64)
        assert len(got) == row["n_audio_samples"], row["utterance_id"]
        wav, rate = soundfile.read(data / row["audio_path"], dtype="float64")
        assert rate == 48000
        ref = wav[:, 0]
        # lag of the decoded sound behind the WAV: the cross-correlation peaks at 0
        size = 1 << int(np.ceil(np.log2(2 * len(ref))))
        c = np.fft.irfft(np.fft.rfft(got, size) * np.conj(np.fft.rfft(ref, size)), size)
        lag = int(np.argmax(c))
        assert (lag if lag < size // 2 else lag - size) == 0, row["utterance_id"]
