"""The sample session's script, readings and noises against the signals that carry them.

The truth tables (``truth/<pattern>/readings.tsv`` and ``noises.tsv``) say where every
reading and noise is; these tests measure the DAT audio, the camera audio and the lip
markers there and elsewhere, with methods of their own (frame energies, marker distances),
and check the script and cut list against the truth.
"""

from __future__ import annotations

import json
import wave
from pathlib import Path

import jsonschema
import numpy as np
import pandas as pd
import pytest
import yaml

from corpus_tools.io.dv import read_dv_audio
from corpus_tools.timecode import parse_timecode

REPO = Path(__file__).resolve().parents[2]
PATTERNS = ("full", "half", "forehead")
FRAME_S = 1001 / 30000
WIN_S = 0.01  # energy frames


def _tsv(path: Path) -> pd.DataFrame:
    return pd.read_csv(path, sep="\t", dtype=str, keep_default_na=False)


@pytest.fixture(scope="module")
def info(sample_session):
    return json.loads((sample_session / "truth" / "session.json").read_text())


def _readings(root: Path, pattern: str) -> pd.DataFrame:
    df = _tsv(root / "truth" / pattern / "readings.tsv")
    df["script_index"] = df["script_index"].astype(int)
    df["valid"] = df["valid"].astype(int)
    for c in ("onset_s", "offset_s"):
        df[c] = pd.to_numeric(df[c].replace("", np.nan))
    return df


def _noises(root: Path, pattern: str) -> pd.DataFrame:
    df = _tsv(root / "truth" / pattern / "noises.tsv")
    for c in ("onset_s", "offset_s"):
        df[c] = df[c].astype(float)
    return df


def _frame_db(x: np.ndarray, rate: int, t0_s: float, n_frames: int) -> np.ndarray:
    """Energy (dB) of consecutive WIN_S frames of ``x`` starting at ``t0_s * rate``."""
    w = round(WIN_S * rate)
    a = round(t0_s * rate)
    seg = np.asarray(x[a : a + w * n_frames], np.float64)
    seg = seg[: seg.shape[0] // w * w].reshape(-1, w)
    return 10 * np.log10(np.mean(seg**2, axis=1) + 1e-20)


def _dat_for_take(root: Path, info: dict, pattern: str, take: dict):
    """DAT ch0 resampled onto the take's video clock (nearest sample) at 48 kHz."""
    tape = next(tp for tp in info["tapes"] if tp["pattern"] == pattern)
    with wave.open(str(root / tape["file"])) as w:
        dat = np.frombuffer(w.readframes(w.getnframes()), "<i2").reshape(-1, 2)
    ratio = 1 + tape["drift_ppm"] * 1e-6
    n = round(take["dv_duration_s"] * 48000)
    j = np.rint((take["offset_s"] + np.arange(n) / 48000 * ratio) * 48000).astype(int)
    return dat[j, 0] / 32768.0


def _spans_mask(t: np.ndarray, spans, before: float, after: float) -> np.ndarray:
    m = np.zeros(t.shape, bool)
    for a, b in spans:
        m |= (t >= a - before) & (t <= b + after)
    return m


# ------------------------------------------------------------- script and truth tables


def test_script_validates_and_matches_the_committed_tables(sample_session):
    schema = yaml.safe_load((REPO / "workflow/schemas/script.schema.yaml").read_text())
    for pattern in PATTERNS:
        text = (sample_session / pattern / "script.tsv").read_text()
        lines = text.splitlines()
        assert lines[0].split("\t") == ["take", "item_id", "text"]
        for line in lines[1:]:
            row = dict(zip(["take", "item_id", "text"], line.split("\t"), strict=True))
            jsonschema.validate(row, schema)
            assert row["text"], f"{pattern}: a script row without its text: {line}"
        for table in ("takes.tsv", "cuts.tsv", "script.tsv"):
            committed = REPO / "config/sample/SAMPLE" / pattern / table
            assert (sample_session / pattern / table).read_bytes() == (
                committed.read_bytes()
            ), f"{committed} differs from what the generator writes: copy it there"
    bad = {"take": "full_t1", "item_id": "A 01"}
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)


def test_readings_follow_the_script_and_the_cuts_hold_the_valid_reading(
    sample_session, info
):
    totals = {"takes": 0, "cut": 0, "retakes": 0, "skips": 0}
    for pattern in PATTERNS:
        script = _tsv(sample_session / pattern / "script.tsv")
        cuts = _tsv(sample_session / pattern / "cuts.tsv")
        readings = _readings(sample_session, pattern)
        noises = _noises(sample_session, pattern)
        takes = {t["take"]: t for t in info["takes"] if t["pattern"] == pattern}
        assert list(readings["take"].unique()) == list(takes)
        kinds = set()
        for take, rows in readings.groupby("take", sort=False):
            order = script[script["take"] == take]["item_id"].tolist()
            # Every script row has a reading or a skip, in order, naming its item.
            assert sorted(set(rows["script_index"])) == list(range(len(order)))
            assert rows["script_index"].is_monotonic_increasing
            assert rows["item_id"].tolist() == [order[i] for i in rows["script_index"]]
            read = rows[rows["kind"] != "skipped"]
            assert (read["onset_s"] < read["offset_s"]).all()
            assert (np.diff(read["onset_s"]) > 0).all()
            assert (read["offset_s"].to_numpy()[:-1] < read["onset_s"].to_numpy()[1:]).all()
            assert read["onset_s"].min() > 0
            assert read["offset_s"].max() < takes[take]["dv_duration_s"]
            assert rows[rows["kind"] == "skipped"]["onset_s"].isna().all()
            for item, per_item in rows.groupby("item_id"):
                full = per_item[per_item["kind"] == "full"]
                if full.empty:
                    assert (per_item["kind"] == "skipped").all()
                    assert (per_item["valid"] == 0).all()
                    assert item not in set(cuts["item_id"])
                    continue
                # The valid reading is the last complete one; its cut holds it.
                assert per_item["valid"].sum() == 1
                assert per_item[per_item["valid"] == 1].index[0] == full.index[-1]
                cut = cuts[cuts["item_id"] == item].iloc[0]
                assert cut["take"] == take
                start = takes[take]["dv_start_frame"]
                t_in = (parse_timecode(cut["tc_in"]) - start) * FRAME_S
                t_out = (parse_timecode(cut["tc_out"]) - start) * FRAME_S
                v = full.iloc[-1]
                assert 0.1 <= v["onset_s"] - t_in <= 0.36 + FRAME_S
                assert 0.1 <= t_out - v["offset_s"] <= 0.36 + FRAME_S
                # ... and no other reading of it.
                for _, o in per_item[per_item["valid"] == 0].iterrows():
                    assert o["offset_s"] < t_in or o["onset_s"] > t_out
            # Noises lie between readings, never inside one.
            tn = noises[noises["take"] == take]
            for _, n in tn.iterrows():
                assert not (
                    (read["onset_s"] < n["offset_s"]) & (read["offset_s"] > n["onset_s"])
                ).any()
            repeated = [i for i in set(order) if order.count(i) > 1]
            false_starts = (rows["kind"] == "false_start").sum()
            totals["retakes"] += len(repeated) + false_starts
            totals["skips"] += (rows["kind"] == "skipped").sum()
            totals["takes"] += 1
            kinds |= (
                set(rows["kind"]) | set(tn["kind"]) | ({"repeat"} if repeated else set())
            )
        totals["cut"] += len(cuts)
        # Every pattern has every event at least once.
        assert {"full", "false_start", "skipped", "repeat", "breath", "smack"} <= kinds
        assert kinds & {"cough", "creak"}
    assert totals == {"takes": 6, "cut": 18, "retakes": 6, "skips": 3}, totals


# -------------------------------------------------------------------------- the audio


@pytest.mark.parametrize("pattern", PATTERNS)
def test_dat_energy_is_where_the_truth_says(sample_session, info, pattern):
    """Readings stand far above the floor, noises above it, nothing else anywhere; the
    speech starts and stops where the truth says (the 10 ms before the onset and after
    the offset are quiet, the first and last 20 ms inside are not)."""
    readings = _readings(sample_session, pattern)
    noises = _noises(sample_session, pattern)
    for take in (t for t in info["takes"] if t["pattern"] == pattern):
        x = _dat_for_take(sample_session, info, pattern, take)
        db = _frame_db(x, 48000, 0.0, x.shape[0] // 480)
        t = (np.arange(db.shape[0]) + 0.5) * WIN_S
        r = readings[(readings["take"] == take["take"]) & (readings["kind"] != "skipped")]
        n = noises[noises["take"] == take["take"]]
        spans = list(zip(r["onset_s"], r["offset_s"], strict=True))
        nspans = list(zip(n["onset_s"], n["offset_s"], strict=True))
        # A noise's span ends where it falls 30 dB below its peak: a cough as loud as
        # speech decays on above the floor for another 0.1 s or so.
        quiet = ~_spans_mask(t, spans, 0.03, 0.03) & ~_spans_mask(t, nspans, 0.03, 0.15)
        floor = np.median(db[quiet])
        # Nothing but the truth's sounds: the quiet frames are all near the floor.
        assert np.percentile(db[quiet], 99.9) < floor + 6.0, take["take"]
        for a, b in spans:
            inside = db[(t > a) & (t < b)]
            assert np.percentile(inside, 75) > floor + 25.0, (take["take"], a)
            # Onset and offset: quiet just outside, speech just inside.
            level = np.max(inside)
            before = _frame_db(x, 48000, a - 0.015, 1)[0]
            after = _frame_db(x, 48000, b + 0.005, 1)[0]
            assert before < level - 25.0 and after < level - 25.0, (take["take"], a, b)
            first = _frame_db(x, 48000, a, 2).max()
            last = _frame_db(x, 48000, b - 0.02, 2).max()
            assert first > floor + 6.0 and last > floor + 6.0, (take["take"], a, b)
        for _, row in n.iterrows():
            inside = db[(t > row["onset_s"] - 0.005) & (t < row["offset_s"] + 0.005)]
            assert inside.max() > floor + 8.0, (take["take"], row.to_dict())


@pytest.mark.parametrize("pattern", PATTERNS)
def test_camera_hears_the_readings_and_the_loud_noises(sample_session, info, pattern):
    readings = _readings(sample_session, pattern)
    noises = _noises(sample_session, pattern)
    for take in (t for t in info["takes"] if t["pattern"] == pattern):
        dv = read_dv_audio(sample_session / pattern / "dv" / f"{take['take']}.dv")
        x = dv[:, 0].astype(np.float64) / 32768.0
        db = _frame_db(x, 48000, 0.0, x.shape[0] // 480)
        t = (np.arange(db.shape[0]) + 0.5) * WIN_S
        r = readings[(readings["take"] == take["take"]) & (readings["kind"] != "skipped")]
        n = noises[noises["take"] == take["take"]]
        spans = list(zip(r["onset_s"], r["offset_s"], strict=True))
        nspans = list(zip(n["onset_s"], n["offset_s"], strict=True))
        # The room rings on (RT60 0.2 s): quiet only 0.3 s after a sound.
        quiet = ~_spans_mask(t, spans + nspans, 0.03, 0.3)
        floor = np.median(db[quiet])
        for a, b in spans:
            assert np.percentile(db[(t > a) & (t < b)], 75) > floor + 12.0
        for _, row in n[n["kind"].isin(["cough", "creak"])].iterrows():
            inside = db[(t > row["onset_s"]) & (t < row["offset_s"])]
            assert inside.max() > floor + 10.0, (take["take"], row.to_dict())


# --------------------------------------------------------------------------- the lips


@pytest.mark.parametrize("pattern", ["full", "half"])
def test_lips_are_closed_outside_the_readings_and_follow_the_noises(
    sample_session, info, pattern
):
    """Mouth opening = upper- to lower-lip marker distance beyond its rest (noiseless
    truth markers): closed except in readings and the noises that move the mouth."""
    readings = _readings(sample_session, pattern)
    noises = _noises(sample_session, pattern)
    for take in (t for t in info["takes"] if t["pattern"] == pattern):
        mk = pd.read_parquet(
            sample_session / "truth" / pattern / f"{take['take']}_markers.parquet"
        )
        up = mk[mk["marker"] == "lip_upper_mid"][["x", "y", "z"]].to_numpy()
        lo = mk[mk["marker"] == "lip_lower_mid"][["x", "y", "z"]].to_numpy()
        gap = np.linalg.norm(up - lo, axis=1)
        opening = gap - np.min(gap)
        t = (np.arange(gap.shape[0]) / 4 - take["pre_frames"]) * FRAME_S
        r = readings[(readings["take"] == take["take"]) & (readings["kind"] != "skipped")]
        n = noises[noises["take"] == take["take"]]
        spans = list(zip(r["onset_s"], r["offset_s"], strict=True))
        moving = [
            (a, b)
            for a, b, k in zip(n["onset_s"], n["offset_s"], n["kind"], strict=True)
            if k != "creak"
        ]
        closed = ~_spans_mask(t, spans, 0.05, 0.15) & ~_spans_mask(t, moving, 0.1, 0.15)
        assert np.max(opening[closed]) < 1e-6, take["take"]
        for (a, b), kind in zip(spans, r["kind"], strict=True):
            peak = opening[(t >= a) & (t <= b)].max()
            assert peak > (1.0 if kind == "false_start" else 2.0), (take["take"], a)
        for _, row in n.iterrows():
            near = (t >= row["onset_s"] - 0.1) & (t <= row["offset_s"] + 0.15)
            peak = opening[near].max()
            if row["kind"] == "cough":
                assert peak > 3.0
            elif row["kind"] == "smack":
                assert 0.05 < peak < 2.5
            elif row["kind"] == "creak":
                assert peak < 1e-6
            else:  # a breath: through the nose (closed) or a slightly open mouth
                assert peak < 1.5
