"""``corpus-tools segment``: write one take's video, audio and mocap clips."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from corpus_tools.atomic import write_text_atomic
from corpus_tools.errors import CorpusError
from corpus_tools.reuse import ReuseStore
from corpus_tools.segment.clips import segment_take
from corpus_tools.segment.plan import index_by_take, make_plan, plan_json_text, read_plan
from corpus_tools.session.inventory import read_inventory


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
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--plan", help="plan.json of the pattern (from corpus-tools plan)")
    source.add_argument(
        "--plan-take",
        action="store_true",
        help=(
            "plan this take here from <raw-dir>/takes.tsv and cuts.tsv (the whole cut "
            "list is validated) with --speaker, --pattern, --inventory, --probe, --sync"
        ),
    )
    parser.add_argument("--take", required=True)
    parser.add_argument("--speaker", help="with --plan-take")
    parser.add_argument("--pattern", help="with --plan-take")
    parser.add_argument(
        "--cuts", help="with --plan-take: the cut table (default <raw-dir>/cuts.tsv)"
    )
    parser.add_argument("--inventory", help="with --plan-take: config/inventory.tsv")
    parser.add_argument("--probe", help="with --plan-take: the take's probe JSON")
    parser.add_argument("--sync", help="with --plan-take: the take's sync JSON")
    parser.add_argument("--raw-dir", required=True, help="the pattern's raw directory")
    parser.add_argument(
        "--out-dir",
        required=True,
        help="the take's directory: <kind>/<item>.<ext> are written under it",
    )
    parser.add_argument("--records", required=True, help="records JSON to write")
    parser.add_argument(
        "--reuse-dir",
        help="keep the clips here by fingerprint and reuse those of unchanged items "
        "(corpus_tools.reuse; default: cut every item)",
    )
    parser.set_defaults(func=run)
    return parser


def _plan_take(args: argparse.Namespace) -> dict:
    """The take's plan, made here: a take job then depends on its own cuts alone."""
    missing = [
        f"--{name}"
        for name in ("speaker", "pattern", "inventory", "probe", "sync")
        if not getattr(args, name)
    ]
    if missing:
        raise CorpusError(f"--plan-take needs {', '.join(missing)}")
    plan = make_plan(
        args.raw_dir,
        speaker=args.speaker,
        pattern=args.pattern,
        inventory=read_inventory(args.inventory),
        probes=index_by_take([args.probe], "probe", ("pattern", "dv", "c3d", "dat")),
        syncs=index_by_take([args.sync], "sync", ("offset_s", "drift_ppm")),
        only_takes={args.take},
        cuts_path=args.cuts,
    )
    return json.loads(plan_json_text(plan))


def run(args: argparse.Namespace) -> int:
    plan = _plan_take(args) if args.plan_take else read_plan(args.plan)
    where = args.plan or args.cuts or f"{args.raw_dir}/cuts.tsv"
    for kind in ("video", "audio", "mocap"):  # even for a take without items
        Path(args.out_dir, kind).mkdir(parents=True, exist_ok=True)
    store = ReuseStore(args.reuse_dir)
    records = segment_take(
        plan, args.take, args.raw_dir, args.out_dir, plan_path=where, reuse=store
    )
    write_text_atomic(args.records, json.dumps(records, indent=1) + "\n")
    print(
        f"segmented {len(records)} utterance(s) of take {args.take} "
        f"({store.reused} unchanged, linked from {args.reuse_dir})"
        if args.reuse_dir
        else f"segmented {len(records)} utterance(s) of take {args.take}"
    )
    return 0
