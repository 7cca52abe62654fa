"""The speaker model and the noise sounds, in process (no session generated).

The rates and ranges checked are the documented ones of :mod:`corpus_tools.sample.reading`
and :mod:`corpus_tools.sample.events`; the sounds are measured here (RMS, spans, mouth).
"""

from __future__ import annotations

import collections

import numpy as np
import pytest

from corpus_tools.sample import events as ev
from corpus_tools.sample.reading import FALSE_START_CATEGORIES, draw_entry
from corpus_tools.sample.session import DEFAULT_INVENTORY
from corpus_tools.sample.speech import synthesize_item
from corpus_tools.session.inventory import read_inventory

RATE = 48000


def _entries(seeds: range):
    inventory = list(read_inventory(DEFAULT_INVENTORY).values())
    for seed in seeds:
        for k, item in enumerate(inventory):
            rng = np.random.default_rng([seed, k])
            yield item, draw_entry(rng, item.item_id, item.category, first=k == 0)


def test_full_size_speaker_rates():
    """Four full-size patterns' worth of entries: actions and gaps at their rates."""
    actions: collections.Counter[str] = collections.Counter()
    eligible = 0
    pauses, smacks, breaths, coughs, creaks = [], 0, 0, 0, 0
    for item, entry in _entries(range(4)):
        actions[entry.action] += 1
        eligible += item.category in FALSE_START_CATEGORIES
        assert (
            len(entry.gaps)
            == {"read": 1, "false_start": 2, "repeat": 2, "skip": 0}[entry.action]
        )
        if entry.action == "false_start":
            assert item.category in FALSE_START_CATEGORIES
            assert 0.6 <= entry.gaps[1].pause_s <= 1.5
        if entry.action == "repeat":
            assert 2.0 <= entry.gaps[1].pause_s <= 5.0
        for g in entry.gaps[:1]:
            pauses.append(g.pause_s)
            smacks += g.smack
            breaths += g.breath
            coughs += g.extra == "cough"
            creaks += g.extra == "creak"
    n = sum(actions.values())
    assert n == 4 * 875
    # Binomial counts within about 3.5 standard deviations of the documented rates.
    for count, p, m in (
        (actions["false_start"], 0.02, eligible),
        (actions["repeat"], 0.01, n),
        (actions["skip"], 0.005, n),
        (smacks, 0.25, len(pauses)),
        (breaths, 0.8, len(pauses)),
        (coughs, 0.02, len(pauses)),
        (creaks, 0.03, len(pauses)),
    ):
        assert abs(count - p * m) < 3.5 * np.sqrt(m * p * (1 - p)) + 1, (count, p, m)
    pauses_a = np.array(pauses)
    assert pauses_a.min() >= 0.6 and pauses_a.max() <= 8.0
    long = np.mean(pauses_a >= 3.0)
    assert 0.015 < long < 0.05, long


@pytest.mark.parametrize("kind", ev.NOISE_KINDS)
def test_noise_sounds_and_their_mouths(kind):
    for seed in range(12):
        snd = ev.MAKERS[kind](np.random.default_rng(seed), RATE)
        n = snd.signal.shape[0]
        assert snd.opening.shape == snd.rounding.shape == (n,)
        a, b = ev.sound_span(snd.signal, RATE)
        assert 0 < a < b < n  # silent padding around the sound
        x = snd.signal[a:b].astype(np.float64)
        rms_db = 20 * np.log10(np.sqrt(np.mean(x**2)) / ev.SPEECH_ACTIVE_RMS)
        peak = float(np.max(np.abs(x)))
        assert snd.opening[0] < 1e-6 and snd.opening[-1] < 1e-6
        assert not np.any(snd.rounding)
        duration = (b - a) / RATE
        if kind == "breath":
            assert -31.0 < rms_db < -20.0 and 0.2 < duration < 0.55
            assert snd.opening.max() <= 0.1
        elif kind == "smack":
            assert duration < 0.03 and 0.5 * 10 ** (-20.5 / 20) < peak < 0.5 * 10**-0.5
            assert 0.05 <= snd.opening.max() <= 0.12
        elif kind == "cough":
            assert 0.35 <= peak <= 0.5 and 0.15 < duration < 0.9
            assert snd.opening.max() >= 0.45
            # the mouth opens before the burst and closes after it
            assert snd.opening[a] > 0.1 and snd.opening[b - 1] > 0.05
        else:  # creak: loud-ish, the mouth does not move
            assert 0.5 * 10 ** (-20.5 / 20) < peak < 0.5 * 10**-0.5
            assert 0.15 < duration < 0.65
            assert not np.any(snd.opening)


def test_false_start_breaks_off_and_closes_the_mouth():
    for seed in range(8):
        item = synthesize_item(("sentence", "word")[seed % 2], np.random.default_rng(seed))
        fs = ev.false_start(item, np.random.default_rng(100 + seed))
        full_on, _ = ev.sound_span(item.signal, RATE)
        a, b = ev.sound_span(fs.signal, RATE)
        # it starts as the reading does (the span is relative to its own peak)
        assert abs(a - full_on) <= 0.01 * RATE
        assert 0.15 < (b - a) / RATE <= 1.0
        assert b < item.signal.shape[0]  # ... and stops before its end
        assert fs.opening[-1] < 1e-6 and fs.opening.max() > 0.1
        n_close = fs.signal.shape[0] - b
        assert 0.06 * RATE <= n_close <= 0.13 * RATE


def test_sound_span_of_a_tone_burst():
    x = np.zeros(RATE)
    x[12000:24000] = np.sin(2 * np.pi * 440 * np.arange(12000) / RATE)
    a, b = ev.sound_span(x, RATE)
    # the 5 ms window smears the edges by at most half its length
    assert abs(a - 12000) <= 120 and abs(b - 24000) <= 120
    assert ev.sound_span(np.zeros(100), RATE) == (0, 0)
