"""From proposals to a reviewed cut list, and the table that says what to look at first.

A pattern's proposals (one ``cuts.proposed.tsv`` per take, :mod:`.table`) become:

* a **reviewed list** (:func:`reviewed_list_text`): ``cuts.tsv``'s four columns, one row
  per cut item in take and reading order, every flagged or low-confidence row preceded
  by a ``#`` comment saying why to look at it, and a skipped item as a comment only
  (nothing is invented; add its row if it was read after all). It is the file a person
  edits; the workflow reads it (``config/cuts/<speaker>/<pattern>.tsv``) in place of the
  proposals for the takes it lists. Comment lines are ignored by every table reader;
* a **review table** (:func:`review_rows`, :func:`review_html`): every row, flagged rows
  first, then by rising confidence, for the Snakemake report.
"""

from __future__ import annotations

import html
from collections.abc import Sequence

from corpus_tools.propose.table import ProposedCut

LOOK_BELOW = 0.8
"""Unflagged rows below this confidence get a comment in the reviewed list too."""


def _why(row: ProposedCut) -> str:
    reasons = []
    if "skipped" in row.flags:
        reasons.append("no reading found (skipped?)")
    if "retake" in row.flags:
        reasons.append("read more than once: this is the last complete reading")
    if "neighbour_close" in row.flags:
        reasons.append("shortened to keep clear of a neighbouring utterance")
    if "low_confidence" in row.flags or row.confidence < LOOK_BELOW:
        reasons.append(f"confidence {row.confidence:.2f}")
    return "; ".join(reasons)


def reviewed_list_text(rows: Sequence[ProposedCut], *, source: str) -> str:
    """The reviewed list's text (see the module); ``source`` is named in its header."""
    lines = [
        f"# reviewed cut list made by corpus-tools review-cuts from {source}",
        "# edit tc_in/tc_out (drop-frame, tc_out exclusive), delete or add rows;",
        "# lines starting with # are comments. The workflow uses this file for the",
        "# takes it lists, in place of the proposals.",
        "item_id\ttake\ttc_in\ttc_out",
    ]
    for row in rows:
        why = _why(row)
        if row.tc_in is None or row.tc_out is None:
            lines.append(f"# {row.item_id} ({row.take}): {why or 'not cut'}")
            continue
        if why:
            lines.append(f"# {row.item_id}: {why}")
        lines.append(f"{row.item_id}\t{row.take}\t{row.tc_in}\t{row.tc_out}")
    return "\n".join(lines) + "\n"


def review_rows(rows: Sequence[ProposedCut]) -> list[ProposedCut]:
    """Flagged rows first, then every row by rising confidence (ties in table order)."""
    return sorted(rows, key=lambda r: (not r.flags, r.confidence))


def review_html(rows: Sequence[ProposedCut], *, title: str) -> str:
    """A self-contained HTML table of :func:`review_rows` (flagged rows tinted)."""
    head = ("item", "take", "tc_in", "tc_out", "onset (s)", "offset (s)", "confidence",
            "flags", "look at")  # fmt: skip
    out = [
        "<!DOCTYPE html>",
        '<html><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title>",
        "<style>body{font-family:sans-serif}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:2px 6px;font-size:13px}"
        "tr.flag{background:#fde2c8}tr.low{background:#fff3c4}</style>",
        f"</head><body><h3>{html.escape(title)}</h3>",
        f"<p>{sum(bool(r.flags) for r in rows)} of {len(rows)} rows flagged; flagged "
        "rows first, then by rising confidence.</p>",
        "<table><tr>" + "".join(f"<th>{h}</th>" for h in head) + "</tr>",
    ]
    for r in review_rows(rows):
        cls = "flag" if r.flags else ("low" if r.confidence < LOOK_BELOW else "")
        cells = (
            r.item_id,
            r.take,
            r.tc_in or "",
            r.tc_out or "",
            "" if r.onset_s is None else f"{r.onset_s:.3f}",
            "" if r.offset_s is None else f"{r.offset_s:.3f}",
            f"{r.confidence:.3f}",
            ", ".join(r.flags),
            _why(r),
        )
        out.append(
            f'<tr class="{cls}">'
            + "".join(f"<td>{html.escape(c)}</td>" for c in cells)
            + "</tr>"
        )
    out.append("</table></body></html>")
    return "\n".join(out) + "\n"
