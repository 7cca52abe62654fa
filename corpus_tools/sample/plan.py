"""The timeline of a synthetic pattern session: takes, items, pauses, tape, and the speech.

One pattern is one recording session on one timecode timeline (29.97 fps drop-frame;
timeline frame ``n`` lies at ``n * 1001 / 30000`` s). Its takes follow each other with a
few seconds of silence between them (DV and Vicon stop, the DAT keeps recording); inside a
take the speaker reads the items with pauses of 0.6-1.5 s, mouth closed before and after
each one. :func:`plan_pattern` lays that out, synthesizes every item's speech into one
continuous **source** (float32, 48 kHz on the video clock; source sample ``i`` sounds at
timeline time ``origin_s + i / 48000``, ``origin_s`` = the first take's first DV frame),
and samples the items' mouth opening and lip rounding at every mocap frame of every take.

The source is streamed to a raw float32 file (not held in memory), so a full-size pattern
(50 minutes) costs one item's worth of memory here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from corpus_tools.errors import CorpusError
from corpus_tools.sample.speech import synthesize_item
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

#: The default small session: per take, items covering the four categories.
SAMPLE_TAKES: tuple[tuple[str, ...], ...] = (
    ("a01", "w001", "s001"),
    ("da01", "b01", "w002"),
)
#: Longest take (s): a C3D written by ezc3d holds at most 65535 mocap frames.
MAX_TAKE_S = 540.0

_FRAMES_PER_HOUR = 6 * FRAMES_PER_10_MINUTES


def rng_for(seed: int, pattern: str, stream: int, *index: int) -> np.random.Generator:
    """The generator of one random stream (plan, item, motion, ...) of a pattern."""
    return np.random.default_rng([int(seed), PATTERN_CODES[pattern], stream, *index])


# RNG stream numbers
STREAM_PLAN, STREAM_SPEECH, STREAM_MOTION, STREAM_GAPS = 0, 1, 2, 3
STREAM_NOISE, STREAM_CAMERA, STREAM_DAT = 4, 5, 6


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
        Cut (timeline frames, ``tc_out`` exclusive): the item plus 0.1-0.25 s margins.
    """

    item_id: str
    category: str
    take: str
    start_sample: int
    n_samples: int
    tc_in: int
    tc_out: int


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
        The items read in the take, in order.
    """

    name: str
    dv_start_frame: int
    n_video_frames: int
    pre_frames: int
    post_frames: int
    items: tuple[ItemPlan, ...]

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


def _take_groups(items: str, inventory: dict[str, Item]) -> list[list[Item]] | None:
    if items == "sample":
        missing = [i for take in SAMPLE_TAKES for i in take if i not in inventory]
        if missing:
            raise CorpusError(
                f"the sample session reads items {', '.join(missing)}, which the "
                "inventory lacks"
            )
        return [[inventory[i] for i in take] for take in SAMPLE_TAKES]
    return None  # "all": split on the fly by duration


def plan_pattern(
    pattern: str,
    seed: int,
    inventory: dict[str, Item],
    items: str,
    source_path: Path,
) -> tuple[PatternPlan, dict[str, Drives]]:
    """Lay out a pattern's session and synthesize its speech into ``source_path``.

    Parameters
    ----------
    pattern
        ``full``, ``half`` or ``forehead``.
    seed
        Session seed.
    inventory
        The prompt inventory (id -> item), in reading order.
    items
        ``"sample"``: :data:`SAMPLE_TAKES` (two takes, about 8 s each); ``"all"``: every
        inventory item in order, split into takes of 7.5-9 minutes.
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

    groups = _take_groups(items, inventory)
    queue: Sequence[Item] = list(inventory.values()) if groups is None else []
    pending = list(groups) if groups is not None else None

    writer = _SourceWriter(source_path)
    takes: list[TakePlan] = []
    drives: dict[str, Drives] = {}
    used_pre: set[int] = set()
    used_post: set[int] = set()
    dv_start = origin
    q = 0  # next inventory item (items="all")
    item_no = 0
    while True:
        if pending is not None:
            if not pending:
                break
            group: list[Item] | None = pending.pop(0)
        else:
            if q >= len(queue):
                break
            group = None
        j = len(takes)
        name = f"{pattern}_t{j + 1}"
        pre = _distinct(rng, used_pre)
        post = _distinct(rng, used_post)
        take_rel_s = (dv_start - origin) * FRAME_S
        take_target_s = rng.uniform(450.0, 530.0)
        cursor = round((take_rel_s + rng.uniform(0.6, 1.0)) * RATE_HZ)
        placed: list[ItemPlan] = []
        pieces: list[tuple[int, np.ndarray, np.ndarray]] = []  # (k0, opening, rounding)
        c3d_rel_frames = dv_start - pre - origin
        end_sample = cursor
        while True:
            if group is not None:
                if len(placed) == len(group):
                    break
                item = group[len(placed)]
            else:
                if q >= len(queue):
                    break
                item = queue[q]
            speech = synthesize_item(
                item.category, rng_for(seed, pattern, STREAM_SPEECH, item_no), RATE_HZ
            )
            n = speech.signal.shape[0]
            lead_out_s = rng.uniform(0.6, 1.0)
            if group is None and placed:
                length_s = (cursor + n) / RATE_HZ + lead_out_s - take_rel_s
                if length_s > min(take_target_s, MAX_TAKE_S):
                    break  # the item opens the next take (same speech stream there)
            item_no += 1
            q += group is None
            writer.put(cursor, speech.signal)
            margin_in = rng.uniform(0.1, 0.25)
            margin_out = rng.uniform(0.1, 0.25)
            tc_in = origin + math.floor((cursor / RATE_HZ - margin_in) / FRAME_S)
            tc_out = origin + math.ceil(((cursor + n) / RATE_HZ + margin_out) / FRAME_S)
            placed.append(
                ItemPlan(item.item_id, item.category, name, cursor, n, tc_in, tc_out)
            )
            # Mouth drives at the mocap frames inside the item.
            u0 = cursor / RATE_HZ / FRAME_S * SUBFRAMES - c3d_rel_frames * SUBFRAMES
            u1 = (
                cursor + n - 1
            ) / RATE_HZ / FRAME_S * SUBFRAMES - c3d_rel_frames * SUBFRAMES
            k = np.arange(math.ceil(u0), math.floor(u1) + 1)
            pos = (c3d_rel_frames + k / SUBFRAMES) * FRAME_S * RATE_HZ - cursor
            xs = np.arange(n)
            pieces.append(
                (
                    int(k[0]) if k.size else 0,
                    np.interp(pos, xs, speech.opening),
                    np.interp(pos, xs, speech.rounding),
                )
            )
            end_sample = cursor + n
            cursor = end_sample + round(rng.uniform(0.6, 1.5) * RATE_HZ)
            last_lead_out = lead_out_s
        if not placed:
            break
        end_rel_s = end_sample / RATE_HZ + last_lead_out
        n_video = math.ceil((end_rel_s - take_rel_s) / FRAME_S)
        take = TakePlan(name, dv_start, n_video, pre, post, tuple(placed))
        takes.append(take)
        opening = np.zeros(take.n_mocap_frames)
        rounding = np.zeros(take.n_mocap_frames)
        for k0, o, r in pieces:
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


def _distinct(rng: np.random.Generator, used: set[int]) -> int:
    """A pre/post roll (2-11 video frames) not used by an earlier take while one is free."""
    free = [v for v in range(2, 12) if v not in used]
    v = int(rng.choice(free)) if free else int(rng.integers(2, 12))
    used.add(v)
    return v
