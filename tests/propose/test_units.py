"""The proposer's parts on small synthetic cases whose answer the test itself sets."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from corpus_tools.errors import CorpusError
from corpus_tools.propose.audio import RATE_HZ, array_features
from corpus_tools.propose.bounds import Span, place_cuts, timecodes
from corpus_tools.propose.classify import classify_events
from corpus_tools.propose.clock import FRAME_S, TakeClock
from corpus_tools.propose.colour import (
    colour_costs,
    fit_colour,
    front_share,
    utterance_colour,
)
from corpus_tools.propose.detect import find_events
from corpus_tools.propose.match import align, expected, first_pace, fit_pace, morae
from corpus_tools.propose.script import read_script
from corpus_tools.propose.table import ProposedCut, proposed_tsv, read_proposed
from corpus_tools.propose.utterances import group_utterances
from corpus_tools.session.inventory import Item


def _vowel(rng, dur_s: float, f0: float, amp: float) -> np.ndarray:
    """A voiced sound: a glottal pulse train through two formants, Hann envelope."""
    n = round(dur_s * RATE_HZ)
    x = np.zeros(n)
    x[:: round(RATE_HZ / f0)] = 1.0
    for f, bw in ((700.0, 90.0), (1500.0, 120.0)):
        r = np.exp(-np.pi * bw / RATE_HZ)
        x = signal.lfilter([1.0], [1.0, -2 * r * np.cos(2 * np.pi * f / RATE_HZ), r * r], x)
    x = signal.lfilter([1.0, -0.97], [1.0], x)
    x *= np.hanning(n) ** 0.3
    return amp * x / np.max(np.abs(x))


def _noise(rng, dur_s: float, amp: float, band=(300.0, 3500.0)) -> np.ndarray:
    n = round(dur_s * RATE_HZ)
    sos = signal.butter(2, band, "bandpass", fs=RATE_HZ, output="sos")
    x = signal.sosfilt(sos, rng.standard_normal(n)) * np.hanning(n)
    return amp * x / np.max(np.abs(x))


def _scene():
    """Two readings (one of two syllables), a breath, a click, a cough; truth spans."""
    rng = np.random.default_rng(7)
    x = 10 ** (-60 / 20) * rng.standard_normal(round(8.0 * RATE_HZ))
    placed = []

    def put(t0, sound, kind):
        i = round(t0 * RATE_HZ)
        x[i : i + sound.size] += sound
        placed.append((kind, t0, t0 + sound.size / RATE_HZ))

    put(0.5, _noise(rng, 0.35, 0.03), "breath")
    put(1.2, _vowel(rng, 0.4, 130.0, 0.4), "speech")
    put(1.75, _vowel(rng, 0.5, 120.0, 0.35), "speech")
    click = np.zeros(round(0.004 * RATE_HZ))
    click[:40] = rng.standard_normal(40) * 0.05
    put(3.0, click, "smack")
    put(4.0, _noise(rng, 0.25, 0.4, (250.0, 8000.0)), "cough")
    put(5.5, _vowel(rng, 0.6, 180.0, 0.45), "speech")
    return x, placed


def test_events_classified_and_grouped():
    """Speech is voiced and found (the two syllables as one utterance); the breath,
    click and cough are heard and rejected."""
    x, placed = _scene()
    feat = array_features(x, x.size / RATE_HZ)
    events, floor = find_events(feat)
    assert abs(np.median(floor) - (-60.0 + 10 * np.log10(1.0))) < 3.0
    classify_events(events, feat, None)
    for kind, a, b in placed:
        hit = [e for e in events if e.onset_s < b and e.offset_s > a]
        assert hit, kind
        if kind == "speech":
            assert all(e.kind == "speech" for e in hit), (kind, hit)
        else:
            assert all(e.kind == kind for e in hit), (kind, [e.kind for e in hit])
    utts = group_utterances(events, feat, None)
    assert len(utts) == 2
    assert abs(utts[0].onset_s - 1.2) < 0.03 and abs(utts[0].offset_s - 2.25) < 0.03
    assert abs(utts[1].onset_s - 5.5) < 0.03 and abs(utts[1].offset_s - 6.1) < 0.03


def test_alignment_skip_retake_extra():
    """A false start, a skip told by the durations and an extra sound are all found."""
    rows = [expected(c) for c in ("sentence", "word", "syllable", "sentence")]
    # false start (0.5 s) of the sentence, sentence, syllable (the word skipped), an
    # extra 0.7 s sound nothing explains... is as likely as a word: keep it clean:
    durations = [0.5, 2.9, 0.3, 3.1]
    a = align(durations, rows, {0: 0.2})
    got = [(r.row, r.utterance, r.attempts) for r in a.readings]
    assert got == [(0, 1, (0,)), (1, None, ()), (2, 2, ()), (3, 3, ())]
    assert all(r.posterior > 0.9 for r in a.readings)
    # one utterance more than the script explains, in the middle
    b = align(
        [2.9, 0.3, 0.3, 3.0], [expected(c) for c in ("sentence", "syllable", "sentence")]
    )
    assert b.readings[0].utterance == 0 and b.readings[-1].utterance == 3
    assert len(b.extra) + sum(len(r.attempts) for r in b.readings) == 1


def test_alignment_posterior_low_where_durations_cannot_tell():
    """A word skipped among words: the path is one of two equal ones, posteriors ~0.5."""
    rows = [expected("word")] * 3
    a = align([0.7, 0.7], rows)
    assert sum(r.utterance is None for r in a.readings) == 1
    assert min(r.posterior for r in a.readings) < 0.7


def _clock(n_frames=600, tc0=1000, pre=8, post=8):
    return TakeClock(
        n_dv_frames=n_frames,
        runs=((0, tc0, n_frames),),
        c3d_start_tc_frame=tc0 - pre,
        c3d_start_subframe=0,
        subframes_per_frame=4,
        n_mocap_frames=4 * (n_frames + pre + post),
        mocap_first_tc=tc0 - pre,
        mocap_end_tc=tc0 + n_frames + post,
    )


def test_cuts_never_overlap_and_stay_in_the_take():
    """Rolls reach into a neighbour: the boundary goes between the two speech spans and
    both are flagged; a cut at the take's start is clamped to its first frame."""
    clock = _clock()
    spans = [
        Span(0.05, 1.0, True, key="a"),
        Span(1.2, 2.0, True, key="b"),
        Span(2.1, 2.4, False, key=0),  # an earlier attempt: kept clear of
        Span(3.0, 4.0, True, key="c"),
    ]
    cuts = place_cuts(spans, clock, {}, pre_roll_s=0.3, post_roll_s=0.3)
    by = {s.key: s for s in cuts}
    assert by["a"].k_in == 0
    assert by["a"].k_out <= by["b"].k_in
    assert by["a"].k_out * FRAME_S >= 1.0 and by["b"].k_in * FRAME_S <= 1.2
    assert by["b"].k_out * FRAME_S <= 2.1 + FRAME_S
    assert {"neighbour_close"} <= by["a"].flags and {"neighbour_close"} <= by["b"].flags
    assert "neighbour_close" not in by["c"].flags
    assert by["c"].k_in == int(np.floor((3.0 - 0.3) / FRAME_S))
    assert by["c"].k_out == int(np.ceil((4.0 + 0.3) / FRAME_S))
    assert timecodes(by["c"], clock) is not None


def test_cut_clamped_to_the_mocap_trial():
    """A trial that ends before the DV: the cut stops at the last fully covered frame."""
    clock = _clock(post=-20)  # mocap ends 20 frames before the DV's end
    last = (600 - 20) * FRAME_S
    (cut,) = place_cuts(
        [Span(last - 1.0, last - 0.1, True, key="x")],
        clock,
        {},
        pre_roll_s=0.2,
        post_roll_s=0.5,
    )
    assert cut.k_out == 580 and "low_confidence" not in cut.flags


def test_table_round_trip(tmp_path):
    rows = [
        ProposedCut("a01", "t1", "01:00:00;00", "01:00:03;00", 0.25, 2.8, 0.93, ()),
        ProposedCut("w003", "t1", None, None, None, None, 0.97, ("skipped",)),
        ProposedCut(
            "w002",
            "t1",
            "01:00:04;00",
            "01:00:05;00",
            4.1,
            4.6,
            0.4,
            ("retake", "low_confidence"),
        ),
    ]
    path = tmp_path / "cuts.proposed.tsv"
    path.write_text(proposed_tsv(rows))
    back = read_proposed(path)
    assert [(r.item_id, r.tc_in, r.flags) for r in back] == [
        (r.item_id, r.tc_in, r.flags) for r in rows
    ]


# ------------------------------------------------------------ prompt texts and pace


def _word_run(pace_s=0.09, skip=6, seed=3):
    """A run of 14 words of 3-9 morae (texts set here), read at ``pace_s`` per mora with
    a 6 % spread, one skipped; returns texts, durations and the skipped row."""
    rng = np.random.default_rng(seed)
    morae = rng.integers(3, 10, 14)
    texts = ["か" + "ー" * (int(n) - 1) for n in morae]
    durations = [
        float(pace_s * n * np.exp(rng.normal(0.0, 0.06)))
        for j, n in enumerate(morae)
        if j != skip
    ]
    return texts, durations, skip


def test_text_durations_locate_a_skip_in_a_run_of_words():
    """Category durations cannot tell where the word was skipped; the texts, at the
    pace fitted on the take, do, with every row confident."""
    texts, durations, skip = _word_run()
    by_category = align(durations, [expected("word")] * len(texts))
    assert min(r.posterior for r in by_category.readings) < 0.6
    guess = first_pace(durations, texts)
    assert guess is not None and abs(guess.s_per_mora / 0.09 - 1) < 0.15
    first = align(durations, [expected("word", t, guess) for t in texts])
    pace = fit_pace(first, durations, texts, ["word"] * len(texts))
    assert pace is not None and abs(pace.s_per_mora / 0.09 - 1) < 0.05
    assert 0.03 < pace.sigma < 0.12
    a = align(durations, [expected("word", t, pace) for t in texts])
    skipped = [r.row for r in a.readings if r.utterance is None]
    assert skipped == [skip]
    assert all(r.posterior > 0.9 for r in a.readings)


def test_one_unusually_fast_reading_does_not_move_the_skip():
    """A reading 30 % faster than its text says is still read, not skipped."""
    texts, durations, skip = _word_run(skip=10)
    durations[3] *= 0.7
    guess = first_pace(durations, texts)
    first = align(durations, [expected("word", t, guess) for t in texts])
    pace = fit_pace(first, durations, texts, ["word"] * len(texts))
    a = align(durations, [expected("word", t, pace) for t in texts])
    assert [r.row for r in a.readings if r.utterance is None] == [skip]
    assert a.readings[3].utterance == 3


def test_morae_of_kana():
    assert morae("きょう は ー") == 4  # きょ is one mora, the space none
    assert morae("がっこう") == 4 and morae("さかな。") == 3


def test_script_text_column(tmp_path):
    inventory = {"w001": Item("w001", "word", "w"), "w002": Item("w002", "word", "w")}
    path = tmp_path / "script.tsv"
    path.write_text("take\titem_id\ttext\nt1\tw001\tさかな\nt1\tw002\t\n", encoding="utf-8")
    rows = read_script(path, {"t1": None}, inventory)["t1"]
    assert [(r.item_id, r.text) for r in rows] == [("w001", "さかな"), ("w002", None)]
    path.write_text("take\titem_id\tnote\nt1\tw001\tx\n", encoding="utf-8")
    with pytest.raises(CorpusError, match="unexpected column"):
        read_script(path, {"t1": None}, inventory)


def test_an_unvoiced_onset_touching_speech_is_part_of_the_utterance():
    """A loud unvoiced burst 50 ms before a vowel (a fricative onset) joins it; the same
    burst 0.5 s before the vowel stays a noise."""
    rng = np.random.default_rng(5)
    x = 10 ** (-60 / 20) * rng.standard_normal(round(6.0 * RATE_HZ))
    burst = _noise(rng, 0.12, 0.4, (2500.0, 9000.0))
    vowel = _vowel(rng, 0.4, 140.0, 0.45)
    for t0, gap in ((1.0, 0.05), (3.5, 0.5)):
        i = round(t0 * RATE_HZ)
        x[i : i + burst.size] += burst
        j = i + burst.size + round(gap * RATE_HZ)
        x[j : j + vowel.size] += vowel
    feat = array_features(x, x.size / RATE_HZ)
    events, _ = find_events(feat)
    classify_events(events, feat, None)
    utts = group_utterances(events, feat, None)
    assert len(utts) == 2
    assert abs(utts[0].onset_s - 1.0) < 0.03  # the burst's onset
    assert abs(utts[1].onset_s - (3.5 + 0.12 + 0.5)) < 0.03  # the vowel's


def test_front_share_of_kana():
    assert front_share("きー") == 1.0 and front_share("かー") == 0.0
    assert front_share("きょう") == 0.0  # きょ is /kjo/, う /u/
    assert front_share("ケーキ") == 1.0  # katakana too
    assert front_share("さかなを見る") is not None  # one kanji in six: still read
    assert front_share("現実") is None and front_share("") is None


def _vowel_pair(rng, f2: float, dur_s: float = 0.5) -> np.ndarray:
    """A vowel with F1 500 Hz and the given F2 (front vowels: F2 above 1.5 kHz)."""
    n = round(dur_s * RATE_HZ)
    x = np.zeros(n)
    x[:: round(RATE_HZ / 130.0)] = 1.0
    for f, bw in ((500.0, 80.0), (f2, 120.0), (2600.0, 160.0)):
        r = np.exp(-np.pi * bw / RATE_HZ)
        x = signal.lfilter([1.0], [1.0, -2 * r * np.cos(2 * np.pi * f / RATE_HZ), r * r], x)
    x = signal.lfilter([1.0, -0.97], [1.0], x) * np.hanning(n) ** 0.3
    return 0.4 * x / np.max(np.abs(x))


def test_vowel_colour_places_a_skip_between_equal_lengths():
    """A run of rows of equal length, one skipped: the lengths leave its place open;
    the front vowels heard (F2 2.3 kHz against 0.9 kHz, set here) against each row's
    text place it, with the take's colour line fitted on the rows the lengths place."""
    rng = np.random.default_rng(9)
    n_rows, skip = 18, 9
    morae = [int(m) for m in rng.integers(3, 10, n_rows)]
    morae[7:12] = [5] * 5  # the run the skip is in
    fronts = [bool(v) for v in rng.integers(0, 2, n_rows)]
    fronts[7:12] = [False, True, False, True, False]  # row 9 skipped: back among fronts
    texts = [
        ("き" if f else "こ") + "ー" * (m - 1) for f, m in zip(fronts, morae, strict=True)
    ]
    said = [(f, m) for j, (f, m) in enumerate(zip(fronts, morae, strict=True)) if j != skip]
    x = 10 ** (-60 / 20) * rng.standard_normal(round((1.5 * len(said) + 1) * RATE_HZ))
    for k, (front, m) in enumerate(said):
        i = round((0.5 + 1.5 * k) * RATE_HZ)
        v = _vowel_pair(rng, 2300.0 if front else 900.0, 0.1 * m)
        x[i : i + v.size] += v
    feat = array_features(x, x.size / RATE_HZ)
    events, _ = find_events(feat)
    classify_events(events, feat, None)
    utts = group_utterances(events, feat, None)
    assert len(utts) == len(said)
    durations = [u.duration_s for u in utts]
    rows = [expected("word", t, first_pace(durations, texts)) for t in texts]
    first = align(durations, rows)
    assert min(r.posterior for r in first.readings) < 0.6  # lengths cannot tell
    shares = [front_share(t) for t in texts]
    colours = [utterance_colour(feat, u) for u in utts]
    fit = fit_colour(first, colours, shares)
    assert fit is not None and fit.slope > 5.0
    a = align(durations, rows, None, colour_costs(colours, shares, fit))
    assert [r.row for r in a.readings if r.utterance is None] == [skip]
    assert all(r.posterior > 0.9 for r in a.readings)
