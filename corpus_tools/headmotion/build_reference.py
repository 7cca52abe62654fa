"""Building a pattern's head and neck reference pose from its takes (rule ``reference_*``).

Read :func:`build_reference`: it registers the reference markers in the first frame
where all are visible and refines their template by normalizing a strided subset of
frames (:func:`corpus_tools.headmotion.normalize.normalize_points`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from corpus_tools.errors import CorpusError
from corpus_tools.headmotion.normalize import NormalizeConfig, normalize_points
from corpus_tools.headmotion.reference import (
    MAX_REST_FRAMES,
    MarkerTrial,
    ReferencePose,
    RefGroup,
    find_reference_frame,
    marker_columns,
    register_group,
)
from corpus_tools.session.layout import Layout

__all__ = ["build_reference"]


def _strided(n_frames: int) -> np.ndarray:
    step = max(1, math.ceil(n_frames / MAX_REST_FRAMES))
    return np.arange(0, n_frames, step)


def build_reference(
    trials: Sequence[MarkerTrial],
    layout: Layout,
    *,
    speaker: str,
    pattern: str,
    frame: int | None = None,
    min_singular_mm: float = 5.0,
) -> ReferencePose:
    """Choose the reference frame(s), build the reference pose and the rest positions.

    Parameters
    ----------
    trials
        The pattern's takes, first take first; labels must include the pattern's
        markers (``corpus_tools.io.c3d.read_c3d(path, marker_names=...)`` gives that).
    layout
        The full layout (the pattern's subset is taken here).
    speaker, pattern
        Recorded in the result; ``pattern`` selects the markers.
    frame
        If given, the head reference frame is this frame of the first trial (refused
        if a head reference is hidden there); the neck frame is the first one at or
        after it with every neck reference visible.
    min_singular_mm
        Conditioning bound used while refining and for the rest normalization.

    Raises
    ------
    CorpusError
        No frame with every reference visible (the message names the files), or a
        named frame that is out of range or hides a reference.
    """
    if not trials:
        raise CorpusError("no take given to build the reference from")
    lay = layout.for_pattern(pattern)
    files = ", ".join(Path(t.path).name for t in trials)
    groups: dict[str, RefGroup | None] = {}
    origin: dict[str, int] = {}
    for group, role in (("head", "head_ref"), ("neck", "neck_ref")):
        names = lay.names_with_role(role)
        if not names:
            if group == "head":
                raise CorpusError(
                    f"layout {layout.name!r} has no head references in pattern {pattern!r}"
                )
            groups[group] = None
            continue
        start = (0, 0)
        if frame is not None:
            n0 = trials[0].points.shape[0]
            if not 0 <= frame < n0:
                raise CorpusError(
                    f"reference frame {frame} is outside the take (0..{n0 - 1})",
                    path=trials[0].path,
                )
            start = (0, frame)
        found = find_reference_frame(trials, names, start=start)
        if group == "head" and frame is not None and found != (0, frame):
            raise CorpusError(
                f"reference frame {frame}: not every head reference is visible",
                path=trials[0].path,
            )
        if found is None:
            raise CorpusError(
                f"no frame with every {group} reference visible ({', '.join(names)}) "
                f"in {files}"
            )
        ti, fi = found
        groups[group] = register_group(
            trials[ti], fi, names, lay.template(names), min_singular_mm=min_singular_mm
        )
        origin[group] = ti

    head = groups["head"]
    assert head is not None
    draft = ReferencePose(
        speaker=speaker,
        pattern=pattern,
        layout=layout.name,
        head=head,
        neck=groups["neck"],
        rest_markers=lay.names,
        rest_mm=np.full((len(lay.names), 3), np.nan),
        rest_frames={},
    )
    config = NormalizeConfig(method="rigid", max_gap_s=0.0, min_singular_mm=min_singular_mm)
    rest = np.full((len(lay.names), 3), np.nan)
    rest_frames: dict[str, int] = {}
    neck_roles = ("neck_ref", "neck")
    for group, ti in sorted(origin.items()):
        trial = trials[ti]
        cols = marker_columns(trial, lay.names)
        rows = _strided(trial.points.shape[0])
        points = np.asarray(trial.points[rows][:, cols, :], dtype=np.float64)
        clip = normalize_points(points, lay, draft, config)
        in_group = np.array(
            [(m.role in neck_roles) == (group == "neck") for m in lay.markers], dtype=bool
        )
        track = clip.neck if group == "neck" else clip.head
        assert track is not None
        ok = track.valid
        rest_frames[group] = int(ok.sum())
        if ok.any():
            with warnings.catch_warnings():  # all-NaN columns: a marker never seen
                warnings.simplefilter("ignore", RuntimeWarning)
                rest[in_group] = np.nanmedian(clip.points_mm[ok][:, in_group, :], axis=0)
    return ReferencePose(
        speaker=speaker,
        pattern=pattern,
        layout=layout.name,
        head=head,
        neck=groups["neck"],
        rest_markers=lay.names,
        rest_mm=rest,
        rest_frames=rest_frames,
    )


# --------------------------------------------------------------------------------------
# JSON
