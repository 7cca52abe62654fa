"""``cuts.proposed.tsv``: one take's proposed cuts, the one writer and reader.

Columns: ``item_id, take, tc_in, tc_out`` exactly as in ``cuts.tsv`` (drop-frame
``HH:MM:SS;FF``, ``tc_out`` exclusive), then ``onset_s, offset_s`` (the detected speech
on the take's video clock, s since its first DV frame, before the pre-/post-roll),
``confidence`` (0..1) and ``flags`` (comma-separated, from :data:`FLAGS`). One row per
item of the take's script, in reading order; an item the speaker skipped is a row with
empty timecodes and times and the flag ``skipped``.

Flags: ``retake`` (the item was read more than once, or started and broken off: the
row is the last complete reading), ``skipped`` (no reading found: nothing is
invented), ``low_confidence`` (confidence below the threshold, or a cut clamped into its
speech), ``neighbour_close`` (the cut was shortened to keep clear of a neighbouring
utterance).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from os import PathLike

from corpus_tools.atomic import write_text_atomic
from corpus_tools.errors import CorpusError
from corpus_tools.textio import read_tsv
from corpus_tools.timecode import parse_timecode

PROPOSED_COLUMNS = (
    "item_id",
    "take",
    "tc_in",
    "tc_out",
    "onset_s",
    "offset_s",
    "confidence",
    "flags",
)
FLAGS = ("retake", "skipped", "low_confidence", "neighbour_close")


@dataclass(frozen=True)
class ProposedCut:
    """One row of ``cuts.proposed.tsv`` (timecodes and times None for a skipped item)."""

    item_id: str
    take: str
    tc_in: str | None
    tc_out: str | None
    onset_s: float | None
    offset_s: float | None
    confidence: float
    flags: tuple[str, ...]
    line: int = 0

    @property
    def skipped(self) -> bool:
        return "skipped" in self.flags


def proposed_tsv(rows: Sequence[ProposedCut]) -> str:
    """The table's text."""
    lines = ["\t".join(PROPOSED_COLUMNS)]
    for r in rows:
        times = ["" if v is None else f"{v:.4f}" for v in (r.onset_s, r.offset_s)]
        lines.append(
            "\t".join(
                [
                    r.item_id,
                    r.take,
                    r.tc_in or "",
                    r.tc_out or "",
                    *times,
                    f"{r.confidence:.3f}",
                    ",".join(r.flags),
                ]
            )
        )
    return "\n".join(lines) + "\n"


def write_proposed(path: str | PathLike[str], rows: Sequence[ProposedCut]) -> None:
    """Write the table atomically."""
    write_text_atomic(path, proposed_tsv(rows))


def read_proposed(path: str | PathLike[str]) -> list[ProposedCut]:
    """Read a table written by :func:`write_proposed` (rows in file order)."""
    out = []
    for row in read_tsv(path, PROPOSED_COLUMNS):
        where = f"line {row['_line']}, item {row['item_id']}"
        flags = tuple(f for f in row["flags"].split(",") if f)
        unknown = [f for f in flags if f not in FLAGS]
        if unknown:
            raise CorpusError(
                f"unknown flag(s) {', '.join(unknown)} (flags: {', '.join(FLAGS)})",
                path=path,
                item=where,
            )
        try:
            conf = float(row["confidence"])
            onset = float(row["onset_s"]) if row["onset_s"] else None
            offset = float(row["offset_s"]) if row["offset_s"] else None
        except ValueError:
            raise CorpusError(
                "onset_s, offset_s and confidence must be numbers", path=path, item=where
            ) from None
        tc_in, tc_out = row["tc_in"] or None, row["tc_out"] or None
        if (tc_in is None) != (tc_out is None) or (
            tc_in is None and "skipped" not in flags
        ):
            raise CorpusError(
                "a row has both timecodes, or neither and the flag skipped",
                path=path,
                item=where,
            )
        for tc in (tc_in, tc_out):
            if tc is not None:
                try:
                    parse_timecode(tc)
                except CorpusError as exc:
                    raise CorpusError(exc.message, path=path, item=where) from None
        out.append(
            ProposedCut(
                row["item_id"],
                row["take"],
                tc_in,
                tc_out,
                onset,
                offset,
                conf,
                flags,
                int(row["_line"]),
            )
        )
    return out
