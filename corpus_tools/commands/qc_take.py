"""``corpus-tools qc-take``: the QC summary of one take (gaps per region, head motion).

One call per take (the workflow's ``qc_take_*`` jobs) reads the take's records and each
of its utterances' clip C3D, head pose and markers Parquet (one utterance at a time) and
writes the small JSON summary :mod:`corpus_tools.qc.take_summary` describes; ``corpus-tools
qc --take-summaries`` merges them. Progress goes to standard output, one line per
utterance. Exit status 0, or 2 on bad input (a missing or malformed file, named).
"""

from __future__ import annotations

import argparse
import time

from corpus_tools.errors import CorpusError
from corpus_tools.qc import measures as qc
from corpus_tools.qc import take_summary as qc_summary
from corpus_tools.session.layout import PATTERNS, read_layout


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``qc-take`` sub-command."""
    p = subparsers.add_parser(
        "qc-take",
        help="QC summary of one take (gap counts per marker region, head motion)",
        description=(
            "Read one take's per-utterance products once and write the summary the "
            "pattern's `corpus-tools qc --take-summaries` merges."
        ),
    )
    p.add_argument("--speaker", required=True)
    p.add_argument("--pattern", required=True, choices=PATTERNS)
    p.add_argument("--take", required=True)
    p.add_argument("--layout", required=True, help="marker layout TSV")
    p.add_argument(
        "--records",
        required=True,
        nargs="+",
        metavar="REC.json",
        help="the take's segment and normalize record files",
    )
    p.add_argument(
        "--data-dir",
        required=True,
        metavar="DIR",
        help="the take's products: DIR/{mocap,headpose,markers}/<item>.*",
    )
    p.add_argument("--out", required=True, metavar="SUMMARY.json")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Summarise the take and write the JSON."""
    t0 = time.perf_counter()
    lay = read_layout(args.layout).for_pattern(args.pattern)
    rows = [r for r in qc.load_utterance_rows(args.records) if r.take == args.take]
    if not rows:
        raise CorpusError(
            f"the record files hold no utterance of take {args.take!r}",
            path=args.records[0],
        )
    print(f"qc-take {args.speaker} {args.pattern} {args.take}: {len(rows)} utterances")
    summary = qc_summary.summarize(
        args.speaker,
        args.pattern,
        args.take,
        rows,
        args.data_dir,
        lay,
        progress=lambda line: print(line, flush=True),
    )
    qc_summary.write_summary(summary, args.out)
    print(f"qc-take {args.take}: wrote {args.out} in {time.perf_counter() - t0:.1f} s")
    return 0
