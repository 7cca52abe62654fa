"""A take with a DV timecode break, probed, synced, planned and cut, against truth.

Ten frames of the sample's take ``full_t1`` are dropped between its first and second
items (tests/tapefaults.py; the other files are the sample's own). The truth is the
generator's clean take: the frames a cut selects by timecode are the clean DV's frames
of those timecodes, and the DAT time of the clean take's frame ``k`` is
``offset_s + (1 + drift_ppm 1e-6) k 1001/30000`` (``truth/session.json``).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import soundfile
from tapefaults import drop_dv_frames, faulty_pattern, read_table, write_table

from corpus_tools.errors import CorpusError
from corpus_tools.io.dv import DV_FRAME_BYTES, read_frame_timecodes
from corpus_tools.segment.clips import clip_paths, segment_take
from corpus_tools.segment.plan import index_by_take, make_plan, plan_json_text, read_plan
from corpus_tools.session.inventory import read_inventory
from corpus_tools.session.probe import probe_take
from corpus_tools.timecode import (
    audio_samples_for_frames,
    format_timecode,
    frame_to_seconds,
    parse_timecode,
)

REPO = Path(__file__).resolve().parents[2]
LAYOUT = REPO / "config" / "layouts" / "atr137.tsv"
INVENTORY = REPO / "config" / "inventory.tsv"
TAKE = "full_t1"
DROP = 10
BOUND_S = 1e-4  # issue 15: audio and mocap at the same instant as before, 0.1 ms


@pytest.fixture(scope="module")
def broken(sample_session: Path, tmp_path_factory) -> dict:
    """The faulty pattern: raw dir, probes and syncs (the faulty take's estimated)."""
    doc = json.loads((sample_session / "truth" / "session.json").read_text())
    truth = next(t for t in doc["takes"] if t["take"] == TAKE)
    truth["drift_ppm"] = next(
        t["drift_ppm"] for t in doc["tapes"] if t["tape"] == truth["tape"]
    )
    work = tmp_path_factory.mktemp("tcbreak")
    raw, dv = faulty_pattern(sample_session, "full", work / "raw", TAKE)
    k = parse_timecode(truth["items"][0]["tc_out"]) - truth["dv_start_frame"] + 4
    drop_dv_frames(sample_session / "full" / "dv" / dv.name, dv, k, DROP)
    probes, syncs, logs = [], [], {}
    for take in read_table(raw / "takes.tsv"):
        name = take["take"]
        probe = probe_take(
            name,
            dv=raw / take["dv"],
            c3d=raw / take["c3d"],
            dat=raw / take["dat"],
            pattern="full",
            layout=LAYOUT,
        )
        probes.append(work / f"{name}.probe.json")
        probes[-1].write_text(json.dumps(probe))
        syncs.append(work / f"{name}.sync.json")
        done = subprocess.run(
            [
                str(Path(sys.executable).parent / "corpus-tools"),
                "sync",
                str(raw / take["dv"]),
                str(raw / take["dat"]),
                "--take",
                name,
                "--out",
                str(syncs[-1]),
            ],
            capture_output=True,
            text=True,
            check=True,
        )
        logs[name] = done.stderr
    return {
        "raw": raw,
        "work": work,
        "truth": truth,
        "k": k,
        "clean_dv": sample_session / "full" / "dv" / dv.name,
        "probes": probes,
        "syncs": syncs,
        "logs": logs,
    }


def _plan(broken: dict):
    return make_plan(
        broken["raw"],
        speaker="SAMPLE",
        pattern="full",
        inventory=read_inventory(INVENTORY),
        probes=index_by_take(broken["probes"], "probe", ("pattern", "dv", "c3d", "dat")),
        syncs=index_by_take(broken["syncs"], "sync", ("offset_s", "drift_ppm")),
    )


def test_probe_reports_the_break_with_its_frame_and_timecodes(broken):
    probe = json.loads(broken["probes"][0].read_text())
    assert probe["take"] == TAKE
    first, k = broken["truth"]["dv_start_frame"], broken["k"]
    assert probe["dv"]["breaks"] == [
        {
            "dv_frame": k,
            "tc_before": format_timecode(first + k - 1),
            "tc_after": format_timecode(first + k + DROP),
            "tc_step_frames": DROP + 1,
            "kind": "forward",
        }
    ]
    assert [r["n_frames"] for r in probe["dv"]["runs"]] == [
        k,
        broken["truth"]["n_video_frames"] - k - DROP,
    ]
    # the C3D trial (one start timecode, continuous) covers both runs whole
    assert [r["c3d_overlap_frames"] for r in probe["dv"]["runs"]] == [
        r["n_frames"] for r in probe["dv"]["runs"]
    ]


def test_sync_places_both_runs_on_the_tape_and_logs_them(broken):
    """The sync command syncs the faulty take as its two runs, on one timecode line,
    one log line per run; the clean take is synced as before (no runs, no jumps)."""
    doc = json.loads(broken["syncs"][0].read_text())
    assert doc["runs_fit"] == "one_line"
    first, k = broken["truth"]["dv_start_frame"], broken["k"]
    assert [r["dv_first_frame"] for r in doc["runs"]] == [0, k]
    assert [j["cause"] for j in doc["jumps"]] == ["timecode"]
    lines = broken["logs"][TAKE].splitlines()
    assert len(lines) == 2
    assert f"timecode run {format_timecode(first + k + DROP)}-" in lines[1]
    clean = json.loads(broken["syncs"][1].read_text())
    assert "runs" not in clean and "jumps" not in clean
    assert broken["logs"]["full_t2"] == ""


def test_cuts_on_both_sides_of_the_break_are_the_frames_of_their_timecodes(broken):
    """Every clip: the clean take's frames of its timecodes byte for byte (so its first
    frame carries tc_in and it has tc_out - tc_in frames), mocap from the trial's frame
    of tc_in, the DAT from the truth's instant of tc_in within 0.1 ms."""
    plan_path = broken["work"] / "plan.json"
    plan_path.write_text(plan_json_text(_plan(broken)))
    plan = read_plan(plan_path)
    entry = next(t for t in plan["takes"] if t["take"] == TAKE)
    out = broken["work"] / "data"
    segment_take(plan, TAKE, broken["raw"], out)
    truth = broken["truth"]
    ratio = 1 + truth["drift_ppm"] * 1e-6
    clean = broken["clean_dv"].read_bytes()
    sides = set()
    for item in entry["items"]:
        tc_in, tc_out = parse_timecode(item["tc_in"]), parse_timecode(item["tc_out"])
        original = tc_in - truth["dv_start_frame"]  # its index in the clean take
        sides.add(original >= broken["k"])
        paths = clip_paths(out, item["item_id"])
        video = paths["video"].read_bytes()
        assert (
            video
            == clean[
                original * DV_FRAME_BYTES : (original + tc_out - tc_in) * DV_FRAME_BYTES
            ]
        ), item["item_id"]
        assert read_frame_timecodes(paths["video"])[0] == tc_in
        assert len(video) == (tc_out - tc_in) * DV_FRAME_BYTES
        assert item["mocap_first_index"] == 4 * (tc_in - truth["c3d_start_frame"])
        true_dat = truth["offset_s"] + ratio * frame_to_seconds(original)
        err_s = item["dat_first_sample"] / 48000 - true_dat
        assert abs(err_s) <= BOUND_S, (item["item_id"], err_s)
        info = soundfile.info(paths["audio"])
        assert info.frames == audio_samples_for_frames(tc_out - tc_in)
    assert sides == {False, True}  # cuts before and after the break


def test_a_cut_across_the_break_is_refused_by_item_and_timecode(broken, tmp_path):
    """The first item's tc_out moved past the break: one line naming cuts.tsv, the
    item, the break's timecodes and the DV file."""
    raw = broken["raw"]
    rows = read_table(raw / "cuts.tsv")
    first, k = broken["truth"]["dv_start_frame"], broken["k"]
    rows[0]["tc_out"] = format_timecode(first + k + DROP + 1)  # one frame past it
    item = rows[0]["item_id"]
    original = (raw / "cuts.tsv").read_text()
    try:
        write_table(raw / "cuts.tsv", rows)
        with pytest.raises(CorpusError) as info:
            _plan(broken)
    finally:
        (raw / "cuts.tsv").write_text(original)
    message = str(info.value)
    assert "\n" not in message
    assert f"item {item}:" in message and "cuts.tsv" in message
    brk = f"{format_timecode(first + k - 1)} -> {format_timecode(first + k + DROP)}"
    assert f"spans the timecode break {brk} before DV frame {k} of " in message
    assert "full_t1.dv" in message


def test_the_qc_sync_table_lists_the_break(broken, tmp_path):
    from corpus_tools.qc import figures as qc_figures
    from corpus_tools.qc import measures as qc

    rows = {r.take: r for r in qc.load_sync_rows(broken["syncs"])}
    first, k = broken["truth"]["dv_start_frame"], broken["k"]
    (line,) = rows[TAKE].jumps
    tape_ms = (1 + broken["truth"]["drift_ppm"] * 1e-6) * frame_to_seconds(DROP) * 1e3
    assert line.startswith(
        f"timecode break at DV frame {k} ({format_timecode(first + k + DROP)}), tape "
        f"{tape_ms:+.2f} ms, timecode off by "
    )
    assert rows["full_t2"].jumps == ()
    qc_figures.write_sync_table(list(rows.values()), tmp_path / "s.html", title="s")
    html = (tmp_path / "s.html").read_text()
    assert "jumps and timecode breaks" in html and line in html
