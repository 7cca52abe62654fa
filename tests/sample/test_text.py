"""The generator's prompt texts: what the synthetic speaker said, one kana per mora.

The texts are checked against the synthesized audio (the speech span of the clean item,
:func:`corpus_tools.sample.events.sound_span`), not against the text writer's own rules,
and the cheap path that writes the texts of an already generated session against the
rows the full generator writes.
"""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from corpus_tools.sample.events import sound_span
from corpus_tools.sample.plan import (
    STREAM_EVENTS,
    plan_pattern,
    rng_for,
    script_texts,
)
from corpus_tools.sample.reading import draw_entry
from corpus_tools.sample.session import DEFAULT_INVENTORY
from corpus_tools.sample.speech import CATEGORIES, item_text, synthesize_item
from corpus_tools.sample.text import LONG_MARK, MORA_S
from corpus_tools.session.inventory import read_inventory


def _morae(text: str) -> int:
    return len(text.replace(" ", ""))  # the writer uses plain kana and ー only


@pytest.mark.parametrize("category", CATEGORIES)
def test_text_length_follows_the_synthesized_speech(category):
    """Speech span over (morae x MORA_S): median within 0.8-1.15, 85 % within +-40 %
    (a one-syllable item's 1-4 morae round its length coarsely)."""
    ratios = []
    for seed in range(12 if category == "sentence" else 25):
        item = synthesize_item(category, np.random.default_rng([11, seed]))
        on, off = sound_span(item.signal, item.rate_hz)
        assert item.text and not item.text.startswith(LONG_MARK)
        ratios.append((off - on) / item.rate_hz / (_morae(item.text) * MORA_S))
    logs = np.log(ratios)
    assert 0.8 <= math.exp(float(np.median(logs))) <= 1.15, ratios
    assert np.mean(np.abs(logs - np.median(logs)) < math.log(1.4)) >= 0.85, ratios


def test_longer_items_have_longer_texts():
    """Across categories the text's morae rank the items' lengths (Spearman > 0.9)."""
    spans, morae = [], []
    for seed in range(6):
        for category in CATEGORIES:
            item = synthesize_item(category, np.random.default_rng([12, seed]))
            on, off = sound_span(item.signal, item.rate_hz)
            spans.append(off - on)
            morae.append(_morae(item.text))
    rank = lambda v: np.argsort(np.argsort(v))  # noqa: E731
    assert np.corrcoef(rank(spans), rank(morae))[0, 1] > 0.9


def test_item_text_is_what_synthesis_says():
    for category in CATEGORIES:
        for seed in range(5):
            said = synthesize_item(category, np.random.default_rng([13, seed])).text
            assert item_text(category, np.random.default_rng([13, seed])) == said


def test_script_texts_are_the_sessions_script(sample_session):
    inventory = read_inventory(DEFAULT_INVENTORY)
    for pattern in ("full", "half", "forehead"):
        with (sample_session / pattern / "script.tsv").open(encoding="utf-8") as fh:
            rows = [(r["item_id"], r["text"]) for r in csv.DictReader(fh, delimiter="\t")]
        assert script_texts(pattern, 2004, inventory, "sample") == rows


def _seed_with_every_action(items, wanted=("skip", "repeat", "false_start")) -> int:
    for seed in range(20000):
        actions = {
            draw_entry(
                rng_for(seed, "full", STREAM_EVENTS, n), it.item_id, it.category, True
            ).action
            for n, it in enumerate(items)
        }
        if set(wanted) <= actions:
            return seed
    raise AssertionError("no seed found")  # pragma: no cover


def test_script_texts_of_a_drawn_session_match_the_generator(tmp_path):
    """The "all" path (drawn actions): a short inventory whose seed draws a skip, a
    repeat and a false start; the cheap texts equal the generator's script rows."""
    full = read_inventory(DEFAULT_INVENTORY)
    by_cat: dict[str, list] = {}
    for it in full.values():
        by_cat.setdefault(it.category, []).append(it)
    items = [it for c in CATEGORIES for it in by_cat[c][:4]]
    inventory = {it.item_id: it for it in items}
    seed = _seed_with_every_action(items)
    plan, _ = plan_pattern("full", seed, inventory, "all", tmp_path / "source.f32")
    rows = [
        (item_id, text)
        for take in plan.takes
        for item_id, text in zip(take.script, take.script_texts, strict=True)
    ]
    assert len(rows) == len(items) + 1  # a repeat adds a row, a skip keeps its row
    assert script_texts("full", seed, inventory, "all") == rows
