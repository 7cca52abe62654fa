"""The timeline of a synthetic pattern session: takes, scripts, readings, noises, tape.

One pattern is one recording session on one timecode timeline (29.97 fps drop-frame;
timeline frame ``n`` lies at ``n * 1001 / 30000`` s). Its takes follow each other with a
few seconds of silence between them (DV and Vicon stop, the DAT keeps recording); inside a
take the speaker reads the take's script as :mod:`corpus_tools.sample.reading` says
(retakes, skips, pauses, breaths, smacks, coughs, creaks), mouth closed before and after
each reading. :func:`plan_pattern` lays that out, synthesizes every sound into one
continuous **source** (float32, 48 kHz on the video clock; source sample ``i`` sounds at
timeline time ``origin_s + i / 48000``, ``origin_s`` = the first take's first DV frame),
and samples the mouth opening and lip rounding at every mocap frame of every take.

The source is streamed to a raw float32 file (not held in memory), so a full-size pattern
(50 minutes) costs one take's worth of sounds here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from corpus_tools.errors import CorpusError
from corpus_tools.sample.events import MAKERS, Sound, false_start, sound_span
from corpus_tools.sample.reading import (
    SAMPLE_SCRIPTS,
    Entry,
    Gap,
    draw_entry,
    sample_entry,
)
from corpus_tools.sample.speech import item_text, synthesize_item
from corpus_tools.session.inventory import Item
from corpus_tools.timecode import FRAMES_PER_10_MINUTES

RATE_HZ = 48000
"""Audio rate of the source, the DV audio and the DAT (Hz)."""
FRAME_S = 1001 / 30000
"""Seconds per video frame."""
SUBFRAMES = 4
"""Mocap frames per video frame (genlock)."""
PATTERN_CODES = {"full": 0, "half": 1, "forehead": 2}
"""Fixed RNG stream number per pattern, so a pattern's data do not depend on which other
patterns are generated with it."""

#: Longest take (s): a C3D written by ezc3d holds at most 65535 mocap frames.
MAX_TAKE_S = 540.0

_FRAMES_PER_HOUR = 6 * FRAMES_PER_10_MINUTES


def rng_for(seed: int, pattern: str, stream: int, *index: int) -> np.random.Generator:
    """The generator of one random stream (plan, item, motion, ...) of a pattern."""
    return np.random.default_rng([int(seed), PATTERN_CODES[pattern], stream, *index])


# RNG stream numbers
STREAM_PLAN, STREAM_SPEECH, STREAM_MOTION, STREAM_GAPS = 0, 1, 2, 3
STREAM_NOISE, STREAM_CAMERA, STREAM_DAT = 4, 5, 6
STREAM_EVENTS, STREAM_SOUNDS, STREAM_CUTS = 7, 8, 9


@dataclass(frozen=True)
class ItemPlan:
    """One read item on the pattern's source and timeline.

    Attributes
    ----------
    item_id, category, take
        Inventory id and category, and the take that holds it.
    start_sample, n_samples
        The item's speech in the pattern source: samples ``[start, start + n)`` (48 kHz,
        video clock); the mouth is closed at both ends.
    tc_in, tc_out
        Cut (timeline frames, ``tc_out`` exclusive) around the valid reading: from the
        frame holding ``start_sample`` minus 0.1-0.25 s (floor) to the frame after its
        end plus 0.1-0.25 s (ceil); the reading's array starts and ends with 40-80 ms
        of silence, so the cut begins 0.14-0.36 s before the speech onset and ends
        0.14-0.36 s after its offset.
    """

    item_id: str
    category: str
    take: str
    start_sample: int
    n_samples: int
    tc_in: int
    tc_out: int


@dataclass(frozen=True)
class ReadingPlan:
    """One reading of a script entry, or the skipped entry itself.

    Attributes
    ----------
    script_index
        Row of the take's script (0-based).
    item_id, kind
        The item, and ``full``, ``false_start`` or ``skipped``.
    start_sample, n_samples
        The reading's sound array in the source (``-1, 0`` when skipped).
    onset_sample, offset_sample
        True speech onset and offset (source samples, offset exclusive;
        :func:`~corpus_tools.sample.events.sound_span`); ``-1`` when skipped.
    valid
        The last complete reading of the item in the take: the one its cut holds.
    """

    script_index: int
    item_id: str
    kind: str
    start_sample: int
    n_samples: int
    onset_sample: int
    offset_sample: int
    valid: bool


@dataclass(frozen=True)
class NoisePlan:
    """A breath, smack, cough or creak: its onset and offset (source samples)."""

    kind: str
    onset_sample: int
    offset_sample: int


@dataclass(frozen=True)
class TakePlan:
    """One take: a DV file and a C3D trial that starts and stops a few frames around it.

    Attributes
    ----------
    name
        Unique in the session (``full_t1``).
    dv_start_frame, n_video_frames
        Timeline frame of DV frame 0, and the DV length in frames.
    pre_frames, post_frames
        Video frames of mocap before DV frame 0 and after the last DV frame.
    items
        The items cut from the take (one per valid reading), in order.
    script
        The take's script: item ids in teleprompter order (a repeated item twice).
    script_texts
        Per script row, the text the teleprompter showed: the kana of the reading the
        row was read as (a false start's row: its full reading; a skipped row: what its
        reading would have said; the generator synthesizes each reading afresh, so
        the two rows of a repeat hold different texts).
    readings, noises
        Every reading (and skipped entry) in order, and every noise in order.
    """

    name: str
    dv_start_frame: int
    n_video_frames: int
    pre_frames: int
    post_frames: int
    items: tuple[ItemPlan, ...]
    script: tuple[str, ...] = ()
    readings: tuple[ReadingPlan, ...] = ()
    noises: tuple[NoisePlan, ...] = ()
    script_texts: tuple[str, ...] = ()

    @property
    def c3d_start_frame(self) -> int:
        """Timeline frame holding the trial's first mocap frame."""
        return self.dv_start_frame - self.pre_frames

    @property
    def n_mocap_frames(self) -> int:
        """Mocap frames in the trial (4 per video frame)."""
        return SUBFRAMES * (self.n_video_frames + self.pre_frames + self.post_frames)

    def mocap_time_s(self, k: np.ndarray) -> np.ndarray:
        """Take time (s from DV frame 0) of mocap frames ``k`` of the trial."""
        return (np.asarray(k, dtype=np.float64) / SUBFRAMES - self.pre_frames) * FRAME_S


@dataclass(frozen=True)
class TapePlan:
    """The pattern's DAT tape: one WAV covering every take.

    Attributes
    ----------
    name
        Tape name (``full_tape1``); its file is ``dat/<name>.wav``.
    start_s, end_s
        Timeline times (s) of DAT sample 0 and of the end of the recording.
    drift_ppm
        DAT clock rate against the video clock (ppm): DAT sample ``j`` is at timeline time
        ``start_s + j / (48000 * (1 + drift_ppm * 1e-6))``.
    """

    name: str
    start_s: float
    end_s: float
    drift_ppm: float

    @property
    def duration_s(self) -> float:
        """Length in DAT seconds."""
        return (self.end_s - self.start_s) * (1.0 + self.drift_ppm * 1e-6)

    @property
    def n_samples(self) -> int:
        """Samples in the WAV."""
        return round(self.duration_s * RATE_HZ)


@dataclass(frozen=True)
class PatternPlan:
    """The whole timeline of one pattern.

    Attributes
    ----------
    pattern
        ``full``, ``half`` or ``forehead``.
    origin_frame
        Timeline frame at source sample 0 (the first take's first DV frame).
    takes, tape
        The takes in order, and the tape that records them.
    n_source_samples
        Length of the source (48 kHz); silence after it.
    """

    pattern: str
    origin_frame: int
    takes: tuple[TakePlan, ...]
    tape: TapePlan
    n_source_samples: int

    @property
    def origin_s(self) -> float:
        """Timeline time (s) of source sample 0."""
        return self.origin_frame * FRAME_S

    def take_start_rel_s(self, take: TakePlan) -> float:
        """Source time (s after ``origin_s``) of a take's first DV frame."""
        return (take.dv_start_frame - self.origin_frame) * FRAME_S


@dataclass(frozen=True)
class Drives:
    """Mouth drives of one take at every mocap frame: ``(n_mocap_frames,)`` each."""

    opening: np.ndarray
    rounding: np.ndarray


class _SourceWriter:
    """Append items to a raw float32 file at increasing sample positions."""

    def __init__(self, path: Path):
        self.path = path
        self.fh = open(path, "wb")  # noqa: SIM115 - closed in finish()
        self.n = 0

    def put(self, start: int, x: np.ndarray) -> None:
        if start < self.n:
            raise ValueError("items overlap in the source")
        zeros = start - self.n
        while zeros > 0:
            k = min(zeros, 1 << 20)
            self.fh.write(bytes(4 * k))
            zeros -= k
        self.fh.write(np.ascontiguousarray(x, dtype="<f4").tobytes())
        self.n = start + x.shape[0]

    def finish(self) -> int:
        self.fh.close()
        return self.n


def open_source(path: Path, n_samples: int) -> np.ndarray:
    """The source written by :func:`plan_pattern` as a read-only ``(n,)`` float32 memmap."""
    if n_samples == 0:
        return np.zeros(0, np.float32)
    return np.memmap(path, dtype="<f4", mode="r", shape=(n_samples,))


def plan_pattern(
    pattern: str,
    seed: int,
    inventory: dict[str, Item],
    items: str,
    source_path: Path,
) -> tuple[PatternPlan, dict[str, Drives]]:
    """Lay out a pattern's session and synthesize its sounds into ``source_path``.

    Parameters
    ----------
    pattern
        ``full``, ``half`` or ``forehead``.
    seed
        Session seed.
    inventory
        The prompt inventory (id -> item), in reading order.
    items
        ``"sample"``: :data:`~corpus_tools.sample.reading.SAMPLE_SCRIPTS` (two takes of
        three or four script entries, 9-12 s each); ``"all"``: every inventory item in
        order, split into takes of 7.5-9 minutes, the speaker's actions and noises drawn
        (:mod:`corpus_tools.sample.reading`).
    source_path
        Raw float32 file to write the source to.

    Returns
    -------
    plan, drives
        The timeline, and per take the mouth drives at every mocap frame.
    """
    rng = rng_for(seed, pattern, STREAM_PLAN)
    code = PATTERN_CODES[pattern]
    origin = (code + 1) * _FRAMES_PER_HOUR + int(rng.integers(1, 40 * 1798))
    tape_lead_s = rng.uniform(3.0, 8.0)
    tape_tail_s = rng.uniform(2.0, 5.0)
    sign = 1.0 if (code + seed) % 2 == 0 else -1.0
    drift_ppm = sign * rng.uniform(10.0, 60.0)

    scripted = _sample_scripts(pattern, items, inventory)
    queue = list(inventory.values())
    writer = _SourceWriter(source_path)
    takes: list[TakePlan] = []
    drives: dict[str, Drives] = {}
    used_pre: set[int] = set()
    used_post: set[int] = set()
    dv_start = origin
    entry_no = 0  # next script entry of the pattern (its random streams)
    q = 0  # next inventory item (items="all")
    while (scripted is not None and len(takes) < len(scripted)) or (
        scripted is None and q < len(queue)
    ):
        j = len(takes)
        name = f"{pattern}_t{j + 1}"
        pre = _distinct(rng, used_pre)
        post = _distinct(rng, used_post)
        take_rel_s = (dv_start - origin) * FRAME_S
        take_target_s = min(rng.uniform(450.0, 530.0), MAX_TAKE_S)
        lead_out_s = rng.uniform(*((0.5, 0.7) if scripted else (0.6, 1.0)))
        take_first = round(take_rel_s * RATE_HZ)
        layout = _TakeLayout(name, take_first, origin)
        k = 0
        while True:
            if scripted is not None:
                if k == len(scripted[j]):
                    break
                item_id, action, noises = scripted[j][k]
                entry = sample_entry(
                    rng_for(seed, pattern, STREAM_EVENTS, entry_no),
                    item_id,
                    action,
                    noises,
                    first=not layout.readings_placed,
                )
            else:
                if q >= len(queue):
                    break
                item = queue[q]
                entry = draw_entry(
                    rng_for(seed, pattern, STREAM_EVENTS, entry_no),
                    item.item_id,
                    item.category,
                    first=not layout.readings_placed,
                )
            block = layout.lay_out(entry, inventory[entry.item_id], seed, pattern, entry_no)
            if scripted is None and layout.readings_placed:
                length_s = block.end / RATE_HZ + lead_out_s - take_rel_s
                if length_s > take_target_s:
                    break  # the entry opens the next take (same random streams there)
            layout.commit(block)
            entry_no += 1
            k += 1
            q += scripted is None
        if not layout.readings_placed:
            break
        end_rel_s = layout.end / RATE_HZ + lead_out_s
        n_video = math.ceil((end_rel_s - take_rel_s) / FRAME_S)
        take = TakePlan(
            name,
            dv_start,
            n_video,
            pre,
            post,
            tuple(layout.items),
            tuple(layout.script),
            tuple(layout.readings),
            tuple(layout.noises),
            tuple(layout.texts),
        )
        takes.append(take)
        c3d_rel_frames = dv_start - pre - origin
        opening = np.zeros(take.n_mocap_frames)
        rounding = np.zeros(take.n_mocap_frames)
        for start, sound in layout.sounds:
            writer.put(start, sound.signal)
            k0, o, r = _drive_piece(start, sound, c3d_rel_frames)
            opening[k0 : k0 + o.shape[0]] = o
            rounding[k0 : k0 + r.shape[0]] = r
        drives[name] = Drives(opening, rounding)
        dv_start = dv_start + n_video + round(rng.uniform(3.0, 6.0) / FRAME_S)
    n_source = writer.finish()
    last = takes[-1]
    tape = TapePlan(
        name=f"{pattern}_tape1",
        start_s=origin * FRAME_S - tape_lead_s,
        end_s=(last.dv_start_frame + last.n_video_frames) * FRAME_S + tape_tail_s,
        drift_ppm=float(drift_ppm),
    )
    return PatternPlan(pattern, origin, tuple(takes), tape, n_source), drives


def script_texts(
    pattern: str, seed: int, inventory: dict[str, Item], items: str
) -> list[tuple[str, str]]:
    """The script rows' ``(item_id, text)`` in reading order, without generating audio.

    The same texts :func:`plan_pattern` gives (``TakePlan.script_texts``): each entry's
    action from its events stream, each row's text from the plan of the reading it was
    read as (:func:`corpus_tools.sample.speech.item_text`), so writing the texts of an
    already generated session takes seconds. Every entry has its own streams, so the
    take split (which needs the audio lengths) does not change the rows.
    """
    scripted = _sample_scripts(pattern, items, inventory)
    if scripted is not None:
        entries = [(item_id, action) for take in scripted for item_id, action, _ in take]
    else:
        entries = [
            (
                it.item_id,
                draw_entry(
                    rng_for(seed, pattern, STREAM_EVENTS, n), it.item_id, it.category, True
                ).action,
            )
            for n, it in enumerate(inventory.values())
        ]
    rows: list[tuple[str, str]] = []
    for entry_no, (item_id, action) in enumerate(entries):
        category = inventory[item_id].category
        readings = {"repeat": (0, 1), "false_start": (1,)}.get(action, (0,))
        for r in readings:
            rng = rng_for(seed, pattern, STREAM_SPEECH, entry_no, r)
            rows.append((item_id, item_text(category, rng)))
    return rows


def _drive_piece(
    start: int, sound: Sound, c3d_rel_frames: int
) -> tuple[int, np.ndarray, np.ndarray]:
    """A sound's mouth drives at the mocap frames inside it: first frame, values."""
    n = sound.signal.shape[0]
    u0 = start / RATE_HZ / FRAME_S * SUBFRAMES - c3d_rel_frames * SUBFRAMES
    u1 = (start + n - 1) / RATE_HZ / FRAME_S * SUBFRAMES - c3d_rel_frames * SUBFRAMES
    k = np.arange(math.ceil(u0), math.floor(u1) + 1)
    pos = (c3d_rel_frames + k / SUBFRAMES) * FRAME_S * RATE_HZ - start
    xs = np.arange(n)
    return (
        int(k[0]) if k.size else 0,
        np.interp(pos, xs, sound.opening),
        np.interp(pos, xs, sound.rounding),
    )


@dataclass
class _Block:
    """One script entry laid out: its sounds, readings, noises and cut (not yet kept)."""

    sounds: list[tuple[int, Sound]]
    script: list[str]
    texts: list[str]
    readings: list[ReadingPlan]
    noises: list[NoisePlan]
    items: list[ItemPlan]
    end: int


class _TakeLayout:
    """Places a take's script entries one after another on the source."""

    def __init__(self, take: str, first_sample: int, origin: int):
        self.take = take
        self.origin = origin
        self.end = first_sample  # end of the last sound (the take's start at first)
        self.sounds: list[tuple[int, Sound]] = []
        self.script: list[str] = []
        self.texts: list[str] = []
        self.readings: list[ReadingPlan] = []
        self.noises: list[NoisePlan] = []
        self.items: list[ItemPlan] = []

    @property
    def readings_placed(self) -> bool:
        return any(r.kind != "skipped" for r in self.readings)

    def lay_out(
        self, entry: Entry, item: Item, seed: int, pattern: str, entry_no: int
    ) -> _Block:
        """Where the entry's gaps, noises and readings go after what is placed."""
        sounds_rng = rng_for(seed, pattern, STREAM_SOUNDS, entry_no)
        cut_rng = rng_for(seed, pattern, STREAM_CUTS, entry_no)
        index = len(self.script)
        block = _Block([], [entry.item_id], [], [], [], [], self.end)
        if entry.action == "repeat":
            block.script.append(entry.item_id)
        if entry.action == "skip":
            block.texts.append(
                item_text(item.category, rng_for(seed, pattern, STREAM_SPEECH, entry_no, 0))
            )
            block.readings.append(
                ReadingPlan(index, entry.item_id, "skipped", -1, 0, -1, -1, False)
            )
            return block
        t = self.end
        for r, gap in enumerate(entry.gaps):
            start = self._gap(gap, t, sounds_rng, block)
            speech = synthesize_item(
                item.category,
                rng_for(seed, pattern, STREAM_SPEECH, entry_no, r),
                RATE_HZ,
            )
            last = r == len(entry.gaps) - 1
            if entry.action == "repeat" or last:
                block.texts.append(speech.text)
            if entry.action == "false_start" and r == 0:
                sound = false_start(
                    speech, np.random.default_rng(entry.false_start_rng_seed)
                )
                kind = "false_start"
            else:
                sound = Sound(speech.signal, speech.opening, speech.rounding)
                kind = "full"
            on, off = sound_span(sound.signal, RATE_HZ)
            n = sound.signal.shape[0]
            block.sounds.append((start, sound))
            block.readings.append(
                ReadingPlan(
                    index + (r if entry.action == "repeat" else 0),
                    entry.item_id,
                    kind,
                    start,
                    n,
                    start + on,
                    start + off,
                    last,
                )
            )
            if last:
                margin_in = cut_rng.uniform(0.1, 0.25)
                margin_out = cut_rng.uniform(0.1, 0.25)
                tc_in = self.origin + math.floor((start / RATE_HZ - margin_in) / FRAME_S)
                tc_out = self.origin + math.ceil(
                    ((start + n) / RATE_HZ + margin_out) / FRAME_S
                )
                block.items.append(
                    ItemPlan(
                        entry.item_id, item.category, self.take, start, n, tc_in, tc_out
                    )
                )
            t = start + n
        block.end = t
        return block

    def _gap(self, gap: Gap, t: int, rng: np.random.Generator, block: _Block) -> int:
        """Place the gap's noises after sample ``t``; the next reading's start sample."""

        def s(lo: float, hi: float) -> int:
            return round(rng.uniform(lo, hi) * RATE_HZ)

        cursor = t
        placed = False
        for kind in ("smack", gap.extra):
            if kind and (kind != "smack" or gap.smack):
                cursor += s(0.12, 0.3)
                sound = MAKERS[kind](rng, RATE_HZ)
                self._noise(block, kind, cursor, sound)
                cursor += sound.signal.shape[0]
                placed = True
        lead, tail = s(0.1, 0.25), s(0.1, 0.25)
        breath_sound = MAKERS["breath"](rng, RATE_HZ) if gap.breath else None
        need = cursor + (lead if placed else 0)
        if breath_sound is not None:
            need = cursor + lead + breath_sound.signal.shape[0] + tail
        start = max(t + round(gap.pause_s * RATE_HZ), need)
        if breath_sound is not None:
            self._noise(
                block, "breath", start - tail - breath_sound.signal.shape[0], breath_sound
            )
        return start

    @staticmethod
    def _noise(block: _Block, kind: str, start: int, sound: Sound) -> None:
        on, off = sound_span(sound.signal, RATE_HZ)
        block.sounds.append((start, sound))
        block.noises.append(NoisePlan(kind, start + on, start + off))

    def commit(self, block: _Block) -> None:
        """Keep a laid-out entry."""
        self.sounds += sorted(block.sounds, key=lambda p: p[0])
        self.script += block.script
        self.texts += block.texts
        self.readings += block.readings
        self.noises += sorted(block.noises, key=lambda n: n.onset_sample)
        self.items += block.items
        self.end = block.end


def _sample_scripts(
    pattern: str, items: str, inventory: dict[str, Item]
) -> tuple[tuple[tuple[str, str, str], ...], ...] | None:
    if items != "sample":
        return None  # "all": split on the fly by duration
    scripts = SAMPLE_SCRIPTS[pattern]
    missing = [e[0] for take in scripts for e in take if e[0] not in inventory]
    if missing:
        raise CorpusError(
            f"the sample session reads items {', '.join(missing)}, which the "
            "inventory lacks"
        )
    return scripts


def _distinct(rng: np.random.Generator, used: set[int]) -> int:
    """A pre/post roll (2-11 video frames) not used by an earlier take while one is free."""
    free = [v for v in range(2, 12) if v not in used]
    v = int(rng.choice(free)) if free else int(rng.integers(2, 12))
    used.add(v)
    return v
