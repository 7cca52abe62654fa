"""Write C3D files with numpy, byte for byte as ezc3d 1.7.2 writes them.

Why this module exists
----------------------
ezc3d builds one C++ object per point and frame and leaks about 3 MB per ``write()``
(1.7.2): the segment stage spent ~7 of its 16 s per 8.5-minute take writing clips, in a
worker process replaced every 50 clips to keep memory bounded. The released corpus holds
the bytes ezc3d wrote (its manifest is committed), so a faster writer must write the
same bytes. It does: ezc3d writes the header and parameter section of one small file
(a *template*); this module finds the few fields that differ from file to file, patches
them, and encodes the frames with numpy. :func:`corpus_tools.io.c3d` checks every new
template against a second ezc3d file before using it and falls back to ezc3d otherwise.

What ezc3d 1.7.2 writes (measured on the files it wrote, Intel float, 512-byte blocks)
---------------------------------------------------------------------------------------
* Block 1, the header (16-bit words, 1-based): word 1 = parameter block (2) and the
  0x50 key, word 2 points, word 3 analog samples (0), **word 4 first frame** (1-based),
  **word 5 last frame** (first + n - 1), word 6 max interpolation gap (10), words 7-8
  scale (float -1.0), word 9 data start block, word 10 analog samples per frame (0),
  words 11-12 rate (float), word 150 = 12345 (4-character event labels).
* Blocks 2.., the parameter section. Per file only these differ, given the labels,
  rate, subject and whether there is a TIMECODE group: ``POINT:FRAMES`` (int16: n),
  ``ROTATION:DATA_START`` (int16: the block after the frames, see below),
  ``TRIAL:ACTUAL_START_FIELD`` / ``ACTUAL_END_FIELD`` (two int16 words: low, high of the
  1-based first / last frame) and, with a TIMECODE group, ``TIMECODES`` (the 11-char
  label), ``SUBFRAMESPERFRAME``, ``FIELD_NUMBERS``, ``OFFSETS``. INT parameters are
  stored as the low 16 bits of the value (40000 is stored as 0x9C40).
* From the data start block, ``n_frames x n_points`` points of four little-endian
  float32: ``x, y, z`` (the float64 value rounded to float32) and a fourth word that is
  ``-1.0`` for a gap (then ``x = y = z = 0``), else ``256 * q`` with
  ``q = trunc(residual / float32(|POINT:SCALE|))`` (ezc3d puts the residual in the high
  byte; the camera-mask byte is 0). A point at exactly ``0, 0, 0`` with a residual is
  written as a valid point.
* Then zeros up to the next block boundary, **a whole block of zeros when the frames end
  on one** (``nbytes // 512 + 1`` blocks after the data start): ``ROTATION:DATA_START``
  is ``data start + nbytes // 512 + 1`` modulo 65536 (it wraps past 65535 for trials
  over 33.5 MB) and the file ends where it points.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from corpus_tools.io.c3d_raw import parameter_entries

__all__ = [
    "BLOCK_BYTES",
    "C3DTemplate",
    "encode_frames",
    "parse_template",
    "patched_head",
    "write_frames",
]

BLOCK_BYTES = 512
"""A C3D block."""

_GAP_WORD = np.float32(-1.0)
_CHUNK_FRAMES = 4096  # frames encoded at a time (bounded temporaries for long trials)
_INT16_SCALAR: tuple[int, ...] = ()
_INT16_PAIR = (2,)

# (group, name) -> (C3D type, dims) expected for the fields patched per file
_FIELDS: dict[tuple[str, str], tuple[int, tuple[int, ...]]] = {
    ("POINT", "FRAMES"): (2, _INT16_SCALAR),
    ("POINT", "DATA_START"): (2, _INT16_SCALAR),
    ("POINT", "SCALE"): (4, _INT16_SCALAR),
    ("ROTATION", "DATA_START"): (2, _INT16_SCALAR),
    ("TRIAL", "ACTUAL_START_FIELD"): (2, _INT16_PAIR),
    ("TRIAL", "ACTUAL_END_FIELD"): (2, _INT16_PAIR),
}
_TC_FIELDS: dict[tuple[str, str], tuple[int, tuple[int, ...]]] = {
    ("TIMECODE", "TIMECODES"): (-1, (11,)),
    ("TIMECODE", "SUBFRAMESPERFRAME"): (2, _INT16_SCALAR),
    ("TIMECODE", "FIELD_NUMBERS"): (2, _INT16_SCALAR),
    ("TIMECODE", "OFFSETS"): (2, _INT16_SCALAR),
}


@dataclass(frozen=True, eq=False)
class C3DTemplate:
    """Header and parameter section of an ezc3d-written file, and where to patch them.

    Attributes
    ----------
    head
        Bytes ``[0, data_offset)`` of the file: header block and parameter blocks.
    data_start_block
        1-based block where the frames start (header word 9, ``POINT:DATA_START``).
    n_points
        Points per frame (header word 2).
    residual_divisor_mm
        ``float32(|POINT:SCALE|)`` widened to float64: ezc3d stores
        ``trunc(residual / residual_divisor_mm)``.
    offsets
        ``(group, name) -> byte offset in head`` of each patched parameter's data.
    has_timecode
        Whether the parameter section holds the TIMECODE fields.
    """

    head: bytes
    data_start_block: int
    n_points: int
    residual_divisor_mm: float
    offsets: Mapping[tuple[str, str], int]
    has_timecode: bool

    @property
    def data_offset(self) -> int:
        """Byte offset of frame 0."""
        return (self.data_start_block - 1) * BLOCK_BYTES


def _records(blob: bytes, start: int) -> dict[tuple[str, str], tuple[int, tuple, int]]:
    """``(group, name) -> (type, dims, data offset)`` of every parameter (Intel layout)."""
    entries = parameter_entries(blob, start) or []
    return {(e.group, e.name): (e.kind, e.dims, e.data) for e in entries}


def parse_template(blob: bytes) -> C3DTemplate | None:
    """The template in the bytes of a file ezc3d 1.7.2 wrote (any number of frames).

    Returns None when the file is not laid out as described in the module docstring
    (another processor type, a missing or differently typed field): the caller then
    writes through ezc3d.
    """
    if len(blob) < BLOCK_BYTES or blob[1] != 0x50 or blob[0] < 2:
        return None
    param_start = (blob[0] - 1) * BLOCK_BYTES
    if len(blob) < param_start + 4 or blob[param_start + 3] != 84:  # 83 + 1: Intel
        return None
    n_points, n_analog = struct.unpack_from("<HH", blob, 2)
    (data_start,) = struct.unpack_from("<H", blob, 16)
    if n_analog != 0 or data_start <= blob[0]:
        return None
    offset = (data_start - 1) * BLOCK_BYTES
    if len(blob) < offset:
        return None
    records = _records(blob[:offset], param_start)
    has_tc = ("TIMECODE", "TIMECODES") in records
    wanted = {**_FIELDS, **(_TC_FIELDS if has_tc else {})}
    offsets: dict[tuple[str, str], int] = {}
    for key, (kind, dims) in wanted.items():
        if key not in records or records[key][:2] != (kind, dims):
            return None
        offsets[key] = records[key][2]
    (p_start,) = struct.unpack_from("<h", blob, offsets[("POINT", "DATA_START")])
    (scale,) = struct.unpack_from("<f", blob, offsets[("POINT", "SCALE")])
    if p_start != data_start or not scale < 0:
        return None
    return C3DTemplate(
        head=bytes(blob[:offset]),
        data_start_block=int(data_start),
        n_points=int(n_points),
        residual_divisor_mm=float(abs(np.float32(scale))),
        offsets=offsets,
        has_timecode=has_tc,
    )


def _tail_blocks(n_frames: int, n_points: int) -> tuple[int, int]:
    """``(data bytes, padding bytes)``: ezc3d pads to the next block, a whole block when
    the frames end on a block boundary."""
    nbytes = 16 * n_frames * n_points
    blocks = nbytes // BLOCK_BYTES + 1
    return nbytes, blocks * BLOCK_BYTES - nbytes


def patched_head(
    template: C3DTemplate,
    *,
    n_frames: int,
    first_frame: int,
    timecode: str | None,
    subframes_per_frame: int,
    start_subframe: int,
) -> bytes:
    """The header and parameter section of one file: the template with its fields set.

    Parameters
    ----------
    template
        From :func:`parse_template`.
    n_frames
        Frames in the file (1..65535; ``first_frame + n_frames <= 65535``).
    first_frame
        0-based capture frame number of frame 0 (``first_frame + 1`` on disk).
    timecode
        The 11-character ``TIMECODE:TIMECODES`` label; None if the template has no
        TIMECODE group (must agree with ``template.has_timecode``).
    subframes_per_frame, start_subframe
        ``TIMECODE:SUBFRAMESPERFRAME`` and ``TIMECODE:OFFSETS`` (ignored without one).

    Raises
    ------
    ValueError
        Arguments the template cannot hold (callers validate user input first).
    """
    if n_frames < 1 or first_frame < 0 or first_frame + n_frames > 0xFFFF:
        raise ValueError(f"frames {first_frame}+{n_frames} do not fit 16-bit frame words")
    if (timecode is not None) != template.has_timecode:
        raise ValueError("timecode given for a template without TIMECODE, or missing")
    head = bytearray(template.head)
    first_field = first_frame + 1
    last_field = first_field + n_frames - 1
    struct.pack_into("<HH", head, 6, first_field, first_frame + n_frames)
    nbytes, _ = _tail_blocks(n_frames, template.n_points)
    rotation_start = template.data_start_block + nbytes // BLOCK_BYTES + 1
    at = template.offsets

    def put16(key: tuple[str, str], *values: int) -> None:
        struct.pack_into(f"<{len(values)}H", head, at[key], *(v & 0xFFFF for v in values))

    put16(("POINT", "FRAMES"), n_frames)
    put16(("ROTATION", "DATA_START"), rotation_start)
    put16(("TRIAL", "ACTUAL_START_FIELD"), first_field, first_field >> 16)
    put16(("TRIAL", "ACTUAL_END_FIELD"), last_field, last_field >> 16)
    if timecode is not None:
        label = timecode.encode("ascii")
        if len(label) != 11:
            raise ValueError(f"timecode label {timecode!r} is not 11 characters")
        start = at[("TIMECODE", "TIMECODES")]
        head[start : start + 11] = label
        put16(("TIMECODE", "SUBFRAMESPERFRAME"), subframes_per_frame)
        put16(("TIMECODE", "FIELD_NUMBERS"), first_field)
        put16(("TIMECODE", "OFFSETS"), start_subframe)
    return bytes(head)


def encode_frames(
    points: np.ndarray, residuals_q: np.ndarray, residual_divisor_mm: float
) -> np.ndarray:
    """Frames as ezc3d 1.7.2 stores them.

    Parameters
    ----------
    points
        ``(n_frames, n_points, 3)`` float, mm; values at gaps are ignored.
    residuals_q
        ``(n_frames, n_points)`` float64 mm, as :func:`corpus_tools.io.c3d` hands them
        to ezc3d: negative at gaps, else a residual whose stored quantum
        ``trunc(r / residual_divisor_mm)`` lies in ``0..255``.
    residual_divisor_mm
        :attr:`C3DTemplate.residual_divisor_mm`.

    Returns
    -------
    numpy.ndarray
        ``(n_frames, n_points, 4)`` little-endian float32: ``x, y, z, 256 q``, and
        ``0, 0, 0, -1`` at gaps.

    Raises
    ------
    ValueError
        A quantum outside ``0..255`` (ezc3d would wrap it; our callers clip first).
    """
    gap = residuals_q < 0
    q = np.trunc(np.where(gap, 0.0, residuals_q) / residual_divisor_mm)
    if q.size and (q.min() < 0 or q.max() > 255):
        raise ValueError("residual quanta outside 0..255: clip them before encoding")
    out = np.empty((*gap.shape, 4), dtype="<f4")
    with np.errstate(over="ignore", invalid="ignore"):  # float32 overflow -> inf, as C++
        out[..., :3] = points
    out[..., 3] = q * 256.0
    out[gap] = (0.0, 0.0, 0.0, _GAP_WORD)
    return out


def write_frames(
    path: str | os.PathLike[str],
    template: C3DTemplate,
    points: np.ndarray,
    residuals_q: np.ndarray,
    *,
    first_frame: int,
    timecode: str | None,
    subframes_per_frame: int,
    start_subframe: int,
) -> None:
    """Write a whole C3D file at ``path`` (not atomically: the caller renames).

    ``points`` ``(n_frames, n_points, 3)`` mm and ``residuals_q`` ``(n_frames, n_points)``
    as in :func:`encode_frames`; the other arguments as in :func:`patched_head`. The
    frames are encoded :data:`_CHUNK_FRAMES` at a time, so temporaries stay small for
    long trials.
    """
    n_frames, n_points = residuals_q.shape
    if n_points != template.n_points or points.shape != (n_frames, n_points, 3):
        raise ValueError(
            f"points {points.shape} / residuals {residuals_q.shape} do not match the "
            f"template's {template.n_points} points"
        )
    head = patched_head(
        template,
        n_frames=n_frames,
        first_frame=first_frame,
        timecode=timecode,
        subframes_per_frame=subframes_per_frame,
        start_subframe=start_subframe,
    )
    _, pad = _tail_blocks(n_frames, n_points)
    with open(path, "wb") as f:
        f.write(head)
        for a in range(0, n_frames, _CHUNK_FRAMES):
            b = min(a + _CHUNK_FRAMES, n_frames)
            divisor = template.residual_divisor_mm
            f.write(encode_frames(points[a:b], residuals_q[a:b], divisor).data)
        f.write(bytes(pad))
