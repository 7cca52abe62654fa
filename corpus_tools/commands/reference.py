"""``corpus-tools reference``: choose and store a speaker's reference pose for a pattern.

Reads the pattern's takes (first take first), picks the first frame with every head
reference visible (and, separately, every neck reference), refines and registers the
reference pose onto the layout template, and stores it with the rest positions of every
marker as JSON (see :mod:`corpus_tools.headmotion.reference`). Exit status 0, or 2 on bad
input (no complete reference frame, a missing marker, an unreadable file).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from corpus_tools.errors import CorpusError
from corpus_tools.headmotion.build_reference import build_reference
from corpus_tools.headmotion.reference import (
    find_reference_frame,
    save_reference,
)
from corpus_tools.session.layout import PATTERNS, read_layout


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``reference`` sub-command."""
    p = subparsers.add_parser(
        "reference",
        help="choose the reference pose of a speaker and pattern (JSON)",
        description=(
            "Find the first frame of the first take with every head (and neck) reference "
            "visible, refine it over that take, register it on the layout template and "
            "store it with per-marker rest positions in the head/neck frame."
        ),
    )
    p.add_argument("--layout", required=True, help="marker layout TSV")
    p.add_argument("--pattern", required=True, choices=PATTERNS)
    p.add_argument("--speaker", required=True)
    p.add_argument("--out", required=True, metavar="REF.json")
    p.add_argument(
        "--frame", type=int, metavar="N",
        help="use frame N (0-based) of the first C3D as the head reference frame",
    )  # fmt: skip
    p.add_argument(
        "--min-singular-mm", type=float, default=5.0, metavar="X",
        help="conditioning bound for the fits over the take (default 5)",
    )  # fmt: skip
    p.add_argument("c3d", nargs="+", metavar="C3D", help="the pattern's takes, in order")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Build and save the reference; read takes only until both frames are found."""
    from corpus_tools.io.c3d import read_c3d

    layout = read_layout(args.layout)
    lay = layout.for_pattern(args.pattern)
    head_names = lay.names_with_role("head_ref")
    neck_names = lay.names_with_role("neck_ref")
    trials = []
    need_head, need_neck = True, bool(neck_names)
    for i, path in enumerate(args.c3d):
        trial = read_c3d(path, marker_names=lay.names)
        trials.append(trial)
        start = (0, args.frame) if (i == 0 and args.frame is not None) else (0, 0)
        if args.frame is not None and i == 0 and not 0 <= args.frame < trial.n_frames:
            raise CorpusError(
                f"--frame {args.frame} is outside the take (0..{trial.n_frames - 1})",
                path=path,
            )
        if need_head and find_reference_frame([trial], head_names, start=start):
            need_head = False
        if need_neck and find_reference_frame([trial], neck_names, start=start):
            need_neck = False
        if not (need_head or need_neck):
            break
    if need_head or need_neck:
        what = "head" if need_head else "neck"
        files = ", ".join(Path(p).name for p in args.c3d)
        raise CorpusError(f"no frame with every {what} reference visible in {files}")
    ref = build_reference(
        trials,
        layout,
        speaker=args.speaker,
        pattern=args.pattern,
        frame=args.frame,
        min_singular_mm=args.min_singular_mm,
    )
    save_reference(ref, args.out)
    return 0
