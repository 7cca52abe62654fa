"""Tests of corpus_tools.probe: what a take probe reports, and every refusal it owes a user.

Bad files are made in tmp_path from small good ones (a 20-frame DV, a 2 s WAV, a C3D of
the forehead pattern); the last test reads back the sample session against its truth.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from conftest import SAMPLE_PATTERNS, render_test_pattern
from corpus_tools.cli import main as cli_main
from corpus_tools.errors import CorpusError
from corpus_tools.io import dv
from corpus_tools.io.c3d import write_c3d
from corpus_tools.session.layout import read_layout
from corpus_tools.session.probe import (
    check_kind,
    pattern_from_path,
    probe_file,
    probe_take,
    sniff_kind,
    timecode_runs,
)
from corpus_tools.timecode import audio_samples_for_frames, format_timecode, parse_timecode

REPO = Path(__file__).resolve().parents[2]
LAYOUT = REPO / "config" / "layouts" / "atr137.tsv"
DV_START = "00:10:00;00"
N_FRAMES = 20
PRE_FRAMES = 2  # the C3D starts 2 video frames before the DV
FOREHEAD = ("forehead_l_1", "forehead_r_1", "forehead_l_2", "forehead_r_2")


def _c3d(path: Path, *, start: str | None, labels=FOREHEAD, rate_hz=120.0, spf=4):
    rng = np.random.default_rng(5)
    points = rng.normal(size=(4 * 24, len(labels), 3)) * 20.0
    write_c3d(
        path,
        labels,
        points,
        rate_hz=rate_hz,
        start_timecode=start,
        subject_prefix="F01",
        subframes_per_frame=spf,
    )


@pytest.fixture(scope="module")
def raw(tmp_path_factory) -> Path:
    """A raw pattern directory ``<raw>/forehead`` with one good take ``t1``."""
    root = tmp_path_factory.mktemp("raw") / "forehead"
    for d in ("dv", "mocap", "dat"):
        (root / d).mkdir(parents=True)
    rng = np.random.default_rng(1)
    audio = rng.integers(-3000, 3000, (audio_samples_for_frames(N_FRAMES), 2)).astype(
        np.int16
    )
    frames = (render_test_pattern(k) for k in range(N_FRAMES))
    dv.write_dv(root / "dv" / "t1.dv", frames, audio, DV_START, n_frames=N_FRAMES)
    start = format_timecode(parse_timecode(DV_START) - PRE_FRAMES)
    _c3d(root / "mocap" / "t1.c3d", start=start)
    tape = rng.integers(-3000, 3000, (96000, 2)).astype(np.int16)
    sf.write(root / "dat" / "tape1.wav", tape, 48000, subtype="PCM_16")
    return root


def _take(raw: Path, **replace: Path) -> dict:
    files = {
        "dv": raw / "dv" / "t1.dv",
        "c3d": raw / "mocap" / "t1.c3d",
        "dat": raw / "dat" / "tape1.wav",
    }
    files.update(replace)
    return probe_take("t1", pattern="forehead", layout=LAYOUT, **files)


# ----------------------------------------------------------------------------- good take


def test_take_probe_reports_the_files_and_their_overlap(raw):
    doc = _take(raw)
    first = parse_timecode(DV_START)
    assert doc["take"] == "t1" and doc["pattern"] == "forehead"
    assert doc["dv"]["n_frames"] == N_FRAMES
    assert doc["dv"]["first_timecode"] == DV_START
    assert doc["dv"]["frame_rate"] == "30000/1001"
    assert doc["dv"]["runs"] == [
        {
            "dv_first_frame": 0,
            "tc_first_frame": first,
            "n_frames": N_FRAMES,
            "tc_first": DV_START,
            "tc_end": format_timecode(first + N_FRAMES),
            "c3d_overlap_frames": N_FRAMES,  # the C3D covers the whole DV run
        }
    ]
    assert doc["dv"]["breaks"] == []
    c3d = doc["c3d"]
    assert c3d["start_tc_frame"] == first - PRE_FRAMES
    assert c3d["subframes_per_frame"] == 4 and c3d["rate_hz"] == 120.0
    assert c3d["labels"] == list(FOREHEAD) and c3d["subject"] == "F01"
    assert c3d["missing"] == []
    assert doc["dat"]["rate_hz"] == 48000 and doc["dat"]["n_samples"] == 96000
    # DV covers [first, first + 20), C3D [first - 2, first + 22): the overlap is the DV
    assert doc["overlap"]["tc_first_frame"] == first
    assert doc["overlap"]["n_frames"] == N_FRAMES
    json.dumps(doc)  # JSON-ready


def test_take_probe_is_deterministic(raw):
    assert json.dumps(_take(raw)) == json.dumps(_take(raw))


def test_timecode_runs_split_at_breaks():
    tc = np.array([10, 11, 12, 50, 51, 2589407, 0, 1])
    assert timecode_runs(tc) == [
        {"dv_first_frame": 0, "tc_first_frame": 10, "n_frames": 3},
        {"dv_first_frame": 3, "tc_first_frame": 50, "n_frames": 2},
        {"dv_first_frame": 5, "tc_first_frame": 2589407, "n_frames": 3},  # midnight
    ]


def test_pattern_from_the_raw_layout(raw, tmp_path):
    assert pattern_from_path(raw / "mocap" / "t1.c3d") == "forehead"
    assert probe_file(raw / "mocap" / "t1.c3d", layout=LAYOUT)["pattern"] == "forehead"
    loose = tmp_path / "t1.c3d"
    shutil.copy(raw / "mocap" / "t1.c3d", loose)
    assert pattern_from_path(loose) is None
    with pytest.raises(CorpusError, match="give --pattern") as exc:
        probe_file(loose, layout=LAYOUT)
    assert exc.value.path == str(loose)
    assert probe_file(loose, pattern="forehead", layout=LAYOUT)["kind"] == "c3d"


def test_kinds_by_content(raw):
    assert sniff_kind(raw / "dv" / "t1.dv") == "dv"
    assert sniff_kind(raw / "mocap" / "t1.c3d") == "c3d"
    assert sniff_kind(raw / "dat" / "tape1.wav") == "dat"
    for name, kind in (
        ("dv/t1.dv", "dv"),
        ("mocap/t1.c3d", "c3d"),
        ("dat/tape1.wav", "dat"),
    ):
        assert check_kind(raw / name) == kind
        assert probe_file(raw / name, layout=LAYOUT)["kind"] == kind


# ------------------------------------------------------------------------------ refusals


def test_refuses_dv_cut_mid_frame(raw, tmp_path):
    bad = tmp_path / "t1.dv"
    bad.write_bytes((raw / "dv" / "t1.dv").read_bytes()[: 5 * 120000 + 7000])
    with pytest.raises(CorpusError, match="cut mid-frame: 7000 bytes") as exc:
        _take(raw, dv=bad)
    assert exc.value.path == str(bad)


def test_refuses_pal_dv(raw, tmp_path):
    pal = tmp_path / "pal.dv"
    subprocess.run(
        [dv._ffmpeg(), "-loglevel", "error", "-f", "lavfi", "-i",
         "testsrc=size=720x576:rate=25", "-f", "lavfi", "-i", "sine=r=48000",
         "-frames:v", "3", "-target", "pal-dv", str(pal)],
        check=True,
    )  # fmt: skip
    with pytest.raises(CorpusError, match="PAL DV, expected NTSC") as exc:
        _take(raw, dv=pal)
    assert exc.value.path == str(pal)


@pytest.mark.parametrize(
    ("rate", "subtype", "message"),
    [
        (44100, "PCM_16", "sample rate is 44100 Hz, expected 48000 Hz"),
        (48000, "PCM_24", r"sample format is .*PCM_24.*expected PCM_16"),
    ],
)
def test_refuses_dat_at_44k_or_24_bit(raw, tmp_path, rate, subtype, message):
    bad = tmp_path / "tape.wav"
    sf.write(bad, np.zeros((rate, 2), np.int16), rate, subtype=subtype)
    with pytest.raises(CorpusError, match=message) as exc:
        _take(raw, dat=bad)
    assert exc.value.path == str(bad)


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"labels": FOREHEAD[:3]}, "head reference marker.* missing: forehead_r_2"),
        ({"rate_hz": 100.0}, "rate 100 Hz, expected 120 Hz"),
        ({"start": None}, "no TIMECODE group"),
        ({"spf": 5}, r"SUBFRAMESPERFRAME is 5, but 120 Hz / 29.97 fps = 4"),
    ],
    ids=["no-head-ref", "100Hz", "no-timecode", "5-subframes"],
)
def test_refuses_bad_c3d(raw, tmp_path, kw, message):
    bad = tmp_path / "t1.c3d"
    args = {"start": format_timecode(parse_timecode(DV_START) - PRE_FRAMES), **kw}
    _c3d(bad, **args)
    with pytest.raises(CorpusError, match=message) as exc:
        _take(raw, c3d=bad)
    assert exc.value.path == str(bad)


def test_refuses_c3d_that_misses_the_dv_take(raw, tmp_path):
    bad = tmp_path / "t1.c3d"
    _c3d(bad, start="00:20:00;00")  # ten minutes after the DV take
    with pytest.raises(CorpusError, match="does not overlap the DV take") as exc:
        _take(raw, c3d=bad)
    assert exc.value.path == str(bad)
    assert "00:20:00;00" in str(exc.value) and DV_START in str(exc.value)


@pytest.mark.parametrize(
    ("name", "column", "message"),
    [
        ("t1.dv", "dv", "not a DV file"),
        ("t1.c3d", "c3d", "not a C3D file"),
        ("tape.wav", "dat", "not a readable WAV file"),
    ],
)
def test_refuses_text_named_like_raw_files(raw, tmp_path, name, column, message):
    bad = tmp_path / name
    bad.write_text("take\tdv\tc3d\tdat\nthis is a table, not a recording\n" * 40)
    with pytest.raises(CorpusError, match=message) as exc:
        _take(raw, **{column: bad})
    assert exc.value.path == str(bad)
    with pytest.raises(CorpusError, match=message):
        probe_file(bad, pattern="forehead", layout=LAYOUT)


@pytest.mark.parametrize(
    ("src", "name", "message"),
    [
        ("dat/tape1.wav", "t1.dv", "expected an NTSC DV file, the content is a WAV file"),
        ("dv/t1.dv", "t1.c3d", "expected a C3D file, the content is an NTSC DV file"),
        ("mocap/t1.c3d", "tape.wav", "expected a WAV file, the content is a C3D file"),
    ],
)
def test_refuses_file_that_is_not_what_its_extension_says(
    raw, tmp_path, src, name, message
):
    bad = tmp_path / name
    shutil.copy(raw / src, bad)
    with pytest.raises(CorpusError, match=message) as exc:
        probe_file(bad, pattern="forehead", layout=LAYOUT)
    assert exc.value.path == str(bad)


# ---------------------------------------------------------------------------------- CLI


def test_cli_file_and_take_modes(raw, tmp_path, capsys):
    assert cli_main(["probe", str(raw / "dat" / "tape1.wav")]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["kind"] == "dat" and doc["n_samples"] == 96000
    out = tmp_path / "probe" / "t1.json"
    argv = ["probe", "--take", "t1", "--pattern", "forehead", "--layout", str(LAYOUT)]
    argv += ["--dv", str(raw / "dv" / "t1.dv"), "--c3d", str(raw / "mocap" / "t1.c3d")]
    argv += ["--dat", str(raw / "dat" / "tape1.wav"), "--out", str(out)]
    assert cli_main(argv) == 0
    assert json.loads(out.read_text()) == json.loads(json.dumps(_take(raw)))


def test_cli_refusal_names_the_file(tmp_path, capsys):
    bad = tmp_path / "t1.dv"
    bad.write_text("not video\n" * 100)
    assert cli_main(["probe", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "not a DV file" in err


# ------------------------------------------------------------------------ sample session


def test_layout_head_refs_are_forehead_markers():
    """The fixture's C3Ds rely on the forehead pattern being the four head references."""
    forehead = read_layout(LAYOUT).for_pattern("forehead")
    assert forehead.names == FOREHEAD
    assert forehead.names_with_role("head_ref") == FOREHEAD


def test_probe_reads_back_what_the_sample_wrote(sample_session):
    truth = json.loads((sample_session / "truth" / "session.json").read_text())
    layout = read_layout(LAYOUT)
    tapes = {t["tape"]: t for t in truth["tapes"]}
    assert sorted({t["pattern"] for t in truth["takes"]}) == sorted(SAMPLE_PATTERNS)
    for take in truth["takes"]:
        pattern, name = take["pattern"], take["take"]
        raw = sample_session / pattern
        tape = tapes[take["tape"]]
        doc = probe_take(
            name,
            dv=raw / "dv" / f"{name}.dv",
            c3d=raw / "mocap" / f"{name}.c3d",
            dat=sample_session / tape["file"],
            pattern=pattern,
            layout=LAYOUT,
        )
        dv_doc, c3d, dat = doc["dv"], doc["c3d"], doc["dat"]
        assert dv_doc["first_timecode"] == take["dv_start_tc"]
        assert dv_doc["first_tc_frame"] == take["dv_start_frame"]
        assert dv_doc["n_frames"] == take["n_video_frames"]
        assert dv_doc["discontinuities"] == []
        assert (dv_doc["audio_rate_hz"], dv_doc["audio_channels"]) == (48000, 2)
        assert dv_doc["frame_rate"] == "30000/1001"
        assert c3d["start_timecode"] == take["c3d_start_tc"]
        assert c3d["start_tc_frame"] == take["c3d_start_frame"]
        assert c3d["n_frames"] == take["n_mocap_frames"]
        assert (c3d["rate_hz"], c3d["subframes_per_frame"]) == (120.0, 4)
        assert c3d["subject"] == truth["speaker"]
        # label set per pattern: exactly the layout's markers of that pattern
        assert sorted(c3d["labels"]) == sorted(layout.for_pattern(pattern).names)
        assert c3d["missing"] == [] and c3d["extra"] == []
        assert (dat["rate_hz"], dat["channels"], dat["subtype"]) == (48000, 2, "PCM_16")
        assert dat["n_samples"] == tape["n_samples"]
        # the C3D starts pre_frames before the DV and ends post_frames after it
        assert doc["overlap"]["tc_first_frame"] == take["dv_start_frame"]
        assert doc["overlap"]["n_frames"] == take["n_video_frames"]
        assert take["n_mocap_frames"] == 4 * (
            take["n_video_frames"] + take["pre_frames"] + take["post_frames"]
        )
