"""Tests for corpus_tools.io.c3d: round trips, timeline arithmetic, segments, refusals.

Ground truth is either the array we wrote (synthetic trials) or ezc3d's own reading of the
real vendor files (for those we check that our conventions, not the numbers, are applied).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

import ezc3d
import numpy as np
import pytest

from conftest import skip_or_fail
from corpus_tools.errors import CorpusError
from corpus_tools.io import c3d as c3d_module
from corpus_tools.io.c3d import (
    MAX_FRAMES,
    RESIDUAL_STEP_MM,
    MocapTrial,
    probe_c3d,
    read_c3d,
    write_c3d,
    write_segment,
)
from corpus_tools.io.c3d_raw import float_layout, read_raw_header
from corpus_tools.timecode import format_timecode, parse_timecode

FLOAT32_REL = 2.0**-24  # round-to-nearest float32 storage: |x - fl(x)| <= |x| * 2^-24

LABELS = ["HEAD_L", "HEAD_R", "NOSE", "LIP_U", "LIP_L", "JAW", "CHEEK_L", "CHEEK_R"]
HEAD_REFS = ["HEAD_L", "HEAD_R", "NOSE"]


def _vendor_dir() -> Path | None:
    """``$CORPUS_TESTDATA`` (the testdata folder or c3d-vendors itself) if set, else
    ``../shared/testdata/c3d-vendors`` beside the repository."""
    env = os.environ.get("CORPUS_TESTDATA")
    if env:
        candidates = [Path(env) / "c3d-vendors", Path(env)]
    else:
        repo = Path(__file__).resolve().parents[2]
        candidates = [repo.parent / "shared" / "testdata" / "c3d-vendors"]
    for cand in candidates:
        if (cand / "Vicon.c3d").is_file():
            return cand
    return None


VENDOR = _vendor_dir()


@pytest.fixture
def _vendor_data() -> None:
    """Skip without the vendor files, but fail in CI, where ../shared is always there."""
    if VENDOR is None:
        skip_or_fail(
            "c3d-vendors test data not found (../shared/testdata or $CORPUS_TESTDATA)"
        )


needs_vendor = pytest.mark.usefixtures("_vendor_data")


def _trial_arrays(n_frames: int = 400, seed: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """Points ``(n_frames, 8, 3)`` mm around a face, with gaps of several shapes."""
    rng = np.random.default_rng(seed)
    base = rng.uniform(-120.0, 120.0, size=(1, len(LABELS), 3)) + np.array([0, 0, 1500.0])
    pts = base + rng.normal(0.0, 2.0, size=(n_frames, len(LABELS), 3))
    gap = rng.random((n_frames, len(LABELS))) < 0.03
    gap[100:130, 4] = True  # a long gap
    gap[0, 0] = gap[-1, -1] = True  # gaps at both ends
    pts[gap] = np.nan
    return pts, gap


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# ----------------------------------------------------------------------------- round trip


def test_round_trip_labels_gaps_values_timecode(tmp_path: Path) -> None:
    pts, gap = _trial_arrays()
    path = tmp_path / "take01.c3d"
    write_c3d(path, LABELS, pts, start_timecode="01:02:03;04", subject_prefix="F01")

    raw = ezc3d.c3d(str(path))
    assert raw["parameters"]["POINT"]["LABELS"]["value"][:2] == ["F01:HEAD_L", "F01:HEAD_R"]

    trial = read_c3d(path)
    assert trial.labels == tuple(LABELS)
    assert trial.subject == "F01"
    assert trial.rate_hz == 120.0
    assert trial.points.shape == pts.shape and trial.points.dtype == np.float64
    assert trial.residuals.shape == gap.shape and trial.residuals.dtype == np.float32
    # NaN exactly where written, residual -1 exactly there
    np.testing.assert_array_equal(np.isnan(trial.points).any(axis=2), gap)
    np.testing.assert_array_equal(np.isnan(trial.points).all(axis=2), gap)
    np.testing.assert_array_equal(trial.residuals < 0, gap)
    assert np.all(trial.residuals[gap] == -1.0)
    # values within float32 storage precision
    ok = ~gap
    err = np.abs(trial.points[ok] - pts[ok])
    assert np.all(err <= np.abs(pts[ok]) * FLOAT32_REL)
    # timecode
    assert trial.start_tc_frame == parse_timecode("01:02:03;04")
    assert trial.start_subframe == 0
    assert trial.subframes_per_frame == 4
    assert trial.drop_frame is True


def test_written_parameter_types_match_vicon_kinds(tmp_path: Path) -> None:
    pts, _ = _trial_arrays(40)
    path = tmp_path / "t.c3d"
    write_c3d(path, LABELS, pts, start_timecode="10:00:00;00", subject_prefix="F01")
    params = ezc3d.c3d(str(path))["parameters"]
    tc = params["TIMECODE"]
    int_type, char_type = ezc3d.ezc3d.INT, ezc3d.ezc3d.CHAR
    for name in ("USED", "DROP_FRAMES", "SUBFRAMESPERFRAME", "FIELD_NUMBERS", "OFFSETS"):
        assert tc[name]["type"] == int_type, name
    for name in ("TIMECODES", "STANDARD"):
        assert tc[name]["type"] == char_type, name
    assert tc["TIMECODES"]["value"] == ["10:00:00;00"]
    assert list(tc["SUBFRAMESPERFRAME"]["value"]) == [4]
    assert params["TRIAL"]["ACTUAL_START_FIELD"]["type"] == int_type
    assert params["SUBJECTS"]["LABEL_PREFIXES"]["value"] == ["F01:"]
    assert params["POINT"]["UNITS"]["value"] == ["mm"]


def test_residuals_quantized_and_clipped(tmp_path: Path) -> None:
    pts, gap = _trial_arrays(200)
    rng = np.random.default_rng(3)
    given = rng.uniform(0.0, 3.5, size=gap.shape)  # part of it above the 2.55 mm ceiling
    path = tmp_path / "r.c3d"
    write_c3d(path, LABELS, pts, start_timecode=None, residuals=given)
    trial = read_c3d(path)
    expected = np.clip(np.rint(given / RESIDUAL_STEP_MM), 0, 255) * RESIDUAL_STEP_MM
    ok = ~gap
    err = np.abs(trial.residuals[ok] - expected[ok])
    assert err.max() <= 1e-6  # exactly the nearest quantum, up to float32
    assert np.all(trial.residuals[gap] == -1.0)
    assert trial.start_tc_frame is None and trial.subframes_per_frame is None


def test_negative_residual_marks_gap(tmp_path: Path) -> None:
    pts, gap = _trial_arrays(50)
    res = np.full(gap.shape, 0.5)
    res[10, 2] = -1.0
    write_c3d(tmp_path / "g.c3d", LABELS, pts, start_timecode=None, residuals=res)
    trial = read_c3d(tmp_path / "g.c3d")
    expected = gap.copy()
    expected[10, 2] = True
    np.testing.assert_array_equal(np.isnan(trial.points).any(axis=2), expected)


def test_write_is_deterministic_and_atomic(tmp_path: Path) -> None:
    pts, _ = _trial_arrays()
    a, b = tmp_path / "a.c3d", tmp_path / "sub" / "b.c3d"
    kwargs = {"start_timecode": "01:02:03;04", "subject_prefix": "F01"}
    write_c3d(a, LABELS, pts, **kwargs)
    write_c3d(b, LABELS, pts, **kwargs)
    assert _sha(a) == _sha(b)
    write_c3d(a, LABELS, pts, **kwargs)  # overwrite in place
    assert _sha(a) == _sha(b)
    leftovers = [
        p.name for p in tmp_path.rglob("*") if p.is_file() and p.name.startswith(".")
    ]
    assert leftovers == []


def test_marker_selection_and_missing_markers(tmp_path: Path) -> None:
    pts, _ = _trial_arrays(60)
    path = tmp_path / "s.c3d"
    write_c3d(path, LABELS, pts, start_timecode=None, subject_prefix="F01")
    full = read_c3d(path)
    pick = ["JAW", "HEAD_L", "LIP_U"]
    sub = read_c3d(path, marker_names=pick)
    assert sub.labels == tuple(pick)
    cols = [LABELS.index(m) for m in pick]
    np.testing.assert_array_equal(sub.points, full.points[:, cols], strict=True)
    with pytest.raises(
        CorpusError, match=r"s\.c3d.*2 marker\(s\) not in the file: EYE, EAR"
    ):
        read_c3d(path, marker_names=["JAW", "EYE", "EAR"])


def test_arrays_are_read_only(tmp_path: Path) -> None:
    pts, _ = _trial_arrays(20)
    write_c3d(tmp_path / "ro.c3d", LABELS, pts, start_timecode=None)
    trial = read_c3d(tmp_path / "ro.c3d")
    with pytest.raises(ValueError, match="read-only"):
        trial.points[0, 0, 0] = 1.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"labels": LABELS[:-1]}, "7 labels for 8 markers"),
        ({"labels": ["A", "A", *LABELS[2:]]}, "unique"),
        ({"labels": ["S:A", *LABELS[1:]]}, "without ':'"),
        ({"start_timecode": "00:01:00;00"}, "does not exist in drop-frame"),
        ({"subject_prefix": "F:01"}, "subject prefix"),
        ({"residuals": np.ones((3, 3))}, "residuals have shape"),
    ],
)
def test_write_refuses_bad_arguments(tmp_path: Path, kwargs: dict, message: str) -> None:
    pts, _ = _trial_arrays(30)
    args = {"labels": LABELS, "start_timecode": None, **kwargs}
    labels = args.pop("labels")
    target = tmp_path / "bad.c3d"
    with pytest.raises(CorpusError, match=message):
        write_c3d(target, labels, pts, **args)
    assert not target.exists()


def test_write_refuses_more_frames_than_c3d_holds(tmp_path: Path) -> None:
    # ezc3d would silently keep only the first 65535 frames
    pts = np.zeros((MAX_FRAMES + 1, 1, 3))
    with pytest.raises(CorpusError, match="at most 65535 frames"):
        write_c3d(tmp_path / "long.c3d", ["A"], pts, start_timecode=None)


# ---------------------------------------------------------------- timeline arithmetic


def test_mocap_index_across_drop_frame_minute(tmp_path: Path) -> None:
    pts, _ = _trial_arrays(400)
    path = tmp_path / "dm.c3d"
    write_c3d(path, LABELS, pts, start_timecode="00:00:59;26")
    trial = read_c3d(path)
    start = parse_timecode("00:00:59;26")
    # 00:00:59;26 .. ;29 are 4 frames, then 00:01:00;00 and ;01 do not exist
    assert trial.mocap_index_at(parse_timecode("00:01:00;02")) == 4 * 4
    assert trial.mocap_index_at(parse_timecode("00:01:00;03")) == 5 * 4
    # a minute later (no frames dropped at minute 10? minute 2 drops again)
    later = parse_timecode("00:02:00;02")
    assert trial.mocap_index_at(later) == (later - start) * 4 == (4 + 1798) * 4
    assert trial.tc_frame_of(17) == (start + 4, 1)
    assert trial.full_tc_range() == (start, start + 100)


def test_start_subframe_and_first_frame_round_trip(tmp_path: Path) -> None:
    pts, _ = _trial_arrays(101)
    path = tmp_path / "sub.c3d"
    write_c3d(
        path, LABELS, pts, start_timecode="01:00:00;10", start_subframe=3, first_frame=250
    )
    assert ezc3d.c3d(str(path))["header"]["points"]["first_frame"] == 250
    trial = read_c3d(path)
    start = parse_timecode("01:00:00;10")
    assert (trial.start_tc_frame, trial.start_subframe) == (start, 3)
    assert trial.mocap_index_at(start) == -3
    assert trial.mocap_index_at(start + 1) == 1
    assert trial.tc_frame_of(0) == (start, 3)
    assert trial.full_tc_range() == (start + 1, start + (3 + 101) // 4)


def test_field_numbers_lead_is_honoured(tmp_path: Path) -> None:
    """A TIMECODE read at capture frame FIELD_NUMBERS, later than the file's first frame."""
    pts, _ = _trial_arrays(40)
    path = tmp_path / "lead.c3d"
    write_c3d(path, LABELS, pts, start_timecode="02:00:00;00", first_frame=99)
    c3d = ezc3d.c3d(str(path))
    # the timecode 02:00:00;00 (subframe 0) was read at the 6th frame of the file
    c3d["parameters"]["TIMECODE"]["FIELD_NUMBERS"]["value"] = np.array([100 + 5])
    c3d.write(str(path))
    trial = read_c3d(path)
    tc = parse_timecode("02:00:00;00")
    assert trial.mocap_index_at(tc) == 5
    assert (trial.start_tc_frame, trial.start_subframe) == (tc - 2, 3)


# ----------------------------------------------------------------------------- segments


def test_write_segment_frames_equal_source(tmp_path: Path) -> None:
    pts, _ = _trial_arrays(400)
    rng = np.random.default_rng(11)
    res = rng.uniform(0.0, 2.0, size=pts.shape[:2])
    src = tmp_path / "take.c3d"
    write_c3d(
        src, LABELS, pts, start_timecode="00:09:59;20", subject_prefix="F01", residuals=res
    )
    trial = read_c3d(src)
    tc_in = parse_timecode("00:10:00;00")  # minute 10 keeps its ;00 and ;01
    tc_out = parse_timecode("00:10:02;05")
    first = trial.mocap_index_at(tc_in)
    n = (tc_out - tc_in) * 4
    assert first == (tc_in - trial.start_tc_frame) * 4 == 40
    clip = tmp_path / "clip" / "a01.c3d"
    write_segment(trial, clip, first, n, start_tc_frame=tc_in)
    seg = read_c3d(clip)
    assert seg.labels == trial.labels and seg.subject is None
    assert ":" not in "".join(
        ezc3d.c3d(str(clip))["parameters"]["POINT"]["LABELS"]["value"]
    )
    np.testing.assert_array_equal(seg.points, trial.points[first : first + n], strict=True)
    np.testing.assert_array_equal(seg.residuals, trial.residuals[first : first + n])
    assert seg.start_tc_frame == tc_in and seg.start_subframe == 0
    assert seg.subframes_per_frame == 4 and seg.rate_hz == trial.rate_hz
    assert format_timecode(seg.start_tc_frame) == "00:10:00;00"
    # deterministic
    again = tmp_path / "again.c3d"
    write_segment(trial, again, first, n, start_tc_frame=tc_in)
    assert _sha(again) == _sha(clip)
    # a segment of a segment keeps the same bytes of data
    seg2 = tmp_path / "seg2.c3d"
    write_segment(seg, seg2, 0, n, start_tc_frame=tc_in)
    np.testing.assert_array_equal(read_c3d(seg2).residuals, seg.residuals)


def test_write_segment_refuses_bad_ranges(tmp_path: Path) -> None:
    pts, _ = _trial_arrays(100)
    src = tmp_path / "take.c3d"
    write_c3d(src, LABELS, pts, start_timecode="00:00:10;00")
    trial = read_c3d(src)
    tc0 = trial.start_tc_frame
    with pytest.raises(
        CorpusError, match=r"take\.c3d.*\[80, 120\) are outside.*\[0, 100\)"
    ):
        write_segment(trial, tmp_path / "x.c3d", 80, 40, start_tc_frame=tc0 + 20)
    with pytest.raises(CorpusError, match="outside"):
        write_segment(trial, tmp_path / "x.c3d", -4, 8, start_tc_frame=tc0 - 1)
    with pytest.raises(CorpusError, match="not the first mocap frame"):
        write_segment(trial, tmp_path / "x.c3d", 6, 8, start_tc_frame=tc0 + 1)
    assert not (tmp_path / "x.c3d").exists()


# ------------------------------------------------------------------------------- probe


def test_probe_reports_layout_and_gaps(tmp_path: Path) -> None:
    pts, gap = _trial_arrays(400)
    path = tmp_path / "p.c3d"
    write_c3d(path, LABELS, pts, start_timecode="01:02:03;04", subject_prefix="F01")
    required = [*LABELS[:6], "EYE_L"]
    info = probe_c3d(path, required_markers=required, head_ref_markers=HEAD_REFS)
    assert info["missing"] == ["EYE_L"]
    assert info["extra"] == ["CHEEK_L", "CHEEK_R"]
    assert info["labels"] == LABELS and info["subject"] == "F01"
    assert info["start_timecode"] == "01:02:03;04"
    assert info["start_tc_frame"] == parse_timecode("01:02:03;04")
    assert info["n_frames"] == 400 and info["subframes_per_frame"] == 4
    assert info["end_tc_frame"] - info["first_full_tc_frame"] == 100
    assert abs(info["gap_fraction"] - gap.mean()) <= 1e-6
    per = info["gap_fraction_per_marker"]
    for j, name in enumerate(LABELS):
        assert abs(per[name] - gap[:, j].mean()) <= 1e-6


@pytest.mark.parametrize(
    ("write_kwargs", "probe_kwargs", "message"),
    [
        ({"rate_hz": 100.0}, {}, r"rate 100 Hz, expected 120 Hz"),
        ({"start_timecode": None}, {}, "no TIMECODE group: cannot place the trial"),
        ({"subframes_per_frame": 5}, {}, r"SUBFRAMESPERFRAME is 5, but 120 Hz / 29\.97"),
        ({}, {"head_ref_markers": [*HEAD_REFS, "TEMPLE_L"]}, "head reference.*TEMPLE_L"),
    ],
)
def test_probe_refusals(
    tmp_path: Path, write_kwargs: dict, probe_kwargs: dict, message: str
) -> None:
    pts, _ = _trial_arrays(80)
    path = tmp_path / "bad_take.c3d"
    write_c3d(path, LABELS, pts, **{"start_timecode": "01:00:00;00", **write_kwargs})
    args = {"required_markers": LABELS, "head_ref_markers": HEAD_REFS, **probe_kwargs}
    with pytest.raises(CorpusError, match=message) as info:
        probe_c3d(path, **args)
    assert info.value.path == str(path)


def test_probe_refuses_non_drop_frame(tmp_path: Path) -> None:
    pts, _ = _trial_arrays(40)
    path = tmp_path / "ndf.c3d"
    write_c3d(path, LABELS, pts, start_timecode="01:00:00;00")
    c3d = ezc3d.c3d(str(path))
    c3d["parameters"]["TIMECODE"]["DROP_FRAMES"]["value"] = np.array([0])
    c3d["parameters"]["TIMECODE"]["TIMECODES"]["value"] = ["01:00:00:00"]
    c3d.write(str(path))
    trial = read_c3d(path)
    assert trial.drop_frame is False and trial.start_tc_frame == 3600 * 30
    with pytest.raises(CorpusError, match="non-drop-frame"):
        probe_c3d(path, required_markers=LABELS, head_ref_markers=HEAD_REFS)


# --------------------------------------------------------------------- broken files


def test_truncated_copy_refused(tmp_path: Path) -> None:
    pts, _ = _trial_arrays(400)
    good = tmp_path / "good.c3d"
    write_c3d(good, LABELS, pts, start_timecode="01:00:00;00")
    data = good.read_bytes()
    for cut in (len(data) - 1000, 512 * 4, 700, 100):
        bad = tmp_path / f"chopped_{cut}.c3d"
        bad.write_bytes(data[:cut])
        with pytest.raises(
            CorpusError, match=rf"chopped_{cut}\.c3d: .*(truncated|not a C3D)"
        ):
            read_c3d(bad)
        with pytest.raises(CorpusError, match=rf"chopped_{cut}\.c3d"):
            probe_c3d(bad, required_markers=LABELS, head_ref_markers=HEAD_REFS)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"item_id\ttake\ttc_in\ttc_out\n" * 40, "not a C3D file"),
        (b"", "empty"),
        (b"\x02\x50" + b"\x00" * 100, "not a C3D file"),
    ],
)
def test_foreign_files_refused(tmp_path: Path, content: bytes, message: str) -> None:
    path = tmp_path / "notes.c3d"
    path.write_bytes(content)
    with pytest.raises(CorpusError, match=rf"notes\.c3d: .*{message}"):
        read_c3d(path)


def test_missing_file_refused(tmp_path: Path) -> None:
    with pytest.raises(CorpusError, match=r"nope\.c3d: no such C3D file"):
        read_c3d(tmp_path / "nope.c3d")


# --------------------------------------------------------------------- vendor files


@needs_vendor
def test_vicon_prefix_stripped_and_gaps_nan() -> None:
    path = VENDOR / "Vicon.c3d"
    ref = ezc3d.c3d(str(path))
    ref_labels = ref["parameters"]["POINT"]["LABELS"]["value"]
    ref_res = ref["data"]["meta_points"]["residuals"][0].T
    ref_pts = ref["data"]["points"][:3].transpose(2, 1, 0)
    trial = read_c3d(path)
    assert all(":" not in name for name in trial.labels)
    assert trial.labels == tuple(name.split(":", 1)[1] for name in ref_labels)
    assert trial.subject == "boite,Daphnee"  # two Vicon subjects in this file
    gap = ref_res < 0
    assert gap.any()
    np.testing.assert_array_equal(np.isnan(trial.points).any(axis=2), gap)
    np.testing.assert_array_equal(trial.points[~gap], ref_pts[~gap])
    assert trial.rate_hz == 100.0
    # this export carries no TIMECODE group: the reader says so, probe refuses
    assert trial.start_tc_frame is None and trial.subframes_per_frame is None
    with pytest.raises(CorpusError, match="no TIMECODE group"):
        probe_c3d(path, required_markers=[], head_ref_markers=[], expected_rate_hz=100.0)


@needs_vendor
@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("Vicon.c3d", r"rate 100 Hz, expected 120 Hz"),
        ("Qualisys.c3d", r"rate 200 Hz, expected 120 Hz"),
        ("BTS.c3d", r"rate 100 Hz, expected 120 Hz"),
        ("Optotrak.c3d", r"truncated C3D file: it promises 1149 frames but holds only 29"),
        ("C3DRotationExample.c3d", r"no 3D points \(0 markers, 340 frames\)"),
        ("read_NOTworking2.c3d", r"rate 25 Hz, expected 120 Hz"),
    ],
)
def test_vendor_files_refused_by_probe(name: str, message: str) -> None:
    path = VENDOR / name
    with pytest.raises(CorpusError, match=message) as info:
        probe_c3d(path, required_markers=LABELS, head_ref_markers=HEAD_REFS)
    assert info.value.path == str(path)


@needs_vendor
@pytest.mark.parametrize(
    ("name", "rate", "n_markers"),
    [
        ("Qualisys.c3d", 200.0, 55),
        ("BTS.c3d", 100.0, 22),
        ("read_NOTworking2.c3d", 25.0, 23),
    ],
)
def test_vendor_files_read(name: str, rate: float, n_markers: int) -> None:
    path = VENDOR / name
    ref = ezc3d.c3d(str(path))
    gap = ref["data"]["meta_points"]["residuals"][0].T < 0
    trial = read_c3d(path)
    assert trial.rate_hz == rate and trial.n_markers == n_markers
    assert trial.n_frames == ref["data"]["points"].shape[2]
    np.testing.assert_array_equal(np.isnan(trial.points).any(axis=2), gap)
    assert trial.start_tc_frame is None


@needs_vendor
def test_vendor_rotation_only_file_refused_by_reader() -> None:
    with pytest.raises(CorpusError, match=r"C3DRotationExample\.c3d: no 3D points"):
        read_c3d(VENDOR / "C3DRotationExample.c3d")


@needs_vendor
def test_vendor_truncated_copy_refused(tmp_path: Path) -> None:
    chopped = tmp_path / "Vicon_chopped.c3d"
    chopped.write_bytes((VENDOR / "Vicon.c3d").read_bytes()[:1_000_000])
    with pytest.raises(CorpusError, match=r"Vicon_chopped\.c3d: truncated.*580 frames"):
        read_c3d(chopped)


# ------------------------------------------------- numpy reader against ezc3d, windows


def _same_trial(a: MocapTrial, b: MocapTrial) -> None:
    assert a.labels == b.labels and a.subject == b.subject
    assert a.rate_hz == b.rate_hz
    assert (a.start_tc_frame, a.start_subframe) == (b.start_tc_frame, b.start_subframe)
    assert (a.subframes_per_frame, a.drop_frame) == (b.subframes_per_frame, b.drop_frame)
    np.testing.assert_array_equal(a.points, b.points, strict=True)
    np.testing.assert_array_equal(a.residuals, b.residuals, strict=True)


def _both_engines(path: Path) -> tuple[Any, Any, Any]:
    """The numpy and the ezc3d reading of ``path`` (private API) and the trial builder."""
    fast = c3d_module._open(path)
    slow = c3d_module._open(path, engine="ezc3d")
    return fast, slow, c3d_module._trial


def test_numpy_reader_equals_ezc3d_on_written_files(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    for n_frames in (1, 3, 37, 400):  # small frames leave block padding after the data
        pts, _ = _trial_arrays(n_frames, seed=n_frames)
        res = rng.uniform(0.0, 2.5, size=pts.shape[:2])
        path = tmp_path / f"t{n_frames}.c3d"
        write_c3d(
            path,
            LABELS,
            pts,
            start_timecode="05:06:07;08",
            residuals=res,
            subject_prefix="F01",
            start_subframe=1,
            first_frame=12,
        )
        assert float_layout(path, read_raw_header(path)) is not None  # the fast path
        fast, slow, trial = _both_engines(path)
        assert fast.n_frames == slow.n_frames == n_frames
        _same_trial(trial(fast, None, None, None), trial(slow, None, None, None))


@needs_vendor
@pytest.mark.parametrize("name", ["Vicon.c3d", "Qualisys.c3d", "BTS.c3d"])
def test_numpy_reader_equals_ezc3d_on_vendor_files(name: str) -> None:
    """Files with analog channels interleaved, camera masks and gaps."""
    path = VENDOR / name
    assert float_layout(path, read_raw_header(path)) is not None
    fast, slow, trial = _both_engines(path)
    _same_trial(trial(fast, None, None, None), trial(slow, None, None, None))
    for group, params in slow.params.items():
        for key, value in params.items():
            if key not in fast.params.get(group, {}):
                continue  # ezc3d adds defaults (ANALOG:FORMAT, ...) absent from the file
            mine = fast.params[group][key]
            if isinstance(value, list):
                assert mine == value, (group, key)
            else:
                np.testing.assert_array_equal(mine, value, err_msg=f"{group}:{key}")


def test_windows_by_frames_and_timecode(tmp_path: Path) -> None:
    pts, _ = _trial_arrays(400)
    path = tmp_path / "w.c3d"
    write_c3d(path, LABELS, pts, start_timecode="00:00:59;27", start_subframe=2)
    full = read_c3d(path)
    start = parse_timecode("00:00:59;27")
    tc_in, tc_out = parse_timecode("00:01:00;02"), parse_timecode("00:01:00;12")
    clip = read_c3d(path, tc_range=(tc_in, tc_out), marker_names=["LIP_U", "JAW"])
    first = (tc_in - start) * 4 - 2
    assert first == 3 * 4 - 2
    cols = [LABELS.index("LIP_U"), LABELS.index("JAW")]
    np.testing.assert_array_equal(clip.points, full.points[first : first + 40][:, cols])
    assert (clip.start_tc_frame, clip.start_subframe, clip.n_frames) == (tc_in, 0, 40)
    assert clip.mocap_index_at(tc_in + 1) == 4
    win = read_c3d(path, frames=(5, 9))
    np.testing.assert_array_equal(win.points, full.points[5:9])
    assert win.tc_frame_of(0) == full.tc_frame_of(5)
    with pytest.raises(CorpusError, match=r"w\.c3d: .*\[396, 404\) are outside"):
        read_c3d(path, frames=(396, 404))
    with pytest.raises(CorpusError, match="outside"):
        read_c3d(path, tc_range=(start - 1, start + 3))
    write_c3d(tmp_path / "n.c3d", LABELS, pts, start_timecode=None)
    with pytest.raises(CorpusError, match=r"n\.c3d: no TIMECODE group"):
        read_c3d(tmp_path / "n.c3d", tc_range=(0, 1))


def test_segment_from_window_equals_segment_from_full_trial(tmp_path: Path) -> None:
    pts, _ = _trial_arrays(400)
    src = tmp_path / "take.c3d"
    write_c3d(src, LABELS, pts, start_timecode="00:03:00;10", subject_prefix="F01")
    full = read_c3d(src)
    tc_in, tc_out = full.start_tc_frame + 7, full.start_tc_frame + 52
    a, b = tmp_path / "a.c3d", tmp_path / "b.c3d"
    first = full.mocap_index_at(tc_in)
    write_segment(full, a, first, (tc_out - tc_in) * 4, start_tc_frame=tc_in)
    clip = read_c3d(src, tc_range=(tc_in, tc_out))
    write_segment(clip, b, 0, clip.n_frames, start_tc_frame=tc_in)
    assert _sha(a) == _sha(b)


# ------------------------------------------------- numpy writer: ezc3d's bytes, exactly
#
# Ground truth is ezc3d 1.7.2 writing the same arrays (``engine="ezc3d"``, the path every
# released clip went through); the bound is zero bytes of difference.


def _write_both(
    tmp_path: Path, name: str, labels: list[str], pts: np.ndarray, res: Any, **kwargs: Any
) -> tuple[bytes, bytes]:
    """Bytes of the numpy writer and of ezc3d for the same arrays and fields."""
    res_q = c3d_module._quantized_residuals(pts, res, name)
    out = []
    for engine in ("auto", "ezc3d"):
        path = tmp_path / f"{name}.{engine}.c3d"
        c3d_module._write(path, labels, pts, res_q, engine=engine, **kwargs)
        out.append(path.read_bytes())
    return out[0], out[1]


def _random_case(rng: np.random.Generator, label_sets: list[list[str]]) -> dict[str, Any]:
    labels = label_sets[int(rng.integers(len(label_sets)))]
    m = len(labels)
    # lengths: 1 frame, block-aligned data (16 * n * m % 512 == 0), and anything else
    kind = int(rng.integers(3))
    if kind == 0:
        n = 1
    elif kind == 1:
        n = 32 // np.gcd(32, m) * int(rng.integers(1, 8))
    else:
        n = int(rng.integers(2, 700))
    pts = rng.normal(0.0, 150.0, size=(n, m, 3)) + np.array([0.0, 0.0, 1500.0])
    gap = rng.random((n, m)) < rng.choice([0.0, 0.05, 0.5])
    pts[gap] = np.nan
    res = rng.uniform(-0.2, 3.0, size=(n, m)) if rng.random() < 0.7 else None
    spf = int(rng.integers(1, 9))
    return {
        "labels": labels,
        "pts": pts,
        "res": res,
        "rate_hz": float(rng.choice([120.0, 100.0, 59.94, 1000.0])),
        "start_tc_frame": None if rng.random() < 0.25 else int(rng.integers(0, 2589408)),
        "start_subframe": int(rng.integers(spf)),
        "subframes_per_frame": spf,
        "subject_prefix": None if rng.random() < 0.5 else "F01",
        "first_frame": int(rng.integers(0, MAX_FRAMES - n + 1)),
    }


def test_numpy_writer_equals_ezc3d_on_random_clips(tmp_path: Path) -> None:
    rng = np.random.default_rng(2024)
    label_sets = [
        LABELS,
        ["A"],
        [f"M{i:03d}" for i in range(137)],
        [f"marker_{'x' * int(k % 23)}{k}" for k in range(31)],  # labels of many lengths
        [f"P{i}" for i in range(300)],  # more than 255: ezc3d adds POINT:LABELS2
    ]
    n_cases = 60
    for i in range(n_cases):
        case = _random_case(rng, label_sets)
        labels, pts, res = case.pop("labels"), case.pop("pts"), case.pop("res")
        mine, ezc = _write_both(tmp_path, f"c{i}", labels, pts, res, **case)
        assert mine == ezc, (i, len(labels), pts.shape[0], case)
        # read back (numpy reader and ezc3d): the values written, within float32
        ok = np.isfinite(pts).all(axis=2)
        if res is not None:
            ok &= res >= 0
        path = tmp_path / f"c{i}.auto.c3d"
        trial = read_c3d(path)
        np.testing.assert_array_equal(np.isnan(trial.points).all(axis=2), ~ok)
        err = np.abs(trial.points[ok] - pts[ok])
        assert np.all(err <= np.abs(pts[ok]) * FLOAT32_REL)
        given = np.full(ok.shape, 1.0) if res is None else res
        want = np.clip(np.rint(given / RESIDUAL_STEP_MM), 0, 255) * RESIDUAL_STEP_MM
        assert np.abs(trial.residuals[ok] - want[ok]).max(initial=0.0) <= 1e-6
        raw = ezc3d.c3d(str(path))
        xyz = raw["data"]["points"][:3].transpose(2, 1, 0)
        np.testing.assert_array_equal(xyz[ok], trial.points[ok])
        assert raw["header"]["points"]["first_frame"] == case["first_frame"]
        # the timecode reads back wherever the clip starts (TIMECODE:FIELD_NUMBERS is
        # stored as 16 bits: first frames past 32766 wrap, the reader unwraps them)
        if case["start_tc_frame"] is not None:
            assert (trial.start_tc_frame, trial.start_subframe) == (
                case["start_tc_frame"],
                case["start_subframe"],
            )
            assert trial.subframes_per_frame == case["subframes_per_frame"]
    print(f"\n{n_cases} random clips: numpy writer bytes == ezc3d bytes")


@pytest.mark.parametrize(
    ("n_frames", "first_frame", "n_markers"),
    [
        (32767, 0, 1),  # POINT:FRAMES at the int16 limit
        (32768, 0, 1),  # ... past it (stored 0x8000); the data ends on a block boundary
        (40000, 25535, 1),  # the last frame is 65535
        (1, 65534, 2),  # first frame 65535 on disk
        (MAX_FRAMES, 0, 1),  # the most a file holds
    ],
)
def test_numpy_writer_equals_ezc3d_near_16_bit_limits(
    tmp_path: Path, n_frames: int, first_frame: int, n_markers: int
) -> None:
    rng = np.random.default_rng(n_frames)
    labels = [f"M{i}" for i in range(n_markers)]
    pts = rng.normal(0.0, 100.0, size=(n_frames, n_markers, 3))
    pts[rng.random((n_frames, n_markers)) < 0.1] = np.nan
    kwargs = {
        "rate_hz": 120.0,
        "start_tc_frame": parse_timecode("09:59:59;29"),
        "start_subframe": 0,
        "subframes_per_frame": 4,
        "subject_prefix": None,
        "first_frame": first_frame,
    }
    mine, ezc = _write_both(tmp_path, "limit", labels, pts, None, **kwargs)
    assert len(mine) == len(ezc) and mine == ezc
    trial = read_c3d(tmp_path / "limit.auto.c3d")
    assert trial.n_frames == n_frames
    np.testing.assert_array_equal(np.isnan(trial.points), np.isnan(pts))


@pytest.mark.slow
def test_numpy_writer_equals_ezc3d_when_rotation_data_start_wraps(tmp_path: Path) -> None:
    """33 markers x 65535 frames: 34.6 MB of frames, past 65535 blocks: ezc3d stores
    ROTATION:DATA_START modulo 65536 (and POINT:FRAMES as 0xFFFF)."""
    rng = np.random.default_rng(1)
    n, m = MAX_FRAMES, 33
    pts = rng.normal(0.0, 100.0, size=(n, m, 3)).astype(np.float32).astype(np.float64)
    pts[rng.random((n, m)) < 0.02] = np.nan
    kwargs = {
        "rate_hz": 120.0,
        "start_tc_frame": None,
        "start_subframe": 0,
        "subframes_per_frame": 4,
        "subject_prefix": "F01",
        "first_frame": 0,
    }
    mine, ezc = _write_both(
        tmp_path, "wrap", [f"M{i}" for i in range(m)], pts, None, **kwargs
    )
    assert mine == ezc


def test_write_c3d_and_write_segment_equal_ezc3d(tmp_path: Path) -> None:
    """The public writers take the numpy path and write what ezc3d writes."""
    pts, _ = _trial_arrays(400)
    res = np.random.default_rng(8).uniform(0.0, 2.0, size=pts.shape[:2])
    src = tmp_path / "take.c3d"
    write_c3d(
        src, LABELS, pts, start_timecode="00:09:59;20", subject_prefix="F01", residuals=res
    )
    tc = parse_timecode("00:09:59;20")
    _, ezc = _write_both(
        tmp_path,
        "take_ref",
        LABELS,
        pts,
        res,
        rate_hz=120.0,
        start_tc_frame=tc,
        start_subframe=0,
        subframes_per_frame=4,
        subject_prefix="F01",
        first_frame=0,
    )
    assert src.read_bytes() == ezc
    trial = read_c3d(src)
    clip = tmp_path / "clip.c3d"
    write_segment(trial, clip, 40, 168, start_tc_frame=tc + 10)
    window = np.asarray(trial.points[40:208])
    _, ezc_clip = _write_both(
        tmp_path,
        "clip_ref",
        list(trial.labels),
        window,
        np.asarray(trial.residuals[40:208], dtype=np.float64),
        rate_hz=trial.rate_hz,
        start_tc_frame=tc + 10,
        start_subframe=0,
        subframes_per_frame=4,
        subject_prefix=None,
        first_frame=0,
    )
    assert clip.read_bytes() == ezc_clip


def test_writer_falls_back_to_ezc3d_when_the_template_check_fails(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A template that does not reproduce ezc3d's check file is refused (with a warning)
    and the file is written through ezc3d: same bytes, just slower."""
    from corpus_tools.io import c3d_write

    real = c3d_write.parse_template

    def broken(blob: bytes) -> c3d_write.C3DTemplate | None:
        tpl = real(blob)
        assert tpl is not None
        offsets = dict(tpl.offsets)
        offsets[("ROTATION", "DATA_START")] += 2  # patch the wrong bytes
        return c3d_write.C3DTemplate(
            tpl.head,
            tpl.data_start_block,
            tpl.n_points,
            tpl.residual_divisor_mm,
            offsets,
            tpl.has_timecode,
        )

    labels = ["FALLBACK_A", "FALLBACK_B"]  # a label set no other test caches
    monkeypatch.setattr(c3d_module, "parse_template", broken)
    c3d_module._template.cache_clear()
    pts = np.random.default_rng(4).normal(0.0, 100.0, size=(50, 2, 3))
    kwargs = {
        "rate_hz": 120.0,
        "start_tc_frame": 1234,
        "start_subframe": 0,
        "subframes_per_frame": 4,
        "subject_prefix": None,
        "first_frame": 0,
    }
    with pytest.warns(RuntimeWarning, match="does not reproduce ezc3d's bytes"):
        mine, ezc = _write_both(tmp_path, "fb", labels, pts, None, **kwargs)
    assert mine == ezc
    assert c3d_module._template(tuple(labels), 120.0, None, True) is None  # cached
    c3d_module._template.cache_clear()


def test_encode_frames_words() -> None:
    """The four words of a point, against values computed by hand."""
    from corpus_tools.io.c3d_write import encode_frames

    divisor = float(np.float32(RESIDUAL_STEP_MM))
    pts = np.array([[[1.0, -2.5, 1e39], [np.nan, 0.0, 0.0], [0.0, 0.0, 0.0]]])
    res = np.array([[2.555, -1.0, 0.005]])  # 255 + 1/2 quanta, a gap, 1/2 quantum
    out = encode_frames(pts, res, divisor)
    assert out.dtype == np.dtype("<f4") and out.shape == (1, 3, 4)
    np.testing.assert_array_equal(out[0, 0], [1.0, -2.5, np.inf, 255 * 256.0])
    np.testing.assert_array_equal(out[0, 1], [0.0, 0.0, 0.0, -1.0])
    np.testing.assert_array_equal(out[0, 2], [0.0, 0.0, 0.0, 0.0])  # valid, residual 0
    with pytest.raises(ValueError, match=r"0\.\.255"):
        encode_frames(pts[:, :1], np.array([[2.57]]), divisor)
