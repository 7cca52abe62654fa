"""Just enough of ISO/IEC 14496-12 (the MP4 box structure) to check a proxy file.

:func:`read_tracks` walks ``moov`` and returns, per track, its handler (``vide``,
``soun``), media timescale, sample count, sample durations (``stts``) and edit list
(``elst``): what the proxy stage checks on every file it writes (n frames of constant
duration; an audio edit list that starts after the encoder's priming samples and lasts
exactly the WAV's sample count). Box layout: a 32-bit big-endian size and a 4-byte type,
a 64-bit size when the size is 1; ``mvhd``, ``mdhd``, ``elst`` version 1 use 64-bit times.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from corpus_tools.errors import CorpusError

_CONTAINERS = {b"moov", b"trak", b"edts", b"mdia", b"minf", b"stbl"}


@dataclass(frozen=True)
class EditSegment:
    """One ``elst`` entry.

    Attributes
    ----------
    duration
        Length of the segment on the presentation timeline, in *movie* timescale units.
    media_time
        First media time shown, in the track's *media* timescale (-1: an empty edit).
    """

    duration: int
    media_time: int


@dataclass(frozen=True)
class Track:
    """What :func:`read_tracks` reports for one ``trak``.

    Attributes
    ----------
    handler
        ``vide`` or ``soun`` (the ``hdlr`` box's handler type).
    timescale
        Media time units per second (``mdhd``).
    sample_count
        Samples in the track (``stsz``): video frames, or AAC packets of 1024 samples.
    sample_deltas
        ``(count, delta)`` runs of the decoding time table (``stts``), media units.
    edits
        The edit list (empty if the track has none).
    """

    handler: str
    timescale: int
    sample_count: int
    sample_deltas: tuple[tuple[int, int], ...]
    edits: tuple[EditSegment, ...]


@dataclass(frozen=True)
class Movie:
    """The movie timescale (``mvhd``) and the tracks, in file order."""

    timescale: int
    tracks: tuple[Track, ...]

    def track(self, handler: str) -> Track:
        """The first track with this handler; CorpusError if there is none."""
        for track in self.tracks:
            if track.handler == handler:
                return track
        raise CorpusError(f"MP4 has no {handler} track")


def _boxes(
    data: bytes, start: int, end: int, path: Path
) -> Iterator[tuple[bytes, int, int]]:
    """(type, payload start, payload end) of the boxes in ``data[start:end]``."""
    pos = start
    while pos + 8 <= end:
        size, kind = struct.unpack_from(">I4s", data, pos)
        head = 8
        if size == 1:
            (size,) = struct.unpack_from(">Q", data, pos + 8)
            head = 16
        elif size == 0:
            size = end - pos
        if size < head or pos + size > end:
            raise CorpusError(
                f"MP4 box {kind!r} at byte {pos} overruns its parent", path=path
            )
        yield kind, pos + head, pos + size
        pos += size


def _find(
    data: bytes, start: int, end: int, kind: bytes, path: Path
) -> tuple[int, int] | None:
    for k, s, e in _boxes(data, start, end, path):
        if k == kind:
            return s, e
    return None


def _full(data: bytes, start: int) -> tuple[int, int]:
    """(version, payload start after the version/flags word) of a full box."""
    return data[start], start + 4


def _track(data: bytes, start: int, end: int, path: Path) -> Track:
    handler, timescale, count = "", 0, 0
    deltas: tuple[tuple[int, int], ...] = ()
    edits: list[EditSegment] = []
    stack = [(start, end)]
    while stack:
        s0, e0 = stack.pop()
        for kind, s, e in _boxes(data, s0, e0, path):
            if kind in _CONTAINERS:
                stack.append((s, e))
            elif kind == b"hdlr":
                handler = data[s + 8 : s + 12].decode("latin-1")
            elif kind == b"mdhd":
                version, p = _full(data, s)
                timescale = struct.unpack_from(">I", data, p + (16 if version else 8))[0]
            elif kind == b"stsz":
                _, p = _full(data, s)
                count = struct.unpack_from(">I", data, p + 4)[0]
            elif kind == b"stts":
                _, p = _full(data, s)
                (n,) = struct.unpack_from(">I", data, p)
                deltas = tuple(
                    struct.unpack_from(">II", data, p + 4 + 8 * i) for i in range(n)
                )
            elif kind == b"elst":
                version, p = _full(data, s)
                (n,) = struct.unpack_from(">I", data, p)
                fmt, step = (">Qq", 20) if version else (">Ii", 12)
                for i in range(n):
                    dur, media = struct.unpack_from(fmt, data, p + 4 + step * i)
                    edits.append(EditSegment(int(dur), int(media)))
    return Track(handler, timescale, count, deltas, tuple(edits))


def read_tracks(path: str | os.PathLike[str]) -> Movie:
    """Read the movie header and every track's tables from an MP4 file.

    Raises
    ------
    CorpusError
        The file cannot be read, has no ``moov`` box, or a box overruns its parent.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise CorpusError(f"cannot read MP4: {exc.strerror}", path=path) from exc
    moov = _find(data, 0, len(data), b"moov", path)
    if moov is None:
        raise CorpusError("not an MP4 file (no moov box)", path=path)
    timescale = 0
    tracks = []
    for kind, s, e in _boxes(data, *moov, path):
        if kind == b"mvhd":
            version, p = _full(data, s)
            timescale = struct.unpack_from(">I", data, p + (16 if version else 8))[0]
        elif kind == b"trak":
            tracks.append(_track(data, s, e, path))
    return Movie(timescale, tuple(tracks))
