"""NTSC DV files: write, probe, read per-frame timecode, cut by frames, decode audio.

A DV file here is a raw DIF stream of NTSC (525/60) DV25 frames of exactly
:data:`DV_FRAME_BYTES` bytes each: frame ``k`` is bytes ``[k * 120000, (k + 1) * 120000)``.
That fixed size is what makes clips exact and cheap: a clip is a byte range of whole frames,
so :func:`cut_dv` copies bytes (in the kernel, :func:`copy_byte_range`) and never
re-encodes or remuxes (a remux with ffmpeg rewrites
every frame's timecode and the recording date, see DESIGN.md).

Timecode is read from every frame's subcode pack (0x13) by :mod:`corpus_tools.io.dv_dif`,
never from ffmpeg, which only reports the first frame's. Audio is unshuffled from the DIF
audio blocks by :func:`corpus_tools.io.dv_dif.decode_audio` too: the same samples as
ffmpeg's DV demuxer, in-process and without a pipe.

Audio clock. NTSC DV audio at 48 kHz is locked to the picture: frames carry 1600, 1602,
1602, 1602, 1602 samples (8008 per 5 frames, 1601.6 per frame on average). ffmpeg's DV
muxer puts 1600 samples in file frame 0, so it needs ``muxer_audio_samples(n)`` samples
(<= ``audio_samples_for_frames(n)``) for ``n`` frames; decoding gives back exactly the
samples written, concatenated frame by frame. The audio of a file is one continuous
signal: decoded sample ``i`` lies at ``i / 48000`` s after the start of the file's frame
0. By the project's rule (:func:`corpus_tools.timecode.audio_samples_for_frames`) frame
``k`` starts at sample ``audio_samples_for_frames(k)`` and ``n`` frames span
``audio_samples_for_frames(n)`` samples; :func:`read_dv_audio` returns exactly that span
(padding with zeros past the end of the decoded audio, which is at most 2 samples short
of ``audio_samples_for_frames(n_frames)``).
"""

from __future__ import annotations

import errno
import functools
import mmap
import os
import subprocess
import tempfile
import threading
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from fractions import Fraction
from pathlib import Path

import numpy as np

from corpus_tools.atomic import atomic_path
from corpus_tools.errors import CorpusError
from corpus_tools.io import dv_dif
from corpus_tools.io.dv_dif import DV_FRAME_BYTES, encode_timecode_pack, open_dif
from corpus_tools.timecode import (
    FRAME_RATE,
    FRAMES_PER_DAY,
    audio_samples_for_frames,
    format_timecode,
    parse_timecode,
)

__all__ = [
    "AUDIO_RATE_HZ",
    "DV_FRAME_BYTES",
    "HEIGHT",
    "WIDTH",
    "DvInfo",
    "TimecodeRun",
    "copy_byte_range",
    "cut_dv",
    "extract_dv_from_avi",
    "iter_dv_audio",
    "iter_dv_audio_range",
    "muxer_audio_samples",
    "probe_dv",
    "probe_dv_timecodes",
    "read_dv_audio",
    "read_frame_audio_samples",
    "read_frame_timecodes",
    "set_frame_timecodes",
    "timecode_runs",
    "timecode_step",
    "write_dv",
]

WIDTH = 720
HEIGHT = 480
AUDIO_RATE_HZ = 48000
AUDIO_CHANNELS = 2
_BYTES_PER_SAMPLE = 2 * AUDIO_CHANNELS  # int16 stereo


@dataclass(frozen=True)
class DvInfo:
    """What :func:`probe_dv` learns from an NTSC DV file's DIF headers.

    Attributes
    ----------
    path
        The file probed.
    system
        ``"NTSC"`` (525/60; PAL files are refused).
    width, height
        Picture size in pixels (720 x 480).
    frame_rate
        Base frame rate in frames per second, ``Fraction(30000, 1001)``.
    n_frames
        Whole 120,000-byte frames in the file.
    first_timecode, last_timecode
        Drop-frame labels ``HH:MM:SS;FF`` of the first and last frame.
    first_tc_frame
        Timeline frame number of the first frame (drop-frame counting).
    discontinuities
        Frame indices ``k >= 1`` whose timecode is not the previous frame's plus one
        (wrapping at 24 hours). Empty for a continuous recording.
    audio_rate_hz, audio_channels, audio_bits
        Audio format from the AAUX source pack (0 if the file has no audio packs).
    recording_date
        ISO 8601 recording date/time of the first frame (VAUX packs 0x62/0x63), or None.
    """

    path: str
    system: str
    width: int
    height: int
    frame_rate: Fraction
    n_frames: int
    first_timecode: str
    last_timecode: str
    first_tc_frame: int
    discontinuities: tuple[int, ...]
    audio_rate_hz: int
    audio_channels: int
    audio_bits: int
    recording_date: str | None

    @property
    def duration_s(self) -> float:
        """Seconds spanned by the frames: ``n_frames * 1001 / 30000``."""
        return float(self.n_frames / self.frame_rate)


def _ffmpeg() -> str:
    import imageio_ffmpeg

    return imageio_ffmpeg.get_ffmpeg_exe()


def _ffmpeg_env() -> dict[str, str]:
    # UTC so that any date ffmpeg derives from metadata does not depend on the machine.
    return {**os.environ, "TZ": "UTC"}


def muxer_audio_samples(n_frames: int) -> int:
    """Samples ffmpeg's DV muxer consumes for ``n_frames`` frames (1600, then 4 x 1602).

    Frame ``k`` of a file written by ffmpeg holds 1600 samples if ``k % 5 == 0`` and 1602
    otherwise, so this is ``8008 * (n // 5) + (1600 + 1602 * (n % 5 - 1) if n % 5 else 0)``.
    It is at most 2 samples below ``audio_samples_for_frames(n_frames)``.
    """
    q, r = divmod(int(n_frames), 5)
    return 8008 * q + (1600 + 1602 * (r - 1) if r else 0)


# --------------------------------------------------------------------------- reading


def read_frame_timecodes(path: str | os.PathLike[str]) -> np.ndarray:
    """Timeline frame number (int64, drop-frame counting) of every frame of a DV file.

    Read from each frame's subcode timecode pack (0x13): 240 bytes per frame by
    ``pread``, decoded vectorised, so the cost is one page per frame. Numbers are
    in ``[0, 2589408)``: a recording that crosses midnight wraps to 0.

    Raises
    ------
    CorpusError
        The file is not NTSC DV, or a frame has no or an invalid timecode.
    """
    dif = open_dif(path)
    packs, found = dv_dif.timecode_packs(dif)
    return dv_dif.decode_timecodes(packs, found, path=dif.path)


def _discontinuities(tc: np.ndarray) -> tuple[int, ...]:
    step = np.diff(tc) % FRAMES_PER_DAY
    return tuple(int(k) + 1 for k in np.flatnonzero(step != 1))


@dataclass(frozen=True)
class TimecodeRun:
    """A stretch of a DV file whose frames' timecodes count up by one.

    Attributes
    ----------
    dv_first_frame
        Index in the file of the run's first frame.
    tc_first_frame
        Timeline frame number (drop-frame counting) of that frame's timecode.
    n_frames
        Frames in the run.
    """

    dv_first_frame: int
    tc_first_frame: int
    n_frames: int

    @property
    def tc_end_frame(self) -> int:
        """Timeline frame just after the run (exclusive end; may pass 24 h)."""
        return self.tc_first_frame + self.n_frames


def timecode_runs(tc_frames: np.ndarray) -> tuple[TimecodeRun, ...]:
    """The contiguous stretches of a DV file's per-frame timecodes, in file order.

    A new run starts wherever a frame's timecode is not the previous frame's plus one
    (modulo 24 hours): frames dropped in capture (the timecode jumps forward), a camera
    stopped and restarted (free-run timecode jumps forward, a new origin may jump
    anywhere).
    """
    tc = np.asarray(tc_frames, dtype=np.int64)
    if tc.size == 0:
        return ()
    breaks = np.flatnonzero(np.diff(tc) % FRAMES_PER_DAY != 1) + 1
    starts = np.concatenate([[0], breaks])
    stops = np.concatenate([breaks, [tc.size]])
    return tuple(
        TimecodeRun(int(a), int(tc[a]), int(b - a))
        for a, b in zip(starts, stops, strict=True)
    )


def timecode_step(before: int, after: int) -> int:
    """Signed timeline step from a frame's timecode to the next one's (1 = no break).

    Wrapped into ``(-12 h, +12 h]``, so a recording across midnight steps by 1.
    """
    half = FRAMES_PER_DAY // 2
    return (int(after) - int(before) + half - 1) % FRAMES_PER_DAY - half + 1


def probe_dv(path: str | os.PathLike[str]) -> DvInfo:
    """Check an NTSC DV file and describe it, reading only the DIF headers.

    Raises
    ------
    CorpusError
        Refusals, each naming the file: not a DV file (no DIF header, e.g. a WAV renamed
        ``.dv``), DV in AVI (use :func:`extract_dv_from_avi`), PAL DV, a file cut
        mid-frame, a wrong frame size, frames without (or with invalid or non-drop-frame)
        timecode.
    """
    return probe_dv_timecodes(path)[0]


def probe_dv_timecodes(path: str | os.PathLike[str]) -> tuple[DvInfo, np.ndarray]:
    """:func:`probe_dv` and every frame's timecode (:func:`read_frame_timecodes`).

    The description needs every frame's timecode pack (for its discontinuities), so a
    caller that wants both gets them from one read of the subcode packs. Refusals as
    :func:`probe_dv`'s.
    """
    dif = open_dif(path)
    packs, found = dv_dif.timecode_packs(dif)
    tc = dv_dif.decode_timecodes(packs, found, path=dif.path)
    as_packs, as_found = dv_dif.audio_source_packs(dif, 0, min(dif.n_frames, 30))
    rate, channels, bits = dv_dif.audio_format(as_packs, as_found)
    info = DvInfo(
        path=dif.path,
        system="NTSC",
        width=WIDTH,
        height=HEIGHT,
        frame_rate=FRAME_RATE,
        n_frames=dif.n_frames,
        first_timecode=format_timecode(int(tc[0])),
        last_timecode=format_timecode(int(tc[-1])),
        first_tc_frame=int(tc[0]),
        discontinuities=_discontinuities(tc),
        audio_rate_hz=rate,
        audio_channels=channels,
        audio_bits=bits,
        recording_date=dv_dif.recording_datetime(dif),
    )
    return info, tc


def read_frame_audio_samples(path: str | os.PathLike[str]) -> np.ndarray:
    """Audio samples (per channel) carried by each frame, int64 (n_frames,), from AAUX.

    For locked 48 kHz NTSC audio the values cycle 1600/1602 (8008 per 5 frames); the
    decoded audio of frames ``[a, b)`` has ``counts[a:b].sum()`` samples.
    """
    dif = open_dif(path)
    packs, found = dv_dif.audio_source_packs(dif)
    return dv_dif.audio_samples_per_frame(packs, found, path=dif.path)


def _frame_counts(
    path: str, packs: np.ndarray, found: np.ndarray, first: int, ref: int | None
) -> tuple[np.ndarray, int]:
    """Samples per frame of frames ``first, ...`` from their AAUX source packs, checked.

    ``ref`` is frame 0's format byte (pack byte 4), None when these rows start at frame
    0: then the format must be 48 kHz stereo 16-bit. Every frame must have a pack, the
    format of frame 0 and at most 1620 samples. Returns the counts and ``ref``.
    """
    if ref is None:
        rate, channels, bits = dv_dif.audio_format(packs, found)
        if (rate, channels, bits) != (AUDIO_RATE_HZ, AUDIO_CHANNELS, 16):
            raise CorpusError(
                f"DV audio is {rate} Hz, {channels} channels, {bits}-bit; expected "
                "48000 Hz stereo 16-bit",
                path=path,
            )
    counts = dv_dif.audio_samples_per_frame(packs, found, path=path, first=first)
    if ref is None:
        ref = int(packs[0, 4])
    other = np.flatnonzero((packs[:, 4] & 0x3F) != (ref & 0x3F))
    if other.size:
        raise CorpusError(
            f"frame {first + int(other[0])} changes the audio format (AAUX source pack); "
            "expected 48000 Hz stereo 16-bit throughout",
            path=path,
        )
    big = np.flatnonzero(counts > dv_dif.AUDIO_VALUES_PER_FRAME // AUDIO_CHANNELS)
    if big.size:
        raise CorpusError(
            f"frame {first + int(big[0])} announces {int(counts[big[0]])} audio samples, "
            "more than a frame holds",
            path=path,
        )
    return counts, ref


@functools.lru_cache(maxsize=8)
def _sample_starts_cached(path: str, _identity: tuple[int, ...]) -> np.ndarray:
    dif = open_dif(path, (0, 1))
    packs, found = dv_dif.audio_source_packs(dif)
    counts, _ = _frame_counts(dif.path, packs, found, 0, None)
    starts = np.concatenate([[0], np.cumsum(counts)])
    starts.setflags(write=False)
    return starts


def _sample_starts(path: str) -> np.ndarray:
    """Decoded-sample index of the start of every frame, (n_frames + 1,) int64.

    From each frame's AAUX count (one page per frame), cached per file identity (inode,
    size, mtime) so that many clips of one long take read the counts once. Refuses audio
    other than 48 kHz stereo 16-bit (in any frame).
    """
    st = os.stat(path)
    return _sample_starts_cached(
        os.path.realpath(path), (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)
    )


def _decode_cmd(path: str, byte_start: int, byte_end: int) -> list[str]:
    """ffmpeg decoding the audio of a byte range (the reference the tests compare to)."""
    src = f"subfile,,start,{byte_start},end,{byte_end},,:file:{os.path.abspath(path)}"
    return [
        _ffmpeg(),
        "-hide_banner",
        "-nostdin",
        "-loglevel",
        "error",
        "-f",
        "dv",
        "-i",
        src,
        "-map",
        "0:a:0",
        "-c:a",
        "pcm_s16le",
        "-f",
        "s16le",
        "pipe:1",
    ]


_DECODE_CHUNK_FRAMES = 64
"""Frames mapped and decoded at once (7.7 MB): bounded memory, few numpy calls."""


_FULL_COUNTS = np.full(_DECODE_CHUNK_FRAMES, dv_dif.AUDIO_VALUES_PER_FRAME // 2)


def _iter_decoded(path: str, first: int, stop: int) -> Iterator[np.ndarray]:
    """Decoded int16 (m, 2) audio of frames ``[first, stop)``, chunk by chunk.

    Each chunk of whole frames is memory-mapped, unshuffled and unmapped again: the
    audio is 3 % of a frame's bytes, and mapping avoids copying the other 97 %; only
    one chunk is mapped at a time, so the mapped page cache adds at most 7.7 MB to the RSS.
    """
    counts = np.diff(_sample_starts(path))
    for chunk in _iter_mapped(path, first, stop, counts):
        yield chunk[2]


def _iter_checked(path: str, n_frames: int) -> Iterator[np.ndarray]:
    """:func:`_iter_decoded` of the whole file, each chunk's frames checked as it is read.

    The frame heads (:func:`dv_dif.check_frame_heads`) and the audio counts (the AAUX
    source packs, :func:`_frame_counts`) come from the mapped chunk itself, so a file is
    read once, in order, instead of once per frame for each of them beforehand (the
    pages they sit on are read for the audio anyway: there is an audio block every
    1,280 bytes of a frame). A bad frame is refused, with the same message, when its
    chunk is reached.
    """
    ref: int | None = None
    for a, b, pcm, heads, packs, found in _iter_mapped(path, 0, n_frames, None):
        dv_dif.check_frame_heads(path, heads, a)
        counts, ref = _frame_counts(path, packs, found, a, ref)
        per = dv_dif.AUDIO_VALUES_PER_FRAME // 2
        keep = np.arange(per)[None, :] < counts[:, None]
        yield pcm.reshape(b - a, per, AUDIO_CHANNELS)[keep]


def _iter_mapped(
    path: str, first: int, stop: int, counts: np.ndarray | None
) -> Iterator[tuple[int, int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Chunks ``(a, b, pcm, heads, packs, found)`` of frames ``[first, stop)``, mapped.

    ``pcm`` is :func:`dv_dif.decode_audio` of frames ``[a, b)`` with ``counts[a:b]``
    samples each, or all 1620 values of every frame when ``counts`` is None; then
    ``heads`` (their first :data:`dv_dif.HEAD_BYTES`) and their AAUX source packs
    are copied out too (empty otherwise). Nothing returned refers to the map, which
    is closed before the chunk is handed on.
    """
    gran = mmap.ALLOCATIONGRANULARITY
    none = np.zeros((0, 0), np.uint8)
    with open(path, "rb") as fh:
        for a in range(first, stop, _DECODE_CHUNK_FRAMES):
            b = min(a + _DECODE_CHUNK_FRAMES, stop)
            byte0 = a * DV_FRAME_BYTES
            skip = byte0 % gran
            length = skip + (b - a) * DV_FRAME_BYTES
            try:
                mm = mmap.mmap(
                    fh.fileno(), length, access=mmap.ACCESS_READ, offset=byte0 - skip
                )
            except (OSError, ValueError) as exc:
                raise CorpusError(
                    f"cannot read DV frames {a}-{b - 1}: {exc}", path=path
                ) from None
            try:
                frames = np.frombuffer(mm, np.uint8, (b - a) * DV_FRAME_BYTES, skip)
                frames = frames.reshape(b - a, DV_FRAME_BYTES)
                if counts is None:
                    pcm = dv_dif.decode_audio(frames, _FULL_COUNTS[: b - a])
                    heads = np.array(frames[:, : dv_dif.HEAD_BYTES])
                    packs, found = dv_dif.frames_audio_source_packs(frames)
                else:
                    pcm = dv_dif.decode_audio(frames, counts[a:b])
                    heads = packs = found = none
                del frames
            finally:
                mm.close()
            yield a, b, pcm, heads, packs, found


def _decode_range(path: str, first: int, stop: int) -> np.ndarray:
    """Decoded int16 (m, 2) audio of frames ``[first, stop)``, m = their AAUX counts."""
    parts = list(_iter_decoded(path, first, stop))
    return np.concatenate(parts) if parts else np.zeros((0, AUDIO_CHANNELS), np.int16)


def read_dv_audio(
    path: str | os.PathLike[str], start_frame: int = 0, n_frames: int | None = None
) -> np.ndarray:
    """Audio of ``n_frames`` frames from ``start_frame``: int16 (n, 2), 48 kHz.

    Sample 0 is the start of ``start_frame``, i.e. sample
    ``audio_samples_for_frames(start_frame)`` of the whole file's decoded audio, and
    ``n = audio_samples_for_frames(n_frames)`` (the project's rule). Only the frames
    needed (plus one on each side) are decoded, so the cost does not grow with the
    take. Where the span runs past the decoded audio (at most 2 samples at the end of
    the file, since ffmpeg-written frame 0 carries 1600 samples, not 1601.6) it is
    padded with zeros.

    Raises
    ------
    CorpusError
        Not NTSC DV, audio not 48 kHz stereo 16-bit, or a frame range outside the file.
    """
    dif = open_dif(path, (0, 1))
    total = dif.n_frames
    if n_frames is None:
        n_frames = total - start_frame
    _check_range(dif.path, total, start_frame, n_frames)
    open_dif(path, (start_frame, start_frame + n_frames))  # check the frames we decode
    starts = _sample_starts(dif.path)  # decoded-sample index of frame k
    want0 = audio_samples_for_frames(start_frame)
    want_n = audio_samples_for_frames(n_frames)
    want1 = want0 + want_n
    # Frames whose samples cover [want0, want1): the rule and the frame boundaries differ
    # by at most 2 samples, so one extra frame on each side always suffices.
    first = max(int(np.searchsorted(starts, want0, side="right")) - 1, 0)
    stop = min(int(np.searchsorted(starts, want1, side="left")) + 1, total)
    audio = _decode_range(dif.path, first, stop)
    lo = want0 - int(starts[first])
    out = audio[lo : lo + want_n]
    if out.shape[0] < want_n:
        out = np.concatenate(
            [out, np.zeros((want_n - out.shape[0], AUDIO_CHANNELS), np.int16)]
        )
    return np.ascontiguousarray(out)


def iter_dv_audio(path: str | os.PathLike[str], block_samples: int) -> Iterator[np.ndarray]:
    """Stream the whole file's audio as int16 (k, 2) blocks of ``block_samples`` samples.

    Memory stays bounded by one block and one decoded chunk of frames, for any take
    length. The blocks concatenate to ``read_dv_audio(path)``:
    ``audio_samples_for_frames(n_frames)`` samples in all (the decoded audio,
    zero-padded by at most 2 samples at the end); the last block may be shorter.
    The file is read once, in order: each chunk's frame heads and audio source packs
    are checked as it is decoded, so a bad frame is refused (as :func:`read_dv_audio`
    refuses it) when the stream reaches it.
    """
    if block_samples <= 0:
        raise ValueError(f"block_samples must be positive, got {block_samples}")
    dif = open_dif(path, (0, 1))  # the rest is checked chunk by chunk
    wanted = audio_samples_for_frames(dif.n_frames)
    decoded = 0

    def chunks() -> Iterator[np.ndarray]:
        nonlocal decoded
        for pcm in _iter_checked(dif.path, dif.n_frames):
            decoded += pcm.shape[0]
            yield pcm
        if decoded < wanted:  # the padding
            yield np.zeros((wanted - decoded, AUDIO_CHANNELS), np.int16)

    parts: list[np.ndarray] = []
    held = 0  # samples in parts
    sent = 0  # samples yielded
    for pcm in chunks():
        pcm = pcm[: wanted - sent - held]
        parts.append(pcm)
        held += pcm.shape[0]
        if held < block_samples:
            continue
        buf = np.concatenate(parts)
        n_out = buf.shape[0] - buf.shape[0] % block_samples
        for i in range(0, n_out, block_samples):
            yield buf[i : i + block_samples]
        parts = [buf[n_out:]]
        held = buf.shape[0] - n_out
        sent += n_out
    if held:
        yield np.concatenate(parts)


_RANGE_CHUNK_FRAMES = 2560
"""Frames per block of :func:`iter_dv_audio_range` (a multiple of 5: 4.1 M samples)."""


def iter_dv_audio_range(
    path: str | os.PathLike[str], start_frame: int, n_frames: int
) -> Iterator[np.ndarray]:
    """Stream the audio of frames ``[start_frame, start_frame + n_frames)`` in blocks.

    The blocks (int16 (k, 2), 48 kHz) concatenate to ``read_dv_audio(path,
    start_frame, n_frames)``: blocks of 2,560 frames (a multiple of 5, so the project's
    sample rule adds up exactly across them). For syncing one timecode run of a take
    with bounded memory.
    """
    for a in range(0, int(n_frames), _RANGE_CHUNK_FRAMES):
        n = min(_RANGE_CHUNK_FRAMES, int(n_frames) - a)
        yield read_dv_audio(path, int(start_frame) + a, n)


# --------------------------------------------------------------------------- cutting


def _check_range(path: str, total: int, first_frame: int, n_frames: int) -> None:
    if (
        int(first_frame) != first_frame
        or int(n_frames) != n_frames
        or first_frame < 0
        or n_frames <= 0
        or first_frame + n_frames > total
    ):
        raise CorpusError(
            f"frame range [{first_frame}, {first_frame + n_frames}) is outside the file's "
            f"{total} frames (or empty)",
            path=path,
        )


def cut_dv(
    src: str | os.PathLike[str],
    dst: str | os.PathLike[str],
    first_frame: int,
    n_frames: int,
) -> None:
    """Copy frames ``[first_frame, first_frame + n_frames)`` of ``src`` to ``dst``.

    A byte-exact copy of whole 120,000-byte frames: picture, audio, timecode and dates
    are untouched. Written atomically. ``src`` is validated as NTSC DV first.

    Raises
    ------
    CorpusError
        ``src`` is not NTSC DV, or the range is empty or outside the file.
    """
    dif = open_dif(src, (0, 1))
    _check_range(dif.path, dif.n_frames, first_frame, n_frames)
    open_dif(src, (first_frame, first_frame + n_frames))  # the frames copied are DV
    with open(dif.path, "rb") as fin, atomic_path(dst) as tmp, open(tmp, "wb") as fout:
        copied = copy_byte_range(
            fin.fileno(),
            fout.fileno(),
            first_frame * DV_FRAME_BYTES,
            n_frames * DV_FRAME_BYTES,
        )
        if copied != n_frames * DV_FRAME_BYTES:
            raise CorpusError("file shrank while being cut", path=dif.path)


#: errors on which a copy goes on with the next method (the kernel lacks the call, or
#: it does not support this pair of files or file systems)
_NO_KERNEL_COPY = frozenset(
    {errno.ENOSYS, errno.EXDEV, errno.EINVAL, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EBADF}
)
_COPY_CHUNK = 64 * DV_FRAME_BYTES


def copy_byte_range(src_fd: int, dst_fd: int, offset: int, count: int) -> int:
    """Append bytes ``[offset, offset + count)`` of ``src_fd`` to ``dst_fd``: the count.

    The bytes are moved by the kernel, without passing through Python buffers:
    ``os.copy_file_range`` (Linux 4.5+; within one file system it may share extents
    instead of copying), else ``os.sendfile`` (file to file on Linux 2.6.33+), else a
    buffered ``read``/``write`` loop. Each method continues where the previous one
    stopped, so a fallback part-way through still yields the same bytes. ``src_fd``'s own
    file position is not used or moved; ``dst_fd`` is written at its current offset (flush
    a buffered writer on it first).
    Fewer than ``count`` bytes come back only when the source ends early.
    """
    done = 0
    for method in (_copy_file_range, _sendfile):
        if method is None:
            continue
        try:
            while done < count:
                n = method(src_fd, dst_fd, offset + done, min(count - done, 1 << 30))
                if n == 0:
                    return done  # end of the source
                done += n
            return done
        except OSError as exc:
            if exc.errno not in _NO_KERNEL_COPY:
                raise
    while done < count:
        chunk = os.pread(src_fd, min(count - done, _COPY_CHUNK), offset + done)
        if not chunk:
            break
        view = memoryview(chunk)
        while view:
            view = view[os.write(dst_fd, view) :]
        done += len(chunk)
    return done


def _kernel_copy(src_fd: int, dst_fd: int, offset: int, count: int) -> int:
    return os.copy_file_range(src_fd, dst_fd, count, offset)


def _kernel_sendfile(src_fd: int, dst_fd: int, offset: int, count: int) -> int:
    return os.sendfile(dst_fd, src_fd, offset, count)


_copy_file_range = _kernel_copy if hasattr(os, "copy_file_range") else None
_sendfile = _kernel_sendfile if hasattr(os, "sendfile") else None


# --------------------------------------------------------------------------- writing


def _audio_block(audio: np.ndarray, lo: int, hi: int) -> bytes:
    """Samples ``[lo, hi)`` of ``audio`` as little-endian bytes, zeros past its end.

    -32768 (0x8000) is DV's "invalid sample" code, which decoders turn into 0, so it is
    stored as -32767.
    """
    part = np.maximum(audio[lo:hi], -32767).astype("<i2")
    pad = (hi - lo) - part.shape[0]
    return part.tobytes() + bytes(max(pad, 0) * _BYTES_PER_SAMPLE)


def _encode_cmd(
    out: Path, audio_fd: int, start_timecode: str, recorded_at: datetime | None
) -> list[str]:
    cmd = [
        _ffmpeg(),
        "-hide_banner",
        "-nostdin",
        "-loglevel",
        "error",
        "-y",
        "-f",
        "rawvideo",
        "-pix_fmt",
        "rgb24",
        "-s",
        f"{WIDTH}x{HEIGHT}",
        "-framerate",
        "30000/1001",
        "-i",
        "pipe:0",
        "-probesize",
        "32",
        "-analyzeduration",
        "0",
        "-f",
        "s16le",
        "-ar",
        str(AUDIO_RATE_HZ),
        "-ac",
        str(AUDIO_CHANNELS),
        "-i",
        f"pipe:{audio_fd}",
        "-map",
        "0:v:0",
        "-map",
        "1:a:0",
        "-af",
        f"asetnsamples=n={_AUDIO_PACKET_SAMPLES}:p=0",
        "-vf",
        "scale=out_color_matrix=bt601:out_range=tv,format=yuv411p",
        "-c:v",
        "dvvideo",
        "-c:a",
        "pcm_s16le",
        "-timecode",
        start_timecode,
        "-fflags",
        "+bitexact",
    ]
    if recorded_at is not None:
        stamp = recorded_at.astimezone(UTC) if recorded_at.tzinfo else recorded_at
        cmd += ["-metadata", f"creation_time={stamp.strftime('%Y-%m-%dT%H:%M:%S')}Z"]
    return [*cmd, "-f", "dv", str(out)]


def write_dv(
    path: str | os.PathLike[str],
    frames: Iterable[np.ndarray],
    audio: np.ndarray,
    start_timecode: str,
    *,
    n_frames: int,
    recorded_at: datetime | None = None,
) -> None:
    """Encode an NTSC DV file (DV25, 720x480, yuv411p, 29.97 fps, 48 kHz 16-bit stereo).

    Parameters
    ----------
    path
        Output ``.dv``, written atomically.
    frames
        Pictures, each (480, 720, 3) uint8 RGB (BT.601 is used to convert). Exactly
        ``n_frames`` are taken and streamed to ffmpeg one at a time (never all in memory);
        a shorter iterable is an error, extra items are not consumed.
    audio
        (m, 2) int16 at 48 kHz on the video clock, sample 0 at the start of frame 0;
        ``m`` should be ``audio_samples_for_frames(n_frames)`` (one frame's worth,
        1602 samples, either way is tolerated). ffmpeg's muxer stores the first
        ``muxer_audio_samples(n_frames)`` of them (at most 2 fewer; missing ones are
        zeros). -32768 is DV's error code (a decoder turns it into 0), so it is stored
        as -32767; every other value round-trips exactly.
    start_timecode
        Drop-frame label of frame 0; frame ``k`` carries label of timeline frame
        ``start + k`` (wrapping at 24 h) in its subcode packs (verified after encoding).
    n_frames
        Frames to write (> 0); the output is verified to hold exactly this many.
    recorded_at
        Recording date/time written into the VAUX packs 0x62/0x63 (the time advances one
        second per second of video). None leaves ffmpeg's fixed default, 1970-01-01
        00:00:00. Either way the bytes depend only on the inputs.
    """
    n_frames = int(n_frames)
    if n_frames <= 0:
        raise ValueError(f"n_frames must be positive, got {n_frames}")
    start = parse_timecode(start_timecode, where="start_timecode")
    audio = np.asarray(audio)
    if audio.ndim != 2 or audio.shape[1] != AUDIO_CHANNELS or audio.dtype != np.int16:
        raise ValueError(f"audio must be (m, 2) int16, got {audio.shape} {audio.dtype}")
    expected = audio_samples_for_frames(n_frames)
    if abs(audio.shape[0] - expected) > 1602:
        raise ValueError(
            f"audio has {audio.shape[0]} samples; {n_frames} frames need "
            f"{expected} (audio_samples_for_frames)"
        )
    with atomic_path(path) as tmp:
        _run_encoder(tmp, frames, audio, n_frames, format_timecode(start), recorded_at)
        size = tmp.stat().st_size
        if size != n_frames * DV_FRAME_BYTES:
            raise RuntimeError(
                f"ffmpeg wrote {size / DV_FRAME_BYTES:g} DV frames, expected {n_frames}"
            )
        expected_tc = (start + np.arange(n_frames, dtype=np.int64)) % FRAMES_PER_DAY
        if not np.array_equal(read_frame_timecodes(tmp), expected_tc):
            set_frame_timecodes(tmp, expected_tc)
            if not np.array_equal(read_frame_timecodes(tmp), expected_tc):
                raise RuntimeError("could not write the per-frame timecodes")


_AUDIO_LEAD_FRAMES = 30
"""Frames of audio fed ahead of the pictures (see :class:`_AudioFeeder`)."""

_AUDIO_PACKET_SAMPLES = 800
"""Audio packet size handed to ffmpeg's DV muxer, in samples.

Measured with this ffmpeg (n9.0.2): the muxer aborts ("Assertion cur_size >= size
failed at libavutil/fifo.c:270") once audio packets exceed the smallest frame's share,
1600 samples: 4096-sample packets (what the WAV and s16le demuxers deliver) die at frame
1,199, 1,601-sample packets at frame 2,669; 800-1,600 samples ran 6,000 frames cleanly.
"""


class _AudioFeeder(threading.Thread):
    """Write the audio into ffmpeg's second input pipe in step with the pictures.

    Why a pipe paced by the pictures rather than a WAV file: no temporary copy of an
    hour of audio on disk, and the audio reaching ffmpeg's DV muxer never runs more
    than :data:`_AUDIO_LEAD_FRAMES` frames ahead of the pictures (its audio FIFO holds
    100 s), whatever the speed of the caller's picture generator. The muxer stores
    samples ``[muxer_audio_samples(k), muxer_audio_samples(k + 1))`` in frame ``k``.
    """

    def __init__(self, fd: int, audio: np.ndarray, n_frames: int) -> None:
        super().__init__(daemon=True)
        self.fd = fd
        self.audio = audio
        self.n_frames = n_frames
        self.allowed = 0
        self.cond = threading.Condition()
        self.stopped = False
        self.error: BaseException | None = None

    def allow(self, frames: int) -> None:
        with self.cond:
            self.allowed = frames
            self.cond.notify()

    def stop(self) -> None:
        with self.cond:
            self.stopped = True
            self.cond.notify()

    def run(self) -> None:
        try:
            k = 0
            while k < self.n_frames:
                with self.cond:
                    while not self.stopped and self.allowed + _AUDIO_LEAD_FRAMES <= k:
                        self.cond.wait()
                    if self.stopped:
                        return
                    stop = min(self.allowed + _AUDIO_LEAD_FRAMES, self.n_frames)
                data = _audio_block(
                    self.audio, muxer_audio_samples(k), muxer_audio_samples(stop)
                )
                view = memoryview(data)
                while view:
                    view = view[os.write(self.fd, view) :]
                k = stop
        except OSError as exc:  # ffmpeg exited; the main thread reports why
            self.error = exc
        finally:
            os.close(self.fd)


def _run_encoder(
    out: Path,
    frames: Iterable[np.ndarray],
    audio: np.ndarray,
    n_frames: int,
    start_timecode: str,
    recorded_at: datetime | None,
) -> None:
    """Run ffmpeg: pictures on stdin, audio on a second pipe, DV into ``out``."""
    read_fd, write_fd = os.pipe()
    with tempfile.TemporaryFile() as err:
        try:
            proc = subprocess.Popen(
                _encode_cmd(out, read_fd, start_timecode, recorded_at),
                stdin=subprocess.PIPE,
                stdout=subprocess.DEVNULL,
                stderr=err,
                env=_ffmpeg_env(),
                pass_fds=(read_fd,),
            )
        except BaseException:
            os.close(write_fd)
            raise
        finally:
            os.close(read_fd)
        feeder = _AudioFeeder(write_fd, audio, n_frames)
        feeder.start()
        assert proc.stdin is not None
        try:
            it = iter(frames)
            for k in range(n_frames):
                try:
                    frame = next(it)
                except StopIteration:
                    raise ValueError(
                        f"frames yielded {k} pictures, n_frames is {n_frames}"
                    ) from None
                frame = np.asarray(frame)
                if frame.shape != (HEIGHT, WIDTH, 3) or frame.dtype != np.uint8:
                    raise ValueError(
                        f"frame {k} must be ({HEIGHT}, {WIDTH}, 3) uint8, got "
                        f"{frame.shape} {frame.dtype}"
                    )
                proc.stdin.write(np.ascontiguousarray(frame).tobytes())
                feeder.allow(k + 1)
            proc.stdin.close()
            rc = proc.wait()
        except BrokenPipeError:
            rc = proc.wait()
        except BaseException:
            feeder.stop()
            proc.kill()
            proc.wait()
            raise
        finally:
            feeder.stop()  # after a normal exit it has written everything already
            feeder.join()
        if rc != 0:
            err.seek(0)
            raise RuntimeError(
                "ffmpeg failed to encode DV: " + err.read().decode(errors="replace")[-1000:]
            )


def set_frame_timecodes(path: str | os.PathLike[str], timeline_frames: np.ndarray) -> None:
    """Overwrite, in place, every subcode timecode pack (0x13) of a DV file we own.

    ``timeline_frames`` (n_frames,) gives each frame's drop-frame frame number. For
    building test material (e.g. a take with a timecode break); never call it on raw
    input. Packs are rewritten in all ten sequences, where a pack of type 0x13 is found.
    """
    dif = open_dif(path)
    frames = np.asarray(timeline_frames, dtype=np.int64)
    if frames.shape != (dif.n_frames,):
        raise ValueError(f"need {dif.n_frames} timecodes, got {frames.shape}")
    fd = os.open(dif.path, os.O_RDWR)
    try:
        # One sequence's subcode blocks 1-2 at a time: 160 bytes, read then written back.
        span = 2 * dv_dif.DIF_BLOCK_BYTES
        local = dv_dif.subcode_pack_offsets_all_sequences()[:12] - dv_dif.DIF_BLOCK_BYTES
        for k, tc in enumerate(frames):
            pack = encode_timecode_pack(int(tc))
            for seq in range(dv_dif.NTSC_SEQUENCES):
                at = (
                    k * DV_FRAME_BYTES
                    + seq * dv_dif.SEQUENCE_BYTES
                    + dv_dif.DIF_BLOCK_BYTES
                )
                block = bytearray(os.pread(fd, span, at))
                hits = [int(o) for o in local if block[o] == dv_dif.PACK_TIMECODE]
                for o in hits:
                    block[o : o + 5] = pack
                if hits:
                    os.pwrite(fd, bytes(block), at)
    finally:
        os.close(fd)


def extract_dv_from_avi(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> None:
    """Extract the raw DIF stream of a DV-in-AVI file into ``dst`` (atomic, byte-exact).

    The AVI's video chunks are whole DV frames; ffmpeg's ``-c copy -f rawvideo`` writes
    them unchanged (unlike ``-f dv``, which rewrites timecodes). The result is checked
    with :func:`probe_dv`.
    """
    src = os.fspath(src)
    with atomic_path(dst) as tmp:
        proc = subprocess.run(
            [_ffmpeg(), "-hide_banner", "-nostdin", "-loglevel", "error", "-y",
             "-i", src, "-map", "0:v:0", "-c", "copy", "-f", "rawvideo", str(tmp)],
            capture_output=True, env=_ffmpeg_env(), check=False,
        )  # fmt: skip
        if proc.returncode != 0:
            raise CorpusError(
                "ffmpeg could not read the AVI: "
                + proc.stderr.decode(errors="replace").strip()[-500:],
                path=src,
            )
        probe_dv(tmp)
