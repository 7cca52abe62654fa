"""The synthetic sample session: raw contract, determinism, and truth consistency.

The session read is the suite's shared sample session (``sample_session`` in
tests/conftest.py: seed 2004, all three patterns, ``--items sample``, the default speaker);
the determinism checks regenerate one pattern only (a pattern's files do not depend on which
other patterns are generated with it), the other seed with another speaker.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import subprocess
import wave
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from corpus_tools.cli import main as cli_main
from corpus_tools.errors import CorpusError
from corpus_tools.io.c3d import read_c3d
from corpus_tools.io.dv import probe_dv, read_dv_audio, read_frame_timecodes
from corpus_tools.sample.acoustics import dat_offset_s
from corpus_tools.sample.plan import open_source, plan_pattern
from corpus_tools.sample.session import (
    DEFAULT_INVENTORY,
    DEFAULT_LAYOUT,
    NOISE_MM,
    generate_session,
)
from corpus_tools.sample.truth import rotation_from_quaternions
from corpus_tools.session.inventory import CATEGORIES, read_inventory
from corpus_tools.session.layout import read_layout
from corpus_tools.timecode import (
    audio_samples_for_frames,
    frame_to_seconds,
    parse_timecode,
)

PATTERN_SIZES = {"full": 137, "half": 78, "forehead": 4}
SPEAKER = "SAMPLE"  # generate_session's default, the shared session's speaker
OTHER_SPEAKER = "F99"


@pytest.fixture(scope="module")
def session(sample_session: Path) -> Path:
    """The shared sample session's directory (read only)."""
    return sample_session


@pytest.fixture(scope="module")
def info(session):
    return json.loads((session / "truth" / "session.json").read_text())


@pytest.fixture(scope="module")
def layout():
    return read_layout(DEFAULT_LAYOUT)


def _tsv(path: Path) -> pd.DataFrame:
    return pd.read_csv(path, sep="\t", dtype=str, keep_default_na=False)


def _takes(info: dict, pattern: str) -> list[dict]:
    return [t for t in info["takes"] if t["pattern"] == pattern]


def _digest(root: Path, parts: list[str]) -> dict[str, str]:
    files = sorted(p for part in parts for p in (root / part).rglob("*") if p.is_file())
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in files
    }


def _truth_lab(
    root: Path, pattern: str, take: str, layout
) -> tuple[np.ndarray, np.ndarray]:
    """Noiseless lab positions from the truth tables, and the occlusion mask."""
    pose = pd.read_parquet(root / "truth" / pattern / f"{take}_pose.parquet")
    mk = pd.read_parquet(root / "truth" / pattern / f"{take}_markers.parquet")
    names = layout.for_pattern(pattern).names
    n, m = len(pose), len(names)
    assert mk["marker"].tolist()[:m] == list(names)
    assert np.array_equal(mk["mocap_frame"].to_numpy(), np.repeat(np.arange(n), m))
    local = mk[["x", "y", "z"]].to_numpy().reshape(n, m, 3)
    occluded = mk["occluded"].to_numpy().reshape(n, m)
    roles = {mm.name: mm.role for mm in layout.markers}
    neck = np.array([roles[nm] in ("neck", "neck_ref") for nm in names])
    rh = rotation_from_quaternions(pose[["qw", "qx", "qy", "qz"]].to_numpy())
    rn = rotation_from_quaternions(pose[["nqw", "nqx", "nqy", "nqz"]].to_numpy())
    th = pose[["tx", "ty", "tz"]].to_numpy()
    tn = pose[["ntx", "nty", "ntz"]].to_numpy()
    head = np.einsum("nij,nmj->nmi", rh, local) + th[:, None]
    torso = np.einsum("nij,nmj->nmi", rn, local) + tn[:, None]
    return np.where(neck[None, :, None], torso, head), occluded


# ------------------------------------------------------------------- raw contract


def test_raw_layout_and_counts(session, info, layout):
    root = session
    inventory = read_inventory(DEFAULT_INVENTORY)
    all_takes = []
    for pattern, size in PATTERN_SIZES.items():
        takes = _tsv(root / pattern / "takes.tsv")
        assert list(takes.columns) == ["take", "dv", "c3d", "dat"]
        assert len(takes) >= 2
        all_takes += takes["take"].tolist()
        for _, row in takes.iterrows():
            for col in ("dv", "c3d", "dat"):
                assert (root / pattern / row[col]).is_file(), row[col]
            assert row["dv"] == f"dv/{row['take']}.dv"
            assert row["c3d"] == f"mocap/{row['take']}.c3d"
        assert takes["dat"].nunique() == 1  # one tape per pattern
        cuts = _tsv(root / pattern / "cuts.tsv")
        assert list(cuts.columns) == ["item_id", "take", "tc_in", "tc_out"]
        assert cuts["item_id"].is_unique
        script = _tsv(root / pattern / "script.tsv")
        # the text of every row (kana, one per mora; tests/sample/test_text.py)
        assert list(script.columns) == ["take", "item_id", "text"]
        assert script["text"].map(lambda t: isinstance(t, str) and t.strip() != "").all()
        assert set(script["take"]) == set(takes["take"])
        assert set(cuts["item_id"]) < set(script["item_id"])  # a skipped item: no cut
        assert set(script["item_id"]) <= set(inventory)
        assert set(cuts["take"]) == set(takes["take"])
        assert {inventory[i].category for i in cuts["item_id"]} == set(CATEGORIES)
        for take in takes["take"]:
            trial = read_c3d(root / pattern / "mocap" / f"{take}.c3d")
            assert trial.labels == layout.for_pattern(pattern).names
            assert trial.n_markers == size
            assert trial.subject == SPEAKER
            assert trial.rate_hz == 120.0
            assert trial.subframes_per_frame == 4
            assert trial.drop_frame is True
    assert len(set(all_takes)) == len(all_takes)  # unique across the session
    assert info["speaker"] == SPEAKER


def test_timecodes_of_takes_and_cuts(session, info):
    root = session
    dv_starts = []
    for pattern in PATTERN_SIZES:
        pres = []
        for t in _takes(info, pattern):
            dv = probe_dv(root / pattern / "dv" / f"{t['take']}.dv")
            assert (
                dv.first_tc_frame == t["dv_start_frame"] == parse_timecode(t["dv_start_tc"])
            )
            assert dv.n_frames == t["n_video_frames"]
            assert dv.discontinuities == ()
            assert (dv.audio_rate_hz, dv.audio_channels, dv.audio_bits) == (48000, 2, 16)
            assert dv.recording_date is not None and not dv.recording_date.startswith(
                "1970"
            )
            tcs = read_frame_timecodes(root / pattern / "dv" / f"{t['take']}.dv")
            assert np.array_equal(tcs, t["dv_start_frame"] + np.arange(dv.n_frames))
            trial = read_c3d(root / pattern / "mocap" / f"{t['take']}.c3d")
            assert trial.start_tc_frame == t["c3d_start_frame"]
            assert t["c3d_start_frame"] == t["dv_start_frame"] - t["pre_frames"]
            assert trial.n_frames == 4 * (
                t["n_video_frames"] + t["pre_frames"] + t["post_frames"]
            )
            assert 2 <= t["pre_frames"] <= 11 and 2 <= t["post_frames"] <= 11
            pres.append(t["pre_frames"])
            dv_starts.append(t["dv_start_frame"])
            first, end = trial.full_tc_range()
            assert first < t["dv_start_frame"] and end > t["dv_start_frame"] + dv.n_frames
        assert len(set(pres)) == len(pres)  # trials start differently around their takes
        cuts = _tsv(root / pattern / "cuts.tsv")
        bounds = {
            t["take"]: (t["dv_start_frame"], t["dv_start_frame"] + t["n_video_frames"])
            for t in _takes(info, pattern)
        }
        for _, c in cuts.iterrows():
            tc_in, tc_out = parse_timecode(c["tc_in"]), parse_timecode(c["tc_out"])
            lo, hi = bounds[c["take"]]
            assert lo <= tc_in < tc_out <= hi, c.to_dict()
        # Items lie inside their cut, mouth closed at the cut's ends.
        for t in _takes(info, pattern):
            for it in t["items"]:
                assert frame_to_seconds(parse_timecode(it["tc_in"])) < it["speech_start_s"]
                assert frame_to_seconds(parse_timecode(it["tc_out"])) > it["speech_end_s"]
    assert all(s > 0 for s in dv_starts) and len(set(dv_starts)) == len(dv_starts)


def test_dv_duration_budget(info):
    total_s = sum(frame_to_seconds(t["n_video_frames"]) for t in info["takes"])
    # The default build must stay quick: at most about a minute of DV.
    assert 30.0 < total_s <= 65.0, total_s


# ----------------------------------------------------------------------- truth


@pytest.mark.parametrize("pattern", list(PATTERN_SIZES))
def test_truth_pose_and_markers_reproduce_the_c3d(session, info, layout, pattern):
    root = session
    for t in _takes(info, pattern):
        trial = read_c3d(root / pattern / "mocap" / f"{t['take']}.c3d")
        lab, occluded = _truth_lab(root, pattern, t["take"], layout)
        assert lab.shape == trial.points.shape
        gap = np.isnan(trial.points)
        assert np.array_equal(gap.any(axis=2), occluded)  # gaps exactly where NaN
        assert np.array_equal(gap.all(axis=2), occluded)
        err = (trial.points - lab)[~occluded]
        rms = np.sqrt(np.mean(err**2, axis=0))
        # 0.2 mm per coordinate: within 10 % with >= 10,000 samples per coordinate.
        assert np.all(np.abs(rms - NOISE_MM) < 0.1 * NOISE_MM), rms
        rms_3d = np.sqrt(np.mean(np.sum(err**2, axis=1)))
        assert abs(rms_3d - NOISE_MM * np.sqrt(3)) < 0.1 * NOISE_MM * np.sqrt(3)
        assert np.max(np.abs(err)) < 7 * NOISE_MM


def test_head_and_neck_references_are_rigid_and_face_moves(session, info, layout):
    root = session
    full = layout.for_pattern("full")
    tpl = full.template()
    names = full.names
    refs = [i for i, m in enumerate(full.markers) if m.role in ("head_ref", "neck_ref")]
    chin, lower_lip = names.index("contour_chin"), names.index("lip_lower_mid")
    for t in _takes(info, "full"):
        mk = pd.read_parquet(root / "truth" / "full" / f"{t['take']}_markers.parquet")
        local = mk[["x", "y", "z"]].to_numpy().reshape(-1, len(names), 3)
        assert np.max(np.abs(local[:, refs] - tpl[refs])) < 1e-9
        chin_mm = np.linalg.norm(local[:, chin] - tpl[chin], axis=1)
        lip_mm = np.linalg.norm(local[:, lower_lip] - tpl[lower_lip], axis=1)
        # Jaw opening: up to about 12 mm at the chin, 10 mm at the lower lip.
        assert 6.0 < chin_mm.max() < 13.0 and 5.0 < lip_mm.max() < 11.5
        # Mouth closed at the cut boundaries (the jaw rests there) unless the truth has
        # a noise (a breath through the mouth, a smack) right there.
        k = np.arange(local.shape[0])
        time_s = frame_to_seconds(t["c3d_start_frame"]) + k * 1001 / 120000
        noises = pd.read_csv(root / "truth" / "full" / "noises.tsv", sep="\t")
        noises = noises[noises["take"] == t["take"]]
        dv0 = frame_to_seconds(t["dv_start_frame"])
        for it in t["items"]:
            for tc in (it["tc_in"], it["tc_out"]):
                tc_s = frame_to_seconds(parse_timecode(tc))
                near = (noises["onset_s"] + dv0 < tc_s + 0.2) & (
                    noises["offset_s"] + dv0 > tc_s - 0.2
                )
                at = np.argmin(np.abs(time_s - tc_s))
                assert near.any() or chin_mm[at] < 1e-9, (t["take"], it["item_id"], tc)
            speaking = (time_s >= it["speech_start_s"]) & (time_s <= it["speech_end_s"])
            assert np.max(chin_mm[speaking]) > 3.0


@pytest.mark.parametrize("pattern", list(PATTERN_SIZES))
def test_gap_rules(session, info, layout, pattern):
    root = session
    pat = layout.for_pattern(pattern)
    roles = np.array([m.role for m in pat.markers])
    head_refs = roles == "head_ref"
    allowed_refs = np.array(
        [
            m.role == "head_ref" and ("temple" in m.name or "forehead" in m.name)
            for m in pat.markers
        ]
    )
    lengths: list[int] = []
    for j, t in enumerate(_takes(info, pattern)):
        _, occ = _truth_lab(root, pattern, t["take"], layout)
        assert not occ[:, (roles != "face") & ~allowed_refs].any()
        assert occ[:, head_refs].sum(axis=1).max() <= 1  # never two references at once
        assert occ[:, head_refs].any()  # now and then a reference is missing
        if j == 0:
            assert not occ[:10].any()  # the reference pose frame exists
        for m in np.flatnonzero((roles == "face") & occ.any(axis=0)):
            d = np.diff(np.concatenate([[0], occ[:, m].astype(int), [0]]))
            lengths += (np.flatnonzero(d == -1) - np.flatnonzero(d == 1)).tolist()
    if (roles == "face").any():
        lengths = np.array(lengths)
        assert ((lengths >= 2) & (lengths < 12)).any()  # short: < 0.1 s
        assert ((lengths >= 24) & (lengths <= 120)).any()  # long: 0.2-1 s


def test_motion_magnitudes(session, info):
    root = session
    for t in _takes(info, "full"):
        pose = pd.read_parquet(root / "truth" / "full" / f"{t['take']}_pose.parquet")
        q = pose[["qw", "qx", "qy", "qz"]].to_numpy()
        qn = pose[["nqw", "nqx", "nqy", "nqz"]].to_numpy()
        # Head rotation relative to the torso: angle = 2 acos(|<q, qn>|) of R_n^T R_h.
        rel = rotation_from_quaternions(qn).transpose(0, 2, 1) @ rotation_from_quaternions(
            q
        )
        angle_deg = np.degrees(
            np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1))
        )
        assert 1.0 < angle_deg.max() < 17.0
        t_mm = pose[["tx", "ty", "tz"]].to_numpy()
        assert np.ptp(t_mm, axis=0).max() < 60.0
        # Head about 1.6 m up.
        assert np.all(np.abs(t_mm[:, 2] - 1600.0) < 40.0)
        # Smooth: per-frame steps far below the noise-free motion range.
        assert np.max(np.abs(np.diff(t_mm, axis=0))) < 1.0


# --------------------------------------------------------------------- audio, sync


def test_sync_truth_matches_the_tape_model(session, info):
    root = session
    sync = pd.read_csv(root / "truth" / "sync.tsv", sep="\t")
    assert list(sync.columns) == ["pattern", "take", "dat", "offset_s", "drift_ppm"]
    tapes = {tp["tape"]: tp for tp in info["tapes"]}
    drifts = [tp["drift_ppm"] for tp in info["tapes"]]
    assert all(10.0 <= abs(d) <= 60.0 for d in drifts)
    assert len(set(drifts)) == len(drifts) and min(drifts) < 0 < max(drifts)
    for _, row in sync.iterrows():
        tape = tapes[row["dat"]]
        t = next(x for x in info["takes"] if x["take"] == row["take"])
        expected = dat_offset_s(
            frame_to_seconds(t["dv_start_frame"]), tape["start_s"], tape["drift_ppm"]
        )
        assert row["offset_s"] == pytest.approx(expected, abs=1e-9)
        assert row["drift_ppm"] == tape["drift_ppm"]
    for pattern in PATTERN_SIZES:
        takes = _takes(info, pattern)
        tape = next(tp for tp in info["tapes"] if tp["pattern"] == pattern)
        lead = frame_to_seconds(takes[0]["dv_start_frame"]) - tape["start_s"]
        last = takes[-1]
        tail = tape["end_s"] - frame_to_seconds(
            last["dv_start_frame"] + last["n_video_frames"]
        )
        assert 3.0 <= lead <= 8.0 and 2.0 <= tail <= 5.0
        for a, b in itertools.pairwise(takes):  # a silent gap between takes
            gap = frame_to_seconds(
                b["dv_start_frame"] - a["dv_start_frame"] - a["n_video_frames"]
            )
            assert 2.5 < gap < 6.5
        with wave.open(str(root / tape["file"])) as w:
            assert (w.getframerate(), w.getnchannels(), w.getsampwidth()) == (48000, 2, 2)
            assert w.getnframes() == tape["n_samples"]


def _dat(root: Path, tape: dict) -> np.ndarray:
    with wave.open(str(root / tape["file"])) as w:
        return np.frombuffer(w.readframes(w.getnframes()), "<i2").reshape(-1, 2) / 32768.0


def _lag_samples(
    ref: np.ndarray, seg: np.ndarray, max_lag: int, band_hz: tuple[float, float]
) -> float:
    """Lag (samples, parabolic peak) of ``seg`` in ``ref`` (``ref[k]`` ~ ``seg[k - lag]``)
    by band-limited GCC-PHAT, searched within ``+-max_lag``."""
    n = 2 * max(ref.shape[0], seg.shape[0])
    spec = np.fft.rfft(ref, n) * np.conj(np.fft.rfft(seg, n))
    spec /= np.maximum(np.abs(spec), 1e-12)  # PHAT: the mics' colours differ
    f = np.fft.rfftfreq(n, 1 / 48000)
    spec[(f < band_hz[0]) | (f > band_hz[1])] = 0.0
    cc = np.fft.irfft(spec, n)
    cc = np.concatenate([cc[-max_lag:], cc[: max_lag + 1]])
    k = int(np.clip(np.argmax(cc), 1, cc.shape[0] - 2))
    a, b, c = cc[k - 1], cc[k], cc[k + 1]
    return k + 0.5 * (a - c) / (a - 2 * b + c) - max_lag


def _loudest(x: np.ndarray, n: int) -> int:
    """Start of the loudest ``n`` samples of ``x``."""
    c = np.concatenate([[0.0], np.cumsum(x**2)])
    return int(np.argmax(c[n:] - c[:-n]))


@pytest.mark.parametrize("pattern", ["full", "half"])
def test_dat_and_dv_audio_agree_with_the_offset_and_drift(session, info, pattern, tmp_path):
    """Cross-check known events: each item's loudest part of the source is found in the
    DAT where ``offset_s + t * (1 + drift)`` puts it, and in the DV audio at its take
    time, within a sample; the DV audio and the DAT agree within the camera mic's
    precision (reverberant, band-limited, noisy)."""
    root = session
    plan, _ = plan_pattern(
        pattern, info["seed"], read_inventory(DEFAULT_INVENTORY), "sample", tmp_path / "s"
    )
    source = np.asarray(open_source(tmp_path / "s", plan.n_source_samples), np.float64)
    tape = next(tp for tp in info["tapes"] if tp["pattern"] == pattern)
    dat = _dat(root, tape)
    ratio = 1.0 + tape["drift_ppm"] * 1e-6
    max_lag = 64
    dat_err, dv_err = [], []
    for t, tp in zip(_takes(info, pattern), plan.takes, strict=True):
        dv = read_dv_audio(root / pattern / "dv" / f"{t['take']}.dv").astype(np.float64)
        assert dv.shape[0] == audio_samples_for_frames(t["n_video_frames"])
        assert np.array_equal(dv[:, 0], dv[:, 1])  # camera mic on both channels
        dv = dv[:, 0] / 32768.0
        for it, item in zip(t["items"], tp.items, strict=True):
            x = source[item.start_sample : item.start_sample + item.n_samples]
            w = item.start_sample + _loudest(x, 4800)
            t_take = w / 48000 - plan.take_start_rel_s(tp)  # take time of the window
            assert t_take == pytest.approx(
                it["speech_start_take_s"] + (w - item.start_sample) / 48000, abs=1e-9
            )
            # DAT: predicted position, drift stretch of the window taken into account.
            seg = source[w : w + 4800]
            j = (t["offset_s"] + t_take * ratio) * 48000
            j0 = int(np.floor(j))
            lag = _lag_samples(dat[j0 : j0 + 4800, 0], seg, max_lag, (200.0, 4000.0))
            dat_err.append(lag - (j - j0) - 0.5 * 4800 * (ratio - 1.0))
            # DV audio: the camera mic on the video clock, no delay.
            seg = source[w : w + 9600]
            i0 = int(np.floor(t_take * 48000))
            lag = _lag_samples(dv[i0 : i0 + 9600], seg, max_lag, (300.0, 3000.0))
            dv_err.append(lag - (t_take * 48000 - i0))
        # DV audio against the DAT directly (what the sync stage does): first item.
        it = t["items"][0]
        i0 = round(it["speech_start_take_s"] * 48000)
        i0 += _loudest(dv[i0 : i0 + it["n_speech_samples"]], 14400)
        seg = dv[i0 : i0 + 14400]
        j = (t["offset_s"] + i0 / 48000 * ratio) * 48000
        j0 = int(np.floor(j))
        lag = _lag_samples(dat[j0 : j0 + 14400, 0], seg, max_lag, (300.0, 4000.0))
        assert abs(lag - (j - j0) - 0.5 * 14400 * (ratio - 1.0)) < 1.5, (t["take"], lag)
        # The camera mic is quieter and noisier than the DAT's overhead mic.
        assert np.std(seg) < 0.5 * np.std(dat[j0 : j0 + 14400, 0])
    # A timing bug would be a frame (1601.6 samples), the drift's sign (tens of samples)
    # or a misplaced origin; noise and PHAT peak interpolation stay within a sample or so.
    for err in (np.array(dat_err), np.array(dv_err)):
        assert abs(np.median(err)) < 0.5 and np.max(np.abs(err)) < 3.0, err
    assert not np.array_equal(dat[:, 0], dat[:, 1])  # the two DAT mics differ


# ---------------------------------------------------------------------- picture


def test_picture_shows_the_mouth_moving(session, info, layout):
    """The dark mouth area in the DV picture follows the true jaw opening."""
    import imageio_ffmpeg

    root = session
    t = _takes(info, "full")[0]
    dv = root / "full" / "dv" / f"{t['take']}.dv"
    cmd = [
        imageio_ffmpeg.get_ffmpeg_exe(),
        "-loglevel",
        "error",
        "-i",
        str(dv),
        "-vf",
        "crop=360:300:180:120",
        "-f",
        "rawvideo",
        "-pix_fmt",
        "rgb24",
        "pipe:1",
    ]  # fmt: skip  (the face, whatever the pose)
    raw = subprocess.run(cmd, capture_output=True, check=True).stdout
    rgb = np.frombuffer(raw, np.uint8).reshape(-1, 300, 360, 3).astype(np.int16)
    assert rgb.shape[0] == t["n_video_frames"]
    # Mouth interior: dark red (the background is dark blue, the eyes dark grey).
    mouth = (rgb[..., 0] - rgb[..., 1] > 25) & (rgb.sum(axis=3) < 160)
    dark = mouth.mean(axis=(1, 2))
    full = layout.for_pattern("full")
    chin = full.names.index("contour_chin")
    mk = pd.read_parquet(root / "truth" / "full" / f"{t['take']}_markers.parquet")
    local = mk[["x", "y", "z"]].to_numpy().reshape(-1, len(full.names), 3)
    opening = np.linalg.norm(local[:, chin] - full.template()[chin], axis=1)
    at_frames = opening[4 * t["pre_frames"] :: 4][: rgb.shape[0]]
    assert np.corrcoef(dark, at_frames)[0, 1] > 0.8


# ------------------------------------------------------------ determinism, errors


def test_same_seed_same_bytes_and_other_seed_differs(session, tmp_path):
    root = session
    # Into empty directories, as Snakemake prepares a job's outputs: accepted.
    prepared = tmp_path / "again"
    (prepared / "forehead" / "dv").mkdir(parents=True)
    (prepared / "truth").mkdir()
    again = generate_session(prepared, seed=2004, patterns="forehead")
    assert again.patterns == ("forehead",) and not (prepared / "full").exists()
    parts = ["forehead", "truth/forehead"]
    digest = _digest(root, parts)
    assert {"forehead/script.tsv", "truth/forehead/readings.tsv"} <= digest.keys()
    assert {"truth/forehead/noises.tsv"} <= digest.keys()
    assert digest == _digest(again.out_dir, parts)
    other = generate_session(
        tmp_path / "other", seed=7, patterns=("forehead",), speaker=OTHER_SPEAKER
    )
    a, b = _digest(root, parts), _digest(other.out_dir, parts)
    assert a.keys() == b.keys()
    differ = [k for k in a if a[k] != b[k]]
    assert all(any(k.endswith(ext) for k in differ) for ext in (".dv", ".c3d", ".wav"))
    # the speaker argument: the C3D subject prefix and the truth's speaker
    other_info = json.loads((other.out_dir / "truth" / "session.json").read_text())
    assert other_info["speaker"] == OTHER_SPEAKER
    for t in _takes(other_info, "forehead"):
        trial = read_c3d(other.out_dir / "forehead" / "mocap" / f"{t['take']}.c3d")
        assert trial.subject == OTHER_SPEAKER
        # the seed, not only the speaker's prefix, changed the C3D: other motion
        mine = read_c3d(root / "forehead" / "mocap" / f"{t['take']}.c3d").points
        assert mine.shape != trial.points.shape or not np.array_equal(
            mine, trial.points, equal_nan=True
        )


def test_refuses_a_non_empty_out_dir_and_bad_arguments(tmp_path, capsys):
    out = tmp_path / "taken"
    out.mkdir()
    (out / "x").write_text("something")
    with pytest.raises(CorpusError, match="not empty"):
        generate_session(out, patterns=("forehead",))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]  # no temp left behind
    with pytest.raises(CorpusError, match="patterns"):
        generate_session(tmp_path / "a", patterns=("nose",))
    with pytest.raises(CorpusError, match="--items 'some' is not one of sample, all"):
        generate_session(tmp_path / "b", items="some")
    with pytest.raises(CorpusError, match="speaker"):
        generate_session(tmp_path / "c", speaker="A:B")
    assert cli_main(["sample", str(out)]) == 2
    assert "not empty" in capsys.readouterr().err
