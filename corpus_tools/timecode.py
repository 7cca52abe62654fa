"""SMPTE 29.97 drop-frame timecode: labels, frame numbers and seconds.

The DV camera and the Vicon system share one timecode generator running NTSC drop-frame
time. A label ``HH:MM:SS;FF`` names a frame on that timeline; the label skips frame numbers
00 and 01 at the start of every minute except minutes divisible by ten, so that the labels
keep pace with the wall clock although the picture runs at 30000/1001 frames per second.

Read :func:`parse_timecode` and :func:`format_timecode` first. We compute it here rather
than through the ``timecode`` package because its real-time conversions are off by one
frame (DESIGN.md, known pitfalls) and the arithmetic is short enough to test
exhaustively: frame ``n`` of the timeline lies at ``n * 1001 / 30000`` s.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING, Any

from corpus_tools.errors import CorpusError

if TYPE_CHECKING:
    from fractions import Fraction

    FRAME_RATE: Fraction
    """Video frames per second on the NTSC timeline (``Fraction(30000, 1001)``)."""
    FRAME_DURATION: Fraction
    """Seconds per video frame (``Fraction(1001, 30000)``)."""

MOCAP_FRAME_PERIOD_S = 1001 / 120000
"""One genlocked mocap frame: a quarter of an NTSC video frame (s)."""

NOMINAL_FPS = 30
FRAMES_PER_10_MINUTES = 17982  # 10 * 60 * 30 - 9 * 2
FRAMES_PER_MINUTE = 1798  # a minute with two labels dropped
FRAMES_PER_DAY = 2589408  # 24 * 6 * 17982

_LABEL = re.compile(r"^(\d{2}):(\d{2}):(\d{2});(\d{2})$")


def parse_timecode(label: str, *, where: str | None = None) -> int:
    """Return the frame number of a drop-frame label ``HH:MM:SS;FF``.

    ``where`` names the file and line for the error message. Labels that drop-frame
    counting skips (``00:01:00;00``), out-of-range fields and non-drop-frame labels
    (``00:01:00:00``) are refused.

    Notes
    -----
    Count nominal frames at 30 per second, then take back the two labels dropped in
    every minute that is not a multiple of ten (SMPTE ST 12-1 drop-frame counting):
    ``n = nominal - 2 * (minutes - minutes // 10)``.

    Examples
    --------
    Minute 1 starts at label ``;02`` (``;00`` and ``;01`` do not exist); minute 10 keeps
    them:

    >>> parse_timecode("00:00:59;29"), parse_timecode("00:01:00;02")
    (1799, 1800)
    >>> parse_timecode("00:10:00;00")
    17982
    >>> parse_timecode("00:01:00;00")
    Traceback (most recent call last):
    ...
    corpus_tools.errors.CorpusError: timecode '00:01:00;00' does not exist ...
    """
    match = _LABEL.match(label.strip()) if isinstance(label, str) else None
    if match is None:
        raise CorpusError(
            f"malformed timecode {label!r}: expected drop-frame HH:MM:SS;FF",
            item=where,
        )
    hours, minutes, seconds, frames = (int(g) for g in match.groups())
    if hours > 23 or minutes > 59 or seconds > 59 or frames > 29:
        raise CorpusError(f"timecode {label!r} has a field out of range", item=where)
    if seconds == 0 and frames < 2 and minutes % 10 != 0:
        raise CorpusError(
            f"timecode {label!r} does not exist in drop-frame counting "
            "(frames 00 and 01 are skipped at the start of this minute)",
            item=where,
        )
    total_minutes = 60 * hours + minutes
    nominal = ((hours * 60 + minutes) * 60 + seconds) * NOMINAL_FPS + frames
    return nominal - 2 * (total_minutes - total_minutes // 10)


def format_timecode(frame: int) -> str:
    """Return the drop-frame label of timeline frame ``frame`` (wraps at 24 hours).

    The inverse of :func:`parse_timecode`: add back the labels skipped before
    ``frame`` (18 per full ten minutes, 2 per later minute), then split the nominal
    count into fields.

    >>> format_timecode(1800), format_timecode(17982)
    ('00:01:00;02', '00:10:00;00')
    """
    if frame < 0:
        raise CorpusError(f"negative timecode frame number {frame}")
    frame = int(frame) % FRAMES_PER_DAY
    tens, rest = divmod(frame, FRAMES_PER_10_MINUTES)
    skipped = 18 * tens
    if rest >= 2:
        skipped += 2 * ((rest - 2) // FRAMES_PER_MINUTE)
    nominal = frame + skipped
    frames = nominal % NOMINAL_FPS
    seconds = nominal // NOMINAL_FPS % 60
    minutes = nominal // (NOMINAL_FPS * 60) % 60
    hours = nominal // (NOMINAL_FPS * 3600)
    return f"{hours:02d}:{minutes:02d}:{seconds:02d};{frames:02d}"


def frame_to_seconds(frame: int | float) -> float:
    """Seconds from timeline frame 0 to the start of ``frame``."""
    return float(frame) * 1001.0 / 30000.0


def seconds_to_frame(seconds: float) -> float:
    """Fractional timeline frame at ``seconds``."""
    return float(seconds) * 30000.0 / 1001.0


def __getattr__(name: str) -> Any:
    """``FRAME_RATE`` and ``FRAME_DURATION`` as exact fractions, made when first asked
    for (the ``fractions`` module is not imported by the jobs that need neither)."""
    if name in ("FRAME_RATE", "FRAME_DURATION"):
        from fractions import Fraction

        return Fraction(30000, 1001) if name == "FRAME_RATE" else Fraction(1001, 30000)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def audio_samples_for_frames(n_frames: int, rate_hz: int = 48000) -> int:
    """Audio samples spanned by ``n_frames`` video frames from a frame boundary.

    At 48 kHz five frames hold exactly 8008 samples (1601.6 per frame). A clip of ``n``
    frames gets ``floor(n * 8008 / 5 + 1/2)``: the samples whose start instants lie in
    ``[0, n * 1001/30000)`` rounded to the nearest sample, the one documented rule
    every stage uses so that the lengths of audio and video always agree.
    """
    # int(n * 1001 * rate / 30000 + 1/2) in integers: (2 n 1001 rate + 30000) / 60000
    num, den = 2 * int(n_frames) * 1001 * int(rate_hz) + 30000, 60000
    if (n_frames, rate_hz) != (int(n_frames), int(rate_hz)):
        raise CorpusError(f"frames and rate must be integers, got {n_frames}, {rate_hz}")
    return num // den if num >= 0 else -(-num // den)
