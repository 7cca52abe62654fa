"""A raw session without ``cuts.tsv``: `snakemake -c2` cuts it from proposals.

One build: the sample session (with its ``script.tsv``) copied, its cut lists deleted,
built by a speaker config that points at it. The release's clips are measured against
the generator's truth readings (the truth the proposer never saw): every valid reading
is an utterance whose frames hold its true speech within the rolls, no skipped prompt is
invented, ``corpus-tools verify`` passes, and the index says which cuts were proposed.
A reviewed list then replaces the proposals of its takes, and an edit of one of its rows
re-runs that take alone.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml

from conftest import SAMPLE_PATTERNS, copy_workflow, planned_jobs, run_snakemake
from corpus_tools.timecode import format_timecode, parse_timecode

pytestmark = pytest.mark.slow

FRAME_S = 1001 / 30000
PRE, POST = 0.15, 0.2


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle, delimiter="\t"))


@pytest.fixture(scope="module")
def build(sample_session, tmp_path_factory):
    """The workflow on the sample session minus its cut lists (hard links, read-only)."""
    root = tmp_path_factory.mktemp("propose-build")
    raw = root / "raw"
    shutil.copytree(sample_session, raw, copy_function=os.link)
    for pattern in SAMPLE_PATTERNS:
        (raw / pattern / "cuts.tsv").unlink()
        assert (raw / pattern / "script.tsv").is_file()
    work = copy_workflow(root / "wf")
    spk = {
        "id": "P01",
        "raw": str(raw),
        "patterns": list(SAMPLE_PATTERNS),
        "layout": "config/layouts/atr137.tsv",
        "coverage": "warn",
        "propose": {"pre_roll_s": PRE, "post_roll_s": POST},
    }
    (work / "config/speakers/P01.yaml").write_text(yaml.safe_dump(spk))
    cfg = yaml.safe_load((work / "config/config.yaml").read_text())
    cfg["speakers"] = ["P01"]
    cfg["corpus"]["version"] = "0.0.1-proposed"
    (work / "config/config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    result = run_snakemake(work, "-c2")
    assert result.returncode == 0, result.stderr[-4000:]
    (release,) = (work / "corpus").iterdir()
    return work, raw, release


def test_release_clips_hold_the_true_speech(build):
    """Every valid reading is an utterance; its frames hold the true speech and reach
    no further than the rolls (plus the rounding to a frame, plus 40 ms of error)."""
    work, raw, release = build
    index = pq.read_table(release / "data" / "utterances.parquet").to_pylist()
    by_id = {row["utterance_id"]: row for row in index}
    n_valid = 0
    for pattern in SAMPLE_PATTERNS:
        for truth in _rows(raw / "truth" / pattern / "readings.tsv"):
            uid = f"P01-{pattern}-{truth['item_id']}"
            if truth["kind"] == "skipped" and not any(
                r["item_id"] == truth["item_id"] and r["kind"] != "skipped"
                for r in _rows(raw / "truth" / pattern / "readings.tsv")
            ):
                assert uid not in by_id, uid  # never invented
                continue
            if truth["valid"] != "1":
                continue
            n_valid += 1
            row = by_id[uid]
            probe = json.loads(
                (work / f"results/P01/{pattern}/probe/{truth['take']}.json").read_text()
            )
            tc0 = probe["dv"]["runs"][0]["tc_first_frame"]
            t_in = (parse_timecode(row["tc_in"]) - tc0) * FRAME_S
            t_out = (parse_timecode(row["tc_out"]) - tc0) * FRAME_S
            on, off = float(truth["onset_s"]), float(truth["offset_s"])
            assert t_in <= on and off <= t_out, (uid, t_in, on, off, t_out)
            assert on - t_in <= PRE + FRAME_S + 0.04, (uid, on - t_in)
            assert t_out - off <= POST + FRAME_S + 0.04, (uid, t_out - off)
            assert row["cut_proposed"] is True and 0.0 <= row["cut_confidence"] <= 1.0
            assert row["take"] == truth["take"]
    assert n_valid >= 18 and len(index) == n_valid


def test_release_verifies(build):
    _, _, release = build
    exe = Path(sys.executable).parent / "corpus-tools"
    result = subprocess.run(
        [str(exe), "verify", str(release)], capture_output=True, text=True, timeout=600
    )
    assert result.returncode == 0, result.stdout + result.stderr


def test_review_table_and_figures(build):
    """The report's review table lists flagged rows first; every take has a figure."""
    work, raw, _ = build
    for pattern in SAMPLE_PATTERNS:
        html = (work / f"results/P01/{pattern}/proposed/review.html").read_text()
        assert "flagged rows first" in html and 'class="flag"' in html
        plain = [html.find('<tr class="">'), html.find('<tr class="low">')]
        first_plain = min((p for p in plain if p >= 0), default=len(html))
        assert html.rindex('class="flag"') < first_plain
        for take in {r["take"] for r in _rows(raw / pattern / "script.tsv")}:
            png = work / f"results/P01/{pattern}/proposed/{take}.png"
            assert png.read_bytes()[:4] == b"\x89PNG"


def test_reviewed_list_replaces_the_proposals_and_an_edit_reruns_one_take(build):
    """review-cuts writes the list; once the workflow uses it, changing one row of
    take full_t2 re-runs that take's jobs and none of full_t1's."""
    work, _, _ = build
    exe = Path(sys.executable).parent / "corpus-tools"
    proposed = sorted((work / "results/P01/full/proposed").glob("*.cuts.proposed.tsv"))
    reviewed = work / "config/cuts/P01/full.tsv"
    subprocess.run(
        [str(exe), "review-cuts", *map(str, proposed), "--out", str(reviewed)],
        check=True,
        cwd=work,
    )
    # the takes switch to the list (cut again once, the same cuts); the index no longer
    # says their cuts were proposed, so the release is a new version
    cfg = yaml.safe_load((work / "config/config.yaml").read_text())
    cfg["corpus"]["version"] = "0.0.2-reviewed"
    (work / "config/config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    result = run_snakemake(work, "-c2")
    assert result.returncode == 0, result.stderr[-4000:]
    lines = reviewed.read_text().splitlines()
    i = next(k for k, line in enumerate(lines) if "\tfull_t2\t" in line)
    item, take, tc_in, tc_out = lines[i].split("\t")
    lines[i] = "\t".join((item, take, tc_in, format_timecode(parse_timecode(tc_out) + 1)))
    reviewed.write_text("\n".join(lines) + "\n")
    jobs = planned_jobs(work)
    assert jobs["segment P01/full/full_t2"] == 1, jobs
    assert "segment P01/full/full_t1" not in jobs, jobs
    assert not [j for j in jobs if j.startswith("propose ")], jobs
