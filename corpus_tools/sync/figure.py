"""QC figure of a sync: window lags along the take against the fitted clock line.

One glance tells a reviewer whether a take's sync can be trusted: the used windows should
lie on a straight line (its slope is the drift), rejected windows (silence, clicks) are
shown apart, and the residual panel shows the scatter the standard errors come from.
Drawn with matplotlib's Agg canvas (no display, no pyplot state) and written atomically.
"""

from __future__ import annotations

import os

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from corpus_tools.atomic import atomic_path
from corpus_tools.sync import SyncResult


def save_sync_figure(result: SyncResult, path: str | os.PathLike[str]) -> None:
    """Write the PNG figure of ``result`` to ``path`` (atomically, deterministic bytes).

    Top: measured lag ``t_dat - t_video`` minus the measured offset (ms) against video
    time (s), used windows coloured by peak-to-sidelobe ratio, rejected ones as grey
    crosses (pinned to the panel's edge when far off), and the fitted line. Bottom:
    residuals of the used windows (ms) with the +-RMS band. Jumps of the lag line are
    dashed vertical lines with their size; the lags after a jump are drawn against the
    offset of their own segment.
    """
    t = np.asarray(result.window_times_s, dtype=float)
    lag = np.asarray(result.window_lags_s, dtype=float)
    used = np.asarray(result.window_used, dtype=bool)
    psr = np.asarray(result.window_psr, dtype=float)
    drift = result.drift_ppm * 1e-6
    delay = (1.0 + drift) * result.acoustic_delay_s
    offset_measured = np.array([result.offset_at_s(float(x)) - delay for x in t])
    rel_ms = (lag - offset_measured) * 1e3
    fit_ms = drift * t * 1e3
    resid_ms = rel_ms - fit_ms

    fig = Figure(figsize=(8.0, 5.5), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
    span = max(float(t.max()) if t.size else 1.0, 1.0)
    line_t = np.array([0.0, span])
    top.plot(line_t, drift * line_t * 1e3, color="C3", lw=1.2, label="fit")
    if used.any():
        lo = float(min(rel_ms[used].min(), 0.0))
        hi = float(max(rel_ms[used].max(), drift * span * 1e3))
    else:
        lo, hi = -1.0, 1.0
    pad = max(0.2 * (hi - lo), 0.05)
    lo, hi = lo - pad, hi + pad
    rej = ~used & np.isfinite(rel_ms)
    top.scatter(
        t[rej],
        np.clip(rel_ms[rej], lo, hi),
        marker="x",
        s=14,
        color="0.6",
        label="rejected",
    )
    sc = top.scatter(
        t[used], rel_ms[used], c=psr[used], s=12, cmap="viridis", label="used", zorder=3
    )
    if used.any():
        fig.colorbar(sc, ax=top, label="peak-to-sidelobe ratio")
    for j in result.jumps:  # each segment's lags are drawn against its own offset
        for ax in (top, bottom):
            ax.axvline(j["t_video_s"], color="C1", lw=1.0, ls="--")
        top.annotate(
            f"jump {j['size_s'] * 1e3:+.2f} ms at {j['t_video_s']:.3f} s",
            (j["t_video_s"], hi),
            fontsize="small",
            color="C1",
            va="top",
        )
    top.set_ylim(lo, hi)
    top.set_ylabel("lag - offset (ms)")
    top.legend(loc="best", fontsize="small")
    top.set_title(
        f"{result.take} on {result.dat}: offset {result.offset_s:.6f} s, "
        f"drift {result.drift_ppm:.3f} \u00b1 {result.drift_se_ppm:.3f} ppm",
        fontsize="medium",
    )
    bottom.axhspan(-result.residual_rms_ms, result.residual_rms_ms, color="C3", alpha=0.15)
    bottom.axhline(0.0, color="C3", lw=1.0)
    bottom.scatter(t[used], resid_ms[used], s=10, color="C0")
    bottom.set_xlabel("video time (s)")
    bottom.set_ylabel("residual (ms)")
    bottom.set_title(
        f"RMS {result.residual_rms_ms:.4f} ms, {result.windows_used} windows used, "
        f"{result.windows_rejected} rejected",
        fontsize="small",
    )
    if not used.any():
        bottom.set_ylim(-1.0, 1.0)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", metadata={"Software": None})
