"""Fill short marker gaps by cubic (Hermite) spline, and leave long ones honestly empty.

Why this module exists
----------------------
An occluded marker is NaN for a few frames (a hand, a head turn hiding a cheek marker).
Gaps of a few tens of milliseconds are shorter than any articulatory movement, so a spline
through the samples on both sides recovers them well, but only in the *head frame*: in lab
coordinates a gap also holds the head's motion, which has nothing to do with the marker.
Longer gaps stay NaN (and ``valid`` false): guessing a lip position over 200 ms would
invent speech.

Rules (every product that says ``filled`` follows them):

* a gap is a run of consecutive frames in which one marker is missing; it lasts
  ``n_missing * frame_period``. Runs of at most ``max_gap_frames`` are filled;
* only gaps with observed samples on *both* sides are filled (no extrapolation at the
  start or end of a clip);
* a gap that contains a *blocked* frame (a frame whose head fit is invalid, so no marker
  of that frame can be placed in the head frame) is not filled at all;
* the interpolant is a cubic Hermite spline from the frame before the gap to the frame
  after it, whose end positions and velocities come from local quadratic least-squares
  fits to the observed samples on each side (``support_frames``, default 8). An
  interpolating spline through the raw samples would not do: with 0.2 mm noise one
  frame apart, its end slopes are noise and overshoot by millimetres in a 90 ms gap.
  Observed samples are never changed.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["fill_gaps", "find_gaps", "max_gap_frames"]


def max_gap_frames(max_gap_s: float, frame_period_s: float) -> int:
    """Longest fillable gap in frames: ``floor(max_gap_s / frame_period_s)``.

    With the genlocked Vicon (``1001 / 120000`` s per frame) the default 0.1 s is 11
    frames (91.8 ms; 12 frames would be 100.1 ms).
    """
    if max_gap_s < 0 or frame_period_s <= 0:
        raise ValueError("max_gap_s must be >= 0 and frame_period_s > 0")
    return math.floor(max_gap_s / frame_period_s + 1e-9)


def find_gaps(missing: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Runs of missing samples, per column.

    Parameters
    ----------
    missing
        ``(n_frames, n_markers)`` bool.

    Returns
    -------
    marker, start, stop
        ``(n_gaps,)`` int arrays: marker column and half-open frame range ``[start,
        stop)`` of every gap, sorted by marker then start.
    """
    missing = np.asarray(missing, dtype=bool)
    n_frames, n_markers = missing.shape
    padded = np.zeros((n_frames + 2, n_markers), dtype=np.int8)
    padded[1:-1] = missing
    edges = np.diff(padded, axis=0)  # +1 at a run start, -1 one past its end
    start_f, start_m = np.nonzero(edges.T == 1)[::-1]
    stop_f, _ = np.nonzero(edges.T == -1)[::-1]
    # np.nonzero on the transpose sorts by marker, then frame, so starts and stops pair up
    return start_m.astype(np.int64), start_f.astype(np.int64), stop_f.astype(np.int64)


def _edge_fits(
    points: np.ndarray,
    missing: np.ndarray,
    marker: np.ndarray,
    edge: np.ndarray,
    direction: int,
    support: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position and slope (per frame) at each gap edge from a local quadratic fit.

    The fit uses the observed samples among the ``support`` frames on one side of the
    gap (``direction`` -1: ``edge - support + 1 .. edge``; +1: ``edge .. edge + support -
    1``), in frame offsets from ``edge``. Returns value ``(G, 3)``, slope ``(G, 3)`` and
    the number of samples used ``(G,)``.
    """
    n_frames = points.shape[0]
    offsets = np.arange(support) * direction  # 0, -1, -2, ... or 0, 1, 2, ...
    frames = edge[:, None] + offsets[None, :]  # (G, k)
    inside = (frames >= 0) & (frames < n_frames)
    safe = np.clip(frames, 0, n_frames - 1)
    used = inside & ~missing[safe, marker[:, None]]
    w = used.astype(np.float64)
    y = np.where(used[..., None], points[safe, marker[:, None], :], 0.0)  # (G, k, 3)
    u = offsets.astype(np.float64)[None, :].repeat(edge.size, axis=0)
    design = np.stack([np.ones_like(u), u, u * u], axis=-1)  # (G, k, 3)
    normal = np.einsum("gk,gki,gkj->gij", w, design, design)
    rhs = np.einsum("gk,gki,gkd->gid", w, design, y)
    count = used.sum(axis=1)
    # a small ridge on the curvature keeps three samples well posed and
    # barely touches a well-supported fit
    # (a tiny one on the others keeps an unsupported edge solvable; it is discarded)
    normal += np.diag([1e-9, 1e-9, 1e-3])
    coef = np.linalg.solve(normal, rhs)  # (G, 3, 3): rows = constant, slope, curvature
    return coef[:, 0, :], coef[:, 1, :], count


def fill_gaps(
    points: np.ndarray,
    max_gap_frames: int,
    blocked: np.ndarray | None = None,
    *,
    support_frames: int = 8,
) -> tuple[np.ndarray, np.ndarray]:
    """Fill short interior gaps of every marker by cubic Hermite spline.

    Parameters
    ----------
    points
        ``(n_frames, n_markers, 3)`` mm, head (or neck) frame; NaN = missing.
    max_gap_frames
        Longest gap filled, in frames (see :func:`max_gap_frames`).
    blocked
        ``(n_frames,)`` bool, optional: frames that must stay empty (invalid head fit);
        a gap that contains one is not filled.
    support_frames
        Frames on each side whose observed samples estimate the edge position and
        velocity (at least 3 must be observed on each side, else the gap stays empty).

    Returns
    -------
    filled_points
        A float64 copy of ``points`` with the filled samples set.
    filled
        ``(n_frames, n_markers)`` bool: samples that were filled.
    """
    out = np.array(points, dtype=np.float64)
    n_frames, n_markers, _ = out.shape
    filled = np.zeros((n_frames, n_markers), dtype=bool)
    if max_gap_frames <= 0 or n_frames < 3:
        return out, filled
    missing = ~np.all(np.isfinite(out), axis=-1)
    marker, start, stop = find_gaps(missing)
    length = stop - start
    ok = (length <= max_gap_frames) & (start > 0) & (stop < n_frames)
    if blocked is not None:
        cum = np.concatenate([[0], np.cumsum(np.asarray(blocked, dtype=np.int64))])
        ok &= cum[stop] - cum[start] == 0
    marker, start, stop = marker[ok], start[ok], stop[ok]
    if marker.size == 0:
        return out, filled
    p0, v0, n0 = _edge_fits(out, missing, marker, start - 1, -1, support_frames)
    p1, v1, n1 = _edge_fits(out, missing, marker, stop, +1, support_frames)
    keep = (n0 >= 3) & (n1 >= 3)
    marker, start, stop = marker[keep], start[keep], stop[keep]
    p0, v0, p1, v1 = p0[keep], v0[keep], p1[keep], v1[keep]
    if marker.size == 0:
        return out, filled
    span = (stop - start + 1).astype(np.float64)  # frames from edge to edge
    lengths = stop - start
    # every frame of every gap, flattened: gap index and frame number
    gap_id = np.repeat(np.arange(marker.size), lengths)
    frame = start[gap_id] + (
        np.arange(lengths.sum()) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    )
    s = ((frame - (start[gap_id] - 1)) / span[gap_id])[:, None]
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    span_g = span[gap_id][:, None]
    values = (
        h00 * p0[gap_id]
        + h10 * span_g * v0[gap_id]
        + h01 * p1[gap_id]
        + h11 * span_g * v1[gap_id]
    )
    out[frame, marker[gap_id], :] = values
    filled[frame, marker[gap_id]] = True
    return out, filled
