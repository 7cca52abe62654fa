"""The session's hand-edited tables: ``takes.tsv`` (files of a take) and ``cuts.tsv``.

Both tables are typed by people during or after a session, so every check here names the
file, the line and the item at fault. The checks mirror the workflow's row schemas
(``workflow/schemas/takes.schema.yaml``, ``cuts.schema.yaml``), which Snakemake applies at
parse time, so that ``corpus-tools plan`` refuses the same rows without Snakemake, and
add what a row-by-row schema cannot see: an item cut twice, two cuts that
overlap in one take, a cut naming a take that ``takes.tsv`` lacks, an unknown item id.

``takes.tsv`` columns: ``take, dv, c3d, dat``; paths are relative to the pattern's raw
directory (``<raw>/<pattern>``) and must stay inside it.

``cuts.tsv`` columns: ``item_id, take, tc_in, tc_out``; timecodes are SMPTE 29.97
drop-frame labels ``HH:MM:SS;FF`` and ``tc_out`` is exclusive: the cut holds the video
frames ``[tc_in, tc_out)`` of the timeline (:mod:`corpus_tools.timecode`).

Whether a cut lies inside its DV take, its C3D trial and its DAT tape needs the probes; that
is checked by :mod:`corpus_tools.segment.plan`.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from corpus_tools.errors import CorpusError
from corpus_tools.session.inventory import Item
from corpus_tools.textio import read_tsv
from corpus_tools.timecode import format_timecode, parse_timecode

TAKES_COLUMNS = ("take", "dv", "c3d", "dat")
CUTS_COLUMNS = ("item_id", "take", "tc_in", "tc_out")

_TAKE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
_ITEM_ID = re.compile(r"^[a-z]+[0-9]+$")
_EXTENSIONS = {"dv": (".dv",), "c3d": (".c3d",), "dat": (".wav",)}


@dataclass(frozen=True)
class Take:
    """One row of ``takes.tsv``: the files that hold one take.

    Attributes
    ----------
    take
        Take name (``[A-Za-z0-9][A-Za-z0-9_.-]*``).
    dv, c3d, dat
        Paths relative to the pattern's raw directory, as written in the table (POSIX).
    line
        Line number in ``takes.tsv`` (header = line 1).
    """

    take: str
    dv: str
    c3d: str
    dat: str
    line: int


@dataclass(frozen=True)
class Cut:
    """One row of ``cuts.tsv``: an item's span on the timecode timeline.

    Attributes
    ----------
    item_id
        Inventory item id.
    take
        Take name (a key of ``takes.tsv``).
    tc_in, tc_out
        Drop-frame labels as written; ``tc_out`` exclusive.
    tc_in_frame, tc_out_frame
        Their timeline frame numbers (frame ``n`` at ``n * 1001/30000`` s).
    line
        Line number in ``cuts.tsv``.
    """

    item_id: str
    take: str
    tc_in: str
    tc_out: str
    tc_in_frame: int
    tc_out_frame: int
    line: int

    @property
    def n_frames(self) -> int:
        """Video frames in the cut (``tc_out - tc_in``)."""
        return self.tc_out_frame - self.tc_in_frame


def _check_relative(value: str, column: str, take: str, path: Path, where: str) -> str:
    """A path inside the pattern directory, with the extension its column needs."""
    if not value:
        raise CorpusError(f"take {take!r}: empty {column} path", path=path, item=where)
    posix = PurePosixPath(value.replace("\\", "/"))
    if posix.is_absolute() or ".." in posix.parts or re.match(r"^[A-Za-z]:", value):
        raise CorpusError(
            f"take {take!r}: {column} path {value!r} must be relative to the pattern "
            "directory and stay inside it",
            path=path,
            item=where,
        )
    if posix.suffix.lower() not in _EXTENSIONS[column]:
        raise CorpusError(
            f"take {take!r}: {column} path {value!r} must end with "
            f"{' or '.join(_EXTENSIONS[column])}",
            path=path,
            item=where,
        )
    return str(posix)


def read_takes(path: str | Path) -> dict[str, Take]:
    """Read ``takes.tsv``: take name -> :class:`Take`, in table order.

    Raises
    ------
    CorpusError
        Missing/extra columns, a malformed or repeated take name, an empty, absolute,
        escaping or wrongly typed path, one DV or C3D file claimed by two takes.
    """
    path = Path(path)
    rows = read_tsv(path, TAKES_COLUMNS, exact="table")
    takes: dict[str, Take] = {}
    owner: dict[tuple[str, str], str] = {}
    for row in rows:
        where = f"line {row['_line']}"
        name = row["take"]
        if not _TAKE_NAME.match(name):
            raise CorpusError(
                f"take name {name!r} must match [A-Za-z0-9][A-Za-z0-9_.-]*",
                path=path,
                item=where,
            )
        if name in takes:
            raise CorpusError(
                f"take {name!r} listed twice (first on line {takes[name].line})",
                path=path,
                item=where,
            )
        files = {
            c: _check_relative(row[c], c, name, path, where) for c in ("dv", "c3d", "dat")
        }
        for column in ("dv", "c3d"):  # a tape (DAT) may hold several takes; a file not
            key = (column, files[column])
            if key in owner:
                raise CorpusError(
                    f"take {name!r}: {column} file {files[column]!r} already belongs to "
                    f"take {owner[key]!r}",
                    path=path,
                    item=where,
                )
            owner[key] = name
        takes[name] = Take(name, files["dv"], files["c3d"], files["dat"], int(row["_line"]))
    if not takes:
        raise CorpusError("no takes listed", path=path)
    return takes


def read_cuts(path: str | Path) -> list[Cut]:
    """Read ``cuts.tsv`` and check each row on its own and the rows against each other.

    Returns the cuts in table order.

    Raises
    ------
    CorpusError
        Missing/extra columns, a malformed item id or take name, a malformed or
        non-existent drop-frame timecode, ``tc_out`` not after ``tc_in``, an item cut twice,
        two cuts overlapping in one take. Every message names the file, the line and the
        item.
    """
    path = Path(path)
    rows = read_tsv(path, CUTS_COLUMNS, exact="table")
    cuts: list[Cut] = []
    first_line: dict[str, int] = {}
    for row in rows:
        line = int(row["_line"])
        item = row["item_id"]
        where = f"line {line}, item {item}" if item else f"line {line}"
        if not _ITEM_ID.match(item):
            raise CorpusError(
                f"item id {item!r} is not an inventory id (letters then digits: a01, w001)",
                path=path,
                item=where,
            )
        if not _TAKE_NAME.match(row["take"]):
            raise CorpusError(
                f"take name {row['take']!r} must match [A-Za-z0-9][A-Za-z0-9_.-]*",
                path=path,
                item=where,
            )
        frames = []
        for column in ("tc_in", "tc_out"):
            try:
                frames.append(parse_timecode(row[column]))
            except CorpusError as exc:
                raise CorpusError(
                    f"{column}: {exc.message}", path=path, item=where
                ) from None
        tc_in_frame, tc_out_frame = frames
        if tc_out_frame <= tc_in_frame:
            raise CorpusError(
                f"tc_out {row['tc_out']} is not after tc_in {row['tc_in']} "
                "(tc_out is exclusive: a cut holds at least one frame)",
                path=path,
                item=where,
            )
        if item in first_line:
            raise CorpusError(
                f"item {item} is cut twice (first on line {first_line[item]})",
                path=path,
                item=where,
            )
        first_line[item] = line
        cuts.append(
            Cut(
                item,
                row["take"],
                row["tc_in"],
                row["tc_out"],
                tc_in_frame,
                tc_out_frame,
                line,
            )
        )
    _check_overlaps(cuts, path)
    return cuts


def _check_overlaps(cuts: list[Cut], path: Path) -> None:
    """Refuse two cuts of one take that share a frame (touching cuts are fine)."""
    by_take: dict[str, list[Cut]] = {}
    for cut in cuts:
        by_take.setdefault(cut.take, []).append(cut)
    for take in sorted(by_take):
        ordered = sorted(by_take[take], key=lambda c: (c.tc_in_frame, c.line))
        for prev, cut in itertools.pairwise(ordered):
            if cut.tc_in_frame < prev.tc_out_frame:
                later, earlier = (cut, prev) if cut.line > prev.line else (prev, cut)
                raise CorpusError(
                    f"cuts overlap in take {take}: {later.item_id} "
                    f"[{later.tc_in}, {later.tc_out}) and {earlier.item_id} "
                    f"[{earlier.tc_in}, {earlier.tc_out}) on line {earlier.line} share "
                    f"frames from {format_timecode(cut.tc_in_frame)}",
                    path=path,
                    item=f"line {later.line}, item {later.item_id}",
                )


def check_cuts(
    cuts: list[Cut],
    takes: Mapping[str, Take],
    inventory: Mapping[str, Item],
    *,
    cuts_path: str | Path,
) -> None:
    """Refuse cuts whose item is not in the inventory or whose take is not in ``takes``.

    Parameters
    ----------
    cuts
        From :func:`read_cuts`.
    takes
        From :func:`read_takes`.
    inventory
        From :func:`corpus_tools.session.inventory.read_inventory`.
    cuts_path
        ``cuts.tsv``, for the messages.
    """
    for cut in cuts:
        where = f"line {cut.line}, item {cut.item_id}"
        if cut.item_id not in inventory:
            raise CorpusError(
                f"unknown item id {cut.item_id!r} (not in the inventory)",
                path=cuts_path,
                item=where,
            )
        if cut.take not in takes:
            raise CorpusError(
                f"take {cut.take!r} is missing from takes.tsv "
                f"(takes listed: {', '.join(sorted(takes))})",
                path=cuts_path,
                item=where,
            )
