"""``corpus-tools review-cuts``: a pattern's proposals as a cut list to review and edit.

Reads the pattern's ``cuts.proposed.tsv`` files (one per take, in the order given) and
writes, with ``--out``, the reviewed list (``cuts.tsv`` columns, comments on the rows to
look at; :mod:`corpus_tools.propose.review`), refusing to overwrite an existing one
without ``--force``; and, with ``--html``, the review table for the report.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from corpus_tools.atomic import write_text_atomic
from corpus_tools.errors import CorpusError
from corpus_tools.propose.review import review_html, reviewed_list_text
from corpus_tools.propose.table import read_proposed


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``review-cuts`` sub-command."""
    p = subparsers.add_parser(
        "review-cuts",
        help="turn a pattern's proposed cuts into a reviewed cut list to edit",
        description=(
            "Merge the proposals (cuts.proposed.tsv per take) into one cut list in "
            "cuts.tsv format with a comment above every row to look at (--out, e.g. "
            "config/cuts/<speaker>/<pattern>.tsv), and/or a review table (--html)."
        ),
    )
    p.add_argument("proposed", nargs="+", help="cuts.proposed.tsv files of the pattern")
    p.add_argument("--out", help="the reviewed list to write")
    p.add_argument("--html", help="the review table (HTML) to write")
    p.add_argument("--title", default="cut proposals", help="the review table's title")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Read, merge, write."""
    if not args.out and not args.html:
        raise CorpusError("give --out (the reviewed list) and/or --html (the table)")
    if args.out and Path(args.out).exists() and not args.force:
        raise CorpusError(
            "exists: a reviewed list is edited by hand and never overwritten "
            "(--force to replace it)",
            path=args.out,
        )
    rows = [row for path in args.proposed for row in read_proposed(path)]
    seen: dict[str, str] = {}
    for path in args.proposed:
        for row in read_proposed(path):
            if row.item_id in seen and row.tc_in is not None:
                raise CorpusError(
                    f"item {row.item_id} is cut in two proposals (the other: "
                    f"{seen[row.item_id]})",
                    path=path,
                    item=f"line {row.line}",
                )
            if row.tc_in is not None:
                seen[row.item_id] = path
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        source = ", ".join(Path(p).name for p in args.proposed)
        write_text_atomic(args.out, reviewed_list_text(rows, source=source))
        n_look = sum(bool(r.flags) for r in rows)
        print(f"wrote {args.out}: {len(seen)} cut(s), {n_look} flagged row(s) to look at")
    if args.html:
        write_text_atomic(args.html, review_html(rows, title=args.title))
    return 0
