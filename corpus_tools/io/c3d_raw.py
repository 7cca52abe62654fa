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

import numpy as np

from corpus_tools.errors import CorpusError

__all__ = [
    "FloatLayout",
    "RawC3DHeader",
    "float_layout",
    "read_float_points",
    "read_raw_header",
]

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


# --------------------------------------------------------------------------------------
# a numpy reader for the common case: Intel byte order, floating-point 3D data
#
# ezc3d builds one C++ object per point and frame (about 15x the file size in memory;
# figures in benchmarks/README.md); a take read for cutting
# needs only a window of it. Vicon Nexus and our own writer produce Intel float files, so
# those are read here with a memory map, frame windows and marker subsets, and give
# bit-identical results to ezc3d (tested). Anything else goes through ezc3d.

_PROC_INTEL = 84


@dataclass(frozen=True)
class FloatLayout:
    """Where the frames of an Intel float C3D lie and what the parameters say.

    Attributes
    ----------
    params
        ``{group: {name: value}}``: numeric values as numpy arrays shaped as stored
        (Fortran order, like ezc3d), CHAR values as lists of right-stripped strings.
    data_offset
        Byte offset of frame 0.
    n_points, n_analog
        3D points and analog samples per frame (float32 each; a point is 4 of them).
    n_frames
        Whole frames the file holds.
    first_frame
        0-based header first frame (header word 4 minus 1, at least 0), as ezc3d gives.
    header_rate_hz
        Header word 11.
    """

    params: dict[str, dict[str, object]]
    data_offset: int
    n_points: int
    n_analog: int
    n_frames: int
    first_frame: int
    header_rate_hz: float

    @property
    def point_scale(self) -> float:
        """``|POINT:SCALE|`` as ezc3d uses it (float32 widened to float64)."""
        value = self.params["POINT"]["SCALE"]
        return abs(float(np.float32(np.asarray(value).ravel()[0])))


@dataclass(frozen=True)
class ParameterEntry:
    """Where one parameter of an Intel parameter section is (its value not decoded).

    ``kind`` is the C3D type (-1 char, 1 byte, 2 int16, 4 float32), ``dims`` its
    dimensions as stored, ``data`` the byte offset of its value in the section's bytes.
    """

    group: str
    name: str
    kind: int
    dims: tuple[int, ...]
    data: int


def parameter_entries(blob: bytes, start: int = 0) -> list[ParameterEntry] | None:
    """Walk the parameter section that begins at ``blob[start]`` (Intel layout).

    One walker for the reader (which decodes the values) and the writer (which patches
    them in place). None if the section is truncated, a parameter names a group that is
    not defined, or a type is unknown.
    """
    groups: dict[int, str] = {}
    found: list[tuple[int, str, int, tuple[int, ...], int]] = []
    off = start + 4
    n = len(blob)
    while off + 2 <= n:
        n_chars = abs(struct.unpack_from("b", blob, off)[0])
        gid = struct.unpack_from("b", blob, off + 1)[0]
        if n_chars == 0:
            break
        name_end = off + 2 + n_chars
        if name_end + 2 > n:
            return None
        name = blob[off + 2 : name_end].decode("latin-1").strip()  # case kept, as ezc3d
        (next_off,) = struct.unpack_from("<h", blob, name_end)
        if gid < 0:
            groups[-gid] = name
        elif gid > 0:
            if name_end + 4 > n:
                return None
            kind = struct.unpack_from("b", blob, name_end + 2)[0]
            ndims = blob[name_end + 3]
            dims = tuple(blob[name_end + 4 : name_end + 4 + ndims])
            data = name_end + 4 + ndims
            size = {-1: 1, 1: 1, 2: 2, 4: 4}.get(kind)
            count = int(np.prod(dims)) if dims else 1
            if size is None or data + count * size > n:
                return None
            found.append((gid, name, kind, dims, data))
        if next_off <= 0:
            break
        off = name_end + next_off
    if any(gid not in groups for gid, *_ in found):
        return None
    return [ParameterEntry(groups[g], name, k, d, at) for g, name, k, d, at in found]


def _decode_parameters(params: bytes) -> dict[str, dict[str, object]] | None:
    """All parameters of an Intel parameter section; None if it cannot be decoded."""
    entries = parameter_entries(params)
    if entries is None:
        return None
    out: dict[str, dict[str, object]] = {}
    for e in entries:
        count = int(np.prod(e.dims)) if e.dims else 1
        size = 1 if e.kind == -1 else abs(e.kind)
        blob = params[e.data : e.data + count * size]
        value: object
        if e.kind == -1:
            text = blob.decode("latin-1")
            if len(e.dims) <= 1:
                value = [text.rstrip()] if count else []
            else:
                width = e.dims[0]
                n_strings = int(np.prod(e.dims[1:]))
                value = [
                    text[i * width : (i + 1) * width].rstrip() for i in range(n_strings)
                ]
        else:
            dtype = {1: "<i1", 2: "<i2", 4: "<f4"}[e.kind]
            arr = np.frombuffer(blob, dtype=dtype).astype(
                np.float64 if e.kind == 4 else np.int64
            )
            value = arr.reshape(e.dims[::-1]).T if len(e.dims) > 1 else arr
        out.setdefault(e.group, {})[e.name] = value
    return out


def float_layout(path: Path, header: RawC3DHeader) -> FloatLayout | None:
    """The layout of an Intel float file, or None if the numpy reader should not be used.

    None for other processors, integer data, unusual parameter sections, or a header
    that disagrees with its parameters (ezc3d then handles the file).
    """
    if header.processor != _PROC_INTEL:
        return None
    with path.open("rb") as f:
        head = f.read(512)
        f.seek((head[0] - 1) * 512)
        first_block = f.read(512)
        params_bytes = first_block + f.read(max(first_block[2] - 1, 0) * 512)
    params = _decode_parameters(params_bytes)
    if params is None or "POINT" not in params:
        return None
    point = params["POINT"]
    words = struct.unpack("<HHHHHfHHf", head[2:24])
    n_points, n_analog, first, _last, _gap, scale, data_start, _ratio, rate = words
    try:
        used = int(np.asarray(point["USED"]).ravel()[0])
        p_scale = float(np.asarray(point["SCALE"]).ravel()[0])
        p_start = int(np.asarray(point["DATA_START"]).ravel()[0])
    except (KeyError, IndexError, TypeError, ValueError):
        return None
    if used != n_points or p_scale >= 0 or scale >= 0 or p_start != data_start:
        return None
    if data_start < 2 or any(k.startswith("LABELS") and k != "LABELS" for k in point):
        return None
    rotations = params.get("ROTATION", {}).get("USED")
    if rotations is not None and np.asarray(rotations).any():
        return None  # rotation blocks follow the points in each frame
    frame_bytes = 4 * (4 * n_points + n_analog)
    offset = (data_start - 1) * 512
    size = path.stat().st_size
    n_frames = max(size - offset, 0) // frame_bytes if frame_bytes else 0
    return FloatLayout(
        params=params,
        data_offset=offset,
        n_points=n_points,
        n_analog=n_analog,
        n_frames=int(n_frames),
        first_frame=max(first - 1, 0),
        header_rate_hz=float(rate),
    )


def read_float_points(
    path: Path,
    layout: FloatLayout,
    columns: np.ndarray,
    start: int,
    stop: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Frames ``[start, stop)`` of markers ``columns`` from an Intel float file.

    Returns
    -------
    points
        ``(stop - start, len(columns), 3)`` float64 mm, NaN where the residual word is
        negative (a gap).
    residuals
        ``(stop - start, len(columns))`` float32 mm, -1 at gaps, decoded as ezc3d 1.7.2
        does (``(int(word) >> 8) * |POINT:SCALE|``; the C3D guide puts the residual in
        the low byte, but reading the way ezc3d writes keeps our round trips exact).
    """
    n_cols = len(columns)
    if stop <= start or n_cols == 0:
        return np.empty((max(stop - start, 0), n_cols, 3)), np.empty(
            (max(stop - start, 0), n_cols), dtype=np.float32
        )
    record = np.dtype(
        [("p", "<f4", (layout.n_points, 4)), ("a", "<f4", (layout.n_analog,))]
    )
    mm = np.memmap(
        path, dtype=record, mode="r", offset=layout.data_offset, shape=(layout.n_frames,)
    )
    try:
        block = np.asarray(mm["p"][start:stop][:, columns, :])  # copies the window only
    finally:
        del mm
    word = block[:, :, 3]
    gap = word < 0
    quanta = (np.where(gap, 0, word).astype(np.int64) >> 8) & 0xFF
    residuals = (quanta * layout.point_scale).astype(np.float32)
    residuals[gap] = -1.0
    points = block[:, :, :3].astype(np.float64)
    points[gap] = np.nan
    return points, residuals
