"""Read the project's tab-separated tables with line-numbered error messages.

Config tables (inventory, layouts, cut lists) are edited by hand, so a problem must be
reported as ``file: line N: what is wrong``. Line numbers count the header as line 1.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

from corpus_tools.errors import CorpusError


def read_tsv(path: str | Path, required: Sequence[str]) -> list[dict[str, str]]:
    """Return the rows of a TSV as dicts, each with its ``_line`` number.

    Refuses a missing file, missing columns, and rows with the wrong number of fields.
    Blank lines and lines starting with ``#`` are skipped.
    """
    path = Path(path)
    if not path.is_file():
        raise CorpusError("file not found", path=path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise CorpusError(f"not a UTF-8 text table ({exc.reason})", path=path) from None
    lines = [(n, ln) for n, ln in enumerate(text.splitlines(), 1)]
    lines = [(n, ln) for n, ln in lines if ln.strip() and not ln.startswith("#")]
    if not lines:
        raise CorpusError("empty table: expected a header line", path=path)
    header_no, header_line = lines[0]
    header = next(csv.reader([header_line], delimiter="\t"))
    missing = [c for c in required if c not in header]
    if missing:
        raise CorpusError(
            f"missing column(s) {', '.join(missing)}; header has {', '.join(header)}",
            path=path,
            item=f"line {header_no}",
        )
    rows = []
    for number, line in lines[1:]:
        fields = next(csv.reader([line], delimiter="\t"))
        if len(fields) != len(header):
            raise CorpusError(
                f"{len(fields)} fields, expected {len(header)} ({', '.join(header)})",
                path=path,
                item=f"line {number}",
            )
        row = {k: v.strip() for k, v in zip(header, fields, strict=True)}
        row["_line"] = str(number)
        rows.append(row)
    return rows
