"""Tests for the QC tables and figures (corpus_tools.qc, qc_figures, the qc command).

The data are made here with known answers: record files with chosen numbers, marker
arrays with gaps at chosen frames, and utterances whose lab markers are head-frame
points moved by a known head pose (so the "before" trajectory, the head motion and the
recovered head-frame points have exact expected values).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from corpus_tools import cli
from corpus_tools import products as tables
from corpus_tools.errors import CorpusError
from corpus_tools.headmotion import rigid
from corpus_tools.io.c3d import write_c3d
from corpus_tools.qc import figures as qc_figures
from corpus_tools.qc import measures as qc
from corpus_tools.session.layout import read_layout
from corpus_tools.timecode import MOCAP_FRAME_PERIOD_S

REPO = Path(__file__).resolve().parents[2]
LAYOUT_PATH = REPO / "config" / "layouts" / "atr137.tsv"
LAYOUT = read_layout(LAYOUT_PATH)
FLOAT32_MM = 1e-3  # float32 storage of ~1000 mm lab coordinates: ~6e-5 mm per value


# ----------------------------------------------------------------------------- records


def _segment(uid: str, take: str, tc_in: str, frames: int) -> dict:
    return {
        "utterance_id": uid,
        "speaker": "S",
        "pattern": "full",
        "item_id": uid.rsplit("-", 1)[1],
        "category": "word",
        "take": take,
        "tc_in": tc_in,
        "n_mocap_frames": frames,
    }


def _normalize(uid: str, frames: int, *, rms: float, invalid: dict | None = None) -> dict:
    invalid = invalid or {}
    return {
        "utterance_id": uid,
        "norm_method": "rigid",
        "norm_rms_mm": rms,
        "norm_rms_max_mm": 2 * rms,
        "invalid_frames": sum(invalid.values()),
        "invalid_reasons": invalid,
        "gap_fraction": 0.05,
        "filled_fraction": 0.01,
        "n_mocap_frames": frames,
        "neck_rms_mm": 0.3,
        "neck_invalid_frames": 0,
        "neck_invalid_reasons": {},
    }


def _write(path: Path, data: object) -> Path:
    path.write_text(json.dumps(data), encoding="utf-8")
    return path


def _record_files(tmp_path: Path) -> list[Path]:
    t1 = [_segment("S-full-w002", "t1", "01:00:05;00", 100)]
    t1.append(_segment("S-full-a01", "t1", "01:00:01;00", 200))
    n1 = [
        _normalize(
            "S-full-a01", 200, rms=0.25, invalid={"too_few_refs": 8, "ill_conditioned": 2}
        ),
        _normalize("S-full-w002", 100, rms=0.5),
    ]
    t2 = [_segment("S-full-b01", "t2", "00:59:00;00", 80)]
    n2 = [_normalize("S-full-b01", 80, rms=0.75)]
    face = [
        {
            "utterance_id": "S-full-b01",
            "face_recon_rms_mm": 0.2,
            "face_recon_max_mm": 0.7,
            "face_missing_fraction": 0.0,
        }
    ]
    return [
        _write(tmp_path / "t1.segment.json", t1),
        _write(tmp_path / "t1.normalize.json", n1),
        _write(tmp_path / "t2.segment.json", t2),
        _write(tmp_path / "t2.normalize.json", n2),
        _write(tmp_path / "t2.facemap.json", face),
    ]


def test_utterance_rows_are_merged_in_recording_order(tmp_path: Path) -> None:
    rows = qc.load_utterance_rows(_record_files(tmp_path))
    # take t1 first (a01 before w002 by tc_in, not file order), then t2
    assert [r.utterance_id for r in rows] == ["S-full-a01", "S-full-w002", "S-full-b01"]
    a01, w002, b01 = rows
    assert a01.invalid_frames == 10
    assert a01.invalid_fraction == pytest.approx(10 / 200, abs=1e-12)
    assert a01.reasons_text == "ill_conditioned 2, too_few_refs 8"
    assert w002.reasons_text == ""
    assert (a01.norm_rms_mm, a01.norm_rms_max_mm) == (0.25, 0.5)
    assert b01.face_recon_max_mm == 0.7 and a01.face_recon_max_mm is None
    assert b01.take == "t2" and b01.item_id == "b01"


def test_missing_record_file_names_it(tmp_path: Path) -> None:
    files = _record_files(tmp_path)
    missing = tmp_path / "t3.normalize.json"
    with pytest.raises(CorpusError, match="not found") as info:
        qc.load_utterance_rows([*files, missing])
    assert str(missing) in str(info.value)


def test_record_file_not_json_names_it(tmp_path: Path) -> None:
    files = _record_files(tmp_path)
    files[1].write_text("[{'utterance_id': 'x'", encoding="utf-8")
    with pytest.raises(CorpusError, match="not valid JSON") as info:
        qc.load_utterance_rows(files)
    assert str(files[1]) in str(info.value)


def test_record_without_normalize_part_is_refused(tmp_path: Path) -> None:
    files = _record_files(tmp_path)
    with pytest.raises(CorpusError, match="no normalize record") as info:
        qc.load_utterance_rows([f for f in files if f.name != "t2.normalize.json"])
    assert "S-full-b01" in str(info.value)


def test_records_that_disagree_are_refused(tmp_path: Path) -> None:
    files = _record_files(tmp_path)
    bad = _write(tmp_path / "other.json", [{"utterance_id": "S-full-b01", "take": "t9"}])
    with pytest.raises(CorpusError, match="disagree on take") as info:
        qc.load_utterance_rows([*files, bad])
    assert str(bad) in str(info.value)


def _sync(take: str, drift_ppm: float, duration_s: float) -> dict:
    return {
        "take": take,
        "dat": "tape1",
        "offset_s": 4.5,
        "drift_ppm": drift_ppm,
        "offset_se_s": 2e-6,
        "drift_se_ppm": 0.4,
        "residual_rms_ms": 0.01,
        "windows_used": 6,
        "windows_rejected": 1,
        "confidence": 5.5,
        "coarse_psr": 6.0,
        "window_times_s": [1.0],
        "video_duration_s": duration_s,
    }


def test_sync_rows(tmp_path: Path) -> None:
    paths = [
        _write(tmp_path / "b.json", _sync("t2", -30.0, 3600.0)),
        _write(tmp_path / "a.json", _sync("t1", 40.0, 7.5)),
    ]
    rows = qc.load_sync_rows(paths)
    assert [r.take for r in rows] == ["t1", "t2"]
    # 30 ppm over an hour is 108 ms (3.6 ms per hour per ppm)
    assert rows[1].drift_over_take_ms == pytest.approx(-30 * 3.6, abs=1e-9)
    assert rows[0].windows_rejected == 1 and rows[0].coarse_psr == 6.0
    broken = _sync("t3", 1.0, 1.0)
    del broken["drift_ppm"]
    bad = _write(tmp_path / "c.json", broken)
    with pytest.raises(CorpusError, match="drift_ppm") as info:
        qc.load_sync_rows([bad])
    assert str(bad) in str(info.value)


# --------------------------------------------------------------------------------- gaps


def _gap_arrays() -> tuple[list[str], np.ndarray]:
    """20 frames, markers lip, lip, jaw, cheek with gaps at known places."""
    missing = np.zeros((20, 4), dtype=bool)
    missing[2:5, 0] = True  # 3 frames
    missing[10, 0] = True  # 1 frame
    missing[0:2, 1] = True  # 2 frames at the clip start
    missing[15:20, 3] = True  # 5 frames at the clip end
    return ["lip", "lip", "jaw", "cheek"], missing


def test_region_gap_counts_known_gaps() -> None:
    regions, missing = _gap_arrays()
    filled = np.zeros_like(missing)
    filled[2:5, 0] = filled[10, 0] = True  # the interior gaps were filled
    valid = ~missing | filled
    counts = qc.region_gap_counts(regions, missing, filled, valid)
    assert list(counts) == ["lip", "jaw", "cheek"]
    lip, jaw, cheek = counts["lip"], counts["jaw"], counts["cheek"]
    assert (lip.n_markers, lip.n_samples, lip.raw_missing, lip.n_gaps) == (2, 40, 6, 3)
    assert lip.gap_lengths == ((1, 1), (2, 1), (3, 1))
    assert lip.longest_gap_frames == 3
    assert lip.longest_gap_s == pytest.approx(3 * 1001 / 120000, abs=1e-12)
    assert lip.gaps_up_to(2) == 2
    assert (lip.filled, lip.missing_after) == (4, 2)
    assert lip.raw_gap_fraction == pytest.approx(6 / 40, abs=1e-12)
    assert lip.missing_fraction == pytest.approx(2 / 40, abs=1e-12)
    assert (jaw.n_gaps, jaw.raw_missing, jaw.longest_gap_frames) == (0, 0, 0)
    assert (cheek.n_gaps, cheek.raw_missing, cheek.gap_lengths) == (1, 5, ((5, 1),))
    no_product = qc.region_gap_counts(regions, missing)
    assert no_product["lip"].filled is None and no_product["lip"].filled_fraction is None


def test_gap_counts_add_up_over_utterances() -> None:
    regions, missing = _gap_arrays()
    other = np.zeros((7, 4), dtype=bool)
    other[1:4, 0] = True  # one more 3-frame lip gap
    other[3:5, 2] = True
    total = qc.merge_gap_counts(
        qc.region_gap_counts(regions, missing), qc.region_gap_counts(regions, other)
    )
    # the same counts as one clip holding both, separated by an observed frame
    joined = np.concatenate([missing, np.zeros((1, 4), dtype=bool), other])
    direct = qc.region_gap_counts(regions, joined)
    for region, counts in total.items():
        d = direct[region]
        assert (counts.n_gaps, counts.raw_missing, counts.gap_lengths) == (
            d.n_gaps,
            d.raw_missing,
            d.gap_lengths,
        )
        assert counts.n_samples == d.n_samples - d.n_markers  # minus the separator row
    assert total["lip"].gap_lengths == ((1, 1), (2, 1), (3, 2))


# ------------------------------------------------------------- synthetic utterances


def _utterance(n_frames: int, pattern: str = "full"):
    """Head-frame points (template + articulation), a known head pose, the lab points."""
    lay = LAYOUT.for_pattern(pattern)
    t = np.arange(n_frames) * MOCAP_FRAME_PERIOD_S
    head = lay.template()[None] + np.zeros((n_frames, 1, 3))
    face = np.array([m.role == "face" for m in lay.markers])
    head[:, face, 1] += 3.0 * np.sin(2 * np.pi * 3.0 * t)[:, None]  # speech-like
    yaw_deg = 8.0 * np.sin(2 * np.pi * 0.7 * t + 0.3)
    rot_lab = Rotation.from_euler("x", 90.0, degrees=True)  # lab z up
    rot = (rot_lab * Rotation.from_euler("y", yaw_deg[:, None], degrees=True)).as_matrix()
    trans = np.array([200.0, -300.0, 1400.0]) + np.stack(
        [10.0 * np.sin(2 * np.pi * 0.5 * t), 4.0 * t, np.zeros_like(t)], axis=1
    )
    lab = np.einsum("fij,fmj->fmi", rot, head) + trans[:, None, :]
    return lay, t, head, rot, trans, yaw_deg, lab


def _write_utterance(data_dir: Path, uid: str, n_frames: int, pattern: str):
    """Write the clip C3D, head pose and (face patterns) markers Parquet of one item."""
    lay, t, head, rot, trans, yaw, lab = _utterance(n_frames, pattern)
    item = uid.rsplit("-", 1)[1]
    names = lay.names
    lab = lab.copy()
    gap_col = names.index("lip_lower_mid") if "lip_lower_mid" in names else 0
    lab[5:8, gap_col] = np.nan  # a 3-frame gap
    write_c3d(data_dir / "mocap" / f"{item}.c3d", names, lab, start_timecode="01:00:00;00")
    n = n_frames
    q = rigid.quaternion_wxyz(rot)
    tables.write_table(
        tables.headpose_table(
            uid, t, q, trans, np.full(n, 0.3), np.full(n, 4), np.ones(n, dtype=bool)
        ),
        data_dir / "headpose" / f"{item}.parquet",
    )
    if pattern != "forehead":
        filled = np.zeros((n, len(names)), dtype=bool)
        filled[5:8, gap_col] = True
        tables.write_table(
            tables.markers_table(
                uid,
                names,
                [m.region for m in lay.markers],
                head,
                filled,
                np.ones((n, len(names)), dtype=bool),
                t,
            ),
            data_dir / "markers" / f"{item}.parquet",
        )
    return lay, head, rot, trans, yaw


def _row(uid: str, take: str, frames: int) -> qc.UtteranceRow:
    return qc.UtteranceRow(
        utterance_id=uid,
        item_id=uid.rsplit("-", 1)[1],
        take=take,
        category=None,
        tc_in=None,
        n_mocap_frames=frames,
        norm_rms_mm=0.3,
        norm_rms_max_mm=0.5,
        invalid_frames=0,
        invalid_reasons=(),
        gap_fraction=0.0,
        filled_fraction=0.0,
    )


def test_read_utterance_gaps_and_trajectories(tmp_path: Path) -> None:
    lay, head, rot, trans, yaw = _write_utterance(tmp_path, "S-full-a01", 60, "full")
    data = qc.read_utterance(tmp_path, _row("S-full-a01", "t1", 60), lay, has_markers=True)
    lip = data.gap_counts()["lip"]
    assert (lip.n_gaps, lip.raw_missing, lip.filled, lip.missing_after) == (1, 3, 3, 0)
    assert data.gap_counts()["cheek"].n_gaps == 0

    markers = qc.pick_trajectory_markers(lay)
    assert markers == qc.TRAJECTORY_MARKERS
    traj = qc.trajectories(data, markers)
    cols = [lay.names.index(m) for m in markers]
    # after: the markers product itself; before: lab through the first frame's pose
    assert np.nanmax(np.abs(traj.after_mm - head[:, cols])) < FLOAT32_MM
    expected_before = np.einsum(
        "ji,fmj->fmi", rot[0], head[:, cols] @ rot.transpose(0, 2, 1)
    )
    expected_before += ((trans - trans[0]) @ rot[0])[:, None, :]
    err = np.nanmax(np.abs(traj.before_mm - expected_before))
    assert err < FLOAT32_MM
    assert np.isnan(traj.before_mm[5:8, 0]).all()  # the gap stays a gap before removal
    assert traj.filled[5:8, 0].all() and not traj.filled[:, 1:].any()
    assert np.abs(traj.before_mm[0] - traj.after_mm[0]).max() < FLOAT32_MM
    assert traj.head_motion_mm == pytest.approx(
        float(np.linalg.norm(trans - trans[0], axis=1).max()), abs=1e-6
    )
    motion = qc.relative_head_motion(data.pose, data.utterance_id)
    # yaw about the head's y axis, relative to frame 0; nothing about x or z
    assert np.abs(motion.rotation_deg[:, 1] - (yaw - yaw[0])).max() < 1e-6
    assert np.abs(motion.rotation_deg[:, [0, 2]]).max() < 1e-6
    assert np.abs(motion.translation_mm - (trans - trans[0])).max() < 1e-9


def test_forehead_trajectories_through_the_pose(tmp_path: Path) -> None:
    lay, head, _, _, _ = _write_utterance(tmp_path, "S-forehead-a01", 40, "forehead")
    data = qc.read_utterance(
        tmp_path, _row("S-forehead-a01", "t1", 40), lay, has_markers=False
    )
    markers = qc.pick_trajectory_markers(lay)
    assert markers == lay.names[:3]  # head references: no lip, jaw or cheek marker
    traj = qc.trajectories(data, markers)
    # each frame through its own pose recovers the head-frame points
    ok = np.isfinite(traj.after_mm)
    assert np.abs(traj.after_mm[ok] - head[:, :3][ok]).max() < FLOAT32_MM
    assert data.gap_counts()["forehead"].filled is None  # no markers product


def test_missing_product_names_the_file(tmp_path: Path) -> None:
    lay, *_ = _write_utterance(tmp_path, "S-full-a01", 30, "full")
    (tmp_path / "markers" / "a01.parquet").unlink()
    with pytest.raises(CorpusError, match="markers file") as info:
        qc.read_utterance(tmp_path, _row("S-full-a01", "t1", 30), lay, has_markers=True)
    assert str(tmp_path / "markers" / "a01.parquet") in str(info.value)
    with pytest.raises(CorpusError, match="record says 31") as info:
        qc.read_utterance(tmp_path, _row("S-full-a01", "t1", 31), lay, has_markers=False)
    assert "a01.c3d" in str(info.value)


# ------------------------------------------------------------------ figures, tables


def test_figures_and_tables_are_deterministic(tmp_path: Path) -> None:
    rows = qc.load_utterance_rows(_record_files(tmp_path))
    regions, missing = _gap_arrays()
    counts = list(qc.region_gap_counts(regions, missing, missing, ~missing).values())
    _write_utterance(tmp_path, "S-full-a01", 50, "full")
    lay = LAYOUT.for_pattern("full")
    data = qc.read_utterance(tmp_path, _row("S-full-a01", "t1", 50), lay, has_markers=True)
    traj = qc.trajectories(data, qc.TRAJECTORY_MARKERS)
    motion = qc.relative_head_motion(data.pose, data.utterance_id)
    syncs = qc.load_sync_rows([_write(tmp_path / "s.json", _sync("t1", 40.0, 7.5))])

    def draw(out: Path) -> dict[str, bytes]:
        qc_figures.residuals_figure(rows, out / "r.png", title="r", has_face=True)
        qc_figures.gaps_figure(counts, out / "g.png", title="g", max_gap_frames=11)
        qc_figures.head_motion_figure(motion, out / "h.png", title="h")
        qc_figures.trajectories_figure(traj, out / "t.png", title="t")
        qc_figures.write_normalization_table(rows, out / "n.html", title="n", has_face=True)
        qc_figures.write_gap_table(counts, out / "g.html", title="g", max_gap_frames=11)
        qc_figures.write_sync_table(syncs, out / "s.html", title="s")
        return {p.name: p.read_bytes() for p in sorted(out.iterdir())}

    first, second = draw(tmp_path / "one"), draw(tmp_path / "two")
    assert first == second
    assert len(first) == 7
    for name, data_bytes in first.items():
        if name.endswith(".png"):
            assert data_bytes.startswith(b"\x89PNG\r\n\x1a\n")
            assert b"Software" not in data_bytes
    table = first["n.html"].decode()
    # the a01 row: 10 invalid frames (tinted), residuals as given
    a01 = table[table.index("S-full-a01") : table.index("</tr>", table.index("S-full-a01"))]
    assert ">0.250<" in a01 and ">0.500<" in a01 and ">10<" in a01
    # a01 has invalid frames; every row has 5 % - 1 % = 4 % left missing (> 1 %)
    assert table.count('<tr class="warn">') == 3
    gaps_html = first["g.html"].decode()
    assert gaps_html.count('<tr class="warn">') == 2  # lip 6/40 and cheek 5/20 missing


# ------------------------------------------------------------------------------ command


def _session(tmp_path: Path, pattern: str = "full") -> list[str]:
    """Records, syncs, coverage and products of two utterances; the qc argv."""
    data = tmp_path / "data"
    recs = tmp_path / "records"
    recs.mkdir()
    items = [("a01", "t1", 48, "01:00:01;00"), ("w001", "t2", 36, "01:02:00;00")]
    records = []
    for item, take, frames, tc in items:
        uid = f"S-{pattern}-{item}"
        _write_utterance(data / take, uid, frames, pattern)
        seg = _segment(uid, take, tc, frames)
        seg["pattern"] = pattern
        records.append(_write(recs / f"{take}.segment.json", [seg]))
        norm = _normalize(uid, frames, rms=0.3)
        records.append(_write(recs / f"{take}.normalize.json", [norm]))
    syncs = [_write(tmp_path / f"{t}.json", _sync(t, 40.0, 7.5)) for t in ("t1", "t2")]
    cov = tmp_path / "coverage.tsv"
    cov.write_text(
        "speaker\tpattern\tcategory\tn_inventory\tn_cut\tn_missing\tmissing\n"
        f"S\t{pattern}\tall\t875\t2\t873\t{','.join(f'x{i}' for i in range(873))}\n",
        encoding="utf-8",
    )
    return [
        "qc",
        "--speaker",
        "S",
        "--pattern",
        pattern,
        "--layout",
        str(LAYOUT_PATH),
        "--records",
        *map(str, records),
        "--sync",
        *map(str, syncs),
        "--coverage",
        str(cov),
        "--takes-dir",
        str(data),
        "--out-dir",
        str(tmp_path / "qc"),
    ]


@pytest.mark.parametrize("pattern", ["half", "forehead"])
def test_command_writes_every_output(
    tmp_path: Path, pattern: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from corpus_tools.commands.qc import OUTPUTS

    assert cli.main(_session(tmp_path, pattern)) == 0
    written = sorted(p.name for p in (tmp_path / "qc").iterdir())
    assert written == sorted(OUTPUTS)
    out = capsys.readouterr().out
    assert f"[2/2] S-{pattern}-w001" in out  # progress, one line per utterance
    coverage = (tmp_path / "qc" / "coverage.html").read_text(encoding="utf-8")
    assert "and 833 more" in coverage  # 873 missing, 40 listed


def test_command_bad_input_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = _session(tmp_path)
    bad = tmp_path / "records" / "t1.normalize.json"
    bad.write_text("not json", encoding="utf-8")
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "not valid JSON" in err
    assert not (tmp_path / "qc").exists()  # nothing written


def _take_argv(argv: list[str], take: str, out: Path) -> list[str]:
    """The ``qc-take`` argv of one take of a ``_session`` qc argv."""
    records = argv[argv.index("--records") + 1 : argv.index("--sync")]
    layout = argv[argv.index("--layout") + 1]
    data = str(Path(argv[argv.index("--takes-dir") + 1]) / take)
    pattern = argv[argv.index("--pattern") + 1]
    take_records = [r for r in records if Path(r).name.startswith(f"{take}.")]
    return [
        "qc-take",
        "--speaker",
        "S",
        "--pattern",
        pattern,
        "--take",
        take,
        "--layout",
        layout,
        "--records",
        *take_records,
        "--data-dir",
        data,
        "--out",
        str(out),
    ]


@pytest.mark.parametrize("pattern", ["full", "forehead"])
def test_take_summaries_give_the_same_report(
    tmp_path: Path, pattern: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """Per-take summaries merged by qc == qc reading every utterance itself."""
    from corpus_tools.commands.qc import OUTPUTS
    from corpus_tools.qc import take_summary as qc_summary

    argv = _session(tmp_path, pattern)
    assert cli.main(argv) == 0
    direct = {n: (tmp_path / "qc" / n).read_bytes() for n in OUTPUTS}
    summaries = []
    for take in ("t1", "t2"):
        out = tmp_path / "summaries" / f"{take}.json"
        assert cli.main(_take_argv(argv, take, out)) == 0
        summaries.append(out)
    # the 3-frame lip gap of each utterance is counted once per take
    lay = read_layout(LAYOUT_PATH).for_pattern(pattern)
    gap_region = (
        lay.markers[lay.names.index("lip_lower_mid")].region
        if "lip_lower_mid" in lay.names
        else lay.markers[0].region
    )
    for path in summaries:
        s = qc_summary.read_summary(path)
        assert len(s.utterances) == 1 and s.utterances[0].head_moved_mm > 0
        gaps = {g.region: g for g in s.gaps}
        assert gaps[gap_region].n_gaps == 1 and gaps[gap_region].gap_lengths == ((3, 1),)
    out_dir = tmp_path / "qc2"
    argv2 = [*argv[: argv.index("--out-dir")], "--out-dir", str(out_dir)]
    argv2 += ["--take-summaries", *map(str, summaries)]
    assert cli.main(argv2) == 0
    for name in OUTPUTS:
        if name.endswith(".html"):
            assert (out_dir / name).read_bytes() == direct[name], name
        else:
            assert (out_dir / name).stat().st_size > 0
    assert "figures show" in capsys.readouterr().out


def test_take_summaries_bad_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = _session(tmp_path, "full")
    one = tmp_path / "summaries" / "t1.json"
    assert cli.main(_take_argv(argv, "t1", one)) == 0
    base = [*argv[: argv.index("--out-dir")], "--out-dir", str(tmp_path / "qc")]
    # an utterance of the records (t2's) is in no summary
    assert cli.main([*base, "--take-summaries", str(one)]) == 2
    assert "in no QC take summary" in capsys.readouterr().err
    # the same take twice
    assert cli.main([*base, "--take-summaries", str(one), str(one)]) == 2
    assert "more than one QC take summary" in capsys.readouterr().err
    # not a summary
    junk = tmp_path / "summaries" / "junk.json"
    junk.write_text('{"format": "something else"}', encoding="utf-8")
    assert cli.main([*base, "--take-summaries", str(junk)]) == 2
    err = capsys.readouterr().err
    assert str(junk) in err and "not a QC take summary" in err
    # a take with no utterance in its records
    t9 = _take_argv(argv, "t1", tmp_path / "summaries" / "t9.json")
    t9[t9.index("--take") + 1] = "t9"
    assert cli.main(t9) == 2
    assert "no utterance of take 't9'" in capsys.readouterr().err
    assert (
        not (tmp_path / "qc").exists() and not (tmp_path / "summaries" / "t9.json").exists()
    )
