"""The proposer against the sample generator's truth: every item, every flag, the edges.

The truth (``truth/<pattern>/readings.tsv`` and ``noises.tsv``) is written by the
generator from the sounds it placed; the proposer never sees it. The take syncs are the
truth's (``truth/sync.tsv``), so what is measured is the proposer, not the sync.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from conftest import SAMPLE_PATTERNS, truth_plan_inputs
from corpus_tools.propose.clock import FRAME_S, TakeClock
from corpus_tools.propose.script import read_script
from corpus_tools.propose.take import propose_take
from corpus_tools.session.cutlist import read_takes
from corpus_tools.session.inventory import read_inventory
from corpus_tools.session.layout import read_layout
from corpus_tools.timecode import parse_timecode

PRE_ROLL_S, POST_ROLL_S = 0.15, 0.2
MEDIAN_MS, P95_MS = 15.0, 40.0


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle, delimiter="\t"))


@pytest.fixture(scope="module")
def proposals(sample_session, repo_root, tmp_path_factory):
    """Per take: (proposal, clock, truth readings, truth noises)."""
    inventory = read_inventory(repo_root / "config/inventory.tsv")
    layout_path = repo_root / "config/layouts/atr137.tsv"
    layout = read_layout(layout_path)
    out = {}
    for pattern in SAMPLE_PATTERNS:
        raw = sample_session / pattern
        work = tmp_path_factory.mktemp(f"propose-{pattern}")
        probes, syncs = truth_plan_inputs(sample_session, pattern, work, layout_path)
        takes = read_takes(raw / "takes.tsv")
        script = read_script(raw / "script.tsv", takes, inventory)
        readings = _rows(sample_session / "truth" / pattern / "readings.tsv")
        noises = _rows(sample_session / "truth" / pattern / "noises.tsv")
        for probe_path, sync_path in zip(probes, syncs, strict=True):
            probe = json.loads(probe_path.read_text())
            take = probe["take"]
            proposal = propose_take(
                take=take,
                pattern=pattern,
                script=script[take],
                probe=probe,
                sync=json.loads(sync_path.read_text()),
                dat_path=raw / takes[take].dat,
                c3d_path=raw / takes[take].c3d,
                layout=layout,
                pre_roll_s=PRE_ROLL_S,
                post_roll_s=POST_ROLL_S,
            )
            out[take] = (
                proposal,
                TakeClock.from_probe(probe),
                [r for r in readings if r["take"] == take],
                [n for n in noises if n["take"] == take],
            )
    return out


def test_every_item_cut_from_its_valid_reading(proposals):
    """Each item with a valid reading has a cut whose speech is that reading (+-0.1 s);
    the cut's frames hold the true speech and lie in the DV take and the mocap trial."""
    n_items = n_right = 0
    wrong = []
    for take, (proposal, clock, readings, _) in proposals.items():
        rows = {r.item_id: r for r in proposal.rows}
        tc0 = clock.tc_of_dv(0)
        for truth in readings:
            if truth["valid"] != "1":
                continue
            n_items += 1
            row = rows.get(truth["item_id"])
            on, off = float(truth["onset_s"]), float(truth["offset_s"])
            if row is None or row.onset_s is None or row.offset_s is None:
                wrong.append((take, truth["item_id"], "not cut"))
                continue
            if abs(row.onset_s - on) > 0.1 or abs(row.offset_s - off) > 0.1:
                wrong.append((take, truth["item_id"], row.onset_s, on, row.offset_s, off))
                continue
            n_right += 1
            assert row.tc_in is not None and row.tc_out is not None
            k_in = parse_timecode(row.tc_in) - tc0
            k_out = parse_timecode(row.tc_out) - tc0
            assert k_in * FRAME_S <= on and off <= k_out * FRAME_S, (take, row)
            lo, hi = clock.cut_span(k_in)
            assert lo <= k_in < k_out <= hi, (take, row, lo, hi)
    assert n_items >= 18
    assert n_right / n_items >= 0.995, wrong


def test_skips_and_retakes_flagged(proposals):
    """100 % of skipped items are rows flagged skipped without timecodes; 100 % of items
    with a false start or a second reading are flagged retake; no other row is."""
    n_skip = n_retake = 0
    for take, (proposal, _, readings, _) in proposals.items():
        rows = {r.item_id: r for r in proposal.rows}
        by_item: dict[str, list[dict[str, str]]] = {}
        for r in readings:
            by_item.setdefault(r["item_id"], []).append(r)
        for item, rs in by_item.items():
            read = [r for r in rs if r["kind"] != "skipped"]
            row = rows[item]
            if not read:
                n_skip += 1
                assert "skipped" in row.flags and row.tc_in is None, (take, row)
            else:
                assert "skipped" not in row.flags, (take, row)
            if len(read) > 1:
                n_retake += 1
            assert ("retake" in row.flags) == (len(read) > 1), (take, row, rs)
    assert (
        n_skip >= 3 and n_retake >= 6
    )  # every pattern has a skip, a repeat, a false start


def test_no_noise_proposed(proposals):
    """No utterance the proposer found (cut or reported) lies on a breath, smack, cough
    or creak instead of a reading; every noise of the truth was heard and rejected."""
    for take, (proposal, _, readings, noises) in proposals.items():
        spans = [
            (float(r["onset_s"]), float(r["offset_s"])) for r in readings if r["onset_s"]
        ]
        for u in proposal.utterances:
            assert any(a < u.offset_s and b > u.onset_s for a, b in spans), (take, u)
        for noise in noises:
            a, b = float(noise["onset_s"]), float(noise["offset_s"])
            heard = [e for e in proposal.events if e.onset_s < b and e.offset_s > a]
            assert heard and all(e.kind != "speech" for e in heard), (take, noise, heard)
        assert len(noises) >= 4


def test_boundary_errors_within_bounds(proposals):
    """Onset and offset errors against the true speech: median <= 15 ms, p95 <= 40 ms."""
    errors = []
    for proposal, _, readings, _ in proposals.values():
        rows = {r.item_id: r for r in proposal.rows}
        for truth in readings:
            row = rows[truth["item_id"]]
            if (
                truth["valid"] == "1"
                and row.onset_s is not None
                and row.offset_s is not None
            ):
                errors += [
                    row.onset_s - float(truth["onset_s"]),
                    row.offset_s - float(truth["offset_s"]),
                ]
    e_ms = np.abs(errors) * 1e3
    assert e_ms.size >= 36
    assert np.median(e_ms) <= MEDIAN_MS, np.median(e_ms)
    assert np.percentile(e_ms, 95) <= P95_MS, np.percentile(e_ms, 95)
