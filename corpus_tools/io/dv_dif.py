"""The byte layout of NTSC DV (IEC 61834 / SMPTE 314M, 25 Mbit/s, 525/60) frames.

Why read the bytes ourselves: ffmpeg reports only the first frame's timecode, and a
remux (``-c copy -f dv``) rewrites every frame's timecode, so per-frame timecode, the
recording date and the audio sample count of each frame are read straight from the DIF
blocks: a few hundred bytes per frame by ``pread`` (one page per frame, read-ahead off),
decoded vectorised with numpy. Not a memory map: on current kernels a mapped page-cache
folio counts whole towards the reader's RSS, so a probe of a 10 GB take would look like a
10 GB job.

Layout of one NTSC frame (120,000 bytes): 10 DIF sequences of 150 blocks of 80 bytes.
Each block starts with a 3-byte ID (section type in the top 3 bits of byte 0: 0 header,
1 subcode, 2 VAUX, 3 audio, 4 video; byte 1 = sequence number << 4 | FSC << 3 | 0b111;
byte 2 = block number in its section). In every sequence:

- block 0: header; byte 3 bit 7 is the DSF flag (0 = 525/60 NTSC, 1 = 625/50 PAL);
- blocks 1-2: subcode, six sync blocks (SSYB) of 8 bytes each: 2 ID bytes, 1 reserved
  byte, then a 5-byte pack (pack 0x13 = SMPTE timecode);
- blocks 3-5: VAUX, fifteen 5-byte packs each (0x62 recording date, 0x63 recording time);
- blocks 6-149: 135 video blocks with an audio block at 6 + 16 i (i = 0..8); the first 5
  payload bytes of each audio block are an AAUX pack (0x50 = audio source: samples in
  this frame, sampling rate, quantisation).

Audio (16-bit, one stereo pair): bytes 8-79 of the 90 audio blocks of a frame hold 36
big-endian samples each, shuffled over the frame (IEC 61834-2; the table and the
decoding are ffmpeg's ``dv_extract_audio``): audio block ``j`` of sequence ``i`` holds
interleaved (left, right, left, ...) values ``shuffle[i][j] + 90 k``, ``k = 0..35``;
sequences 0-4 carry the left channel, 5-9 the right. Only the first ``2 x`` (samples in
the frame) values are audio; the value 0x8000 is an error code, decoded as 0.

Timecode pack 0x13 (bytes 1-4, BCD): frames (bit 6 = drop-frame flag, bits 5-4 tens,
3-0 units), seconds (bits 6-4 tens), minutes (bits 6-4 tens), hours (bits 5-4 tens); the
other bits are flags (colour frame, bi-phase, binary group flags) and are ignored.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from corpus_tools.errors import CorpusError
from corpus_tools.timecode import FRAMES_PER_DAY, NOMINAL_FPS

DV_FRAME_BYTES = 120_000
"""Bytes of one NTSC (525/60) DV25 frame: 10 sequences x 150 blocks x 80 bytes."""

PAL_FRAME_BYTES = 144_000
"""Bytes of one PAL (625/50) DV25 frame: 12 sequences x 150 blocks x 80 bytes."""

DIF_BLOCK_BYTES = 80
BLOCKS_PER_SEQUENCE = 150
SEQUENCE_BYTES = DIF_BLOCK_BYTES * BLOCKS_PER_SEQUENCE
NTSC_SEQUENCES = 10

PACK_TIMECODE = 0x13
PACK_AUDIO_SOURCE = 0x50
PACK_REC_DATE = 0x62
PACK_REC_TIME = 0x63

# Byte offsets (within a frame) of the 12 subcode packs of sequence 0: blocks 1 and 2,
# sync block j at 3 + 8 j, its pack 3 bytes further.
_SUBCODE_PACK_OFFSETS = np.array(
    [b * DIF_BLOCK_BYTES + 3 + 8 * j + 3 for b in (1, 2) for j in range(6)], dtype=np.int64
)
# Byte offsets of the 45 VAUX packs of sequence 0 (blocks 3-5, 15 packs each).
_VAUX_PACK_OFFSETS = np.array(
    [b * DIF_BLOCK_BYTES + 3 + 5 * j for b in (3, 4, 5) for j in range(15)], dtype=np.int64
)
# Byte offsets of the AAUX packs of the 9 audio blocks of sequence 0.
_AAUX_PACK_OFFSETS = np.array(
    [(6 + 16 * i) * DIF_BLOCK_BYTES + 3 for i in range(9)], dtype=np.int64
)

_AUDIO_RATE_HZ = {0: 48000, 1: 44100, 2: 32000}
# Smallest number of samples per frame for each rate, 525/60 (IEC 61834-4): the AAUX
# source pack stores the excess over it in 6 bits.
_AUDIO_MIN_SAMPLES_525 = {0: 1580, 1: 1452, 2: 1053}


HEAD_BYTES = 3 * DIF_BLOCK_BYTES
"""Bytes read from the start of every frame: header block and subcode blocks 1-2."""

_AS_PACK_OFFSET = (6 + 16 * 3) * DIF_BLOCK_BYTES + 3
"""Where the AAUX source pack usually sits: audio block 3 of sequence 0 (IEC 61834-4
puts it in block 3 of even and block 0 of odd sequences; ffmpeg reads it here too)."""


@dataclass(frozen=True)
class DifFile:
    """A validated NTSC DV file.

    Attributes
    ----------
    path
        The file.
    n_frames
        Whole 120,000-byte frames.
    first
        Index of the first frame whose head was read and checked (0 unless
        :func:`open_dif` was given a range).
    head
        (n, 240) uint8: the header and subcode blocks 1-2 of sequence 0 of frames
        ``first .. first + n - 1`` (bytes ``[k * 120000, k * 120000 + 240)``).
    """

    path: str
    n_frames: int
    first: int
    head: np.ndarray


_PARALLEL_MIN_FRAMES = 2048
_READ_THREADS = 16


def read_frame_bytes(
    path: str, frames: Sequence[int] | np.ndarray, start: int, length: int
) -> np.ndarray:
    """Bytes ``[start, start + length)`` of each listed frame: (len(frames), length) uint8.

    One ``pread`` per frame with read-ahead disabled, so a cold file costs one disk page
    per frame, not the whole file. Long lists are read by 16 threads: the reads wait on
    the disk, not the CPU, and overlapping them shortens a cold read several times (no
    effect on a file already in the page cache; figures in ``benchmarks/README.md``).
    """
    out = np.empty((len(frames), length), dtype=np.uint8)
    fd = os.open(path, os.O_RDONLY)

    def work(lo: int, hi: int) -> int:
        for row in range(lo, hi):
            k = int(frames[row])
            if os.preadv(fd, [out[row]], k * DV_FRAME_BYTES + start) != length:
                return k
        return -1

    try:
        if hasattr(os, "posix_fadvise"):
            os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_RANDOM)
        if len(frames) < _PARALLEL_MIN_FRAMES:
            short = [work(0, len(frames))]
        else:
            edges = np.linspace(0, len(frames), _READ_THREADS + 1).astype(int)
            with ThreadPoolExecutor(_READ_THREADS) as pool:
                short = list(pool.map(work, edges[:-1].tolist(), edges[1:].tolist()))
    finally:
        os.close(fd)
    bad = [k for k in short if k >= 0]
    if bad:
        raise CorpusError(f"file shrank while reading frame {bad[0]}", path=path)
    return out


def read_frame(path: str, k: int) -> np.ndarray:
    """All 120,000 bytes of frame ``k``, uint8."""
    return read_frame_bytes(path, [k], 0, DV_FRAME_BYTES)[0]


def _raise_not_dv(path: str, head: bytes) -> None:
    if head[:4] == b"RIFF" and head[8:12] == b"AVI ":
        raise CorpusError(
            "DV in an AVI container is not read directly: extract the raw DV stream "
            "with corpus_tools.io.dv.extract_dv_from_avi (byte-exact DIF frames)",
            path=path,
        )
    if head[:4] in (b"RIFF", b"RF64") and head[8:12] == b"WAVE":
        raise CorpusError(
            "not a DV file: it is a WAV (RIFF/WAVE) audio file, no DIF header", path=path
        )
    raise CorpusError(
        f"not a DV file: no DIF header block at byte 0 (first bytes {head[:8].hex(' ')})",
        path=path,
    )


def _is_header_id(b0: np.ndarray, b1: np.ndarray, b2: np.ndarray) -> np.ndarray:
    """True where three ID bytes are those of a DIF header block of sequence 0."""
    return ((b0 >> 5) == 0) & ((b1 >> 4) == 0) & ((b1 & 0x07) == 0x07) & (b2 == 0)


def open_dif(
    path: str | os.PathLike[str], frames: tuple[int, int] | None = None
) -> DifFile:
    """Open an NTSC DV file, read its frames' header and subcode, check the structure.

    The size must be a whole number of 120,000-byte frames and every checked frame must
    start with a DIF header block of sequence 0 with the 525/60 flag, followed by a
    subcode block. All frames are checked unless ``frames = (first, stop)`` limits the
    check (and ``head``) to frame 0 and frames ``[first, stop)``, which keeps a cut from
    a long take cheap. Refusals are :class:`CorpusError` with the path and the reason
    (not DV, AVI, WAV, PAL, cut mid-frame, wrong frame size).
    """
    path = os.fspath(path)
    try:
        size = os.path.getsize(path)
    except OSError as exc:
        raise CorpusError(f"cannot read DV file: {exc.strerror}", path=path) from exc
    if size == 0:
        raise CorpusError("empty file, expected NTSC DV", path=path)
    with open(path, "rb") as fh:
        head = fh.read(DIF_BLOCK_BYTES * 2)
    ids = np.frombuffer(head.ljust(DIF_BLOCK_BYTES * 2, b"\0"), dtype=np.uint8)
    if len(head) < DIF_BLOCK_BYTES * 2 or not (
        _is_header_id(ids[0:1], ids[1:2], ids[2:3])[0] and (ids[80] >> 5) == 1
    ):
        _raise_not_dv(path, head)
    if ids[3] & 0x80:
        raise CorpusError(
            "PAL DV, expected NTSC (the header's DSF flag says 625/50 with 144,000-byte "
            "frames; this pipeline needs 525/60 with 120,000-byte frames)",
            path=path,
        )
    if ids[1] & 0x08:
        raise CorpusError(
            "DIF stream starts on the second channel (FSC=1) of a 50 Mbit/s frame; "
            "expected 25 Mbit/s NTSC DV",
            path=path,
        )
    n_frames, rest = divmod(size, DV_FRAME_BYTES)
    if n_frames == 0:
        raise CorpusError(
            f"cut mid-frame: {size} bytes, less than one whole {DV_FRAME_BYTES:,}-byte "
            "frame",
            path=path,
        )
    if rest:
        raise CorpusError(
            f"cut mid-frame: {rest} bytes after the last whole frame "
            f"({n_frames} whole {DV_FRAME_BYTES:,}-byte frames)",
            path=path,
        )
    first, stop = (0, n_frames) if frames is None else frames
    first, stop = max(int(first), 0), min(int(stop), n_frames)
    stop = max(stop, first)
    head_all = read_frame_bytes(path, range(first, stop), 0, HEAD_BYTES)
    check_frame_heads(path, head_all, first)
    return DifFile(path=path, n_frames=n_frames, first=first, head=head_all)


def check_frame_heads(path: str, head_all: np.ndarray, first: int) -> None:
    """Refuse frames ``first, first + 1, ...`` whose head is not NTSC DV25's.

    ``head_all`` is ``(m, >= 81)`` uint8, the first bytes of each frame. Every frame
    must start with a DIF header block of sequence 0 with the 525/60 flag and one
    channel (25 Mbit/s), followed by a subcode block; the refusal names the first
    frame that does not (:class:`CorpusError`).
    """
    starts = head_all[:, :4]
    ok = _is_header_id(starts[:, 0], starts[:, 1], starts[:, 2])
    ok &= (head_all[:, DIF_BLOCK_BYTES] >> 5) == 1  # block 1 is subcode
    if not ok.all():
        k = first + int(np.flatnonzero(~ok)[0])
        raise CorpusError(
            f"wrong frame size: no DIF header at frame {k} (byte {k * DV_FRAME_BYTES:,}); "
            f"expected one every {DV_FRAME_BYTES:,} bytes (NTSC DV25)",
            path=path,
        )
    pal = (starts[:, 3] & 0x80) != 0
    if pal.any():
        k = first + int(np.flatnonzero(pal)[0])
        raise CorpusError(
            f"frame {k} is PAL DV, expected NTSC (625/50 flag set in its header)", path=path
        )
    if ((starts[:, 1] & 0x08) != 0).any():
        raise CorpusError(
            "50 Mbit/s DV (two channels per frame), expected 25 Mbit/s NTSC DV", path=path
        )


def _bcd(byte: np.ndarray, tens_mask: int) -> tuple[np.ndarray, np.ndarray]:
    """Value of a BCD byte (tens in bits 4+ under ``tens_mask``) and a validity mask."""
    units = (byte & 0x0F).astype(np.int64)
    tens = ((byte >> 4) & tens_mask).astype(np.int64)
    return tens * 10 + units, units <= 9


def timecode_packs(dif: DifFile) -> tuple[np.ndarray, np.ndarray]:
    """The timecode pack of every frame: (packs (n, 5) uint8, found (n,) bool).

    The first pack of type 0x13 among the 12 subcode sync blocks of sequence 0 is taken;
    frames without one there are searched in all ten sequences (cameras place the
    timecode in varying sync blocks). Rows are the frames of ``dif.head``.
    """
    window = dif.head[:, DIF_BLOCK_BYTES:HEAD_BYTES]  # blocks 1-2 of sequence 0
    offs = _SUBCODE_PACK_OFFSETS - DIF_BLOCK_BYTES
    is_tc = window[:, offs] == PACK_TIMECODE
    found = is_tc.any(axis=1)
    start = offs[is_tc.argmax(axis=1)]
    packs = window[np.arange(len(window))[:, None], start[:, None] + np.arange(5)]
    all_offs = subcode_pack_offsets_all_sequences()
    for k in np.flatnonzero(~found):
        frame = read_frame(dif.path, dif.first + int(k))
        hit = np.flatnonzero(frame[all_offs] == PACK_TIMECODE)
        if hit.size:
            o = int(all_offs[hit[0]])
            packs[k] = frame[o : o + 5]
            found[k] = True
    return packs, found


def decode_timecodes(packs: np.ndarray, found: np.ndarray, *, path: str) -> np.ndarray:
    """Drop-frame timeline frame numbers (int64) of timecode packs; refuse bad ones.

    Refused with the first offending frame index: frames without a timecode pack (or an
    all-0xFF, i.e. unset, pack), BCD digits out of range, the drop-frame flag clear
    (non-drop-frame timecode), and labels that drop-frame counting skips.
    """
    n = len(packs)
    blank = (packs[:, 1:] == 0xFF).all(axis=1)
    missing = ~found | blank
    if missing.any():
        idx = np.flatnonzero(missing)
        raise CorpusError(
            f"frames without timecode: {idx.size} of {n} frames have no SMPTE timecode "
            f"pack (0x13), first at frame {int(idx[0])}",
            path=path,
        )
    ff, ok_f = _bcd(packs[:, 1], 0x3)
    ss, ok_s = _bcd(packs[:, 2], 0x7)
    mm, ok_m = _bcd(packs[:, 3], 0x7)
    hh, ok_h = _bcd(packs[:, 4], 0x3)
    ok = ok_f & ok_s & ok_m & ok_h & (ff < NOMINAL_FPS) & (ss < 60) & (mm < 60) & (hh < 24)
    if not ok.all():
        k = int(np.flatnonzero(~ok)[0])
        raise CorpusError(
            f"invalid timecode pack at frame {k} (bytes {packs[k].tobytes().hex(' ')})",
            path=path,
        )
    drop_flag = (packs[:, 1] & 0x40) != 0
    if not drop_flag.all():
        k = int(np.flatnonzero(~drop_flag)[0])
        raise CorpusError(
            f"non-drop-frame timecode at frame {k} "
            f"({hh[k]:02d}:{mm[k]:02d}:{ss[k]:02d}:{ff[k]:02d}); expected SMPTE "
            "drop-frame (HH:MM:SS;FF)",
            path=path,
        )
    total_min = hh * 60 + mm
    skipped = (ss == 0) & (ff < 2) & (mm % 10 != 0)
    if skipped.any():
        k = int(np.flatnonzero(skipped)[0])
        raise CorpusError(
            f"timecode {hh[k]:02d}:{mm[k]:02d}:{ss[k]:02d};{ff[k]:02d} at frame {k} does "
            "not exist in drop-frame counting",
            path=path,
        )
    nominal = (total_min * 60 + ss) * NOMINAL_FPS + ff
    return nominal - 2 * (total_min - total_min // 10)


def encode_timecode_pack(frame: int) -> bytes:
    """The 5-byte SMPTE drop-frame timecode pack (0x13) of timeline frame ``frame``.

    Flag bits are written as ffmpeg's DV muxer writes them (colour frame 0, drop-frame 1,
    bi-phase and binary group flags 1), so patched files look like ffmpeg's own.
    """
    # Local import: corpus_tools.timecode formats labels; we need the fields.
    from corpus_tools.timecode import format_timecode

    label = format_timecode(int(frame) % FRAMES_PER_DAY)
    hh, mm, ss, ff = (int(label[i : i + 2]) for i in (0, 3, 6, 9))

    def bcd(v: int) -> int:
        return (v // 10) << 4 | (v % 10)

    return bytes(
        [PACK_TIMECODE, 0x40 | bcd(ff), 0x80 | bcd(ss), 0x80 | bcd(mm), 0xC0 | bcd(hh)]
    )


def audio_source_packs(
    dif: DifFile, start: int = 0, stop: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """AAUX source pack (0x50) of frames ``[start, stop)``: (packs (n, 5) uint8, found).

    Read at its usual place (audio block 3 of sequence 0); frames without it there are
    searched in every audio block of every sequence.
    """
    stop = dif.n_frames if stop is None else int(stop)
    packs = read_frame_bytes(dif.path, range(start, stop), _AS_PACK_OFFSET, 5)
    found = packs[:, 0] == PACK_AUDIO_SOURCE
    for k in np.flatnonzero(~found):
        _search_audio_source_pack(
            read_frame(dif.path, start + int(k)), packs, found, int(k)
        )
    return packs, found


def frames_audio_source_packs(frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`audio_source_packs` of whole frames in memory, ``(m, 120000)`` uint8."""
    packs = np.array(frames[:, _AS_PACK_OFFSET : _AS_PACK_OFFSET + 5])
    found = packs[:, 0] == PACK_AUDIO_SOURCE
    for k in np.flatnonzero(~found):
        _search_audio_source_pack(frames[k], packs, found, int(k))
    return packs, found


def _search_audio_source_pack(
    frame: np.ndarray, packs: np.ndarray, found: np.ndarray, k: int
) -> None:
    """Row ``k`` of ``packs``/``found``: the first AAUX source pack in any audio block."""
    seq = np.arange(NTSC_SEQUENCES, dtype=np.int64)[:, None] * SEQUENCE_BYTES
    all_offs = (seq + _AAUX_PACK_OFFSETS[None, :]).ravel()
    hit = np.flatnonzero(frame[all_offs] == PACK_AUDIO_SOURCE)
    if hit.size:
        o = int(all_offs[hit[0]])
        packs[k] = frame[o : o + 5]
        found[k] = True


def audio_format(packs: np.ndarray, found: np.ndarray) -> tuple[int, int, int]:
    """(rate_hz, channels, bits) from the first frame's audio source pack; 0s if none."""
    if not found.any():
        return 0, 0, 0
    p = packs[int(np.flatnonzero(found)[0])]
    smp = (int(p[4]) >> 3) & 0x07
    quant = int(p[4]) & 0x07
    rate = _AUDIO_RATE_HZ.get(smp, 0)
    bits = {0: 16, 1: 12, 2: 20}.get(quant, 0)
    # 16-bit (and 12-bit at 48/44.1 kHz): one stereo pair; 12-bit at 32 kHz: two pairs.
    channels = 4 if (quant == 1 and smp == 2) else 2
    return rate, channels, bits


def audio_samples_per_frame(
    packs: np.ndarray, found: np.ndarray, *, path: str, first: int = 0
) -> np.ndarray:
    """Audio samples (per channel) that each frame carries, from its AAUX source pack.

    Locked 48 kHz NTSC audio cycles 1600, 1602, 1602, 1602, 1602 (8008 per 5 frames).
    Row ``i`` is frame ``first + i`` (the number a refusal names).
    """
    if not found.all():
        k = first + int(np.flatnonzero(~found)[0])
        raise CorpusError(f"frame {k} has no audio source pack (AAUX 0x50)", path=path)
    smp = (packs[:, 4] >> 3) & 0x07
    base = np.zeros(len(packs), dtype=np.int64)
    for code, n_min in _AUDIO_MIN_SAMPLES_525.items():
        base[smp == code] = n_min
    return base + (packs[:, 1] & 0x3F).astype(np.int64)


_AUDIO_SHUFFLE_525 = np.array(
    [
        [0, 30, 60, 20, 50, 80, 10, 40, 70],
        [6, 36, 66, 26, 56, 86, 16, 46, 76],
        [12, 42, 72, 2, 32, 62, 22, 52, 82],
        [18, 48, 78, 8, 38, 68, 28, 58, 88],
        [24, 54, 84, 14, 44, 74, 4, 34, 64],
        [1, 31, 61, 21, 51, 81, 11, 41, 71],
        [7, 37, 67, 27, 57, 87, 17, 47, 77],
        [13, 43, 73, 3, 33, 63, 23, 53, 83],
        [19, 49, 79, 9, 39, 69, 29, 59, 89],
        [25, 55, 85, 15, 45, 75, 5, 35, 65],
    ],
    dtype=np.int64,
)
AUDIO_VALUES_PER_FRAME = 3240
"""16-bit audio values a 525/60 frame can hold: 90 blocks x 36 (1620 stereo samples)."""

# _AUDIO_ORDER[v]: index, in the frame's audio payload read block by block (sequence,
# block, byte pair), of interleaved value v.
_AUDIO_ORDER = np.argsort(
    (_AUDIO_SHUFFLE_525[:, :, None] + 90 * np.arange(36)[None, None, :]).ravel()
)


def decode_audio(frames: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Unshuffle the 16-bit stereo audio of whole frames: int16 ``(counts.sum(), 2)``.

    ``frames`` is ``(m, 120000)`` uint8 (whole NTSC frames), ``counts`` the samples per
    channel each carries (from its AAUX source pack, at most 1620). The result is what
    ffmpeg's DV demuxer decodes for these frames, sample for sample.
    """
    m = frames.shape[0]
    counts = np.asarray(counts, dtype=np.int64)
    blocks = frames.reshape(m, NTSC_SEQUENCES, BLOCKS_PER_SEQUENCE, DIF_BLOCK_BYTES)
    payload = np.ascontiguousarray(blocks[:, :, 6::16, 8:])  # (m, 10, 9, 72)
    values = payload.view(">i2").reshape(m, AUDIO_VALUES_PER_FRAME)
    pcm = values[:, _AUDIO_ORDER].astype(np.int16)  # (m, 3240), native byte order
    pcm[pcm == -32768] = 0
    keep = np.arange(AUDIO_VALUES_PER_FRAME)[None, :] < 2 * counts[:, None]
    return pcm[keep].reshape(-1, 2)


def recording_datetime(dif: DifFile) -> str | None:
    """First frame's recording date/time from VAUX packs 0x62/0x63 as ISO 8601, or None.

    Two-digit years below 70 are read as 20xx, others as 19xx (IEC 61834 stores only
    two digits). Unset (0xFF) fields give None.
    """
    vaux = read_frame_bytes(dif.path, [0], HEAD_BYTES, 3 * DIF_BLOCK_BYTES)[0]
    packs = vaux[(_VAUX_PACK_OFFSETS - HEAD_BYTES)[:, None] + np.arange(5)]
    date = next((p for p in packs if p[0] == PACK_REC_DATE), None)
    if date is None or (date[2:] == 0xFF).all():
        return None
    day, ok_d = _bcd(date[2:3], 0x3)
    month, ok_mo = _bcd(date[3:4], 0x1)
    year, ok_y = _bcd(date[4:5], 0xF)
    if not (ok_d & ok_mo & ok_y)[0] or not (1 <= month[0] <= 12 and 1 <= day[0] <= 31):
        return None
    y = int(year[0])
    y += 2000 if y < 70 else 1900
    out = f"{y:04d}-{int(month[0]):02d}-{int(day[0]):02d}"
    tpack = next((p for p in packs if p[0] == PACK_REC_TIME), None)
    if tpack is not None and not (tpack[2:] == 0xFF).all():
        s, ok1 = _bcd(tpack[2:3], 0x7)
        m, ok2 = _bcd(tpack[3:4], 0x7)
        h, ok3 = _bcd(tpack[4:5], 0x3)
        if (ok1 & ok2 & ok3)[0] and h[0] < 24 and m[0] < 60 and s[0] < 60:
            out += f"T{int(h[0]):02d}:{int(m[0]):02d}:{int(s[0]):02d}"
    return out


def subcode_pack_offsets_all_sequences() -> np.ndarray:
    """Byte offsets within a frame of every subcode pack (10 sequences x 12), int64."""
    seq = np.arange(NTSC_SEQUENCES, dtype=np.int64)[:, None] * SEQUENCE_BYTES
    return (seq + _SUBCODE_PACK_OFFSETS[None, :]).ravel()
