"""The ``markers`` and ``headpose`` Parquet products: schemas, writers, readers.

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

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from corpus_tools.atomic import atomic_path
from corpus_tools.errors import CorpusError

__all__ = [
    "HEADPOSE_SCHEMA",
    "MARKERS_SCHEMA",
    "headpose_table",
    "markers_arrays",
    "markers_table",
    "read_headpose",
    "read_markers",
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


def _repeated_string(value: str, n: int) -> pa.Array:
    """``n`` copies of ``value``: a plain string array built from buffers, no objects."""
    data = value.encode("utf-8")
    offsets = np.arange(n + 1, dtype=np.int32) * len(data)
    return pa.StringArray.from_buffers(n, pa.py_buffer(offsets), pa.py_buffer(data * n))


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
        _repeated_string(utterance_id, n),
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
        _repeated_string(utterance_id, n_frames),
        pa.array(np.arange(n_frames, dtype=np.int32)),
        pa.array(np.asarray(time_s, dtype=np.float64)),
        *_pose_columns(quaternion_wxyz, translation_mm, rms_mm, n_refs, valid, n_frames),
        *_pose_columns(*(neck or (None,) * 5), n_frames),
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
    try:
        table = pq.read_table(path)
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


def read_markers(path: str | os.PathLike[str]) -> pa.Table:
    """Read a ``markers`` file, checking its columns and types (CorpusError if wrong)."""
    return _read(path, MARKERS_SCHEMA, "markers")


def read_headpose(path: str | os.PathLike[str]) -> pa.Table:
    """Read a ``headpose`` file, checking its columns and types (CorpusError if wrong)."""
    return _read(path, HEADPOSE_SCHEMA, "headpose")


def markers_arrays(
    table: pa.Table,
) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray]:
    """Unpack one utterance's ``markers`` table into arrays.

    Returns
    -------
    markers
        Names in column order (layout order).
    points_mm
        ``(n_frames, n_markers, 3)`` float64 mm.
    filled, valid
        ``(n_frames, n_markers)`` bool.
    """
    marker_col = table.column("marker").combine_chunks()
    names = tuple(marker_col.dictionary.to_pylist())
    n_markers = len(names)
    n_frames = table.num_rows // max(1, n_markers)
    if n_frames * n_markers != table.num_rows:
        raise CorpusError("markers table is not frames x markers (rows missing)")
    codes = marker_col.indices.to_numpy()
    frames = table.column("frame").to_numpy()
    expected_codes = np.tile(np.arange(n_markers), n_frames)
    expected_frames = np.repeat(np.arange(n_frames), n_markers)
    if not (
        np.array_equal(codes, expected_codes) and np.array_equal(frames, expected_frames)
    ):
        raise CorpusError("markers table rows are not ordered by frame, then layout order")
    xyz = np.stack([table.column(c).to_numpy() for c in ("x", "y", "z")], axis=-1)
    shape = (n_frames, n_markers)
    return (
        names,
        xyz.astype(np.float64).reshape(*shape, 3),
        table.column("filled").to_numpy().reshape(shape),
        table.column("valid").to_numpy().reshape(shape),
    )
