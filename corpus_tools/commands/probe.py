"""``corpus-tools probe``: describe one raw file, or probe and cross-check a whole take."""

from __future__ import annotations

import argparse
import json
import sys

from corpus_tools.atomic import write_text_atomic
from corpus_tools.errors import CorpusError
from corpus_tools.session.probe import (
    DEFAULT_LAYOUT,
    describe_break,
    probe_file,
    probe_take,
)


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "probe",
        help="read DV/C3D/WAV headers; refuse bad files",
        description=(
            "With PATH: print what one raw file is (DV, C3D or WAV, judged by content and "
            "extension). With --take/--dv/--c3d/--dat: probe the three files of a take, "
            "check that the C3D overlaps the DV take on the timeline, write take JSON."
        ),
    )
    parser.add_argument("path", nargs="?", help="one raw file to describe")
    parser.add_argument("--take", help="take name (per-take mode)")
    parser.add_argument("--dv", help="the take's DV file")
    parser.add_argument("--c3d", help="the take's C3D trial")
    parser.add_argument("--dat", help="the take's DAT tape (WAV)")
    parser.add_argument(
        "--pattern",
        help="marker pattern (full, half, forehead); default: from <raw>/<pattern>/mocap/",
    )
    parser.add_argument(
        "--layout", default=str(DEFAULT_LAYOUT), help="marker layout table (%(default)s)"
    )
    parser.add_argument("--out", help="write the JSON here instead of standard output")
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    take_args = [args.take, args.dv, args.c3d, args.dat]
    if args.path is not None:
        if any(a is not None for a in take_args):
            raise CorpusError("give either PATH or --take/--dv/--c3d/--dat, not both")
        result = probe_file(args.path, pattern=args.pattern, layout=args.layout)
    else:
        if any(a is None for a in take_args) or args.pattern is None:
            raise CorpusError(
                "per-take probe needs --take, --dv, --c3d, --dat and --pattern "
                "(or give one PATH)"
            )
        result = probe_take(
            args.take,
            dv=args.dv,
            c3d=args.c3d,
            dat=args.dat,
            pattern=args.pattern,
            layout=args.layout,
        )
    dv_doc = result.get("dv", result)
    for brk in dv_doc.get("breaks", ()):
        print(
            f"corpus-tools probe: warning: {dv_doc['path']}: {describe_break(brk)}; the "
            "take is synced and cut as its timecode runs",
            file=sys.stderr,
        )
    text = json.dumps(result, indent=1, sort_keys=False) + "\n"
    if args.out:
        write_text_atomic(args.out, text)
    else:
        sys.stdout.write(text)
    return 0
