"""The utterance index, ``data/utterances.parquet``: one row per utterance.

The index is what a user opens first (``pandas.read_parquet``, DuckDB ``FROM
'data/utterances.parquet'``) to pick utterances by speaker, pattern, category or quality
and find their files. Its inputs are the per-take JSON record files the stages write, each
a list of partial per-utterance dicts keyed by ``utterance_id`` (segmentation gives the
timing and counts, normalization the residuals and gap figures); they are merged here.

Schema (fixed; column order as below):

=================  ========  =====================================================
column             type      meaning
=================  ========  =====================================================
utterance_id       string    ``<speaker>-<pattern>-<item_id>``, rows sorted by it
speaker            string    speaker id (``F01``)
pattern            string    marker pattern (``full``, ``half``, ``forehead``)
item_id            string    prompt id (``a01``, ``w001``, ``da01``)
category           string    prompt category (sentence, word, syllable, digit…)
text               string    prompt text from the optional texts TSV, else null
take               string    take the utterance was cut from
tc_in, tc_out      string    SMPTE drop-frame ``HH:MM:SS;FF``; ``tc_out`` exclusive
n_video_frames     int32     DV frames in the clip
n_mocap_frames     int32     mocap frames (4 per video frame)
n_audio_samples    int64     audio samples per channel at 48 kHz
duration_s         float64   clip duration, s
sync_offset_s      float64   DAT offset against the video, s
sync_drift_ppm     float64   DAT clock drift against the video, ppm
invalid_frames     int32     mocap frames without a valid head pose
gap_fraction       float64   fraction of marker samples missing before filling
filled_fraction    float64   fraction of marker samples filled by spline
(other fields)     inferred  any other record key, sorted by name (see below)
video_path …       string    paths relative to ``data/``, null when the file is absent
=================  ========  =====================================================

A take cut from proposals (:mod:`corpus_tools.propose`) adds ``cut_proposed`` (bool),
``cut_confidence`` (float64, 0..1) and ``cut_flags`` (string) as such columns (below);
utterances cut from a hand-typed or reviewed list have null there.

Record keys not listed above (normalization residuals such as ``head_rms_mm_median``)
become columns after the declared ones, sorted by name, with a type fixed by the name or
the values: a unit among the ``_``-separated words of the name (``s``, ``ms``, ``mm``,
``ppm``, ``hz``, ``deg``, ``fraction``: ``head_rms_mm_median``) gives float64, so a JSON
``0`` does not turn a residual column into integers; otherwise all-bool gives bool, all-int
int64, int/float float64, all-str string, and anything else is refused.
The path columns are ``video_path`` (``.dv``), ``video_mp4_path`` (``.mp4``, the proxy),
``audio_path`` (``.wav``), ``mocap_path`` (``.c3d``), ``markers_path``, ``headpose_path``,
``face_path`` (``.parquet``) and ``face_glb_path`` (``.glb``), e.g.
``F01/full/video/a01.dv``: relative to the directory holding the index, so the corpus can
be moved.

Strings are plain (not dictionary-encoded) so that a filter on ``utterance_id`` is pushed
down to row-group statistics; the file is written by pyarrow with zstd, fixed row groups of
:data:`ROW_GROUP_ROWS` rows and statistics, which is byte-identical for the same table and
pyarrow version.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Collection, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from corpus_tools.atomic import atomic_path
from corpus_tools.errors import CorpusError
from corpus_tools.textio import read_lines, read_records

INDEX_NAME = "utterances.parquet"
"""File name of the index, directly in the payload ``data/``."""

ROW_GROUP_ROWS = 1024
"""Rows per Parquet row group (a session has ~2,600 utterances: a few groups, each with
min/max statistics on the sorted ``utterance_id``)."""

_STRING = pa.string()
DECLARED_COLUMNS: tuple[tuple[str, pa.DataType, str], ...] = (
    ("utterance_id", _STRING, "<speaker>-<pattern>-<item_id>"),
    ("speaker", _STRING, "speaker id"),
    ("pattern", _STRING, "marker pattern: full, half or forehead"),
    ("item_id", _STRING, "prompt id"),
    ("category", _STRING, "prompt category"),
    ("text", _STRING, "prompt text (from the texts TSV), null if not given"),
    ("take", _STRING, "take the utterance was cut from"),
    ("tc_in", _STRING, "SMPTE drop-frame timecode of the first frame, HH:MM:SS;FF"),
    ("tc_out", _STRING, "SMPTE drop-frame timecode after the last frame (exclusive)"),
    ("n_video_frames", pa.int32(), "DV video frames"),
    ("n_mocap_frames", pa.int32(), "mocap frames (4 per video frame)"),
    ("n_audio_samples", pa.int64(), "audio samples per channel at 48 kHz"),
    ("duration_s", pa.float64(), "clip duration in seconds"),
    ("sync_offset_s", pa.float64(), "DAT offset against the video clock, s"),
    ("sync_drift_ppm", pa.float64(), "DAT clock drift against the video clock, ppm"),
    ("invalid_frames", pa.int32(), "mocap frames without a valid head pose"),
    ("gap_fraction", pa.float64(), "fraction of marker samples missing before filling"),
    ("filled_fraction", pa.float64(), "fraction of marker samples filled by spline"),
)
"""Columns with a fixed type: (name, Arrow type, description)."""

PATH_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("video_path", "video", "dv"),
    ("video_mp4_path", "video_mp4", "mp4"),
    ("audio_path", "audio", "wav"),
    ("mocap_path", "mocap", "c3d"),
    ("markers_path", "markers", "parquet"),
    ("headpose_path", "headpose", "parquet"),
    ("face_path", "face", "parquet"),
    ("face_glb_path", "face", "glb"),
)
"""(column, payload sub-directory, extension) of the per-utterance files."""

REQUIRED = ("utterance_id", "speaker", "pattern", "item_id")
_UNIT_TOKENS = frozenset({"s", "ms", "mm", "ppm", "hz", "deg", "fraction"})
_DECLARED = {name: typ for name, typ, _ in DECLARED_COLUMNS}
_RESERVED = {"text", *(c for c, _, _ in PATH_COLUMNS)}


def _check_value(name: str, value: Any, typ: pa.DataType) -> str | None:
    """Why ``value`` cannot go into a column of type ``typ`` (None if it can)."""
    if value is None:
        return None
    if pa.types.is_string(typ):
        ok = isinstance(value, str)
    elif pa.types.is_integer(typ):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif pa.types.is_floating(typ):
        ok = isinstance(value, int | float) and not isinstance(value, bool)
    elif pa.types.is_boolean(typ):
        ok = isinstance(value, bool)
    else:  # pragma: no cover - only the types above are used
        ok = False
    if not ok:
        return f"{name} must be {typ}, got {type(value).__name__} {value!r}"
    return None


def check_record(record: Mapping[str, Any], *, where: str, path: Any = None) -> None:
    """Refuse a record with no string ``utterance_id`` or a wrongly typed declared field.

    ``where`` names the entry (``entry 3``) and ``path`` the record file for the message.
    """
    uid = record.get("utterance_id")
    if not isinstance(uid, str) or not uid:
        raise CorpusError("record has no string 'utterance_id'", path=path, item=where)
    for key in sorted(record):
        if key in _RESERVED:
            raise CorpusError(
                f"record key {key!r} is filled in by the index itself", path=path, item=uid
            )
        if key in _DECLARED:
            why = _check_value(key, record[key], _DECLARED[key])
            if why:
                raise CorpusError(why, path=path, item=uid)


def load_records(paths: Iterable[str | os.PathLike[str]]) -> list[dict[str, Any]]:
    """Read per-take JSON record files (each a list of per-utterance objects).

    Each file is read by :func:`corpus_tools.textio.read_records` and every entry
    checked with :func:`check_record`, so a bad entry is reported with
    its file and position. The entries are returned in file order (merging and sorting
    is :func:`build_utterance_index`'s job).
    """
    records: list[dict[str, Any]] = []
    for path in paths:
        for i, entry in enumerate(read_records(path)):
            check_record(entry, where=f"entry {i}", path=path)
            records.append(entry)
    return records


def load_texts(path: str | os.PathLike[str]) -> dict[str, str]:
    """Read a prompt-text TSV ``item_id<TAB>text`` (an ``item_id  text`` header is skipped).

    Texts are licensed separately from the corpus, so this file is optional and supplied
    by the user. Blank lines are skipped; a line without a tab, an empty id or an id given
    twice is refused with its line number.
    """
    texts: dict[str, str] = {}
    # UTF-8 with or without BOM, LF or CRLF; lines numbered as in an editor
    for lineno, line in read_lines(path):
        if not line.strip():
            continue
        if "\t" not in line:
            raise CorpusError(
                "expected 'item_id<TAB>text'", path=path, item=f"line {lineno}"
            )
        item, text = line.split("\t", 1)
        item = item.strip()
        if lineno == 1 and item == "item_id":
            continue
        if not item:
            raise CorpusError("empty item_id", path=path, item=f"line {lineno}")
        if item in texts:
            raise CorpusError(
                f"item {item!r} given twice", path=path, item=f"line {lineno}"
            )
        texts[item] = text.strip()
    return texts


def merge_records(records: Iterable[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Merge partial records by ``utterance_id``; refuse conflicting values.

    Two records may both carry a key (``speaker`` in the segmentation and normalization
    records) only with equal values. Missing ``speaker``/``pattern``/``item_id`` are taken
    from the id (``F01-full-a01``: pattern and item ids contain no ``-``), and an id that
    disagrees with them is refused.
    """
    merged: dict[str, dict[str, Any]] = {}
    for i, record in enumerate(records):
        check_record(record, where=f"record {i}")
        uid = record["utterance_id"]
        row = merged.setdefault(uid, {})
        for key in sorted(record):
            value = _scalar(record[key])
            if key in row and row[key] != value and not _both_nan(row[key], value):
                raise CorpusError(
                    f"records disagree on {key}: {row[key]!r} and {value!r}", item=uid
                )
            row[key] = value
    for uid, row in merged.items():
        parts = uid.rsplit("-", 2)
        if len(parts) != 3 or not all(parts):
            raise CorpusError("utterance_id is not <speaker>-<pattern>-<item_id>", item=uid)
        for key, part in zip(("speaker", "pattern", "item_id"), parts, strict=True):
            row.setdefault(key, part)
        expected = f"{row['speaker']}-{row['pattern']}-{row['item_id']}"
        if expected != uid:
            raise CorpusError(
                f"utterance_id disagrees with speaker/pattern/item_id ({expected})",
                item=uid,
            )
    return merged


def _scalar(value: Any) -> Any:
    """A nested value (``invalid_reasons``: counts per reason) becomes compact JSON text.

    The index stays one flat table that pandas and DuckDB read directly; DuckDB's
    ``json_extract`` or ``json.loads`` recovers the structure.
    """
    if isinstance(value, dict | list):
        return json.dumps(value, sort_keys=True, separators=(",", ":"))
    return value


def _both_nan(a: Any, b: Any) -> bool:
    return isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)


def _extra_type(name: str, values: Sequence[Any]) -> pa.DataType:
    """Arrow type of an undeclared column (rules in the module docstring)."""
    present = [v for v in values if v is not None]
    if _UNIT_TOKENS & set(name.split("_")) or (
        present
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in present)
        and any(isinstance(v, float) for v in present)
    ):
        typ: pa.DataType = pa.float64()
    elif present and all(isinstance(v, bool) for v in present):
        typ = pa.bool_()
    elif present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        typ = pa.int64()
    elif all(isinstance(v, str) for v in present):
        typ = _STRING
    else:
        kinds = sorted({type(v).__name__ for v in present})
        raise CorpusError(f"column {name!r} mixes value types {kinds}")
    for v in present:
        why = _check_value(name, v, typ)
        if why:
            raise CorpusError(why)
    return typ


def index_schema(extra: Mapping[str, pa.DataType] | None = None) -> pa.Schema:
    """The index schema: declared columns, extra columns (sorted), path columns."""
    fields = [pa.field(n, t, metadata={"description": d}) for n, t, d in DECLARED_COLUMNS]
    for name in sorted(extra or {}):
        fields.append(pa.field(name, (extra or {})[name]))
    for col, sub, ext in PATH_COLUMNS:
        desc = f"path of the {sub} .{ext} file relative to data/, null if absent"
        fields.append(pa.field(col, _STRING, metadata={"description": desc}))
    return pa.schema(fields)


def build_utterance_index(
    records: Iterable[Mapping[str, Any]],
    *,
    data_dir: str | os.PathLike[str] | None = None,
    files: Collection[str] | None = None,
    texts: Mapping[str, str] | None = None,
) -> pa.Table:
    """Merge per-utterance records into the index table, sorted by ``utterance_id``.

    Parameters
    ----------
    records
        Partial per-utterance dicts (see :func:`load_records`); merged by id.
    data_dir
        The payload directory (``data/`` of the release, or the staging tree laid out the
        same way). A path column is filled only when its file exists there; with ``None``
        all path columns are null.
    files
        Instead of ``data_dir``: the payload paths relative to ``data/`` that exist
        (``F01/full/video/a01.dv``; the release's staging, which may be take
        directories).
    texts
        item_id -> prompt text; items without a text get null.

    Returns
    -------
    pyarrow.Table
        One row per utterance, schema :func:`index_schema`.
    """
    merged = merge_records(records)
    uids = sorted(merged)
    rows = [merged[u] for u in uids]
    extra_names = sorted({k for r in rows for k in r} - set(_DECLARED))
    extra = {n: _extra_type(n, [r.get(n) for r in rows]) for n in extra_names}
    schema = index_schema(extra)
    base = None if data_dir is None else Path(data_dir)
    columns: dict[str, list[Any]] = {f.name: [] for f in schema}
    for row in rows:
        for name, _, _ in DECLARED_COLUMNS:
            if name == "text":
                columns[name].append(None if texts is None else texts.get(row["item_id"]))
            else:
                columns[name].append(row.get(name))
        for name in extra_names:
            columns[name].append(row.get(name))
        for col, sub, ext in PATH_COLUMNS:
            rel = f"{row['speaker']}/{row['pattern']}/{sub}/{row['item_id']}.{ext}"
            if files is not None:
                exists = rel in files
            else:
                exists = base is not None and (base / rel).is_file()
            columns[col].append(rel if exists else None)
    for name in REQUIRED:
        if any(v is None for v in columns[name]):
            raise CorpusError(f"every record needs {name}")
    arrays = []
    for f in schema:
        try:
            arrays.append(pa.array(columns[f.name], type=f.type))
        except (pa.ArrowInvalid, OverflowError) as exc:
            raise CorpusError(f"column {f.name} does not fit {f.type}: {exc}") from exc
    return pa.Table.from_arrays(arrays, schema=schema)


def write_index_parquet(table: pa.Table, path: str | os.PathLike[str]) -> None:
    """Write the index to ``path`` deterministically (zstd, plain strings, fixed groups).

    Not atomic by itself: use it inside a directory that is renamed into place as a whole
    (the release), else :func:`write_utterance_index`.
    """
    pq.write_table(
        table,
        path,
        compression="zstd",
        use_dictionary=False,
        row_group_size=ROW_GROUP_ROWS,
        write_statistics=True,
    )


def write_utterance_index(table: pa.Table, path: str | os.PathLike[str]) -> None:
    """Write the index atomically (temp name + rename)."""
    with atomic_path(path) as tmp:
        write_index_parquet(table, tmp)
