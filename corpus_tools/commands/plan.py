"""``corpus-tools plan``: map a pattern's cuts onto DV frames, mocap frames, DAT samples."""

from __future__ import annotations

import argparse
import sys

from corpus_tools.atomic import write_text_atomic
from corpus_tools.segment.plan import (
    check_coverage,
    coverage_tsv,
    index_by_take,
    make_plan,
    plan_json_text,
)
from corpus_tools.session.inventory import read_inventory


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "plan",
        help="validate cuts.tsv/takes.tsv, map every item to DV/mocap/DAT ranges",
        description=(
            "Read <raw-dir>/takes.tsv and cuts.tsv, the inventory, and the per-take probe "
            "and sync JSON files; write plan.json (per item: DV frame range, mocap frame "
            "range, DAT sample position) and the inventory coverage table."
        ),
    )
    parser.add_argument("--raw-dir", required=True, help="the pattern's raw directory")
    parser.add_argument("--speaker", required=True)
    parser.add_argument("--pattern", required=True)
    parser.add_argument(
        "--cuts", help="the cut table (default <raw-dir>/cuts.tsv; e.g. a merged list)"
    )
    parser.add_argument("--inventory", required=True, help="config/inventory.tsv")
    parser.add_argument("--probe", nargs="+", default=[], help="per-take probe JSON files")
    parser.add_argument("--sync", nargs="+", default=[], help="per-take sync JSON files")
    parser.add_argument(
        "--coverage",
        choices=("warn", "error"),
        default="error",
        help="are inventory items without a cut an error or a warning (%(default)s)",
    )
    parser.add_argument("--out", required=True, help="plan.json")
    parser.add_argument("--coverage-out", required=True, help="coverage.tsv")
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    inventory = read_inventory(args.inventory)
    plan = make_plan(
        args.raw_dir,
        speaker=args.speaker,
        pattern=args.pattern,
        inventory=inventory,
        probes=index_by_take(args.probe, "probe", ("pattern", "dv", "c3d", "dat")),
        syncs=index_by_take(args.sync, "sync", ("offset_s", "drift_ppm")),
        cuts_path=args.cuts,
    )
    # the coverage table is written whatever the mode: it is the report of what is missing
    write_text_atomic(args.coverage_out, coverage_tsv(plan.coverage))
    for warning in check_coverage(plan.coverage, args.coverage):
        print(f"corpus-tools plan: warning: {warning}", file=sys.stderr)
    write_text_atomic(args.out, plan_json_text(plan))
    n_items = sum(len(items) for _, items in plan.takes)
    print(
        f"planned {n_items} item(s) in {len(plan.takes)} take(s) for "
        f"{args.speaker}/{args.pattern}"
    )
    return 0
