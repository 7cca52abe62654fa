"""The loader on the sample release: every array equals what the files hold.

The expected values are read independently of the loader: the Parquet files through
pandas (rows pivoted by marker name or vertex, not by the loader's dictionary codes),
the WAV files through the standard library's ``wave`` module, the index counts from
``utterances.parquet``, the frame counts by decoding with ffmpeg.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import wave
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from conftest import REPO
from corpus_tools.dataset import open_release
from corpus_tools.errors import CorpusError

pytestmark = pytest.mark.slow

MOCAP_PERIOD_S = 1001 / 120000


@pytest.fixture(scope="module")
def index(sample_release) -> pd.DataFrame:
    return pd.read_parquet(sample_release / "data" / "utterances.parquet")


def _wav_int16(path: Path) -> np.ndarray:
    with wave.open(str(path), "rb") as w:
        assert w.getsampwidth() == 2
        raw = w.readframes(w.getnframes())
        return np.frombuffer(raw, "<i2").reshape(-1, w.getnchannels())


def test_every_utterance_is_listed_and_filters_match_the_index(sample_release, index):
    release = open_release(sample_release)
    assert [u.utterance_id for u in release] == index["utterance_id"].tolist()
    for pattern in index["pattern"].unique():
        sel = index[(index["pattern"] == pattern) & index["item_id"].str.startswith("w")]
        got = release.utterances(pattern=pattern, item="w*")
        assert [u.utterance_id for u in got] == sel["utterance_id"].tolist()
    words = index[index["category"] == "word"]["utterance_id"].tolist()
    assert [u.utterance_id for u in release.utterances(category="word")] == words


def test_audio_equals_the_wav_samples(sample_release, index):
    release = open_release(sample_release)
    for row in index.itertuples():
        audio = release[row.utterance_id].audio()
        want = _wav_int16(sample_release / "data" / row.audio_path)
        assert audio.samples.dtype == np.int16 and audio.rate_hz == 48000
        np.testing.assert_array_equal(audio.samples, want)
        assert audio.samples.shape[0] == row.n_audio_samples
        np.testing.assert_allclose(audio.time_s[-1], (row.n_audio_samples - 1) / 48000)
        scaled = release[row.utterance_id].audio(dtype="float32").samples
        np.testing.assert_array_equal(scaled * 32768, want.astype(np.float32))


def test_markers_headpose_and_face_equal_the_parquet(sample_release, index):
    release = open_release(sample_release)
    checked = 0
    for row in index.itertuples():
        utt = release[row.utterance_id]
        if pd.isna(row.markers_path):  # forehead: head pose only
            with pytest.raises(CorpusError, match="no markers file"):
                utt.markers()
        else:
            m = utt.markers()
            df = pd.read_parquet(sample_release / "data" / row.markers_path)
            df["marker"] = df["marker"].astype(str)
            names = list(dict.fromkeys(df["marker"]))  # first frame's order
            assert list(m.names) == names
            regions = df.drop_duplicates("marker").set_index("marker")["region"]
            assert list(m.regions) == [str(regions[n]) for n in names]
            assert m.points_mm.shape == (row.n_mocap_frames, len(names), 3)
            for k, col in enumerate(("x", "y", "z", "valid", "filled")):
                want = df.pivot(index="frame", columns="marker", values=col)[names]
                got = m.points_mm[:, :, k] if k < 3 else getattr(m, col)
                np.testing.assert_array_equal(got, want.to_numpy().astype(got.dtype))
            assert m.points_mm.dtype == np.float32
            np.testing.assert_array_equal(m.frame, np.arange(row.n_mocap_frames))
            np.testing.assert_allclose(
                m.time_s, m.frame * MOCAP_PERIOD_S, rtol=0, atol=1e-9
            )

            f = utt.face()
            fd = pd.read_parquet(sample_release / "data" / row.face_path)
            n_v = fd["vertex"].nunique()
            assert f.displacement_mm.shape == (row.n_mocap_frames, n_v, 3)
            for col, k in (("dx", 0), ("dy", 1), ("dz", 2)):
                want = fd.pivot(index="frame", columns="vertex", values=col).to_numpy()
                np.testing.assert_array_equal(f.displacement_mm[:, :, k], want)
            assert f.glb_path == sample_release / "data" / row.face_glb_path
            checked += 1

        h = utt.headpose()
        hd = pd.read_parquet(sample_release / "data" / row.headpose_path)
        np.testing.assert_array_equal(h.frame, hd["frame"].to_numpy())
        np.testing.assert_array_equal(h.time_s, hd["time_s"].to_numpy())
        for prefix, pose in (("", h.head), ("neck_", h.neck)):
            q = hd[[prefix + c for c in ("qw", "qx", "qy", "qz")]].to_numpy()
            np.testing.assert_array_equal(pose.quaternion, q)
            t = hd[[prefix + c for c in ("tx", "ty", "tz")]].to_numpy()
            np.testing.assert_array_equal(pose.translation_mm, t)
            np.testing.assert_array_equal(pose.valid, hd[prefix + "valid"].to_numpy())
            np.testing.assert_array_equal(pose.n_refs, hd[prefix + "n_refs"].to_numpy())
        ok = h.head.valid
        want = Rotation.from_quat(h.head.quaternion[ok], scalar_first=True).as_matrix()
        np.testing.assert_allclose(h.head.rotation_matrices()[ok], want, atol=1e-7)
    assert checked >= 12  # full and half patterns


def test_video_frames_from_dv_and_from_an_mp4_proxy(sample_release, index, tmp_path):
    release = open_release(sample_release)
    for row in index.drop_duplicates("pattern").itertuples():
        utt = release[row.utterance_id]
        # the release carries MP4 proxies (corpus-tools proxy): frames come from them
        assert utt.mp4_path is not None and utt.video().source == utt.mp4_path
        from_mp4 = list(utt.video_frames())
        from_dv = list(utt.video_frames(source="dv"))
        assert len(from_mp4) == len(from_dv) == row.n_video_frames
        assert from_dv[0].shape == (480, 720, 3) and from_dv[0].dtype == np.uint8
        assert from_dv[0].std() > 10  # a picture, not a blank frame
        # lossy H.264 of the same pictures: close to the DV frames, frame for frame
        pairs = zip(from_mp4, from_dv, strict=True)
        err = [np.abs(a.astype(int) - b.astype(int)).mean() for a, b in pairs]
        assert max(err) < 8, err
    # a release without proxies: a copy of one utterance's files, no video_mp4/
    row = index.iloc[0]
    copy = tmp_path / "rel"
    (copy / "data").mkdir(parents=True)
    shutil.copy2(sample_release / "data" / "utterances.parquet", copy / "data")
    for col in ("video_path", "audio_path", "headpose_path"):
        dst = copy / "data" / row[col]
        dst.parent.mkdir(parents=True, exist_ok=True)
        os.link(sample_release / "data" / row[col], dst)
    utt = open_release(copy)[row.utterance_id]
    assert utt.mp4_path is None and utt.video().source.suffix == ".dv"
    assert len(list(utt.video_frames())) == row.n_video_frames


def test_verify_on_open_refuses_a_changed_copy(sample_release, tmp_path):
    open_release(sample_release, verify=True)
    copy = tmp_path / "copy"
    shutil.copytree(sample_release, copy, copy_function=os.link)
    target = next((copy / "data").rglob("*.wav"))
    data = bytearray(target.read_bytes())
    data[-1] ^= 0xFF
    target.unlink()  # a new file, not the shared inode
    target.write_bytes(bytes(data))
    open_release(copy)  # without verification, opening reads the index only
    with pytest.raises(CorpusError, match="does not match its manifest"):
        open_release(copy, verify=True)


def test_the_five_line_example_in_the_data_card_runs(sample_build):
    text = (REPO / "docs" / "DATA.md").read_text()
    block = re.search(r"<!-- loader-example.*?-->\n```python\n(.*?)```", text, re.S)
    assert block, "docs/DATA.md lost its loader example"
    code = block.group(1)
    assert len(code.strip().splitlines()) == 5
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=sample_build, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    assert re.match(
        r"SAMPLE-full-\w+ \(.+\) \(\d+, 137, 3\) \(\d+, 2\)$", out.stdout.strip()
    )
