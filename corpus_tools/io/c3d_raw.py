"""The few C3D header facts we read from the bytes themselves, not through ezc3d.

Why: ezc3d 1.7 reads a truncated file "successfully": it returns the whole frames it found
and rewrites the header frame range and ``POINT:FRAMES`` to match, so the promise the file
made is lost. We read that promise here: the 512-byte header and the ``POINT:FRAMES``
parameter from the raw parameter section. The header's frame range alone is not enough:
real exports disagree with it (the vendor ``Optotrak.c3d`` header says frames 1..1149
while ``POINT:FRAMES`` and the file size say 29), and the C3D user guide says to trust
``POINT:FRAMES``.

Layout used (C3D user guide): header word 1 = parameter block number and 0x50 key, words
2..6 = points, analog samples, first and last frame (1-based); the parameter section
starts with 4 bytes (the fourth is 83 + processor type: 1 Intel, 2 DEC, 3 MIPS
big-endian), then records ``int8 name length (negative = locked), int8 group id
(negative for a group), name, int16 offset to the next record, [int8 type, uint8 ndims,
dims, data]``.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from pathlib import Path

from corpus_tools.errors import CorpusError

__all__ = ["RawC3DHeader", "read_raw_header"]

_PROC_DEC = 85
_PROC_MIPS = 86


@dataclass(frozen=True)
class RawC3DHeader:
    """What the file says about itself before ezc3d interprets it.

    Attributes
    ----------
    n_points
        Header word 2: 3D points per frame.
    first_frame, last_frame
        Header words 4-5 (1-based, 16-bit; 0 in some exports).
    point_frames
        ``POINT:FRAMES`` as stored in the parameter section (None if absent or unreadable).
    processor
        83 + processor type byte (84 Intel, 85 DEC, 86 MIPS).
    """

    n_points: int
    first_frame: int
    last_frame: int
    point_frames: int | None
    processor: int

    @property
    def promised_frames(self) -> int:
        """Frames the file promises: ``POINT:FRAMES`` if stored, else the header range."""
        if self.point_frames is not None and self.point_frames > 0:
            return self.point_frames
        if self.last_frame >= self.first_frame:
            return self.last_frame - max(self.first_frame, 1) + 1
        return 0


def _dec_float(raw: bytes) -> float:
    """A DEC VAX F-float (4 bytes, as stored by processor type 2) as a Python float."""
    swapped = raw[2:4] + raw[0:2]
    return struct.unpack("<f", swapped)[0] / 4.0


def _point_frames(params: bytes, endian: str, processor: int) -> int | None:
    """Scan the raw parameter records for ``POINT:FRAMES``; None if not found."""
    groups: dict[int, str] = {}
    frames: list[tuple[int, int | float]] = []  # (group id, value)
    off = 4
    while off + 2 <= len(params):
        n_chars = abs(struct.unpack_from("b", params, off)[0])
        gid = struct.unpack_from("b", params, off + 1)[0]
        if n_chars == 0:
            break
        name_end = off + 2 + n_chars
        if name_end + 2 > len(params):
            break
        name = params[off + 2 : name_end].decode("ascii", "replace").strip().upper()
        (next_off,) = struct.unpack_from(endian + "h", params, name_end)
        if gid < 0:
            groups[-gid] = name
        elif name == "FRAMES" and name_end + 4 <= len(params):
            kind = struct.unpack_from("b", params, name_end + 2)[0]
            ndims = params[name_end + 3]
            data = name_end + 4 + ndims
            if kind == 2 and data + 2 <= len(params):
                frames.append((gid, struct.unpack_from(endian + "H", params, data)[0]))
            elif kind == 4 and data + 4 <= len(params):
                raw = params[data : data + 4]
                value = (
                    _dec_float(raw)
                    if processor == _PROC_DEC
                    else struct.unpack(endian + "f", raw)[0]
                )
                frames.append((gid, value))
        if next_off <= 0:
            break
        off = name_end + next_off
    for gid, value in frames:
        if groups.get(gid) == "POINT":
            return round(value) if math.isfinite(value) else None
    return None


def read_raw_header(path: Path) -> RawC3DHeader:
    """Read the header and ``POINT:FRAMES`` of ``path`` from its bytes.

    Raises
    ------
    CorpusError
        Empty file, no C3D key (byte 2 must be 0x50), shorter than a header, or no
        parameter section: messages name the file.
    """
    try:
        with path.open("rb") as f:
            head = f.read(512)
            params = b""
            n_blocks = 0
            if len(head) == 512 and head[1] == 0x50 and head[0] >= 1:
                f.seek((head[0] - 1) * 512)
                first_block = f.read(512)
                n_blocks = first_block[2] if len(first_block) >= 3 else 0
                params = first_block + f.read(max(n_blocks - 1, 0) * 512)
    except OSError as exc:
        raise CorpusError(
            f"cannot read the file ({exc.strerror or exc})", path=path
        ) from exc
    if len(head) == 0:
        raise CorpusError("not a C3D file: the file is empty", path=path)
    if len(head) < 512 or head[1] != 0x50:
        short = "; shorter than one 512-byte header" if len(head) < 512 else ""
        raise CorpusError(
            f"not a C3D file: no C3D header (byte 2 must be 0x50){short}", path=path
        )
    if len(params) < 4:
        raise CorpusError("truncated C3D file: the parameter section is missing", path=path)
    if len(params) < n_blocks * 512:
        raise CorpusError(
            f"truncated C3D file: the parameter section holds {len(params)} of its "
            f"{n_blocks * 512} bytes",
            path=path,
        )
    processor = params[3]
    endian = ">" if processor == _PROC_MIPS else "<"
    n_points, _, first, last = struct.unpack(endian + "HHHH", head[2:10])
    return RawC3DHeader(
        n_points=n_points,
        first_frame=first,
        last_frame=last,
        point_frames=_point_frames(params, endian, processor),
        processor=processor,
    )
