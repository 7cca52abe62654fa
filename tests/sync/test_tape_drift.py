"""One drift per DAT tape from its takes' syncs, each take checked, against the truth.

The sample session records each pattern's takes on one tape with one true drift
(``truth/session.json``). The takes' own syncs are measured here; a take whose clock
disagrees is made from a real one by tilting its window lags (a deck that ran 20 ppm
fast during that take).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from corpus_tools.cli import main
from corpus_tools.io.dv import iter_dv_audio
from corpus_tools.qc import measures as qc
from corpus_tools.sync import BLOCK_FRAMES, SyncResult, estimate_sync, fit_tape
from corpus_tools.timecode import frame_to_seconds, parse_timecode

BOUND_S = 1e-4


@pytest.fixture(scope="module")
def tape_takes(sample_session: Path) -> tuple[list[SyncResult], dict]:
    doc = json.loads((sample_session / "truth" / "session.json").read_text())
    takes = [t for t in doc["takes"] if t["pattern"] == "full"]
    tape = next(t for t in doc["tapes"] if t["tape"] == takes[0]["tape"])
    results = [
        estimate_sync(
            iter_dv_audio(sample_session / "full" / "dv" / f"{t['take']}.dv", BLOCK_FRAMES),
            sample_session / "full" / "dat" / f"{t['tape']}.wav",
            take=t["take"],
        )
        for t in takes
    ]
    return results, {"takes": takes, "drift_ppm": tape["drift_ppm"]}


def _tilted(r: SyncResult, ppm: float, name: str) -> SyncResult:
    """``r`` as if the DAT ran ``ppm`` faster during it (its own fit tilted too)."""
    return dataclasses.replace(
        r,
        take=name,
        window_lags_s=tuple(
            y + ppm * 1e-6 * t
            for t, y in zip(r.window_times_s, r.window_lags_s, strict=True)
        ),
        drift_ppm=r.drift_ppm + ppm,
    )


def test_the_tape_drift_fits_every_take_within_bounds(tape_takes):
    """No take flagged; the tape's drift within 3 SE of the truth; every item's DAT
    position through the tape fit within 0.1 ms of the truth."""
    results, truth = tape_takes
    fit = fit_tape(results)
    assert fit.n_flagged == 0 and fit.dat == results[0].dat
    assert abs(fit.drift_ppm - truth["drift_ppm"]) <= 3 * fit.drift_se_ppm
    assert fit.drift_se_ppm < min(r.drift_se_ppm for r in results)
    ratio_true = 1 + truth["drift_ppm"] * 1e-6
    for t, on_tape in zip(truth["takes"], fit.takes, strict=True):
        assert abs(on_tape.disagreement_se) <= 3
        for it in t["items"]:
            for tc in (it["tc_in"], it["tc_out"]):
                s = frame_to_seconds(parse_timecode(tc) - t["dv_start_frame"])
                est = on_tape.offset_s + (1 + fit.drift_ppm * 1e-6) * s
                assert abs(est - (t["offset_s"] + ratio_true * s)) <= BOUND_S


def test_a_take_whose_clock_disagrees_is_flagged_and_left_out(tape_takes):
    results, _ = tape_takes
    bad = _tilted(results[0], 20.0, "full_t3")
    fit = fit_tape([*results, bad])
    assert [t.flagged for t in fit.takes] == [False, False, True]
    assert fit.takes[2].disagreement_se > 3
    good = fit_tape(results)
    assert fit.drift_ppm == pytest.approx(good.drift_ppm, abs=1e-9)
    assert fit.takes[2].offset_s == bad.offset_s  # the flagged take keeps its own


def test_command_and_qc_table_show_the_check(tape_takes, tmp_path, capsys):
    results, _ = tape_takes
    paths = []
    for r in [*results, _tilted(results[0], 20.0, "full_t3")]:
        paths.append(tmp_path / f"{r.take}.json")
        paths[-1].write_text(json.dumps(r.to_json_dict()))
    out = tmp_path / "tape.json"
    assert main(["tape-drift", *map(str, paths), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "take full_t3's drift" in err and "left out of the tape's fit" in err
    doc = json.loads(out.read_text())
    assert doc["n_flagged"] == 1 and doc["dat"] == results[0].dat
    rows = qc.with_tape_fits(qc.load_sync_rows(paths), [out])
    assert [r.drift_flagged for r in rows] == [False, False, True]
    assert all(r.tape_drift_ppm == doc["drift_ppm"] for r in rows)
    # a sync result read back is the one written
    assert SyncResult.from_json_dict(json.loads(paths[0].read_text())) == results[0]
