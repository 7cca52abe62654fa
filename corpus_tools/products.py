"""The ``markers`` and ``headpose`` Parquet products: schemas, writers, readers.

Read first: :func:`markers_table` and :func:`write_table` (how normalize writes them),
:func:`read_markers` and :func:`read_headpose` (the one reader of each: the stages and
the loader, :mod:`corpus_tools.dataset`, use them), :func:`arrow_to_numpy` (columns to
numpy without pandas).

Why this module exists
----------------------
These two tables are what corpus users load most, usually many utterances at once with
``pyarrow.dataset`` or pandas. So the layout is fixed here once, and every writer goes
through :func:`write_table`:

* one file per utterance, one row group, zstd;
* ``utterance_id`` is a plain string column (not Arrow-dictionary typed and not
  dictionary encoded), so a dataset filter on it prunes row groups by statistics;
* ``marker`` and ``region`` are dictionary strings whose dictionaries follow layout order;
* the same table gives byte-identical files (single-threaded ``pq.write_table``, no
  pandas metadata, no timestamps).

``markers`` rows are ordered by ``frame``, then layout order; ``headpose`` has one row per
mocap frame. Coordinate conventions: see :mod:`corpus_tools.headmotion.normalize` (the data
card).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from corpus_tools.atomic import atomic_path
from corpus_tools.errors import CorpusError

__all__ = [
    "HEADPOSE_SCHEMA",
    "MARKERS_SCHEMA",
    "MarkerFrames",
    "arrow_to_numpy",
    "headpose_table",
    "markers_table",
    "numpy_to_arrow",
    "read_headpose",
    "read_markers",
    "repeated_string",
    "write_table",
]

_DICT = pa.dictionary(pa.int16(), pa.string())

MARKERS_SCHEMA = pa.schema(
    [
        pa.field("utterance_id", pa.string(), nullable=False),
        pa.field("frame", pa.int32(), nullable=False),
        pa.field("time_s", pa.float64(), nullable=False),
        pa.field("marker", _DICT, nullable=False),
        pa.field("region", _DICT, nullable=False),
        pa.field("x", pa.float32()),
        pa.field("y", pa.float32()),
        pa.field("z", pa.float32()),
        pa.field("filled", pa.bool_(), nullable=False),
        pa.field("valid", pa.bool_(), nullable=False),
    ]
)
"""Tidy normalized markers: mm in the head frame (``region == "neck"``: the neck frame)."""

_POSE_COLUMNS = [
    ("qw", pa.float64()),
    ("qx", pa.float64()),
    ("qy", pa.float64()),
    ("qz", pa.float64()),
    ("tx", pa.float64()),
    ("ty", pa.float64()),
    ("tz", pa.float64()),
    ("rms_mm", pa.float32()),
    ("n_refs", pa.int8()),
    ("valid", pa.bool_()),
]

HEADPOSE_SCHEMA = pa.schema(
    [
        pa.field("utterance_id", pa.string(), nullable=False),
        pa.field("frame", pa.int32(), nullable=False),
        pa.field("time_s", pa.float64(), nullable=False),
        *[pa.field(n, t, nullable=n not in ("n_refs", "valid")) for n, t in _POSE_COLUMNS],
        *[
            pa.field(f"neck_{n}", t, nullable=n not in ("n_refs", "valid"))
            for n, t in _POSE_COLUMNS
        ],
    ]
)
"""Head pose per mocap frame (``lab = R(q) @ head + t``) and the neck's (``neck_*``)."""


def repeated_string(value: str, n: int) -> pa.StringArray:
    """A string array of ``n`` copies of ``value``, built from its buffers.

    ``pa.array`` of an object array visits ``n`` Python objects; the offsets and the
    repeated bytes are two numpy/bytes operations. Same values and type, so the same
    Parquet bytes. Beyond 32-bit offsets (``n * len(value) >= 2**31`` bytes) pyarrow
    builds the array itself.
    """
    raw = value.encode("utf-8")
    if n * len(raw) >= 2**31:
        return pa.array(np.full(n, value, dtype=object), pa.string())
    offsets = np.arange(n + 1, dtype=np.int32) * np.int32(len(raw))
    return pa.StringArray.from_buffers(n, pa.py_buffer(offsets), pa.py_buffer(raw * n))


def _dictionary(values: Sequence[str], codes: np.ndarray) -> pa.DictionaryArray:
    return pa.DictionaryArray.from_arrays(
        pa.array(codes.astype(np.int16), type=pa.int16()),
        pa.array(list(values), pa.string()),
    )


def markers_table(
    utterance_id: str,
    markers: Sequence[str],
    regions: Sequence[str],
    points_mm: np.ndarray,
    filled: np.ndarray,
    valid: np.ndarray,
    time_s: np.ndarray,
) -> pa.Table:
    """Build the tidy ``markers`` table of one utterance.

    Parameters
    ----------
    utterance_id
        ``<speaker>-<pattern>-<item>``.
    markers, regions
        ``n_markers`` names and their regions, in layout order.
    points_mm
        ``(n_frames, n_markers, 3)`` mm (head/neck frame), NaN where not valid.
    filled, valid
        ``(n_frames, n_markers)`` bool.
    time_s
        ``(n_frames,)`` s from the clip start.

    Returns
    -------
    pyarrow.Table
        :data:`MARKERS_SCHEMA`, ``n_frames * n_markers`` rows, frame-major.
    """
    points_mm = np.asarray(points_mm)
    n_frames, n_markers, _ = points_mm.shape
    if len(markers) != n_markers or len(regions) != n_markers:
        raise ValueError("markers/regions must have one entry per marker column")
    n = n_frames * n_markers
    region_values = list(dict.fromkeys(regions))
    region_codes = np.array([region_values.index(r) for r in regions], dtype=np.int16)
    flat = points_mm.reshape(n, 3).astype(np.float32)
    columns = [
        repeated_string(utterance_id, n),
        pa.array(np.repeat(np.arange(n_frames, dtype=np.int32), n_markers)),
        pa.array(np.repeat(np.asarray(time_s, dtype=np.float64), n_markers)),
        _dictionary(markers, np.tile(np.arange(n_markers, dtype=np.int16), n_frames)),
        _dictionary(region_values, np.tile(region_codes, n_frames)),
        pa.array(flat[:, 0]),
        pa.array(flat[:, 1]),
        pa.array(flat[:, 2]),
        pa.array(np.asarray(filled, dtype=bool).reshape(n)),
        pa.array(np.asarray(valid, dtype=bool).reshape(n)),
    ]
    return pa.Table.from_arrays(columns, schema=MARKERS_SCHEMA)


_NO_POSE: tuple[None, None, None, None, None] = (None, None, None, None, None)
"""A missing pose (no neck references): NaN / 0 / false columns."""


def _pose_columns(
    quaternion_wxyz: np.ndarray | None,
    translation_mm: np.ndarray | None,
    rms_mm: np.ndarray | None,
    n_refs: np.ndarray | None,
    valid: np.ndarray | None,
    n_frames: int,
) -> list[pa.Array]:
    nan = np.full(n_frames, np.nan)
    q = np.full((n_frames, 4), np.nan) if quaternion_wxyz is None else quaternion_wxyz
    t = np.full((n_frames, 3), np.nan) if translation_mm is None else translation_mm
    rms = nan if rms_mm is None else rms_mm
    refs = np.zeros(n_frames) if n_refs is None else n_refs
    ok = np.zeros(n_frames, dtype=bool) if valid is None else valid
    return [
        *[pa.array(np.asarray(q[:, i], dtype=np.float64)) for i in range(4)],
        *[pa.array(np.asarray(t[:, i], dtype=np.float64)) for i in range(3)],
        pa.array(np.asarray(rms, dtype=np.float32)),
        pa.array(np.asarray(refs).astype(np.int8)),
        pa.array(np.asarray(ok, dtype=bool)),
    ]


def headpose_table(
    utterance_id: str,
    time_s: np.ndarray,
    quaternion_wxyz: np.ndarray,
    translation_mm: np.ndarray,
    rms_mm: np.ndarray,
    n_refs: np.ndarray,
    valid: np.ndarray,
    neck: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> pa.Table:
    """Build the ``headpose`` table of one utterance.

    Parameters
    ----------
    utterance_id
        ``<speaker>-<pattern>-<item>``.
    time_s
        ``(n_frames,)`` s from the clip start.
    quaternion_wxyz
        ``(n_frames, 4)``: rotation head frame -> lab, ``w >= 0``; NaN where invalid.
    translation_mm
        ``(n_frames, 3)`` mm: the head-frame origin in lab coordinates.
    rms_mm, n_refs, valid
        ``(n_frames,)``: fit residual (mm), references used, fit valid.
    neck
        The same five arrays for the neck frame, or None (no neck references in the
        pattern: the ``neck_*`` columns are NaN / 0 / false).

    Returns
    -------
    pyarrow.Table
        :data:`HEADPOSE_SCHEMA`.
    """
    n_frames = int(np.asarray(time_s).shape[0])
    columns = [
        repeated_string(utterance_id, n_frames),
        pa.array(np.arange(n_frames, dtype=np.int32)),
        pa.array(np.asarray(time_s, dtype=np.float64)),
        *_pose_columns(quaternion_wxyz, translation_mm, rms_mm, n_refs, valid, n_frames),
        *(_pose_columns(*neck, n_frames) if neck else _pose_columns(*_NO_POSE, n_frames)),
    ]
    return pa.Table.from_arrays(columns, schema=HEADPOSE_SCHEMA)


def write_table(table: pa.Table, path: str | os.PathLike[str]) -> None:
    """Write one utterance's table atomically: zstd, one row group, deterministic bytes.

    Only the ``marker`` and ``region`` columns are dictionary encoded.
    """
    dict_columns = [n for n in ("marker", "region") if n in table.column_names]
    with atomic_path(path) as tmp:
        pq.write_table(
            table,
            tmp,
            compression="zstd",
            row_group_size=max(1, table.num_rows),
            use_dictionary=dict_columns or False,
            write_statistics=True,
        )


def _read(path: str | os.PathLike[str], schema: pa.Schema, what: str) -> pa.Table:
    if not Path(path).is_file():
        raise CorpusError(f"{what} file not found", path=path)
    try:  # ParquetFile: pq.read_table would import pyarrow.dataset for one file
        table = pq.ParquetFile(path).read(use_threads=False)
    except (OSError, pa.ArrowException) as exc:
        raise CorpusError(
            f"cannot read the {what} Parquet file ({exc})", path=path
        ) from exc
    missing = [f.name for f in schema if f.name not in table.column_names]
    if missing:
        raise CorpusError(
            f"not a {what} table: missing column(s) {', '.join(missing)}", path=path
        )
    for field in schema:
        actual = table.schema.field(field.name).type
        if actual != field.type:
            raise CorpusError(
                f"{what} column {field.name!r} has type {actual}, expected {field.type}",
                path=path,
            )
    return table.select(schema.names)


def read_headpose(path: str | os.PathLike[str]) -> pa.Table:
    """Read a ``headpose`` file, checking its columns and types (CorpusError if wrong)."""
    return _read(path, HEADPOSE_SCHEMA, "headpose")


# ------------------------------------------------------------------ the markers reader


@dataclass(frozen=True, eq=False)
class MarkerFrames:
    """The normalized markers of one utterance as arrays.

    Attributes
    ----------
    utterance_id
        ``<speaker>-<pattern>-<item>``.
    frames
        Shape (n_frames,), int32: mocap frame numbers, increasing.
    time_s
        Shape (n_frames,), float64: seconds from the clip start.
    markers
        Marker names in file (layout) order.
    positions_mm
        Shape (n_frames, n_markers, 3), float64, head frame; NaN where the sample is
        missing or not valid.
    filled, valid
        Shape (n_frames, n_markers), bool: the ``filled`` and ``valid`` columns (False
        for a (frame, marker) pair the file has no row for).
    regions
        The region of each marker (``head``, ``face``, ``neck``, ...), in the order of
        ``markers``; empty when the file has no ``region`` column.
    """

    utterance_id: str
    frames: np.ndarray
    time_s: np.ndarray
    markers: tuple[str, ...]
    positions_mm: np.ndarray
    filled: np.ndarray
    valid: np.ndarray
    regions: tuple[str, ...] = ()

    def select(self, names: Sequence[str]) -> np.ndarray:
        """Positions of ``names`` (n_frames, len(names), 3); NaN for a marker not here."""
        index = {n: i for i, n in enumerate(self.markers)}
        dst = [j for j, n in enumerate(names) if n in index]
        src = [index[names[j]] for j in dst]
        if len(dst) == len(names):  # the usual case: every marker asked for is here
            return np.take(self.positions_mm, src, axis=1)
        out = np.full((self.frames.size, len(names), 3), np.nan)
        out[:, dst] = self.positions_mm[:, src]
        return out


_MARKER_KINDS = {
    "utterance_id": ("string", pa.types.is_string),
    "frame": ("integer", pa.types.is_integer),
    "time_s": ("floating-point", pa.types.is_floating),
    "marker": ("string", lambda t: pa.types.is_string(t) or _is_string_dictionary(t)),
    "x": ("floating-point", pa.types.is_floating),
    "y": ("floating-point", pa.types.is_floating),
    "z": ("floating-point", pa.types.is_floating),
    "filled": ("boolean", pa.types.is_boolean),
    "valid": ("boolean", pa.types.is_boolean),
}
"""The columns :func:`read_markers` reads, with the kind of type each must have."""

_REGION_KIND = ("string", lambda t: pa.types.is_string(t) or _is_string_dictionary(t))
"""``region``: read when the file has it."""


def _is_string_dictionary(t: pa.DataType) -> bool:
    return pa.types.is_dictionary(t) and pa.types.is_string(t.value_type)


def read_markers(
    path: str | os.PathLike[str], *, dtype: type[np.floating] = np.float64
) -> MarkerFrames:
    """Read one utterance's ``markers`` Parquet (the normalize stage's product).

    The one reader of this product (the face map, QC, the loader and tests use it). It
    needs the columns of :data:`MARKERS_SCHEMA` but ``region``, each of the right kind
    (an integer ``frame``, floating-point ``time_s`` and ``x, y, z``, boolean flags,
    string or dictionary-of-string ``marker``, and ``region`` if present); the exact
    widths are the writer's business. ``dtype`` is that of ``positions_mm``:
    ``np.float64`` (what the stages compute in) or ``np.float32`` (the stored values,
    what the loader returns).

    The normalize stage writes a full grid, frame-major with the markers in layout order
    in every frame; that layout is recognised and reshaped directly (a few array
    comparisons, no sorting or hashing of the ~60k rows). Any other row order, or a
    grid with holes, goes through the general path (markers in order of first
    appearance, frames sorted; a (frame, marker) pair without a row is NaN); both give
    the same arrays for the same rows.

    Raises
    ------
    CorpusError
        If the file is missing or unreadable, lacks a column, holds more than one
        utterance, repeats a (frame, marker) pair or gives one frame two times.
    """
    if dtype not in (np.float32, np.float64):
        raise ValueError(f"dtype must be np.float32 or np.float64, got {dtype!r}")
    path = Path(path)
    if not path.is_file():
        raise CorpusError("markers file not found", path=path)
    try:
        parquet = pq.ParquetFile(path)
        schema = parquet.schema_arrow
    except (pa.ArrowInvalid, OSError) as exc:
        raise CorpusError(f"not a readable Parquet file ({exc})", path=path) from None
    missing = [c for c in _MARKER_KINDS if c not in schema.names]
    if missing:
        raise CorpusError(
            f"not a markers table: missing column(s) {', '.join(missing)}", path=path
        )
    kinds = dict(_MARKER_KINDS)
    if "region" in schema.names:
        kinds["region"] = _REGION_KIND
    for name, (kind, is_kind) in kinds.items():
        actual = schema.field(name).type
        if not is_kind(actual):
            raise CorpusError(
                f"markers column {name!r} has type {actual}, expected a {kind} type",
                path=path,
            )
    utterance_id = _constant_string_column(parquet, "utterance_id")
    columns = [c for c in kinds if c != "utterance_id" or utterance_id is None]
    table = parquet.read(columns=columns, use_threads=False)
    if table.num_rows == 0:
        raise CorpusError("markers table has no rows", path=path)
    if utterance_id is None:
        uniq = table.column("utterance_id").combine_chunks().unique().to_pylist()
        if len(uniq) != 1:
            raise CorpusError(
                f"expected one utterance per markers file, found {len(uniq)}: {uniq[:3]}",
                path=path,
            )
        utterance_id = str(uniq[0])
    frame = arrow_to_numpy(table.column("frame")).astype(np.int64)
    time_s = arrow_to_numpy(table.column("time_s")).astype(np.float64)
    codes, dictionary = _string_codes(table.column("marker"), "a marker name", path)

    def regions_of(rows: np.ndarray) -> tuple[str, ...]:
        """The regions in these rows (none when the file has no region column)."""
        if "region" not in kinds:
            return ()
        region, region_names = _string_codes(table.column("region"), "a region", path)
        return tuple(str(region_names[c]) for c in region[rows])

    xyz = np.empty((table.num_rows, 3), dtype=dtype)
    for k, c in enumerate("xyz"):
        xyz[:, k] = arrow_to_numpy(table.column(c))
    valid = arrow_to_numpy(table.column("valid")).astype(bool)
    filled = arrow_to_numpy(table.column("filled")).astype(bool)
    xyz[~valid] = np.nan
    grid = _regular_grid(frame, codes)
    if grid is not None:
        n_frames, order = grid
        names = [str(dictionary[c]) for c in order]
        times = time_s.reshape(n_frames, order.size)
        # a frame's time is its last row's, as in the general path's scatter
        per_frame = times[:, -1].copy()
        if not (np.abs(times - per_frame[:, None]) <= 1e-9).all():
            raise CorpusError("a frame has rows with different time_s", path=path)
        shape = (n_frames, order.size)
        return MarkerFrames(
            utterance_id,
            frame[:: order.size].astype(np.int32),
            per_frame,
            tuple(names),
            xyz.reshape(*shape, 3),
            filled.reshape(shape),
            valid.reshape(shape),
            regions_of(np.arange(order.size)),  # the first frame's rows
        )
    # markers in order of first appearance (the file's layout order)
    used, first = np.unique(codes, return_index=True)
    appearance = np.argsort(first)
    used = used[appearance]
    names = [str(dictionary[c]) for c in used]
    remap = np.full(len(dictionary), -1, dtype=np.int64)
    remap[used] = np.arange(used.size)
    mcode = remap[codes]
    frames, fcode = np.unique(frame, return_inverse=True)
    frame_time = np.full(frames.size, np.nan)
    frame_time[fcode] = time_s
    if not np.allclose(frame_time[fcode], time_s, rtol=0, atol=1e-9):
        raise CorpusError("a frame has rows with different time_s", path=path)
    key = fcode * len(names) + mcode
    if np.unique(key).size != key.size:
        dup = int(np.flatnonzero(np.bincount(key) > 1)[0])
        raise CorpusError(
            f"marker {names[dup % len(names)]!r} appears twice in frame "
            f"{int(frames[dup // len(names)])}",
            path=path,
        )
    pos = np.full((frames.size, len(names), 3), np.nan, dtype=dtype)
    pos[fcode, mcode] = xyz
    flags = np.zeros((2, frames.size, len(names)), dtype=bool)
    flags[0, fcode, mcode] = filled
    flags[1, fcode, mcode] = valid
    return MarkerFrames(
        utterance_id,
        frames.astype(np.int32),
        frame_time,
        tuple(names),
        pos,
        flags[0],
        flags[1],
        regions_of(first[appearance]),  # a marker's region: that of its first row
    )


_EXACT_STATISTICS_BYTES = 64
"""String statistics shorter than this are exact: writers that truncate min/max
(parquet-mr, arrow-rs) keep at least 64 bytes; Arrow C++ drops, never truncates."""


def _constant_string_column(parquet: pq.ParquetFile, name: str) -> str | None:
    """The one value of a string column, if the file's statistics prove there is one.

    Why: the markers file holds its utterance id once per row (~60k times, stored
    plain); decoding it is half the cost of reading the file, while every row group's
    statistics already say ``min == max``, no nulls. None when they do not say so
    (missing statistics, several values, nulls, a long value): then read the column.
    """
    meta = parquet.metadata
    paths = [meta.schema.column(i).path for i in range(meta.num_columns)]
    if name not in paths or meta.num_row_groups == 0:
        return None
    index = paths.index(name)
    value = None
    for g in range(meta.num_row_groups):
        group = meta.row_group(g)
        stats = group.column(index).statistics
        if (
            stats is None
            or not stats.has_min_max
            or not stats.has_null_count
            or stats.null_count != 0
            or stats.num_values != group.num_rows
            or not isinstance(stats.min, str)
            or stats.min != stats.max
            or len(stats.min.encode("utf-8")) >= _EXACT_STATISTICS_BYTES
            or (value is not None and stats.min != value)
        ):
            return None
        value = stats.min
    return value


def _string_codes(
    column: pa.ChunkedArray, what: str, path: Path
) -> tuple[np.ndarray, list]:
    """Integer codes (int64, one per row) and the distinct names they index.

    A single dictionary chunk with distinct values (what pyarrow reads from a file
    written with a dictionary column) is used as it is; anything else (plain strings,
    several chunks with their own dictionaries) is re-encoded.
    """
    marker = column.combine_chunks()
    if marker.null_count:
        raise CorpusError(f"markers table has rows without {what}", path=path)
    if pa.types.is_dictionary(marker.type):
        dictionary = marker.dictionary.to_pylist()
        if (
            column.num_chunks == 1
            and pa.types.is_string(marker.type.value_type)
            and len(set(dictionary)) == len(dictionary)
        ):
            codes = arrow_to_numpy(marker.indices)
            return codes.astype(np.int64), dictionary
        marker = marker.cast(pa.string())  # re-encode: chunks may have had own dictionaries
    marker = marker.dictionary_encode()
    codes = arrow_to_numpy(marker.indices).astype(np.int64)
    return codes, marker.dictionary.to_pylist()


_NUMPY_TYPES = {
    pa.int8(): np.int8,
    pa.int16(): np.int16,
    pa.int32(): np.int32,
    pa.int64(): np.int64,
    pa.uint8(): np.uint8,
    pa.uint16(): np.uint16,
    pa.uint32(): np.uint32,
    pa.uint64(): np.uint64,
    pa.float32(): np.float32,
    pa.float64(): np.float64,
}
_ARROW_TYPES = {np.dtype(v): k for k, v in _NUMPY_TYPES.items()}


def arrow_to_numpy(column: pa.ChunkedArray | pa.Array) -> np.ndarray:
    """A numeric or boolean Arrow column without nulls as a (read-only) numpy array.

    Why not ``to_numpy``: pyarrow imports pandas on its first ``to_numpy`` or
    ``pa.array`` (a large part of a take job's start-up, more than the loader's whole
    read of an utterance), and the readers need nothing of pandas. The corpus tables
    hold such columns, so the data buffer is viewed directly (booleans unpacked from
    their bitmap); columns with nulls or of other types take ``to_numpy`` (NaN for a
    null float). Copy the result (``np.array``) to write into it.
    """
    arr = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
    if arr.null_count == 0 and pa.types.is_boolean(arr.type):
        bits = np.unpackbits(np.frombuffer(arr.buffers()[1], np.uint8), bitorder="little")
        return bits[arr.offset : arr.offset + len(arr)].view(bool)
    dtype = _NUMPY_TYPES.get(arr.type)
    if arr.null_count or dtype is None:
        return arr.to_numpy(zero_copy_only=False)
    size = np.dtype(dtype).itemsize
    return np.frombuffer(arr.buffers()[1], dtype, count=len(arr), offset=arr.offset * size)


def numpy_to_arrow(values: np.ndarray) -> pa.Array:
    """A 1-D numeric numpy array as an Arrow array without nulls (NaN stays a value).

    The same array as ``pa.array(values)`` (see :func:`arrow_to_numpy` for why not that).
    """
    values = np.ascontiguousarray(values)
    return pa.Array.from_buffers(
        _ARROW_TYPES[values.dtype], values.size, [None, pa.py_buffer(values)]
    )


def _regular_grid(frame: np.ndarray, codes: np.ndarray) -> tuple[int, np.ndarray] | None:
    """``(n_frames, marker codes of a frame)`` if the rows are a full frame-major grid.

    That is: frame numbers non-decreasing and changing every M rows, and every frame
    listing the same M distinct markers in the same order. None otherwise.
    """
    n = frame.size
    steps = np.flatnonzero(frame[1:] != frame[:-1])
    m = int(steps[0]) + 1 if steps.size else n
    if n % m or not (frame[1:] >= frame[:-1]).all():
        return None
    n_frames = n // m
    if steps.size != n_frames - 1 or not (steps == np.arange(m - 1, n - 1, m)).all():
        return None
    grid = codes.reshape(n_frames, m)
    order = grid[0]
    ranked = np.sort(order)  # distinct markers (np.unique would import numpy.ma)
    if (ranked[1:] == ranked[:-1]).any() or not (grid == order).all():
        return None
    return n_frames, order
