"""How the synthetic speaker reads a script: retakes, skips, pauses and noises.

A take's script is the prompts in teleprompter order. For each script entry the speaker
does one of four things (an :class:`Entry`):

* ``read``: reads it once;
* ``false_start``: starts it, breaks off after a few hundred ms to about 1 s (sentences
  and words only), pauses 0.6-1.5 s, reads it fully;
* ``repeat``: reads it, is asked to read it again (the script lists the item twice, the
  second row right after the first), waits 2-5 s, reads it again;
* ``skip``: does not read it (the item stays in the script).

Before every reading comes a gap: a pause of 0.6-1.3 s (3 % of them long, 3-8 s), the
first of a take 0.6-1.0 s after the camera starts; a gap holds a breath (80 %) ending
0.1-0.25 s before the reading's sound (which opens with 40-80 ms of silence), a lip smack
(25 %) 0.12-0.3 s after the previous sound, and now and then a cough (2 %) or a chair
creak (3 %) after that; noises that do not fit in the pause lengthen it. So a full-size
take of about 125 items has 2-4 coughs and 3-5 creaks, most gaps a breath.

The default small session is fixed instead (:data:`SAMPLE_SCRIPTS`): per pattern two
takes that hold every event at least once (a false start, a repeat, a skip, breaths,
smacks, a cough and a creak), with short pauses so the whole session stays near a minute
of DV; the pause before a requested repeat is the long one (3-3.3 s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ACTIONS = ("read", "false_start", "repeat", "skip")
FALSE_START_CATEGORIES = ("sentence", "word")

#: The default small session per pattern: takes of (item_id, action, noises before it).
SAMPLE_SCRIPTS: dict[str, tuple[tuple[tuple[str, str, str], ...], ...]] = {
    "full": (
        (("a01", "false_start", "breath"), ("w001", "read", "smack breath"),
         ("s001", "read", "cough breath")),
        (("da01", "read", "breath"), ("w003", "skip", ""),
         ("b01", "read", "smack breath"), ("w002", "repeat", "creak")),
    ),
    "half": (
        (("a01", "read", "breath"), ("w001", "false_start", "cough breath"),
         ("s001", "read", "smack")),
        (("da01", "repeat", "smack breath"), ("b01", "read", "creak breath"),
         ("w003", "skip", ""), ("w002", "read", "breath")),
    ),
    "forehead": (
        (("a01", "read", "smack breath"), ("w003", "skip", ""),
         ("w001", "repeat", "breath"), ("s001", "read", "creak")),
        (("da01", "read", "breath"), ("b01", "false_start", "cough breath"),
         ("w002", "read", "smack breath")),
    ),
}  # fmt: skip


@dataclass(frozen=True)
class Gap:
    """What happens before a reading: its length (s) and the noises in it.

    ``pause_s`` is the silence from the previous sound (or the take's start) to the
    reading when the gap is empty; noises that do not fit lengthen it.
    """

    pause_s: float
    smack: bool
    extra: str  # "" | "cough" | "creak"
    breath: bool


@dataclass(frozen=True)
class Entry:
    """What the speaker does with one script entry, and the gaps before its readings."""

    item_id: str
    action: str
    gaps: tuple[Gap, ...]  # one per reading (none for a skip)
    false_start_rng_seed: int


def _random_gap(rng: np.random.Generator, first: bool, pause_s: float | None) -> Gap:
    lead_in = rng.uniform(0.6, 1.0)
    long = rng.random() < 0.03
    pause = rng.uniform(3.0, 8.0) if long else rng.uniform(0.6, 1.3)
    smack = bool(rng.random() < 0.25)
    u = rng.random()
    extra = "cough" if u < 0.02 else "creak" if u < 0.05 else ""
    breath = bool(rng.random() < 0.8)
    if pause_s is not None:
        pause = pause_s
    return Gap(lead_in if first else pause, smack, extra, breath)


def draw_entry(rng: np.random.Generator, item_id: str, category: str, first: bool) -> Entry:
    """A full-size session's entry: its action and gaps, drawn (see the module)."""
    u = rng.random()
    if u < 0.02 and category in FALSE_START_CATEGORIES:
        action = "false_start"
    elif 0.02 <= u < 0.03:
        action = "repeat"
    elif 0.03 <= u < 0.035:
        action = "skip"
    else:
        action = "read"
    gaps = [_random_gap(rng, first, None)]
    second_pause = rng.uniform(0.6, 1.5) if action == "false_start" else rng.uniform(2, 5)
    gaps.append(_random_gap(rng, False, second_pause))
    n = {"read": 1, "false_start": 2, "repeat": 2, "skip": 0}[action]
    return Entry(item_id, action, tuple(gaps[:n]), int(rng.integers(1 << 31)))


def sample_entry(
    rng: np.random.Generator, item_id: str, action: str, noises: str, first: bool
) -> Entry:
    """A default session's entry: the scripted action and noises, drawn pauses."""
    kinds = noises.split()
    extra = next((k for k in kinds if k in ("cough", "creak")), "")
    pause = rng.uniform(0.5, 0.7) if first else rng.uniform(0.6, 0.75)
    gaps = [Gap(pause, "smack" in kinds, extra, "breath" in kinds)]
    if action == "false_start":
        gaps.append(Gap(rng.uniform(0.5, 0.8), False, "", True))
    elif action == "repeat":
        gaps.append(Gap(rng.uniform(3.0, 3.3), False, "", True))
    n = {"read": 1, "false_start": 2, "repeat": 2, "skip": 0}[action]
    return Entry(item_id, action, tuple(gaps[:n]), int(rng.integers(1 << 31)))
