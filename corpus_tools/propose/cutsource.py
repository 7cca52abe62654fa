"""Which cut table a take is cut from, and a pattern's cut list merged from them.

A take's cuts come from the first of these that lists the take:

1. the **reviewed list** ``config/cuts/<speaker>/<pattern>.tsv`` (``cuts.tsv`` format,
   written by ``corpus-tools review-cuts`` and edited by a person; the raw directory
   stays read-only);
2. the raw session's ``<raw>/<pattern>/cuts.tsv`` (a hand-typed cut list);
3. the **proposals**: the take's row in ``script.tsv`` makes the workflow propose its
   cuts (``corpus-tools propose-cuts``), written as a per-take ``cuts.tsv``.

:func:`merge_cut_tables` writes a pattern's cut list from the per-take choices (what
the pattern's plan and coverage read).
"""

from __future__ import annotations

from collections.abc import Sequence
from os import PathLike
from pathlib import Path

from corpus_tools.errors import CorpusError
from corpus_tools.session.cutlist import CUTS_COLUMNS, read_cuts

REVIEWED_DIR = Path("config/cuts")
"""Where reviewed lists live: ``<REVIEWED_DIR>/<speaker>/<pattern>.tsv``."""
SOURCES = ("reviewed", "raw", "proposed")


def reviewed_path(speaker: str, pattern: str, root: str | PathLike[str] = ".") -> Path:
    """The reviewed list of a speaker's pattern (it may not exist)."""
    return Path(root) / REVIEWED_DIR / speaker / f"{pattern}.tsv"


def merge_cut_tables(sources: Sequence[tuple[str, str | PathLike[str]]]) -> str:
    """A ``cuts.tsv`` of each take's rows from its own table, in the order given.

    Parameters
    ----------
    sources
        ``(take, table)`` pairs; each table is read and checked by
        :func:`corpus_tools.session.cutlist.read_cuts`, and only the take's rows kept.

    Raises
    ------
    CorpusError
        A table's own refusals, or an item cut in two takes (naming both tables).
    """
    lines = ["\t".join(CUTS_COLUMNS)]
    first: dict[str, tuple[str, str]] = {}
    cache: dict[str, list] = {}
    for take, table in sources:
        key = str(table)
        if key not in cache:
            cache[key] = read_cuts(Path(table))
        for cut in cache[key]:
            if cut.take != take:
                continue
            if cut.item_id in first:
                other_take, other_table = first[cut.item_id]
                raise CorpusError(
                    f"item {cut.item_id} is cut in take {take} and in take {other_take} "
                    f"({other_table})",
                    path=table,
                    item=f"line {cut.line}, item {cut.item_id}",
                )
            first[cut.item_id] = (take, key)
            lines.append("\t".join((cut.item_id, cut.take, cut.tc_in, cut.tc_out)))
    return "\n".join(lines) + "\n"
