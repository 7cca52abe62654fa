"""The lip opening of a take, from the raw C3D: what the mouth does, whatever the head does.

The distance between an upper- and a lower-lip marker is a length on the face, so it does
not change when the head moves; no head-motion removal is needed. The pairs come from the
marker layout by name: every ``lip`` marker whose name holds ``upper`` is paired with
the marker of the same name with ``lower`` (``lip_upper_mid`` / ``lip_lower_mid``,
``lip_upper_l_1`` / ``lip_lower_l_1``, ...), if both belong to the pattern. A pattern
without such a pair (``forehead``) has no lip track: the proposer listens only.

The opening of a frame is the median over the pairs visible in it (a marker gap drops a
pair, not the frame) minus the take's closed-mouth distance (the 5th percentile of that
median), in mm; a frame with no visible pair is NaN.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from corpus_tools.io.c3d import read_c3d
from corpus_tools.propose.clock import TakeClock
from corpus_tools.session.layout import Layout


@dataclass(frozen=True)
class LipTrack:
    """Lip opening at every mocap frame of a take.

    Attributes
    ----------
    t_s
        ``(n,)`` video time of each mocap frame (s).
    opening_mm
        ``(n,)`` opening above the closed mouth (mm), NaN where no pair is visible.
    pairs
        The (upper, lower) marker names used.
    """

    t_s: np.ndarray
    opening_mm: np.ndarray
    pairs: tuple[tuple[str, str], ...]

    def at(self, t: np.ndarray) -> np.ndarray:
        """Opening (mm) at video times ``t``, linear between frames, NaN outside."""
        ok = np.isfinite(self.opening_mm)
        if not ok.any():
            return np.full(np.shape(t), np.nan)
        return np.interp(t, self.t_s[ok], self.opening_mm[ok], left=np.nan, right=np.nan)


def lip_pairs(layout: Layout, pattern: str) -> tuple[tuple[str, str], ...]:
    """Upper/lower lip marker pairs of ``pattern`` in the layout, by name."""
    names = set(layout.for_pattern(pattern).names)
    lips = [m.name for m in layout.markers if m.region == "lip" and m.name in names]
    pairs = []
    for name in lips:
        if "upper" in name:
            lower = name.replace("upper", "lower")
            if lower in names:
                pairs.append((name, lower))
    return tuple(pairs)


def read_lip_track(
    c3d_path: str | os.PathLike[str], pairs: tuple[tuple[str, str], ...], clock: TakeClock
) -> LipTrack | None:
    """The lip opening of a take's trial, or None when there are no pairs."""
    if not pairs:
        return None
    names = [n for pair in pairs for n in pair]
    trial = read_c3d(c3d_path, marker_names=names)
    p = trial.points  # (frames, markers, 3) mm, NaN gaps
    d = np.linalg.norm(p[:, 0::2, :] - p[:, 1::2, :], axis=2)
    with np.errstate(all="ignore"):
        dist = np.nanmedian(np.where(np.isfinite(d), d, np.nan), axis=1)
    ok = np.isfinite(dist)
    closed = float(np.percentile(dist[ok], 5)) if ok.any() else 0.0
    return LipTrack(clock.mocap_times(trial.n_frames), dist - closed, pairs)
