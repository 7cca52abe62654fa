"""``corpus-tools sample OUT_DIR``: write the synthetic sample session and its truth."""

from __future__ import annotations

import argparse
import time

from corpus_tools.sample.session import ITEMS_CHOICES, generate_session
from corpus_tools.session.layout import PATTERNS


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``sample`` sub-command."""
    parser = subparsers.add_parser(
        "sample",
        help="generate a synthetic raw session (DV, C3D, DAT, cut lists) with ground truth",
        description=(
            "Write a synthetic raw session in the raw contract layout "
            "(<out>/<pattern>/{dv,mocap,dat}, takes.tsv, cuts.tsv) and its ground truth "
            "under <out>/truth. Same seed, same bytes. OUT_DIR must not exist or be empty."
        ),
    )
    parser.add_argument("out_dir", metavar="OUT_DIR", help="new session directory")
    parser.add_argument("--seed", type=int, default=2004, help="random seed (default 2004)")
    parser.add_argument(
        "--items",
        choices=ITEMS_CHOICES,
        default="sample",
        help="'sample': two short takes per pattern (default); 'all': the whole inventory",
    )
    parser.add_argument(
        "--patterns",
        default=",".join(PATTERNS),
        help=f"comma list of marker patterns (default {','.join(PATTERNS)})",
    )
    parser.add_argument(
        "--speaker", default="SAMPLE", help="speaker id and C3D subject prefix"
    )
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Generate the session and print a one-line summary per pattern."""
    t0 = time.perf_counter()
    truth = generate_session(
        args.out_dir,
        seed=args.seed,
        items=args.items,
        patterns=tuple(args.patterns.split(",")),
        speaker=args.speaker,
    )
    for plan in truth.plans:
        frames = sum(t.n_video_frames for t in plan.takes)
        n_items = sum(len(t.items) for t in plan.takes)
        print(
            f"{plan.pattern}: {len(plan.takes)} takes, {n_items} items, "
            f"{frames * 1001 / 30000:.1f} s of DV, tape {plan.tape.name} "
            f"({plan.tape.duration_s:.1f} s, {plan.tape.drift_ppm:+.1f} ppm)"
        )
    print(f"wrote {truth.out_dir} in {time.perf_counter() - t0:.1f} s")
    return 0
