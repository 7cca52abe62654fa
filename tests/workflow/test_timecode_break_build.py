"""A DV timecode break through the workflow: the sample build, one take faulted, rebuilt.

Reuses the shared sample build (``conftest.sample_build``): a hard-linked copy of it has
ten frames of take ``full_t1`` dropped between its first two items (tests/tapefaults.py),
and Snakemake re-runs what depends on that DV (probe, sync, the tape fit, plan, segment)
up to the take's clips. Measured against the clean build and the generator's truth: the
video and mocap clips are the clean build's bytes (the frames of the same timecodes), the
sync of both runs lies within 0.1 ms of the truth, and the probe's and sync's logs and
the tape fit name the break.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
import yaml
from tapefaults import drop_dv_frames

from conftest import linked_copy, run_snakemake
from corpus_tools.timecode import format_timecode, frame_to_seconds, parse_timecode

pytestmark = pytest.mark.slow

TAKE, PATTERN, DROP = "full_t1", "full", 10
BOUND_S = 1e-4


@pytest.fixture(scope="module")
def rebuilt(sample_build: Path, tmp_path_factory) -> dict:
    work = tmp_path_factory.mktemp("tcbreak-build") / "wf"
    linked_copy(sample_build, work)
    spk = yaml.safe_load((work / "config/speakers/SAMPLE.yaml").read_text())
    raw = work / spk["raw"]
    truth_doc = json.loads((raw / "truth" / "session.json").read_text())
    truth = next(t for t in truth_doc["takes"] if t["take"] == TAKE)
    truth["drift_ppm"] = next(
        t["drift_ppm"] for t in truth_doc["tapes"] if t["tape"] == truth["tape"]
    )
    dv = raw / PATTERN / "dv" / f"{TAKE}.dv"
    clean = work.parent / "clean.dv"
    shutil.copyfile(dv, clean)
    k = parse_timecode(truth["items"][0]["tc_out"]) - truth["dv_start_frame"] + 4
    dv.unlink()
    drop_dv_frames(clean, dv, k, DROP)
    seg = f"results/SAMPLE/{PATTERN}/records/{TAKE}.segment.json"
    tape = f"results/SAMPLE/{PATTERN}/sync/tape/{truth['tape']}.json"
    result = run_snakemake(work, "-c2", seg, tape)
    assert result.returncode == 0, result.stderr[-4000:]
    return {"work": work, "clean_build": sample_build, "truth": truth, "k": k}


def test_the_take_with_dropped_frames_is_cut_as_the_clean_one(rebuilt):
    work, clean = rebuilt["work"], rebuilt["clean_build"]
    data = f"results/takes/SAMPLE/{PATTERN}/{TAKE}"
    record = f"results/SAMPLE/{PATTERN}/records/{TAKE}.segment.json"
    items = json.loads((work / record).read_text())
    after = rebuilt["truth"]["dv_start_frame"] + rebuilt["k"] + DROP
    assert {parse_timecode(it["tc_in"]) >= after for it in items} == {False, True}
    for it in items:
        for kind, ext in (("video", "dv"), ("mocap", "c3d")):
            path = f"{data}/{kind}/{it['item_id']}.{ext}"
            assert (work / path).read_bytes() == (clean / path).read_bytes(), path
            assert not os.path.samefile(work / path, clean / path)  # really rewritten


def test_both_runs_sync_to_the_truth_and_the_logs_name_the_break(rebuilt):
    work, truth, k = rebuilt["work"], rebuilt["truth"], rebuilt["k"]
    sync = json.loads((work / f"results/SAMPLE/{PATTERN}/sync/{TAKE}.json").read_text())
    assert sync["runs_fit"] == "one_line"
    ratio = 1 + truth["drift_ppm"] * 1e-6
    for run, original in zip(sync["runs"], (0, k + DROP), strict=True):
        err = run["offset_s"] - (truth["offset_s"] + ratio * frame_to_seconds(original))
        assert abs(err) <= BOUND_S, (run, err)
    first = truth["dv_start_frame"]
    brk = f"{format_timecode(first + k - 1)} -> {format_timecode(first + k + DROP)}"
    probe_log = (work / f"logs/SAMPLE/{PATTERN}/probe/{TAKE}.log").read_text()
    assert f"timecode break before DV frame {k}: {brk} ({DROP} frame(s) missing)" in (
        probe_log
    )
    sync_log = (work / f"logs/SAMPLE/{PATTERN}/sync/{TAKE}.log").read_text()
    assert sync_log.count("timecode run ") == 2
    tape = json.loads(
        (work / f"results/SAMPLE/{PATTERN}/sync/tape/{truth['tape']}.json").read_text()
    )
    assert tape["n_flagged"] == 0
    assert abs(tape["drift_ppm"] - truth["drift_ppm"]) <= 3 * tape["drift_se_ppm"]
