"""Per-take QC summary: what the QC of a pattern needs of each utterance, computed once.

Why a summary: the QC tables of a pattern need the gap statistics of every clip and the
head motion of every utterance, which means reading every clip C3D, head-pose and markers
Parquet of the pattern (thousands of files, tens of seconds at full size). Computed per
take (one ``qc-take`` job per take, beside the take's other jobs), a changed cut re-reads
only that take; the pattern's ``qc`` job then merges the small summaries and reads the
products of one utterance only (the one its head-pose and trajectory figures show).

The summary file (JSON, sorted keys, ``format`` = :data:`FORMAT`)::

    {"format": "corpus-tools qc-take 1", "speaker": ..., "pattern": ..., "take": ...,
     "utterances": [{"utterance_id": ..., "item_id": ..., "head_moved_mm": ...}, ...],
     "gaps": [{GapCounts fields}, ...]}

``gaps`` holds one :class:`~corpus_tools.qc.measures.GapCounts` per marker region, summed
over the take's utterances (counts are additive; see :meth:`GapCounts.__add__`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

from corpus_tools.atomic import write_bytes_atomic
from corpus_tools.errors import CorpusError
from corpus_tools.qc import measures as qc
from corpus_tools.session.layout import Layout
from corpus_tools.textio import read_json

FORMAT = "corpus-tools qc-take 1"


@dataclass(frozen=True)
class UtteranceMotion:
    """How far one utterance's head moved (picks the utterance the figures show)."""

    utterance_id: str
    item_id: str
    head_moved_mm: float


@dataclass(frozen=True)
class TakeSummary:
    """The QC facts of one take (or of any group of utterances).

    Attributes
    ----------
    speaker, pattern, take
        Identity (``take`` is empty for a summary over several takes).
    utterances
        Head motion per utterance, in record order.
    gaps
        Gap counts per marker region, summed over the utterances, in layout order.
    """

    speaker: str
    pattern: str
    take: str
    utterances: tuple[UtteranceMotion, ...]
    gaps: tuple[qc.GapCounts, ...]

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "speaker": self.speaker,
            "pattern": self.pattern,
            "take": self.take,
            "utterances": [asdict(u) for u in self.utterances],
            "gaps": [
                {**asdict(g), "gap_lengths": [list(p) for p in g.gap_lengths]}
                for g in self.gaps
            ],
        }


def summarize(
    speaker: str,
    pattern: str,
    take: str,
    rows: Sequence[qc.UtteranceRow],
    data_dir: str | os.PathLike[str],
    layout: Layout,
    *,
    progress: Callable[[str], None] | None = None,
    counter: tuple[int, int] | None = None,
) -> TakeSummary:
    """Read each utterance's products (one at a time) and summarise them.

    ``layout`` is the pattern's layout (``Layout.for_pattern``); ``rows`` come from the
    take's records (:func:`corpus_tools.qc.measures.load_utterance_rows`). CorpusError
    (naming the file) if a product is missing or does not match its record.

    ``progress`` gets one line per utterance, ``[i/n] <utterance>: ...``; ``counter`` =
    (utterances before these, total) numbers them within a larger run.
    """
    done, total = counter if counter is not None else (0, len(rows))
    has_markers = pattern != "forehead"
    gaps: dict[str, qc.GapCounts] = {}
    motions = []
    for i, row in enumerate(rows, start=done + 1):
        data = qc.read_utterance(data_dir, row, layout, has_markers=has_markers)
        gaps = qc.merge_gap_counts(gaps, data.gap_counts())
        moved = qc.head_motion_mm(data.pose)
        motions.append(UtteranceMotion(row.utterance_id, row.item_id, moved))
        if progress is not None:
            progress(
                f"[{i}/{total}] {row.utterance_id}: {row.n_mocap_frames} frames, "
                f"head moved {moved:.1f} mm"
            )
    return TakeSummary(speaker, pattern, take, tuple(motions), tuple(gaps.values()))


def merge(summaries: Iterable[TakeSummary]) -> TakeSummary:
    """One summary over several (gaps added region by region, utterances concatenated).

    CorpusError if they are of different speakers or patterns, or an utterance repeats.
    """
    summaries = list(summaries)
    if not summaries:
        raise CorpusError("no QC take summary to merge")
    first = summaries[0]
    gaps: dict[str, qc.GapCounts] = {}
    motions: list[UtteranceMotion] = []
    for s in summaries:
        if (s.speaker, s.pattern) != (first.speaker, first.pattern):
            raise CorpusError(
                f"QC summaries of {first.speaker} {first.pattern} and "
                f"{s.speaker} {s.pattern} cannot be merged"
            )
        try:
            gaps = qc.merge_gap_counts(gaps, {g.region: g for g in s.gaps})
        except ValueError as exc:
            raise CorpusError(f"QC summary of take {s.take}: {exc}") from None
        motions += s.utterances
    ids = [m.utterance_id for m in motions]
    if len(set(ids)) != len(ids):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise CorpusError(f"utterance {dup} is in more than one QC take summary")
    take = first.take if len(summaries) == 1 else ""
    return TakeSummary(
        first.speaker, first.pattern, take, tuple(motions), tuple(gaps.values())
    )


def write_summary(summary: TakeSummary, path: str | os.PathLike[str]) -> None:
    """Write the JSON (sorted keys, trailing newline) atomically."""
    text = json.dumps(summary.to_dict(), indent=1, sort_keys=True) + "\n"
    write_bytes_atomic(path, text.encode("utf-8"))


def read_summary(path: str | os.PathLike[str]) -> TakeSummary:
    """Read a summary written by :func:`write_summary` (CorpusError naming the file)."""
    doc = read_json(path, "QC take summary")
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise CorpusError(f"not a QC take summary (format is not {FORMAT!r})", path=path)
    try:
        motions = tuple(
            UtteranceMotion(
                str(u["utterance_id"]), str(u["item_id"]), float(u["head_moved_mm"])
            )
            for u in doc["utterances"]
        )
        gaps = tuple(
            qc.GapCounts(
                **{
                    **g,
                    "gap_lengths": tuple((int(a), int(b)) for a, b in g["gap_lengths"]),
                }
            )
            for g in doc["gaps"]
        )
        return TakeSummary(
            str(doc["speaker"]), str(doc["pattern"]), str(doc["take"]), motions, gaps
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise CorpusError(f"malformed QC take summary ({exc!r})", path=path) from None
