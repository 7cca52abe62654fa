"""``corpus-tools merge-cuts``: a pattern's cut list from each take's own cut table.

Each ``--source TAKE=TABLE`` keeps the rows of TAKE from TABLE (a reviewed list, the raw
``cuts.tsv`` or a take's proposed cuts; :mod:`corpus_tools.propose.cutsource`); the
merged ``cuts.tsv`` is what the pattern's plan and coverage read.
"""

from __future__ import annotations

import argparse

from corpus_tools.atomic import write_text_atomic
from corpus_tools.errors import CorpusError
from corpus_tools.propose.cutsource import merge_cut_tables


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``merge-cuts`` sub-command."""
    p = subparsers.add_parser(
        "merge-cuts",
        help="merge per-take cut tables into a pattern's cuts.tsv",
        description="Keep each take's rows from its own table; write one cuts.tsv.",
    )
    p.add_argument(
        "--source",
        action="append",
        required=True,
        metavar="TAKE=TABLE",
        help="a take and the cut table it is cut from (repeat per take)",
    )
    p.add_argument("--out", required=True, help="the merged cuts.tsv")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Merge and write."""
    sources = []
    for spec in args.source:
        take, sep, table = spec.partition("=")
        if not sep or not take or not table:
            raise CorpusError(f"--source {spec!r}: expected TAKE=TABLE")
        sources.append((take, table))
    text = merge_cut_tables(sources)
    write_text_atomic(args.out, text)
    print(f"merged {text.count(chr(10)) - 1} cut(s) of {len(sources)} take(s)")
    return 0
