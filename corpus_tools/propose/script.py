"""The teleprompter script of a pattern: ``<raw>/<pattern>/script.tsv``.

A studio writes one row per prompt shown to the speaker, in reading order: ``take``
(a take of ``takes.tsv``), ``item_id`` (an inventory id) and, optionally, ``text``: what
the teleprompter showed (kana, one character per mora, is what the proposer's duration
prior counts best; see :func:`corpus_tools.propose.match.morae`). An item may appear twice
when the speaker was asked to read it again (the second row right after the first); the
proposer then cuts the last complete reading and flags the other. Rows of one take need
not be contiguous in the file, but their order within the take is the reading order.

Every refusal names the file and the line (``script.tsv: line 7, item w003: ...``).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from os import PathLike
from pathlib import Path

from corpus_tools.errors import CorpusError
from corpus_tools.session.inventory import Item
from corpus_tools.textio import read_tsv

SCRIPT_COLUMNS = ("take", "item_id")
OPTIONAL_COLUMNS = ("text",)

_ITEM_ID = re.compile(r"^[a-z]+[0-9]+$")


@dataclass(frozen=True)
class ScriptRow:
    """One prompt of a take's script.

    Attributes
    ----------
    take, item_id
        The take and the inventory item.
    category
        The item's inventory category (its expected duration).
    index
        0-based position in the take's reading order.
    line
        Line number in ``script.tsv`` (header = line 1).
    text
        The prompt text shown, or None (no ``text`` column, or an empty cell).
    """

    take: str
    item_id: str
    category: str
    index: int
    line: int
    text: str | None = None


def read_script(
    path: str | PathLike[str],
    takes: Mapping[str, object],
    inventory: Mapping[str, Item],
) -> dict[str, list[ScriptRow]]:
    """Read ``script.tsv``: take -> its rows in reading order (takes in file order).

    Parameters
    ----------
    path
        The pattern's ``script.tsv``.
    takes
        The takes of ``takes.tsv`` (only their names are used).
    inventory
        :func:`corpus_tools.session.inventory.read_inventory`.

    Raises
    ------
    CorpusError
        Missing or extra columns, a take that ``takes.tsv`` lacks, an item id that is
        malformed or not in the inventory, no rows: one line naming file and line.
    """
    path = Path(path)
    rows = read_tsv(path, SCRIPT_COLUMNS, exact="script", optional=OPTIONAL_COLUMNS)
    script: dict[str, list[ScriptRow]] = {}
    for row in rows:
        line = int(row["_line"])
        take, item_id = row["take"], row["item_id"]
        where = f"line {line}, item {item_id}" if item_id else f"line {line}"
        if take not in takes:
            raise CorpusError(
                f"take {take!r} is not in takes.tsv (takes: {', '.join(takes)})",
                path=path,
                item=where,
            )
        if not _ITEM_ID.match(item_id):
            raise CorpusError(
                f"item id {item_id!r} is not an inventory id (letters then digits: a01)",
                path=path,
                item=where,
            )
        if item_id not in inventory:
            raise CorpusError(
                f"unknown item id {item_id!r} (not in the inventory)",
                path=path,
                item=where,
            )
        entries = script.setdefault(take, [])
        text = (row.get("text") or "").strip() or None
        entries.append(
            ScriptRow(take, item_id, inventory[item_id].category, len(entries), line, text)
        )
    if not script:
        raise CorpusError("the script lists no prompts", path=path)
    return script
