"""``corpus-tools qc``: the QC tables and figures of one speaker and pattern.

One call per speaker and pattern (the workflow's ``qc`` job) reads the take records, the
sync results, the coverage table and the per-take summaries of ``corpus-tools qc-take``
(gap counts per region, head motion per utterance; without ``--take-summaries`` it
computes them here, reading every utterance's clip C3D, head pose and markers Parquet one
at a time), then the products of the one utterance its figures show, and writes into
``--out-dir``:

============================  ===================================================
``coverage.html``             inventory coverage per category (if ``--coverage``)
``sync.html``                 per take: offset, drift, standard errors, residual, windows
``normalization.html``        per utterance: residuals, invalid frames, gaps, face error
``residuals.png``             the same per utterance, in recording order
``gaps.html``, ``gaps.png``   per marker region: gaps in the clips, filled, left missing
``headpose.png``              head pose of one utterance relative to its first frame
``trajectories.png``          a few markers before/after head-motion removal
============================  ===================================================

The forehead pattern has no markers product: its trajectories are its head references,
"after" being the clip mapped through the head pose (only the fit's scatter remains).

The utterance shown in ``headpose.png`` and ``trajectories.png`` is the one whose head
moved most (largest excursion of the head-frame origin), unless ``--trajectory-item``
names one. Progress goes to standard output, one line per utterance. Everything is
computed before anything is written, and each file is written atomically. Exit status
0, or 2 on bad input (a missing or malformed file, named in the message).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from corpus_tools.errors import CorpusError
from corpus_tools.qc import figures as qc_figures
from corpus_tools.qc import measures as qc
from corpus_tools.qc import take_summary as qc_summary
from corpus_tools.segment.plan import read_coverage
from corpus_tools.session.layout import PATTERNS, read_layout

OUTPUTS = (
    "coverage.html",
    "sync.html",
    "normalization.html",
    "residuals.png",
    "gaps.html",
    "gaps.png",
    "headpose.png",
    "trajectories.png",
)
"""File names written into ``--out-dir`` (``coverage.html`` only with ``--coverage``)."""


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``qc`` sub-command."""
    p = subparsers.add_parser(
        "qc",
        help="QC tables (HTML) and figures (PNG) of one speaker and pattern",
        description=(
            "Summarise a built speaker and pattern for the report: sync per take, "
            "normalization per utterance, gaps per marker region, the head pose and a "
            "few marker trajectories before and after head-motion removal."
        ),
    )
    p.add_argument("--speaker", required=True)
    p.add_argument("--pattern", required=True, choices=PATTERNS)
    p.add_argument("--layout", required=True, help="marker layout TSV")
    p.add_argument(
        "--records",
        required=True,
        nargs="+",
        metavar="REC.json",
        help="per-take segment, normalize and facemap record files",
    )
    p.add_argument("--sync", required=True, nargs="+", metavar="SYNC.json")
    p.add_argument(
        "--tape-fits",
        nargs="*",
        default=[],
        metavar="TAPE.json",
        help="tape drift fits (`corpus-tools tape-drift`): each take checked on its tape",
    )
    p.add_argument("--coverage", metavar="COVERAGE.tsv", help="from `corpus-tools plan`")
    p.add_argument(
        "--takes-dir",
        required=True,
        metavar="DIR",
        help="the pattern's take directories: DIR/<take>/{mocap,headpose,markers}/<item>.*",
    )
    p.add_argument(
        "--take-summaries",
        nargs="+",
        metavar="SUMMARY.json",
        help="per-take summaries from `corpus-tools qc-take` (default: read every "
        "utterance's products here)",
    )
    p.add_argument("--out-dir", required=True, metavar="DIR")
    p.add_argument(
        "--max-gap-s",
        type=float,
        default=0.1,
        help="the longest gap normalization fills, s (default 0.1)",
    )
    p.add_argument(
        "--trajectory-item",
        metavar="ITEM",
        help="item shown in headpose.png/trajectories.png (default: most head motion)",
    )
    p.add_argument(
        "--trajectory-markers",
        default=",".join(qc.TRAJECTORY_MARKERS),
        metavar="M1,M2,...",
        help=f"markers of trajectories.png (default {','.join(qc.TRAJECTORY_MARKERS)})",
    )
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Compute every table and figure, then write them."""
    t0 = time.perf_counter()
    name = f"{args.speaker} {args.pattern}"
    has_markers = args.pattern != "forehead"
    lay = read_layout(args.layout).for_pattern(args.pattern)
    rows = qc.load_utterance_rows(args.records)
    syncs = qc.with_tape_fits(qc.load_sync_rows(args.sync), args.tape_fits)
    coverage = read_coverage(args.coverage) if args.coverage else None
    if not rows:
        raise CorpusError("the record files hold no utterance", path=args.records[0])
    if args.trajectory_item and args.trajectory_item not in {r.item_id for r in rows}:
        raise CorpusError(
            f"--trajectory-item {args.trajectory_item!r} is not in the records"
        )
    markers = qc.pick_trajectory_markers(
        lay, [m for m in args.trajectory_markers.split(",") if m]
    )
    print(f"qc {name}: {len(rows)} utterances, {len(syncs)} takes", flush=True)

    if args.take_summaries:
        summary = qc_summary.merge(qc_summary.read_summary(p) for p in args.take_summaries)
        if (summary.speaker, summary.pattern) != (args.speaker, args.pattern):
            raise CorpusError(
                f"the QC take summaries are of {summary.speaker} {summary.pattern}, "
                f"not {name}",
                path=args.take_summaries[0],
            )
        missing = {r.utterance_id for r in rows} - {
            u.utterance_id for u in summary.utterances
        }
        if missing:
            raise CorpusError(
                f"{len(missing)} utterance(s) of the records are in no QC take summary, "
                f"e.g. {sorted(missing)[0]}",
                path=args.take_summaries[0],
            )
    else:
        parts, done = [], 0
        for take in dict.fromkeys(r.take for r in rows):
            of_take = [r for r in rows if r.take == take]
            parts.append(
                qc_summary.summarize(
                    args.speaker,
                    args.pattern,
                    take,
                    of_take,
                    Path(args.takes_dir) / take,
                    lay,
                    progress=lambda line: print(line, flush=True),
                    counter=(done, len(rows)),
                )
            )
            done += len(of_take)
        summary = qc_summary.merge(parts)
    shown = _shown_utterance(rows, summary, args.trajectory_item)
    data = qc.read_utterance(
        Path(args.takes_dir) / shown.take, shown, lay, has_markers=has_markers
    )
    moved = qc.head_motion_mm(data.pose)
    motion = qc.relative_head_motion(data.pose, shown.utterance_id)
    traj = qc.trajectories(data, markers)
    print(f"qc {name}: figures show {shown.utterance_id} (head moved {moved:.1f} mm)")
    fill = qc.fillable_frames(args.max_gap_s)
    counts = list(summary.gaps)

    out = Path(args.out_dir)
    if coverage is not None:
        qc_figures.write_coverage_table(
            coverage, out / "coverage.html", title=f"{name}: inventory coverage"
        )
    qc_figures.write_sync_table(syncs, out / "sync.html", title=f"{name}: sync per take")
    qc_figures.write_normalization_table(
        rows,
        out / "normalization.html",
        title=f"{name}: normalization per utterance",
        has_face=has_markers,
    )
    qc_figures.residuals_figure(
        rows,
        out / "residuals.png",
        title=f"{name}: head-motion removal per utterance",
        has_face=has_markers,
    )
    qc_figures.write_gap_table(
        counts,
        out / "gaps.html",
        title=f"{name}: gaps per marker region",
        max_gap_frames=fill,
    )
    qc_figures.gaps_figure(
        counts,
        out / "gaps.png",
        title=f"{name}: gaps per marker region",
        max_gap_frames=fill,
    )
    qc_figures.head_motion_figure(
        motion,
        out / "headpose.png",
        title=f"{motion.utterance_id}: head pose relative to the first valid frame "
        f"(head moved up to {moved:.1f} mm)",
    )
    qc_figures.trajectories_figure(
        traj,
        out / "trajectories.png",
        title=f"{traj.utterance_id}: before (grey, one fixed head pose) and after "
        "head-motion removal, head frame",
    )
    print(f"qc {name}: wrote {out} in {time.perf_counter() - t0:.1f} s", flush=True)
    return 0


def _shown_utterance(
    rows: list[qc.UtteranceRow], summary: qc_summary.TakeSummary, item: str | None
) -> qc.UtteranceRow:
    """The utterance of the head-pose and trajectory figures: ``item``, or the one whose
    head moved most (the first of equals, in record order)."""
    if item:
        return next(r for r in rows if r.item_id == item)
    moved = {u.utterance_id: u.head_moved_mm for u in summary.utterances}
    best = max(range(len(rows)), key=lambda i: (moved.get(rows[i].utterance_id, 0.0), -i))
    return rows[best]
