"""Tests of corpus_tools.cuts and corpus_tools.plan against the sample session's truth.

The plan of a sample pattern is compared with ranges computed independently from
``truth/session.json`` (DV start frame, C3D start frame, tape start and drift); every bad
cut list is written into a copy of the pattern's tables (the raw files stay in place, the
copy links to them) and must be refused with a message naming the file, line and item.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from conftest import truth_plan_inputs
from corpus_tools.cli import main as cli_main
from corpus_tools.errors import CorpusError
from corpus_tools.io.c3d import read_c3d, write_c3d
from corpus_tools.segment.plan import (
    CoverageRow,
    check_coverage,
    coverage_tsv,
    index_by_take,
    make_plan,
    plan_json_text,
    read_coverage,
)
from corpus_tools.session.cutlist import read_cuts, read_takes
from corpus_tools.session.inventory import CATEGORIES, read_inventory
from corpus_tools.session.probe import probe_take
from corpus_tools.timecode import audio_samples_for_frames, format_timecode, parse_timecode

REPO = Path(__file__).resolve().parents[2]
LAYOUT = REPO / "config" / "layouts" / "atr137.tsv"
INVENTORY_PATH = REPO / "config" / "inventory.tsv"
PATTERN = "full"
SPEAKER = "SAMPLE"


@pytest.fixture(scope="module")
def inventory():
    return read_inventory(INVENTORY_PATH)


@pytest.fixture(scope="module")
def truth(sample_session):
    return json.loads((sample_session / "truth" / "session.json").read_text())


@pytest.fixture(scope="module")
def inputs(sample_session, tmp_path_factory):
    """Probe and (truth) sync JSON files of every take of the pattern."""
    out = tmp_path_factory.mktemp("plan-inputs")
    return truth_plan_inputs(sample_session, PATTERN, out, LAYOUT)


def _plan(raw: Path, inventory, probes, syncs):
    return make_plan(
        raw,
        speaker=SPEAKER,
        pattern=PATTERN,
        inventory=inventory,
        probes=index_by_take(probes, "probe", ("pattern", "dv", "c3d", "dat")),
        syncs=index_by_take(syncs, "sync", ("offset_s", "drift_ppm")),
    )


# ------------------------------------------------------------------------- good plan


def test_plan_maps_every_item_as_the_truth_says(sample_session, truth, inventory, inputs):
    plan = _plan(sample_session / PATTERN, inventory, *inputs)
    tape = next(t for t in truth["tapes"] if t["pattern"] == PATTERN)
    ratio = 1 + tape["drift_ppm"] * 1e-6
    by_take = {t["take"]: t for t in truth["takes"] if t["pattern"] == PATTERN}
    n_items = 0
    for take, items in plan.takes:
        t = by_take[take.take]
        assert [i.item_id for i in items] == [i["item_id"] for i in t["items"]]
        for item, true in zip(items, t["items"], strict=True):
            n_items += 1
            tc_in, tc_out = parse_timecode(true["tc_in"]), parse_timecode(true["tc_out"])
            n = tc_out - tc_in
            assert item.utterance_id == f"{SPEAKER}-{PATTERN}-{true['item_id']}"
            assert item.category == true["category"]
            assert (item.tc_in, item.tc_out) == (true["tc_in"], true["tc_out"])
            assert item.n_video_frames == n
            assert item.dv_first_frame == tc_in - t["dv_start_frame"]
            assert item.mocap_first_index == 4 * (tc_in - t["c3d_start_frame"])
            assert item.n_mocap_frames == 4 * n
            assert item.n_audio_samples == audio_samples_for_frames(n) == round(n * 1601.6)
            # DAT sample of the first frame's instant from the tape's own clock model
            t_first = tc_in * 1001 / 30000
            want = (t_first - tape["start_s"]) * 48000 * ratio
            assert abs(item.dat_first_sample - want) < 1e-6  # samples (float rounding)
            assert item.dat == f"dat/{tape['tape']}.wav"
            assert item.duration_s == pytest.approx(n * 1001 / 30000, abs=1e-12)
    assert n_items == 6


def test_plan_json_is_deterministic_and_grouped_by_take(sample_session, inventory, inputs):
    raw = sample_session / PATTERN
    text = plan_json_text(_plan(raw, inventory, *inputs))
    assert text == plan_json_text(_plan(raw, inventory, *inputs))
    doc = json.loads(text)
    assert [t["take"] for t in doc["takes"]] == list(read_takes(raw / "takes.tsv"))
    item = doc["takes"][0]["items"][0]
    for key in (
        "item_id", "utterance_id", "category", "take", "tc_in", "tc_out", "tc_in_frame",
        "n_video_frames", "dv_first_frame", "mocap_first_index", "n_mocap_frames", "dat",
        "dat_first_sample", "n_audio_samples", "sync_offset_s", "sync_drift_ppm",
        "duration_s",
    ):  # fmt: skip
        assert key in item, key


def test_coverage_counts_missing_items(sample_session, inventory, inputs, tmp_path):
    plan = _plan(sample_session / PATTERN, inventory, *inputs)
    cut = {c.item_id for c in read_cuts(sample_session / PATTERN / "cuts.tsv")}
    rows = {r.category: r for r in plan.coverage}
    assert set(rows) == {"all", *CATEGORIES}
    assert rows["all"].n_inventory == len(inventory) == 875
    assert rows["all"].n_cut == len(cut) == 6
    for category in CATEGORIES:
        ids = [i for i, it in inventory.items() if it.category == category]
        r = rows[category]
        assert r.n_inventory == len(ids)
        assert r.n_cut == len(cut & set(ids)) >= 1  # the sample covers every category
        assert list(r.missing) == [i for i in ids if i not in cut]
    assert sum(rows[c].n_missing for c in CATEGORIES) == rows["all"].n_missing == 869
    table = coverage_tsv(plan.coverage).splitlines()
    assert table[0].split("\t")[:6] == [
        "speaker", "pattern", "category", "n_inventory", "n_cut", "n_missing",
    ]  # fmt: skip
    assert table[1].split("\t")[:6] == [SPEAKER, PATTERN, "all", "875", "6", "869"]
    (tmp_path / "coverage.tsv").write_text("\n".join(table) + "\n", encoding="utf-8")
    assert tuple(read_coverage(tmp_path / "coverage.tsv")) == plan.coverage
    (warning,) = check_coverage(plan.coverage, "warn")
    assert "869 of 875 inventory items are not cut" in warning
    with pytest.raises(CorpusError, match=r"869 of 875 .* \(coverage is an error"):
        check_coverage(plan.coverage, "error")


def test_complete_coverage_passes_in_error_mode(sample_session, inputs):
    cut = [c.item_id for c in read_cuts(sample_session / PATTERN / "cuts.tsv")]
    small = {i: it for i, it in read_inventory(INVENTORY_PATH).items() if i in cut}
    plan = _plan(sample_session / PATTERN, small, *inputs)
    assert check_coverage(plan.coverage, "error") == []


def test_cli_writes_plan_and_coverage(sample_session, inputs, tmp_path, capsys):
    probes, syncs = inputs
    out, cov = tmp_path / "plan.json", tmp_path / "coverage.tsv"
    argv = ["plan", "--raw-dir", str(sample_session / PATTERN), "--speaker", SPEAKER]
    argv += ["--pattern", PATTERN, "--inventory", str(INVENTORY_PATH)]
    argv += ["--probe", *map(str, probes), "--sync", *map(str, syncs)]
    argv += ["--out", str(out), "--coverage-out", str(cov)]
    assert cli_main([*argv, "--coverage", "warn"]) == 0
    assert "warning: speaker SAMPLE pattern full: 869 of 875" in capsys.readouterr().err
    assert sum(len(t["items"]) for t in json.loads(out.read_text())["takes"]) == 6
    assert cov.read_text().splitlines()[1].startswith("SAMPLE\tfull\tall\t875\t6\t869\t")
    out.unlink()
    assert cli_main([*argv, "--coverage", "error"]) == 2
    assert "coverage is an error" in capsys.readouterr().err
    assert not out.exists()


# -------------------------------------------------------------------- bad cut lists


@pytest.fixture
def tables(sample_session, tmp_path) -> Path:
    """A pattern directory whose tables are copies and whose media link to the raw ones."""
    raw = sample_session / PATTERN
    copy = tmp_path / PATTERN
    copy.mkdir()
    for name in ("takes.tsv", "cuts.tsv"):
        shutil.copy(raw / name, copy / name)
    for sub in ("dv", "mocap", "dat"):
        (copy / sub).symlink_to(raw / sub, target_is_directory=True)
    return copy


def _rows(path: Path) -> list[list[str]]:
    return [line.split("\t") for line in path.read_text().splitlines()]


def _write(path: Path, rows: list[list[str]]) -> None:
    path.write_text("".join("\t".join(r) + "\n" for r in rows))


def _refused(tables, inventory, inputs, pattern: str, *, item: str | None = None):
    with pytest.raises(CorpusError) as exc:
        _plan(tables, inventory, *inputs)
    assert re.search(pattern, str(exc.value)), str(exc.value)
    return exc.value


# each case: (row edit on cuts.tsv, message, offending line (header = 1), item id)
def _tc(label: str, frames: int) -> str:
    return format_timecode(parse_timecode(label) + frames)


CUT_CASES = {
    "malformed-timecode": (
        lambda r: r[1].__setitem__(2, r[1][2].replace(";", ":")),
        r"tc_in: malformed timecode '\d\d:\d\d:\d\d:\d\d': expected drop-frame",
        2,
    ),
    "dropped-label": (
        lambda r: r[1].__setitem__(2, "01:01:00;00"),
        r"tc_in: timecode '01:01:00;00' does not exist in drop-frame counting",
        2,
    ),
    "tc_out-not-after-tc_in": (
        lambda r: r[1].__setitem__(3, r[1][2]),
        r"tc_out \S+ is not after tc_in \S+",
        2,
    ),
    "unknown-item": (
        lambda r: r[2].__setitem__(0, "zz999"),
        r"unknown item id 'zz999' \(not in the inventory\)",
        3,
    ),
    "bad-item-id": (
        lambda r: r[2].__setitem__(0, "A-01"),
        r"item id 'A-01' is not an inventory id",
        3,
    ),
    "item-cut-twice": (
        lambda r: r[3].__setitem__(0, r[1][0]),
        r"item a01 is cut twice \(first on line 2\)",
        4,
    ),
    "cuts-overlap": (
        lambda r: r[2].__setitem__(2, _tc(r[1][3], -3)),
        r"cuts overlap in take full_t1: w001 .* and a01 .* on line 2 share frames",
        3,
    ),
    "take-missing-from-takes.tsv": (
        lambda r: r[2].__setitem__(1, "full_t9"),
        r"take 'full_t9' is missing from takes.tsv",
        3,
    ),
    "outside-dv-take": (  # starts 20 frames before the take's DV (C3D starts 8 before)
        lambda r: r[1].__setitem__(2, "01:28:23;24"),
        r"cut \[01:28:23;24, \S+\) is outside its DV take .*full_t1.dv, which covers "
        r"\[01:28:24;14, 01:28:33;05\)",
        2,
    ),
    "runs-past-dv-take": (
        lambda r: r[3].__setitem__(3, "01:28:33;20"),
        r"runs past the end of its DV take .*full_t1.dv at 01:28:33;05",
        4,
    ),
    "extra-column": (
        lambda r: [row.append("x") for row in r],
        r"unexpected column\(s\) x",
        1,
    ),
}


@pytest.mark.parametrize("case", sorted(CUT_CASES))
def test_bad_cuts_are_refused_naming_file_line_and_item(case, tables, inventory, inputs):
    edit, message, line = CUT_CASES[case]
    rows = _rows(tables / "cuts.tsv")
    edit(rows)
    _write(tables / "cuts.tsv", rows)
    err = _refused(tables, inventory, inputs, message)
    assert err.path == str(tables / "cuts.tsv")
    assert err.item is not None and err.item.startswith(f"line {line}")
    if line > 1:
        assert err.item == f"line {line}, item {rows[line - 1][0]}"


def test_sample_truth_matches_the_edge_cases(truth):
    """The DV spans used above are the sample's (so the cases stay meaningful)."""
    t1 = next(t for t in truth["takes"] if t["take"] == "full_t1")
    assert t1["dv_start_tc"] == "01:28:24;14"
    assert format_timecode(t1["dv_start_frame"] + t1["n_video_frames"]) == "01:28:33;05"
    assert format_timecode(t1["c3d_start_frame"]) == "01:28:24;06"


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda r: r.append(list(r[1])),
            r"take 'full_t1' listed twice \(first on line 2\)",
        ),
        (lambda r: r[1].__setitem__(1, "dv/full_t1.avi"), r"dv path .* must end with \.dv"),
        (lambda r: r[1].__setitem__(2, "/abs/t1.c3d"), r"must be relative to the pattern"),
        (lambda r: r[1].__setitem__(3, "../dat/x.wav"), r"must be relative to the pattern"),
        (
            lambda r: r[2].__setitem__(1, r[1][1]),
            r"dv file 'dv/full_t1.dv' already belongs",
        ),
        (lambda r: r[1].__setitem__(0, "bad take"), r"take name 'bad take' must match"),
    ],
    ids=["duplicate", "extension", "absolute", "escaping", "shared-dv", "name"],
)
def test_bad_takes_are_refused(edit, message, tables, inventory, inputs):
    rows = _rows(tables / "takes.tsv")
    edit(rows)
    _write(tables / "takes.tsv", rows)
    err = _refused(tables, inventory, inputs, message)
    assert err.path == str(tables / "takes.tsv")
    assert err.item is not None and err.item.startswith("line ")


def test_take_with_cuts_needs_its_probe_and_sync(tables, inventory, inputs):
    probes, syncs = inputs
    with pytest.raises(CorpusError, match="no probe JSON given for take 'full_t2'") as exc:
        _plan(tables, inventory, probes[:1], syncs)
    assert exc.value.path == str(tables / "takes.tsv")
    with pytest.raises(CorpusError, match="no sync JSON given for take 'full_t2'"):
        _plan(tables, inventory, probes, syncs[:1])
    with pytest.raises(CorpusError, match="a second probe for take 'full_t1'"):
        _plan(tables, inventory, [*probes, probes[0]], syncs)


def test_probe_of_another_file_is_refused(tables, inventory, inputs, tmp_path):
    probes, syncs = inputs
    doc = json.loads(probes[0].read_text())
    doc["dv"]["path"] = str(tables / "dv" / "full_t2.dv")
    bad = tmp_path / "bad.probe.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(CorpusError, match=r"the probe read dv .*full_t2\.dv, takes\.tsv"):
        _plan(tables, inventory, [bad, probes[1]], syncs)


def test_cut_outside_its_c3d_trial_is_refused(tables, inventory, inputs):
    """A real shorter C3D: the trial's last 40 video frames cut off, probed for real."""
    probes, syncs = inputs
    mocap = tables / "mocap"
    mocap.unlink()  # replace the link by a directory of our own
    mocap.mkdir()
    raw_mocap = Path(json.loads(probes[0].read_text())["c3d"]["path"]).parent
    for f in raw_mocap.iterdir():
        (mocap / f.name).symlink_to(f)
    (mocap / "full_t1.c3d").unlink()
    src = read_c3d(raw_mocap / "full_t1.c3d")
    keep = src.n_frames - 4 * 40
    write_c3d(
        mocap / "full_t1.c3d",
        src.labels,
        src.points[:keep],
        residuals=src.residuals[:keep],
        start_timecode=format_timecode(src.start_tc_frame),
        subject_prefix=src.subject,
    )
    doc = probe_take(
        "full_t1",
        dv=tables / "dv" / "full_t1.dv",
        c3d=mocap / "full_t1.c3d",
        dat=tables / "dat" / "full_tape1.wav",
        pattern=PATTERN,
        layout=LAYOUT,
    )
    short = tables.parent / "short.probe.json"
    short.write_text(json.dumps(doc))
    end = format_timecode(src.start_tc_frame + keep // 4)
    tc_in, tc_out = _rows(tables / "cuts.tsv")[3][2:4]  # s001, the take's last cut
    err = _refused(
        tables,
        inventory,
        ([short, probes[1]], syncs),
        rf"cut \[{tc_in}, {tc_out}\) is outside its C3D trial .*full_t1.c3d, "
        rf"which fully covers \[01:28:24;06, {end}\)",
    )
    assert err.path == str(tables / "cuts.tsv") and err.item == "line 4, item s001"


def test_cut_outside_its_dat_tape_is_refused(tables, inventory, inputs, tmp_path):
    probes, syncs = inputs
    doc = json.loads(syncs[1].read_text())
    doc["offset_s"] = 1000.0  # far past the tape's end: take 2's first item runs off it
    bad = tmp_path / "late.sync.json"
    bad.write_text(json.dumps(doc))
    err = _refused(
        tables,
        inventory,
        (probes, [syncs[0], bad]),
        r"cut \[\S+, \S+\) maps to DAT samples \[\d+\.\d, \d+\.\d\) through the sync "
        r"model, outside its tape dat/full_tape1.wav of \d+ samples",
    )
    assert err.path == str(tables / "cuts.tsv") and err.item == "line 5, item da01"


def test_sync_against_another_tape_is_refused(tables, inventory, inputs, tmp_path):
    probes, syncs = inputs
    doc = json.loads(syncs[0].read_text())
    doc["dat"] = "half_tape1"
    bad = tmp_path / "other.sync.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(CorpusError, match=r"against tape 'half_tape1', takes\.tsv"):
        _plan(tables, inventory, probes, [bad, syncs[1]])


def test_a_jump_in_the_lag_line_cuts_each_item_from_its_segment(
    tables, inventory, inputs, tmp_path
):
    """A sync with a 50 ms jump (a DAT dropout) between a take's first two items: the
    first is cut as before, the second 50 ms later on the tape; a jump inside the first
    item refuses it by name, with the jump's time."""
    probes, syncs = inputs
    plan = _plan(tables, inventory, probes, syncs)
    take, items = plan.takes[0]
    a, b = items[0], items[1]
    frame = 1001 / 30000
    t_a_end = (a.dv_first_frame + a.n_video_frames) * frame
    t_b = b.dv_first_frame * frame
    k = next(
        i for i, s in enumerate(syncs) if json.loads(s.read_text())["take"] == take.take
    )
    doc = json.loads(syncs[k].read_text())
    jump = {
        "located_within_s": 1 / 48000,
        "size_s": 0.05,
        "offset_s": doc["offset_s"] + 0.05,
    }
    doc["jumps"] = [dict(jump, t_video_s=(t_a_end + t_b) / 2)]
    between = tmp_path / "between.sync.json"
    between.write_text(json.dumps(doc))
    moved = [between if i == k else s for i, s in enumerate(syncs)]
    _, items2 = _plan(tables, inventory, probes, moved).takes[0]
    assert items2[0].dat_first_sample == a.dat_first_sample
    assert abs(items2[1].dat_first_sample - (b.dat_first_sample + 0.05 * 48000)) < 1e-6
    doc["jumps"] = [dict(jump, t_video_s=a.dv_first_frame * frame + 0.1)]
    inside = tmp_path / "inside.sync.json"
    inside.write_text(json.dumps(doc))
    err = _refused(
        tables,
        inventory,
        (probes, [inside if i == k else s for i, s in enumerate(syncs)]),
        r"cut \[\S+, \S+\) spans a jump of 50\.0 ms in the DAT's lag line at video "
        rf"time {a.dv_first_frame * frame + 0.1:.4f} s",
    )
    assert err.item.endswith(f"item {a.item_id}")


def test_timecode_label_round_trip_of_cuts(sample_session):
    cuts = read_cuts(sample_session / PATTERN / "cuts.tsv")
    frames = np.array([(c.tc_in_frame, c.tc_out_frame) for c in cuts])
    assert (frames[:, 1] > frames[:, 0]).all()
    assert [format_timecode(c.tc_in_frame) for c in cuts] == [c.tc_in for c in cuts]


def test_a_take_with_a_timecode_break_maps_cuts_through_the_frames_own_timecodes():
    from corpus_tools.segment.plan import _dv_first_frame
    from corpus_tools.session.cutlist import Cut

    runs = [(0, 108000, 100), (100, 120000, 50)]  # a break after DV frame 99
    dv_doc = {
        "path": "dv/t.dv",
        "runs": [
            {
                "dv_first_frame": a,
                "tc_first_frame": tc,
                "n_frames": n,
                "tc_first": format_timecode(tc),
                "tc_end": format_timecode(tc + n),
            }
            for a, tc, n in runs
        ],
    }

    def cut(tc_in: int, tc_out: int) -> Cut:
        return Cut(
            "a01", "t", format_timecode(tc_in), format_timecode(tc_out), tc_in, tc_out, 2
        )

    assert _dv_first_frame(cut(108010, 108090), dv_doc, "line 2", Path("c")) == 10
    assert _dv_first_frame(cut(120005, 120050), dv_doc, "line 2", Path("c")) == 105
    brk = (
        f"the timecode break {format_timecode(108099)} -> {format_timecode(120000)} "
        "before DV frame 100 of dv/t.dv"
    )
    with pytest.raises(CorpusError, match=f"spans {brk}: its frames are not one"):
        _dv_first_frame(cut(108090, 108110), dv_doc, "line 2", Path("c"))
    with pytest.raises(
        CorpusError, match=f"^c: line 2: .* lies in the frames missing at {brk}$"
    ):
        _dv_first_frame(cut(110000, 110010), dv_doc, "line 2", Path("c"))
    with pytest.raises(CorpusError, match=f"spans {brk}: its frames"):
        _dv_first_frame(cut(110000, 120010), dv_doc, "line 2", Path("c"))
    with pytest.raises(CorpusError, match=r"outside its DV take dv/t.dv, which covers"):
        _dv_first_frame(cut(130000, 130010), dv_doc, "line 2", Path("c"))
    # a restart whose labels repeat: the cut list cannot say which frames are meant
    dv_doc["runs"][1] |= {"tc_first_frame": 108050, "tc_first": format_timecode(108050)}
    with pytest.raises(CorpusError, match=r"occurs 2 times .*\(DV frames 60, 110: the"):
        _dv_first_frame(cut(108060, 108070), dv_doc, "line 2", Path("c"))


def test_coverage_table_is_read_back(tmp_path: Path) -> None:
    """A hand-written coverage table: counts and missing ids as written, an empty
    ``missing`` field as no ids, a non-integer count refused with its line."""
    path = tmp_path / "coverage.tsv"
    path.write_text(
        "speaker\tpattern\tcategory\tn_inventory\tn_cut\tn_missing\tmissing\n"
        "S\tfull\tall\t4\t2\t2\ta02,w003\n"
        "S\tfull\tword\t2\t2\t0\t\n",
        encoding="utf-8",
    )
    rows = read_coverage(path)
    assert rows[0] == CoverageRow("S", "full", "all", 4, 2, 2, ("a02", "w003"))
    assert rows[1].missing == ()
    path.write_text(path.read_text().replace("\t2\t0\t", "\t2\tnone\t"))
    with pytest.raises(CorpusError, match=r"line 3: n_inventory, n_cut and n_missing"):
        read_coverage(path)
