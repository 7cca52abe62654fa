"""The prompt inventory: item ids, categories and subsets (texts live in a separate file).

The ATR prompt texts are licensed separately, so the project ships ids and categories
only; a user adds texts from their own copy as a TSV ``item_id<TAB>text``.
"""

from __future__ import annotations

from dataclasses import dataclass
from os import PathLike
from pathlib import Path

from corpus_tools.checks import check_option
from corpus_tools.errors import CorpusError
from corpus_tools.textio import read_tsv

CATEGORIES = ("sentence", "word", "syllable", "digit_alpha")


@dataclass(frozen=True)
class Item:
    """One prompt of the inventory."""

    item_id: str
    category: str
    subset: str


def read_inventory(path: str | PathLike[str]) -> dict[str, Item]:
    """Read the inventory, refusing duplicate ids and unknown categories."""
    path = Path(path)
    items: dict[str, Item] = {}
    for row in read_tsv(path, ("item_id", "category", "subset")):
        where = f"line {row['_line']}"
        item_id = row["item_id"]
        if item_id in items:
            raise CorpusError(f"item {item_id!r} listed twice", path=path, item=where)
        category = f"item {item_id!r}: category"
        check_option(category, row["category"], CATEGORIES, path=path, item=where)
        items[item_id] = Item(item_id, row["category"], row["subset"])
    return items


def read_texts(path: str | Path, inventory: dict[str, Item]) -> dict[str, str]:
    """Read a user's prompt texts (``item_id``, ``text``); ids must be in the inventory."""
    path = Path(path)
    texts: dict[str, str] = {}
    for row in read_tsv(path, ("item_id", "text")):
        if row["item_id"] not in inventory:
            raise CorpusError(
                f"unknown item id {row['item_id']!r} (not in the inventory)",
                path=path,
                item=f"line {row['_line']}",
            )
        texts[row["item_id"]] = row["text"]
    return texts
