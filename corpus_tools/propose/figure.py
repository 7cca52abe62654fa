"""The review figure of a take's proposals: what to look at before trusting the cuts.

One row per minute of take (so a 9-minute take stays legible): the DAT's 5 ms level
(dB, grey) over the adaptive noise floor (dashed), the lip opening (mm, blue, right
axis; none for the forehead pattern), each proposed cut as a band labelled with its item
id (green; orange with its flags when flagged), earlier readings of a retaken item
hatched grey, utterances the script does not explain red, and the noises the classifier
rejected as letters (b breath, s smack, c cough, k creak). Skipped items are listed in
the title. Drawn with matplotlib's Agg canvas and written atomically.
"""

from __future__ import annotations

import math
import os

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from corpus_tools.atomic import atomic_path
from corpus_tools.propose.take import TakeProposal
from corpus_tools.timecode import parse_timecode

ROW_S = 60.0
_LETTER = {"breath": "b", "smack": "s", "cough": "c", "creak": "k"}


def save_review_figure(p: TakeProposal, path: str | os.PathLike[str], tc0: int) -> None:
    """Write the PNG review figure of a take (``tc0``: timeline frame of DV frame 0)."""
    feat = p.features
    t_end = float(feat.t_fine[-1]) if feat.t_fine.size else 1.0
    n_rows = max(1, math.ceil(t_end / ROW_S))
    row_s = min(ROW_S, max(t_end, 1.0))
    fig = Figure(figsize=(12.0, 1.0 + 2.2 * n_rows), dpi=90, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(n_rows, 1, squeeze=False)[:, 0]
    # envelope decimated to 10 ms maxima
    k = 10
    n = feat.level_db.shape[0] // k * k
    t10 = feat.t_fine[:n:k]
    lev = feat.level_db[:n].reshape(-1, k).max(axis=1)
    floor10 = p.floor_db[:n:k]
    top = float(np.percentile(lev, 99.9)) + 3.0 if lev.size else 0.0
    bottom = float(np.min(floor10)) - 6.0 if floor10.size else -80.0
    skipped = [r.item_id for r in p.rows if r.skipped]
    for r_i, ax in enumerate(axes):
        lo, hi = r_i * row_s, (r_i + 1) * row_s
        sel = (t10 >= lo) & (t10 < hi)
        ax.plot(t10[sel], lev[sel], color="0.45", lw=0.6)
        ax.plot(t10[sel], floor10[sel], color="0.3", lw=0.8, ls="--")
        ax.set_xlim(lo, hi)
        ax.set_ylim(bottom, top)
        ax.set_ylabel("DAT level (dB)", fontsize="small")
        if p.lips is not None:
            lax = ax.twinx()
            ls = (p.lips.t_s >= lo) & (p.lips.t_s < hi)
            lax.plot(p.lips.t_s[ls], p.lips.opening_mm[ls], color="C0", lw=0.8)
            lax.set_ylim(-1.0, max(10.0, float(np.nanmax(p.lips.opening_mm)) * 1.1))
            lax.set_ylabel("lip opening (mm)", fontsize="small", color="C0")
        for ev in p.events:
            if ev.kind in _LETTER and lo <= ev.onset_s < hi:
                ax.annotate(
                    _LETTER[ev.kind],
                    ((ev.onset_s + ev.offset_s) / 2, ev.peak_db),
                    fontsize="small",
                    color="C4",
                    ha="center",
                    va="bottom",
                )
        for u, role in zip(p.utterances, p.roles, strict=True):
            if not (u.offset_s >= lo and u.onset_s < hi):
                continue
            if role == "extra":
                ax.axvspan(u.onset_s, u.offset_s, color="C3", alpha=0.25, lw=0)
                ax.annotate("?", (u.onset_s, top), color="C3", va="top")
            elif role.startswith("retake:"):
                ax.axvspan(
                    u.onset_s,
                    u.offset_s,
                    facecolor="none",
                    edgecolor="0.4",
                    hatch="///",
                    lw=0,
                )
                ax.annotate(
                    f"({role.split(':', 1)[1]})",
                    (u.onset_s, top),
                    fontsize="x-small",
                    color="0.3",
                    va="top",
                )
        for row in p.rows:
            if row.tc_in is None or row.tc_out is None:
                continue
            a = (parse_timecode(row.tc_in) - tc0) * 1001 / 30000
            b = (parse_timecode(row.tc_out) - tc0) * 1001 / 30000
            if not (b >= lo and a < hi):
                continue
            flagged = bool(row.flags)
            colour = "C1" if flagged else "C2"
            ax.axvspan(a, b, color=colour, alpha=0.18, lw=0)
            if row.onset_s is not None and row.offset_s is not None:
                ax.plot([row.onset_s, row.offset_s], [top - 1.5] * 2, color=colour, lw=3)
            label = row.item_id + (f" [{','.join(row.flags)}]" if flagged else "")
            label += f" {row.confidence:.2f}"
            ax.annotate(
                label,
                (a, top - 3.0),
                fontsize="x-small",
                color="k",
                va="top",
                rotation=0 if b - a > 0.04 * row_s else 90,
            )
    axes[-1].set_xlabel("video time of the take (s)")
    title = f"{p.take}: {sum(r.tc_in is not None for r in p.rows)} cuts proposed"
    n_flag = sum(bool(r.flags) for r in p.rows)
    title += f", {n_flag} flagged"
    if skipped:
        title += f"; skipped: {', '.join(skipped)}"
    axes[0].set_title(title, fontsize="medium")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", metadata={"Software": None})
