"""``corpus-tools normalize``: remove head motion from a take's utterance clips.

One call per take: every clip (a per-utterance C3D segment) is normalized into the
speaker's reference pose (:mod:`corpus_tools.headmotion.normalize`) and written as
``<markers-dir>/<item>.parquet`` and ``<headpose-dir>/<item>.parquet`` (item = the clip's
file stem, utterance id ``<speaker>-<pattern>-<item>``; the clips are files, or the items
of the take's segment record in ``--clips-dir``); a JSON list with one summary per
utterance goes to ``--summary``. The ``forehead`` pattern has no markers product (its
four markers are the references): only head pose is written. Exit status 0, or 2 on bad
input.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

from corpus_tools.atomic import write_text_atomic
from corpus_tools.errors import CorpusError
from corpus_tools.headmotion.normalize import (
    NormalizeConfig,
    normalize_trial,
    write_products,
)
from corpus_tools.headmotion.reference import load_reference
from corpus_tools.reuse import ReuseStore, file_identity, file_sha256, fingerprint
from corpus_tools.session.layout import PATTERNS, read_layout
from corpus_tools.textio import record_items


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``normalize`` sub-command."""
    p = subparsers.add_parser(
        "normalize",
        help="markers in the head frame, neck in the neck frame, head pose (Parquet)",
        description=(
            "Fit the head references of every mocap frame onto the speaker's reference "
            "pose, map the markers into the head frame (the neck into the neck frame), "
            "fill short gaps, and write markers and headpose Parquet files per clip."
        ),
    )
    p.add_argument("--layout", required=True, help="marker layout TSV")
    p.add_argument("--pattern", required=True, choices=PATTERNS)
    p.add_argument("--speaker", required=True)
    p.add_argument(
        "--reference",
        required=True,
        metavar="REF.json",
        help="from `corpus-tools reference`",
    )
    p.add_argument(
        "--markers-dir",
        metavar="DIR",
        help="output directory for markers (not used by the forehead pattern)",
    )
    p.add_argument("--headpose-dir", required=True, metavar="DIR")
    p.add_argument("--summary", required=True, metavar="OUT.json")
    p.add_argument("--method", choices=("rigid", "affine"), default="rigid")
    p.add_argument(
        "--max-gap-s",
        type=float,
        default=0.1,
        help="longest gap filled by spline, s (default 0.1)",
    )
    p.add_argument(
        "--min-singular-mm",
        type=float,
        default=5.0,
        metavar="X",
        help="conditioning bound on the centred references, mm (default 5)",
    )
    p.add_argument(
        "--min-refs",
        type=int,
        metavar="N",
        help="fewest visible references per frame (default 3 rigid, 4 affine)",
    )
    p.add_argument(
        "--max-rms-mm",
        type=float,
        metavar="X",
        help="frames fitting worse than this are invalid (default: no bound)",
    )
    p.add_argument(
        "--pose-smooth-s",
        type=float,
        default=0.02,
        metavar="S",
        help="Gaussian sigma of the head pose smoothing, s (0 = off; default 0.02)",
    )
    p.add_argument(
        "--segment-records",
        metavar="REC.json",
        help="the take's segment record: its items' clips <clips-dir>/<item>.c3d",
    )
    p.add_argument("--clips-dir", metavar="DIR", help="with --segment-records")
    p.add_argument(
        "--reuse-dir",
        metavar="DIR",
        help="keep the products here by fingerprint and reuse those of unchanged clips "
        "(corpus_tools.reuse; default: normalize every clip)",
    )
    p.add_argument("clips", nargs="*", metavar="CLIP.c3d")
    p.set_defaults(func=run)
    return p


def _clips(args: argparse.Namespace) -> list[str]:
    """The clips given as files, or those the segment record lists in ``--clips-dir``."""
    if (args.segment_records is None) != (args.clips_dir is None):
        raise CorpusError("--segment-records and --clips-dir go together")
    clips = list(args.clips)
    if args.segment_records is not None:
        clips += [
            str(Path(args.clips_dir) / f"{item}.c3d")
            for item in record_items(args.segment_records)
        ]
    if not clips:
        raise CorpusError("no clips: give CLIP.c3d files or --segment-records")
    return clips


def run(args: argparse.Namespace) -> int:
    """Normalize every clip; write its products and the summary list."""
    config = NormalizeConfig(
        method=args.method,
        max_gap_s=args.max_gap_s,
        min_singular_mm=args.min_singular_mm,
        min_refs=args.min_refs,
        max_rms_mm=args.max_rms_mm,
        pose_smooth_s=args.pose_smooth_s,
    )
    layout = read_layout(args.layout)
    lay = layout.for_pattern(args.pattern)
    reference = load_reference(args.reference)
    for key, want in (("speaker", args.speaker), ("pattern", args.pattern)):
        if getattr(reference, key) != want:
            raise CorpusError(
                f"reference is for {key} {getattr(reference, key)!r}, not {want!r}",
                path=args.reference,
            )
    if reference.layout != layout.name:
        raise CorpusError(
            f"reference was built with layout {reference.layout!r}, not {layout.name!r}",
            path=args.reference,
        )
    has_markers = args.pattern != "forehead"
    if has_markers and not args.markers_dir:
        raise CorpusError(f"--markers-dir is required for the {args.pattern} pattern")
    items: dict[str, str] = {}
    for clip in _clips(args):
        item = Path(clip).stem
        if item in items:
            raise CorpusError(f"item {item!r} given twice ({items[item]})", path=clip)
        items[item] = clip
    for out_dir in (args.headpose_dir, args.markers_dir if has_markers else None):
        if out_dir:  # made even for a take without items (a declared directory)
            Path(out_dir).mkdir(parents=True, exist_ok=True)
    summaries = []
    started = time.perf_counter()
    store = ReuseStore(args.reuse_dir)
    # what every clip's products depend on besides the clip itself
    shared = [
        "normalize", args.speaker, args.pattern, dataclasses.asdict(config),
        file_sha256(args.reference), file_sha256(args.layout),
    ]  # fmt: skip
    for number, (item, clip) in enumerate(items.items(), start=1):
        utterance_id = f"{args.speaker}-{args.pattern}-{item}"
        finals = {"headpose": Path(args.headpose_dir) / f"{item}.parquet"}
        if has_markers:
            finals["markers"] = Path(args.markers_dir) / f"{item}.parquet"
        key = fingerprint(*shared, item, file_identity(clip))
        kept = store.fetch_record(key, item)
        if kept is not None and store.fetch(key, finals):
            summaries.append(kept)
            print(f"[{number}/{len(items)}] {utterance_id}: unchanged, reused", flush=True)
            continue
        result = normalize_trial(clip, lay, reference, config, utterance_id=utterance_id)
        write_products(result, finals.get("markers"), finals["headpose"])
        summary = result.summary
        summaries.append(summary.to_dict())
        store.keep(key, finals)
        store.keep_record(key, item, summaries[-1])
        # one line per clip, flushed: a take job runs for minutes and its log is a file
        rms = "-" if summary.norm_rms_mm is None else f"{summary.norm_rms_mm:.3f} mm"
        print(
            f"[{number}/{len(items)}] {utterance_id}: {summary.n_mocap_frames} frames, "
            f"head rms {rms}, {summary.invalid_frames} invalid, "
            f"{time.perf_counter() - started:.1f} s",
            flush=True,
        )
    store.prune()
    write_text_atomic(args.summary, json.dumps(summaries, indent=1, allow_nan=False) + "\n")
    return 0
