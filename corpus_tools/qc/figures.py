"""QC figures (PNG) and tables (self-contained HTML) for the ``snakemake --report``.

A reviewer opens the report in a browser: figures must be readable at a glance and tables
must show in the page (the report displays HTML and images inline, offers any other file
only as a download). So every table here is a small HTML document with its own CSS, no
script and no external resource; rows that need a look are tinted, and a note under each
table says what the columns mean and which rule tints a row.

Figures are drawn on a bare matplotlib ``Figure`` (Agg canvas, no pyplot state) and
written atomically with ``metadata={"Software": None}``, so the same data give the same
bytes on every run (the PNG carries no time stamp or version string). The computations
live in :mod:`corpus_tools.qc.measures.measures`.
"""

from __future__ import annotations

import html
import math
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from corpus_tools.atomic import atomic_path, write_text_atomic
from corpus_tools.qc.measures import (
    GapCounts,
    HeadMotion,
    SyncRow,
    Trajectories,
    UtteranceRow,
)
from corpus_tools.timecode import MOCAP_FRAME_PERIOD_S

if TYPE_CHECKING:
    from corpus_tools.segment.plan import CoverageRow

__all__ = [
    "LONG_GAP_WARN_FRACTION",
    "gaps_figure",
    "head_motion_figure",
    "residuals_figure",
    "trajectories_figure",
    "write_coverage_table",
    "write_gap_table",
    "write_normalization_table",
    "write_sync_table",
]

LONG_GAP_WARN_FRACTION = 0.01
"""A row is tinted when more than this fraction of its samples stays missing."""

_MISSING_SHOWN = 40
"""Missing item ids listed per coverage row before "... and N more"."""

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; font-size: 14px;
       margin: 12px; color: #222; }
h1 { font-size: 17px; margin: 0 0 6px 0; }
p.summary { margin: 4px 0 10px 0; }
table { border-collapse: collapse; }
th, td { border: 1px solid #ccc; padding: 3px 7px; }
th { background: #f0f0f0; text-align: center; vertical-align: bottom; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
td.text { text-align: left; white-space: nowrap; }
td.ids { text-align: left; font-size: 12px; max-width: 60em; }
tr.warn td { background: #fde2cf; }
p.note { color: #555; font-size: 12.5px; max-width: 70em; }
"""


# ------------------------------------------------------------------------------ tables


def _fmt(value: float | int | None, digits: int = 3) -> str:
    """A table cell: fixed decimals, an en dash for a missing value."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "\u2013"
    if isinstance(value, int) and not isinstance(value, bool):
        return str(value)
    return f"{value:.{digits}f}"


def _pct(value: float | None, digits: int = 2) -> str:
    return _fmt(None if value is None else 100.0 * value, digits)


def _page(
    title: str,
    summary: str,
    header: Sequence[str],
    rows: Sequence[Sequence[tuple[str, str]]],
    warn: Sequence[bool],
    note: str,
) -> str:
    """One HTML document: title, summary line, table, note.

    ``rows`` hold ``(css_class, text)`` cells; text is escaped here.
    """
    esc = html.escape
    out = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{esc(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{esc(title)}</h1>",
        f'<p class="summary">{esc(summary)}</p>',
        "<table><thead><tr>",
        "".join(f"<th>{esc(h)}</th>" for h in header),
        "</tr></thead><tbody>",
    ]
    for cells, bad in zip(rows, warn, strict=True):
        tr = '<tr class="warn">' if bad else "<tr>"
        tds = "".join(f'<td class="{cls}">{esc(text)}</td>' for cls, text in cells)
        out.append(f"{tr}{tds}</tr>")
    out += ["</tbody></table>", f'<p class="note">{esc(note)}</p>', "</body></html>", ""]
    return "\n".join(out)


def write_sync_table(
    rows: Sequence[SyncRow], path: str | os.PathLike[str], *, title: str
) -> None:
    """Write the per-take sync table of one pattern (HTML)."""
    header = (
        "take",
        "DAT tape",
        "offset (s)",
        "offset SE (\u00b5s)",
        "drift (ppm)",
        "drift SE (ppm)",
        "drift over take (ms)",
        "residual RMS (ms)",
        "windows used",
        "windows rejected",
        "confidence (PSR)",
        "coarse PSR",
        "take length (s)",
        "tape drift (ppm)",
        "drift vs tape (SE)",
        "jumps and timecode breaks",
    )
    cells = [
        [
            ("text", r.take),
            ("text", r.dat),
            ("num", _fmt(r.offset_s, 6)),
            ("num", _fmt(r.offset_se_s * 1e6, 2)),
            ("num", _fmt(r.drift_ppm, 2)),
            ("num", _fmt(r.drift_se_ppm, 2)),
            ("num", _fmt(r.drift_over_take_ms, 3)),
            ("num", _fmt(r.residual_rms_ms, 4)),
            ("num", _fmt(r.windows_used)),
            ("num", _fmt(r.windows_rejected)),
            ("num", _fmt(r.confidence, 2)),
            ("num", _fmt(r.coarse_psr, 2)),
            ("num", _fmt(r.video_duration_s, 1)),
            ("num", _fmt(r.tape_drift_ppm, 2)),
            (
                "num",
                _fmt(r.drift_vs_tape_se, 1) + (" (flagged)" if r.drift_flagged else ""),
            ),
            ("text", "; ".join(r.jumps) or "none"),
        ]
        for r in rows
    ]
    warn = [r.windows_rejected > r.windows_used or bool(r.drift_flagged) for r in rows]
    if rows:
        drifts = [r.drift_ppm for r in rows]
        summary = (
            f"{len(rows)} takes; drift {min(drifts):+.2f} to {max(drifts):+.2f} ppm; "
            f"largest residual {max(r.residual_rms_ms for r in rows):.4f} ms; "
            f"{sum(r.windows_rejected for r in rows)} of "
            f"{sum(r.windows_used + r.windows_rejected for r in rows)} windows rejected; "
            f"{sum(len(r.jumps) for r in rows)} jumps and timecode breaks; "
            f"{sum(bool(r.drift_flagged) for r in rows)} takes whose drift disagrees "
            "with their tape's."
        )
    else:
        summary = "No takes."
    note = (
        "Fit t_dat = offset + (1 + drift) t_video per take. SE: standard error of the "
        "fit. Drift over take: how far the DAT clock walks against the video over the "
        "take. Confidence: median peak-to-sidelobe ratio (PSR) of the used windows; "
        "coarse PSR: the check of the take's position on the tape. Jumps: where the "
        "lag line steps (a DAT dropout or deck pause; a DV timecode break, the take "
        "synced as its timecode runs); a cut across one is refused. Tape drift: one "
        "drift fitted over every take of the DAT tape; drift vs tape: how many of the "
        "take's own standard errors its drift lies from it (beyond 3: flagged, left "
        "out of the tape's fit). Rows with more windows rejected than used, or "
        "flagged, are tinted."
    )
    write_text_atomic(path, _page(title, summary, header, cells, warn, note))


def write_normalization_table(
    rows: Sequence[UtteranceRow],
    path: str | os.PathLike[str],
    *,
    title: str,
    has_face: bool,
) -> None:
    """Write the per-utterance normalization table of one pattern (HTML).

    ``has_face``: add the gap, neck and face-clip columns (not the forehead pattern).
    """
    header = [
        "utterance",
        "take",
        "frames",
        "residual median (mm)",
        "residual max (mm)",
        "invalid frames",
        "invalid reasons",
    ]
    if has_face:
        header += [
            "gap (%)",
            "filled (%)",
            "left missing (%)",
            "neck residual (mm)",
            "neck invalid",
            "face recon RMS (mm)",
            "face recon max (mm)",
        ]
    cells = []
    warn = []
    for r in rows:
        row = [
            ("text", r.utterance_id),
            ("text", r.take),
            ("num", _fmt(r.n_mocap_frames)),
            ("num", _fmt(r.norm_rms_mm, 3)),
            ("num", _fmt(r.norm_rms_max_mm, 3)),
            ("num", _fmt(r.invalid_frames)),
            ("text", r.reasons_text),
        ]
        left = _left_missing(r)
        if has_face:
            row += [
                ("num", _pct(r.gap_fraction)),
                ("num", _pct(r.filled_fraction)),
                ("num", _pct(left)),
                ("num", _fmt(r.neck_rms_mm, 3)),
                ("num", _fmt(r.neck_invalid_frames)),
                ("num", _fmt(r.face_recon_rms_mm, 3)),
                ("num", _fmt(r.face_recon_max_mm, 3)),
            ]
        cells.append(row)
        warn.append(
            r.invalid_frames > 0 or (left is not None and left > LONG_GAP_WARN_FRACTION)
        )
    medians = [r.norm_rms_mm for r in rows if r.norm_rms_mm is not None]
    maxima = [r.norm_rms_max_mm for r in rows if r.norm_rms_max_mm is not None]
    n_bad = sum(1 for r in rows if r.invalid_frames)
    summary = (
        f"{len(rows)} utterances, {sum(r.n_mocap_frames for r in rows)} mocap frames; "
        f"{n_bad} utterance(s) with invalid frames "
        f"({sum(r.invalid_frames for r in rows)} frames)"
    )
    if medians:
        summary += (
            f"; head-fit residual median of medians {float(np.median(medians)):.3f} mm, "
            f"largest {max(maxima):.3f} mm."
        )
    else:
        summary += "; no valid frame at all."
    note = (
        "Residual: RMS distance of a frame's head references from the reference pose "
        "after the fit (median and maximum over the utterance's valid frames); it is "
        "marker noise plus any skin sliding of the references. Invalid frames have no "
        "head pose (too_few_refs: fewer visible references than the fit needs; "
        "ill_conditioned: references too close to a line; residual_too_high) and all "
        "their markers are missing."
    )
    if has_face:
        note += (
            " Gap: face-marker samples missing before filling (occluded or in an invalid "
            "frame); filled: gaps short enough to be filled by spline; left missing = gap "
            "- filled. Neck: the neck frame's fit. Face recon: error of the .glb face "
            "clip against the per-vertex motion it encodes."
        )
    note += (
        f" Rows with invalid frames or more than {100 * LONG_GAP_WARN_FRACTION:g} % "
        "left missing are tinted."
    )
    write_text_atomic(path, _page(title, summary, header, cells, warn, note))


def _left_missing(row: UtteranceRow) -> float | None:
    if row.gap_fraction is None or row.filled_fraction is None:
        return None
    return max(0.0, row.gap_fraction - row.filled_fraction)


def write_gap_table(
    counts: Sequence[GapCounts],
    path: str | os.PathLike[str],
    *,
    title: str,
    max_gap_frames: int,
) -> None:
    """Write the per-region gap table of one pattern (HTML).

    ``max_gap_frames``: the longest gap normalization fills (for the "fillable" column).
    """
    has_after = any(c.filled is not None for c in counts)
    header = [
        "region",
        "markers",
        "samples",
        "gaps",
        "occluded (%)",
        "longest gap (ms)",
        f"gaps \u2264 {max_gap_frames * MOCAP_FRAME_PERIOD_S * 1e3:.0f} ms",
    ]
    if has_after:
        header += ["filled (%)", "missing after normalization (%)"]
    cells = []
    warn = []
    for c in counts:
        row = [
            ("text", c.region),
            ("num", _fmt(c.n_markers)),
            ("num", _fmt(c.n_samples)),
            ("num", _fmt(c.n_gaps)),
            ("num", _pct(c.raw_gap_fraction)),
            ("num", _fmt(c.longest_gap_s * 1e3, 1)),
            ("num", _fmt(c.gaps_up_to(max_gap_frames))),
        ]
        if has_after:
            row += [("num", _pct(c.filled_fraction)), ("num", _pct(c.missing_fraction))]
        cells.append(row)
        bad = c.missing_fraction if has_after else c.raw_gap_fraction
        warn.append(bad is not None and bad > LONG_GAP_WARN_FRACTION)
    total_gaps = sum(c.n_gaps for c in counts)
    samples = sum(c.n_samples for c in counts)
    occluded = sum(c.raw_missing for c in counts)
    summary = (
        f"{total_gaps} gaps in {len(counts)} regions; "
        f"{_pct(occluded / samples if samples else 0.0)} % of {samples} marker samples "
        "occluded in the clips."
    )
    note = (
        "From the clip C3D files (lab coordinates, as the cameras saw them): a gap is a "
        "run of consecutive frames in which one marker is missing (a run at a clip's "
        "start or end counts too); occluded = missing samples / samples."
    )
    if has_after:
        note += (
            f" Gaps of at most {max_gap_frames} frames with data on both sides are "
            "filled by spline in the head frame. From the markers Parquet: filled = "
            "samples filled; missing after normalization = samples without a position "
            "(long gaps, and every marker of a frame without a head pose)."
        )
    else:
        note += (
            " This pattern has no markers product: its markers are the head references, "
            "and a frame with too few of them visible has no head pose (see the "
            "normalization table)."
        )
    note += (
        f" Regions with more than {100 * LONG_GAP_WARN_FRACTION:g} % of samples "
        f"{'missing after normalization' if has_after else 'occluded'} are tinted."
    )
    write_text_atomic(path, _page(title, summary, header, cells, warn, note))


def write_coverage_table(
    rows: Sequence[CoverageRow], path: str | os.PathLike[str], *, title: str
) -> None:
    """Write the inventory coverage of one pattern (HTML, from ``coverage.tsv``)."""
    header = ("category", "inventory", "cut", "missing", "missing items")
    cells = []
    for r in rows:
        shown = ", ".join(r.missing[:_MISSING_SHOWN])
        if len(r.missing) > _MISSING_SHOWN:
            shown += f", \u2026 and {len(r.missing) - _MISSING_SHOWN} more"
        cells.append(
            [
                ("text", r.category),
                ("num", _fmt(r.n_inventory)),
                ("num", _fmt(r.n_cut)),
                ("num", _fmt(r.n_missing)),
                ("ids", shown),
            ]
        )
    warn = [r.n_missing > 0 for r in rows]
    total = next((r for r in rows if r.category == "all"), None)
    if total is not None:
        summary = (
            f"{total.n_cut} of {total.n_inventory} inventory items cut, "
            f"{total.n_missing} missing."
        )
    else:
        summary = f"{len(rows)} categories."
    note = (
        "Items of the prompt inventory that the cut list covers, per category (the "
        "full list of missing ids is in coverage.tsv). Categories with missing items are "
        "tinted: a captured session should miss none."
    )
    write_text_atomic(path, _page(title, summary, header, cells, warn, note))


# ----------------------------------------------------------------------------- figures


def _new_figure(width_in: float, height_in: float) -> Figure:
    fig = Figure(figsize=(width_in, height_in), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | os.PathLike[str]) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", metadata={"Software": None})


def _take_spans(rows: Sequence[UtteranceRow]) -> list[tuple[str, int, int]]:
    spans: list[tuple[str, int, int]] = []
    for i, r in enumerate(rows):
        if spans and spans[-1][0] == r.take:
            spans[-1] = (r.take, spans[-1][1], i + 1)
        else:
            spans.append((r.take, i, i + 1))
    return spans


def _nan(values: Sequence[float | None]) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], dtype=float)


def residuals_figure(
    rows: Sequence[UtteranceRow],
    path: str | os.PathLike[str],
    *,
    title: str,
    has_face: bool,
) -> None:
    """Per-utterance normalization figure, utterances in recording order.

    Top: head-fit residual per utterance, median (dot) and maximum (triangle) over its
    valid frames, mm, and (face patterns) the neck fit's median. Middle: invalid frames
    (% of the utterance's frames). Bottom (face patterns): face-marker samples missing
    before filling and left missing after it (%). Takes are separated by dotted lines.
    """
    n = len(rows)
    x = np.arange(n)
    panels = 3 if has_face else 2
    fig = _new_figure(10.0, 2.3 * panels + 1.2)
    axes = fig.subplots(panels, 1, sharex=True, height_ratios=(2, 1, 1)[:panels])
    top = axes[0]
    med = _nan([r.norm_rms_mm for r in rows])
    mx = _nan([r.norm_rms_max_mm for r in rows])
    top.vlines(x, med, mx, color="C0", lw=0.8, alpha=0.5)
    top.plot(x, mx, "^", color="C0", ms=4, label="head fit, max")
    top.plot(x, med, "o", color="C0", ms=4, label="head fit, median")
    if has_face:
        neck = _nan([r.neck_rms_mm for r in rows])
        if np.isfinite(neck).any():
            top.plot(x, neck, "s", color="C2", ms=3.5, label="neck fit, median")
    top.set_ylabel("fit residual (mm)")
    peak = np.nanmax(mx) if np.isfinite(mx).any() else 1.0
    top.set_ylim(0.0, 1.3 * float(peak))
    top.legend(loc="upper right", fontsize="small", ncols=3)
    top.set_title(title, fontsize="medium")
    mid = axes[1]
    inv = np.array([100.0 * r.invalid_fraction for r in rows])
    mid.bar(x, inv, color="C3", width=0.8)
    mid.set_ylabel("invalid frames (%)")
    mid.set_ylim(0.0, max(1.0, float(inv.max()) * 1.15 if n else 1.0))
    if not inv.any():
        mid.text(0.5, 0.5, "no invalid frame", transform=mid.transAxes, ha="center")
    if has_face:
        bot = axes[2]
        gap = 100.0 * _nan([r.gap_fraction for r in rows])
        left = 100.0 * _nan([_left_missing(r) for r in rows])
        bot.bar(
            x, np.nan_to_num(gap), color="C1", width=0.8, label="missing before filling"
        )
        bot.bar(x, np.nan_to_num(left), color="C4", width=0.5, label="left missing")
        bot.set_ylabel("face samples (%)")
        top_gap = float(np.nanmax(gap)) if np.isfinite(gap).any() else 0.0
        bot.set_ylim(0.0, max(0.5, top_gap * 1.25))
        bot.legend(loc="upper right", fontsize="small", ncols=2)
    last = axes[-1]
    for _take, start, _stop in _take_spans(rows)[1:]:
        for ax in axes:
            ax.axvline(start - 0.5, color="0.5", ls=":", lw=0.8)
    if n <= 40:
        last.set_xticks(x, [r.item_id for r in rows], rotation=90, fontsize="small")
    else:
        spans = _take_spans(rows)
        last.set_xticks([(a + b - 1) / 2 for _, a, b in spans], [t for t, _, _ in spans])
    last.set_xlim(-0.7, max(n - 0.3, 0.7))
    last.set_xlabel("utterance (recording order)")
    _save(fig, path)


_GAP_BINS_FRAMES = (1, 2, 3, 5, 8, 12, 18, 30, 60, 120, 240)
"""Left edges of the gap-length histogram bins, mocap frames (last bin open)."""


def gaps_figure(
    counts: Sequence[GapCounts],
    path: str | os.PathLike[str],
    *,
    title: str,
    max_gap_frames: int,
) -> None:
    """Per-region gap figure of one pattern.

    Top: per region, occluded samples in the clips and (with a markers product) samples
    filled and left missing after normalization, % (log scale). Bottom: how many gaps of
    each length, stacked by region, with the longest fillable gap marked.
    """
    fig = _new_figure(10.0, 7.0)
    top, bottom = fig.subplots(2, 1)
    regions = [c.region for c in counts]
    x = np.arange(len(counts))
    has_after = any(c.filled is not None for c in counts)
    series: list[tuple[str, Sequence[float | None], str]] = [
        ("occluded in clips", [c.raw_gap_fraction for c in counts], "C1")
    ]
    if has_after:
        series += [
            ("filled", [c.filled_fraction for c in counts], "C2"),
            ("missing after normalization", [c.missing_fraction for c in counts], "C3"),
        ]
    width = 0.8 / len(series)
    floor = 1e-3  # % (log axis): zero bars are drawn at the floor, labelled 0
    for k, (label, values, colour) in enumerate(series):
        pct = 100.0 * _nan(values)
        xs = x - 0.4 + width * (k + 0.5)
        top.bar(xs, np.maximum(np.nan_to_num(pct), floor), width, color=colour, label=label)
    for i, c in enumerate(counts):
        top.annotate(
            f"gaps: {c.n_gaps}",
            (i, 1.0),
            xycoords=("data", "axes fraction"),
            ha="center",
            va="top",
            fontsize="x-small",
        )
    top.set_yscale("log")
    top.set_ylim(floor, 100.0 * 3)
    top.set_xticks(x, regions)
    top.set_ylabel("marker samples (%)")
    top.legend(loc="upper left", fontsize="small", ncols=3, bbox_to_anchor=(0.0, 0.93))
    top.set_title(title, fontsize="medium")

    # bin edges in frames; one edge just past the longest fillable gap so the dashed
    # line separates fillable from unfillable lengths exactly
    starts = sorted({*_GAP_BINS_FRAMES, max_gap_frames + 1})
    ends: list[int | None] = [*starts[1:], None]
    labels = []
    for a, b in zip(starts, ends, strict=True):
        ms_a = a * MOCAP_FRAME_PERIOD_S * 1e3
        if b is None:
            labels.append(f"\u2265{ms_a:.0f}")
        elif b - a == 1:
            labels.append(f"{ms_a:.0f}")
        else:
            labels.append(f"{ms_a:.0f}\u2013{(b - 1) * MOCAP_FRAME_PERIOD_S * 1e3:.0f}")
    bx = np.arange(len(labels))
    base = np.zeros(len(labels))
    for k, c in enumerate(counts):
        hist = np.zeros(len(labels))
        for length, n_gaps in c.gap_lengths:
            b = int(np.searchsorted(starts, length, side="right")) - 1
            hist[b] += n_gaps
        if hist.any():
            bottom.bar(bx, hist, 0.8, bottom=base, color=f"C{k % 10}", label=c.region)
            base += hist
    bottom.axvline(
        starts.index(max_gap_frames + 1) - 0.5,
        color="k",
        ls="--",
        lw=1.0,
        label=f"filled up to {max_gap_frames * MOCAP_FRAME_PERIOD_S * 1e3:.0f} ms",
    )
    if not base.any():
        bottom.text(0.5, 0.5, "no gaps", transform=bottom.transAxes, ha="center")
    bottom.set_xticks(bx, labels, fontsize="small")
    bottom.set_xlabel("gap length (ms)")
    bottom.set_ylabel("gaps")
    bottom.yaxis.set_major_locator(MaxNLocator(integer=True))
    bottom.legend(loc="upper right", fontsize="small", ncols=2)
    _save(fig, path)


def head_motion_figure(
    motion: HeadMotion, path: str | os.PathLike[str], *, title: str
) -> None:
    """Head pose of one utterance relative to its first valid frame.

    Top: translation of the head-frame origin (mm, lab axes). Middle: rotation about the
    head's x (pitch), y (yaw) and z (roll) axes (degrees). Bottom: the reference fit
    residual (mm) and the references used; invalid frames shaded red in every panel.
    """
    t = motion.time_s
    fig = _new_figure(10.0, 7.0)
    a_t, a_r, a_e = fig.subplots(3, 1, sharex=True)
    for k, name in enumerate(("x", "y", "z")):
        a_t.plot(t, motion.translation_mm[:, k], color=f"C{k}", lw=1.0, label=f"t{name}")
    a_t.set_ylabel("translation (mm)")
    a_t.legend(loc="upper left", fontsize="small", ncols=3)
    a_t.set_title(title, fontsize="medium")
    for k, name in enumerate(("pitch (x)", "yaw (y)", "roll (z)")):
        a_r.plot(t, motion.rotation_deg[:, k], color=f"C{k}", lw=1.0, label=name)
    a_r.set_ylabel("rotation (deg)")
    a_r.legend(loc="upper left", fontsize="small", ncols=3)
    a_e.plot(t, motion.rms_mm, color="C3", lw=1.0, label="fit residual")
    a_e.set_ylabel("residual (mm)")
    a_e.set_ylim(bottom=0.0)
    a_e.set_xlabel("time from clip start (s)")
    twin = a_e.twinx()
    twin.step(t, motion.n_refs, where="mid", color="0.5", lw=0.8, label="references")
    twin.set_ylabel("references used")
    twin.set_ylim(0, max(1, int(np.max(motion.n_refs)) if t.size else 1) + 1)
    a_e.legend(loc="upper left", fontsize="small")
    twin.legend(loc="upper right", fontsize="small")
    bad = ~motion.valid
    if bad.any():
        for ax in (a_t, a_r, a_e):
            ax.fill_between(
                t,
                0,
                1,
                where=bad,
                transform=ax.get_xaxis_transform(),
                color="C3",
                alpha=0.2,
            )
    _save(fig, path)


def trajectories_figure(
    traj: Trajectories, path: str | os.PathLike[str], *, title: str
) -> None:
    """A few markers' y (up) and z (forward) before and after head-motion removal.

    One row per marker, columns y and z, head-frame mm. Grey: the lab trajectory through
    one fixed pose (the first valid frame's); colour: the normalized trajectory, with
    filled samples as dots.
    """
    k_markers = len(traj.markers)
    fig = _new_figure(10.0, 1.0 + 2.0 * max(1, k_markers))
    axes = np.atleast_2d(fig.subplots(max(1, k_markers), 2, sharex=True, squeeze=False))
    t = traj.time_s
    removed = traj.removed_mm
    for i, marker in enumerate(traj.markers):
        for j, (axis, name) in enumerate(((1, "y (up)"), (2, "z (forward)"))):
            ax = axes[i, j]
            ax.plot(t, traj.before_mm[:, i, axis], color="0.55", lw=1.0, label="before")
            ax.plot(t, traj.after_mm[:, i, axis], color=f"C{i}", lw=1.2, label="after")
            filled = traj.filled[:, i]
            if filled.any():
                ax.plot(
                    t[filled],
                    traj.after_mm[filled, i, axis],
                    ".",
                    color="k",
                    ms=3,
                    label="filled",
                )
            ax.set_ylabel(f"{name} (mm)")
            if j == 0:
                ax.set_title(
                    f"{marker}: head motion removed up to {_fmt(float(removed[i]), 1)} mm",
                    fontsize="small",
                    loc="left",
                )
            if i == 0 and j == 1:
                ax.legend(loc="upper right", fontsize="small", ncols=3)
    for ax in axes[-1]:
        ax.set_xlabel("time from clip start (s)")
    fig.suptitle(title, fontsize="medium")
    _save(fig, path)
