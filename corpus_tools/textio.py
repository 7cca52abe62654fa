"""Read the project's tab-separated tables with line-numbered error messages.

Config tables (inventory, layouts, cut lists) are edited by hand or saved by a
spreadsheet, so :func:`read_tsv` accepts what those tools write (UTF-8 with or without a
byte-order mark, LF or CRLF line ends, spaces around a cell) and reports anything else as
``file: line N, column C: what is wrong``. Lines are counted as an editor counts them: the
first line of the file is line 1 and blank or comment lines count too. The workflow's
parse-time reading (``workflow/rules/common.smk``) uses the same function, so a table is
read the same way with and without Snakemake. JSON documents are read by
:func:`read_json` (one message per kind of failure).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from os import PathLike
from pathlib import Path
from typing import Any

from corpus_tools.errors import CorpusError


def _decode(path: Path, data: bytes) -> str:
    """UTF-8 text of ``data`` without a leading byte-order mark; refuse other encodings."""
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line_start = data.rfind(b"\n", 0, exc.start) + 1
        line = data.count(b"\n", 0, exc.start) + 1
        column = len(data[line_start : exc.start].decode("utf-8", "replace")) + 1
        raise CorpusError(
            f"byte 0x{data[exc.start]:02x} is not UTF-8 text (save the table as UTF-8)",
            path=path,
            item=f"line {line}, column {column}",
        ) from None


def read_lines(path: str | PathLike[str]) -> list[tuple[int, str]]:
    """The lines of a text table as ``(line number, text)``, numbered as in an editor.

    ``\\r\\n`` and ``\\n`` end a line; a carriage return anywhere else, or a NUL byte, is
    refused with its line and column (a binary file or a table from a classic Mac).
    """
    path = Path(path)
    if path.is_dir():
        raise CorpusError("is a directory, expected a table", path=path)
    if not path.is_file():
        raise CorpusError("file not found", path=path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise CorpusError(f"cannot read the table: {exc.strerror}", path=path) from None
    text = _decode(path, data)
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    out = []
    for number, line in enumerate(lines, 1):
        if line.endswith("\r"):
            line = line[:-1]
        for char, what in (("\r", "a carriage return"), ("\x00", "a NUL byte")):
            if char in line:
                raise CorpusError(
                    f"{what} inside the line (not a text table?)",
                    path=path,
                    item=f"line {number}, column {line.index(char) + 1}",
                )
        out.append((number, line))
    return out


def _fields(line: str) -> list[str]:
    return next(csv.reader([line], delimiter="\t"))


def read_tsv(
    path: str | PathLike[str],
    required: Sequence[str],
    *,
    exact: str | None = None,
    optional: Sequence[str] = (),
) -> list[dict[str, str]]:
    """Return the rows of a TSV as dicts, each with its ``_line`` number.

    Cells and header names are stripped of surrounding spaces. Refuses a missing file,
    missing columns, and rows with the wrong number of fields (naming the line and the
    first column too many or too few). Blank lines and lines starting with ``#`` are
    skipped, but counted. ``exact`` names the table (``"script"``) when its columns are
    exactly ``required`` (and those of ``optional`` it has): a header with any other
    column is then refused too, naming the header's line and the columns it should have.
    """
    path = Path(path)
    lines = [(n, ln) for n, ln in read_lines(path) if ln.strip() and not ln.startswith("#")]
    if not lines:
        raise CorpusError("empty table: expected a header line", path=path)
    header_no, header_line = lines[0]
    header = [h.strip() for h in _fields(header_line)]
    missing = [c for c in required if c not in header]
    if missing:
        raise CorpusError(
            f"missing column(s) {', '.join(missing)}; header has {', '.join(header)}",
            path=path,
            item=f"line {header_no}",
        )
    extra = [c for c in header if c not in required and c not in optional]
    if exact is not None and extra:
        also = f" and optionally {', '.join(optional)}" if optional else ""
        raise CorpusError(
            f"unexpected column(s) {', '.join(extra)}; the {exact} has exactly "
            f"{', '.join(required)}{also}",
            path=path,
            item=f"line {header_no}",
        )
    rows = []
    for number, line in lines[1:]:
        fields = _fields(line)
        if len(fields) != len(header):
            column = min(len(fields), len(header)) + 1
            raise CorpusError(
                f"{len(fields)} fields, expected {len(header)} ({', '.join(header)})",
                path=path,
                item=f"line {number}, column {column}",
            )
        row = {k: v.strip() for k, v in zip(header, fields, strict=True)}
        row["_line"] = str(number)
        rows.append(row)
    return rows


def column_of(row: dict[str, str], name: str) -> int:
    """1-based column of ``name`` in a row from :func:`read_tsv` (for error messages)."""
    return [k for k in row if k != "_line"].index(name) + 1


def read_marker_rows(
    path: str | PathLike[str],
    required: Sequence[str],
    name_column: str,
    what: str = "position",
) -> list[tuple[dict[str, str], str, tuple[float, float, float]]]:
    """The rows of a table of named marker positions: each row, its name, its point.

    The marker layout and the face placement share this shape: a marker name per row
    (column ``name_column``) and a point in mm (``x_mm``, ``y_mm``, ``z_mm``). Refuses,
    naming the file and line, an empty name, a name on two lines and a point that is not
    three finite numbers (``what`` names it in the message).
    """
    path = Path(path)
    out = []
    seen: dict[str, str] = {}
    for row in read_tsv(path, required):
        where = f"line {row['_line']}"
        name = row[name_column]
        if not name:
            raise CorpusError("empty marker name", path=path, item=where)
        if name in seen:
            raise CorpusError(
                f"marker {name!r} listed twice (first on line {seen[name]})",
                path=path,
                item=where,
            )
        seen[name] = row["_line"]
        try:
            x, y, z = (float(row[c]) for c in ("x_mm", "y_mm", "z_mm"))
        except ValueError:
            raise CorpusError(
                f"marker {name!r}: {what} is not numeric", path=path, item=where
            ) from None
        if not all(math.isfinite(c) for c in (x, y, z)):
            raise CorpusError(
                f"marker {name!r}: {what} is not finite", path=path, item=where
            )
        out.append((row, name, (x, y, z)))
    return out


# ------------------------------------------------------------------------------ JSON


def read_json(path: str | PathLike[str], what: str) -> Any:
    """The JSON document in ``path``, or a one-line :class:`CorpusError` naming the file.

    ``what`` names the document in the message (``"sync"``, ``"reference"``, ...):
    ``<path>: sync file not found``, ``<path>: cannot read the sync file: <reason>`` or
    ``<path>: the sync file is not valid JSON (<where>)``. Checking the document's
    shape (object or list, its ``format`` key) is the caller's job.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CorpusError(f"{what} file not found", path=path) from None
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise CorpusError(f"cannot read the {what} file: {reason}", path=path) from None
    except UnicodeDecodeError as exc:
        raise CorpusError(
            f"the {what} file is not valid JSON (not UTF-8: {exc.reason})", path=path
        ) from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise CorpusError(f"the {what} file is not valid JSON ({exc})", path=path) from None


def read_records(path: str | PathLike[str]) -> list[dict[str, Any]]:
    """One per-take record file: a JSON list of per-utterance objects, in file order.

    The ``segment``, ``normalize`` and ``facemap`` commands each write one per take;
    QC (:func:`corpus_tools.qc.measures.load_utterance_rows`) and the release index
    (:func:`corpus_tools.release.index.load_records`) merge them by ``utterance_id``.
    Refuses (naming the file and ``entry i``) a document that is not a list, an entry
    that is not an object or has no non-empty string ``utterance_id``.
    """
    data = read_json(path, "record")
    if not isinstance(data, list):
        raise CorpusError("a record file must hold a JSON list of objects", path=path)
    for i, entry in enumerate(data):
        if not isinstance(entry, dict):
            raise CorpusError("entry is not a JSON object", path=path, item=f"entry {i}")
        uid = entry.get("utterance_id")
        if not isinstance(uid, str) or not uid:
            raise CorpusError(
                "record has no string 'utterance_id'", path=path, item=f"entry {i}"
            )
    return data


def record_items(path: str | PathLike[str]) -> list[str]:
    """The ``item_id`` of every entry of a record file, in file order (once each).

    A take job that reads the previous stage's directory (``<take>/mocap/``,
    ``<take>/markers/``) takes its utterances, and their order, from the segment record
    instead of listing the directory. Refuses an entry without a string ``item_id`` or
    an item listed twice.
    """
    items: dict[str, int] = {}
    for i, entry in enumerate(read_records(path)):
        item = entry.get("item_id")
        if not isinstance(item, str) or not item:
            raise CorpusError(
                "record has no string 'item_id'", path=path, item=f"entry {i}"
            )
        if item in items:
            raise CorpusError(
                f"item {item!r} listed twice (first in entry {items[item]})",
                path=path,
                item=f"entry {i}",
            )
        items[item] = i
    return list(items)
