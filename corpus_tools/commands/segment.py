"""``corpus-tools segment``: write one take's video, audio and mocap clips."""

from __future__ import annotations

import argparse
import json

from corpus_tools.atomic import write_text_atomic
from corpus_tools.plan import read_plan
from corpus_tools.segment import segment_take


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "segment",
        help="cut a take's utterances: byte-exact DV, DAT audio on the video clock, C3D",
        description=(
            "For every item of TAKE in the plan write <out-dir>/video/<item>.dv, "
            "<out-dir>/audio/<item>.wav and <out-dir>/mocap/<item>.c3d (atomically), and "
            "a JSON list of per-utterance records for the release index."
        ),
    )
    parser.add_argument("--plan", required=True, help="plan.json of the pattern")
    parser.add_argument("--take", required=True)
    parser.add_argument("--raw-dir", required=True, help="the pattern's raw directory")
    parser.add_argument("--out-dir", required=True, help="data/<speaker>/<pattern>")
    parser.add_argument("--records", required=True, help="records JSON to write")
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    plan = read_plan(args.plan)
    records = segment_take(plan, args.take, args.raw_dir, args.out_dir, plan_path=args.plan)
    write_text_atomic(args.records, json.dumps(records, indent=1) + "\n")
    print(f"segmented {len(records)} utterance(s) of take {args.take}")
    return 0
