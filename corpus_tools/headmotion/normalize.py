"""Normalize one utterance's markers: head motion removed, neck in its own frame, head pose.

Why this module exists
----------------------
A mocap clip holds the face markers in lab coordinates, where every head movement moves
every marker. Speech research wants the face's own motion: this stage maps every frame
into the speaker's reference pose (:mod:`corpus_tools.headmotion.reference`), fills short
gaps in that frame, and keeps the head's motion as a separate product (the head pose).

Per clip (all frames at once, no per-frame Python loop):

1. fit, per mocap frame, the transform that carries the visible head references onto
   the reference pose (rigid by default, the paper's 12-parameter affine on request;
   :mod:`corpus_tools.headmotion.rigid`); a frame whose references are too few or too badly
   spread (or, optionally, fit too badly) is *invalid*: its markers are NaN and ``valid``
   false, never guessed;
2. compose with the reference -> template registration: the result maps lab
   coordinates into the head frame; its inverse is the head pose;
3. smooth the head pose in time (Gaussian-weighted local quadratic, sigma
   ``pose_smooth_s``, default 0.02 s): a single-frame fit with 0.2 mm marker noise knows
   the head rotation to about 0.17 degree only; the smoothed pose is within 1 % of the
   true motion up to about 4 Hz and halves that jitter. ``pose_smooth_s = 0`` gives the
   raw per-frame fits;
4. map the head references and face markers through it; the neck references and neck
   markers likewise through the neck's own fit (4 neck references, neck frame);
5. fill gaps of at most ``max_gap_s`` by spline in the head (neck) frame
   (:mod:`corpus_tools.headmotion.gapfill`).

Data card: the ``markers`` and ``headpose`` tables
--------------------------------------------------
*Units*: millimetres and seconds. *Time*: ``time_s = frame * 1001 / 120000`` from the
clip start: the Vicon is genlocked at 4 frames per NTSC video frame, so a mocap frame
lasts 1001/120000 s (119.88 Hz, although the C3D header says 120). ``frame`` is the
0-based mocap frame within the clip.

*Head frame* (``markers`` rows of every region except ``neck``): the layout's template
frame, origin at the midpoint of the two temple markers, +x towards the speaker's left,
+y up, +z forward (out of the face). The speaker's reference pose is registered onto the
template by one rigid fit, so a marker at rest sits near its layout position and
utterances and speakers share axes. *Neck frame* (``region == "neck"``: the neck
references and neck markers): the same template frame, registered on the 4 neck
references (it follows the torso; neck markers move in it with the neck's own motion).

``markers``: one row per (frame, marker), ordered by frame then layout order.
``filled``: the sample was a short gap filled by cubic spline in that frame.
``valid``: the fit of that frame is valid and the sample is observed or filled;
otherwise ``x, y, z`` are NaN.

``headpose``: one row per frame. ``qw, qx, qy, qz`` (``qw >= 0``) and ``tx, ty, tz`` give
the head pose as ``lab = R(q) @ head + t``: ``R`` rotates head-frame vectors into the lab
(the mocap system's coordinates), ``t`` is the head-frame origin in the lab, mm. ``rms_mm``
is the RMS distance between the frame's visible references and the reference pose mapped
through that (smoothed) pose; ``n_refs`` the references used; ``valid`` whether the frame
could be fitted. ``neck_*``: the same for the neck frame (NaN / 0 / false in the
``forehead`` pattern, which has no neck references). With the affine method the quaternion
is the rotation nearest (polar decomposition) to the affine linear part, and ``t`` is its
translation.

Forehead pattern: only the 4 forehead markers exist; they are the head references and
the product is the head pose (no ``markers`` file).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from corpus_tools.checks import check_option
from corpus_tools.errors import CorpusError
from corpus_tools.headmotion import gapfill, rigid
from corpus_tools.headmotion.reference import ReferencePose, RefGroup
from corpus_tools.session.layout import Layout
from corpus_tools.timecode import MOCAP_FRAME_PERIOD_S

__all__ = [
    "NormalizeConfig",
    "NormalizedClip",
    "PoseTrack",
    "UtteranceSummary",
    "frame_times_s",
    "normalize_points",
    "normalize_trial",
    "write_products",
]

_HEAD_ROLES = ("head_ref", "face")
_NECK_ROLES = ("neck_ref", "neck")


def frame_times_s(n_frames: int, subframes_per_frame: int = 4) -> np.ndarray:
    """``(n_frames,)`` times from the clip start, s: ``k * 1001 / (30000 * spf)``."""
    return np.arange(n_frames, dtype=np.float64) * (1001 / (30000 * subframes_per_frame))


@dataclass(frozen=True)
class NormalizeConfig:
    """Parameters of the normalize stage.

    Attributes
    ----------
    method
        ``"rigid"`` (Kabsch, default) or ``"affine"`` (12 parameters, ATR 2004).
    max_gap_s
        Longest gap filled by spline, s (0 = no filling).
    min_singular_mm
        Conditioning bound on the centred references' singular value (``s2`` rigid,
        ``s3`` affine), mm.
    min_refs
        Fewest references a frame must show (None: 3 rigid, 4 affine).
    max_rms_mm
        If set, frames whose fit residual exceeds it are invalid.
    pose_smooth_s
        Gaussian sigma of the pose smoothing, s (0 = per-frame fits as they are).
    """

    method: str = "rigid"
    max_gap_s: float = 0.1
    min_singular_mm: float = 5.0
    min_refs: int | None = None
    max_rms_mm: float | None = None
    pose_smooth_s: float = 0.02

    def __post_init__(self) -> None:
        check_option("normalization method", self.method, rigid.METHODS)
        floor = rigid.MIN_REFS[self.method]
        if self.min_refs is not None and self.min_refs < floor:
            raise CorpusError(
                f"min_refs {self.min_refs} is below {floor}, the fewest a {self.method} "
                "fit can use"
            )
        for name in ("max_gap_s", "min_singular_mm", "pose_smooth_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise CorpusError(f"{name} must be a finite number >= 0, got {value!r}")
        if self.max_rms_mm is not None and not self.max_rms_mm > 0:
            raise CorpusError(f"max_rms_mm must be > 0, got {self.max_rms_mm!r}")


@dataclass(frozen=True)
class PoseTrack:
    """The fit of one reference group (head or neck) in every frame of a clip.

    Attributes
    ----------
    to_frame_linear, to_frame_translation_mm
        ``(F, 3, 3)``, ``(F, 3)``: lab -> head (neck) frame; NaN where invalid.
    rotation
        ``(F, 3, 3)``: head (neck) frame -> lab rotation (nearest rotation for affine).
    translation_mm
        ``(F, 3)``: the frame's origin in the lab, mm.
    rms_mm
        ``(F,)`` reference residual of the final pose, mm.
    n_refs
        ``(F,)`` visible references.
    reason
        ``(F,)`` int8 codes into :data:`corpus_tools.headmotion.rigid.REASONS` (0 = valid).
    """

    to_frame_linear: np.ndarray
    to_frame_translation_mm: np.ndarray
    rotation: np.ndarray
    translation_mm: np.ndarray
    rms_mm: np.ndarray
    n_refs: np.ndarray
    reason: np.ndarray

    @property
    def valid(self) -> np.ndarray:
        """``(F,)`` bool."""
        return self.reason == 0

    @property
    def quaternion_wxyz(self) -> np.ndarray:
        """``(F, 4)`` of :attr:`rotation`, ``w >= 0``; NaN where invalid."""
        return rigid.quaternion_wxyz(self.rotation)

    def reason_counts(self) -> dict[str, int]:
        """``{reason: frames}`` of the invalid frames."""
        return rigid.count_reasons(self.reason)


@dataclass(frozen=True)
class UtteranceSummary:
    """Per-utterance figures merged into the utterance index by the release stage.

    Attributes
    ----------
    norm_rms_mm, norm_rms_max_mm
        Median and largest per-frame head fit residual over valid frames, mm (None: no
        valid frame).
    invalid_frames, invalid_reasons
        Frames whose head fit is invalid, and why.
    gap_fraction
        Face-marker samples missing before filling (occluded, or in an invalid frame),
        as a fraction of all face-marker samples (None without face markers).
    filled_fraction
        Face-marker samples filled by spline, same denominator.
    """

    utterance_id: str
    norm_method: str
    norm_rms_mm: float | None
    norm_rms_max_mm: float | None
    invalid_frames: int
    invalid_reasons: dict[str, int]
    gap_fraction: float | None
    filled_fraction: float | None
    n_mocap_frames: int
    neck_rms_mm: float | None = None
    neck_invalid_frames: int | None = None
    neck_invalid_reasons: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict with a fixed key order and rounded floats."""

        def r(x: float | None, nd: int) -> float | None:
            return None if x is None else round(float(x), nd)

        return {
            "utterance_id": self.utterance_id,
            "norm_method": self.norm_method,
            "norm_rms_mm": r(self.norm_rms_mm, 5),
            "norm_rms_max_mm": r(self.norm_rms_max_mm, 5),
            "invalid_frames": self.invalid_frames,
            "invalid_reasons": dict(self.invalid_reasons),
            "gap_fraction": r(self.gap_fraction, 7),
            "filled_fraction": r(self.filled_fraction, 7),
            "n_mocap_frames": self.n_mocap_frames,
            "neck_rms_mm": r(self.neck_rms_mm, 5),
            "neck_invalid_frames": self.neck_invalid_frames,
            "neck_invalid_reasons": dict(self.neck_invalid_reasons),
        }


@dataclass(frozen=True)
class NormalizedClip:
    """One normalized utterance.

    Attributes
    ----------
    utterance_id
        ``<speaker>-<pattern>-<item>``.
    markers, regions, roles
        The pattern's markers in layout order.
    time_s
        ``(F,)`` s from the clip start.
    points_mm
        ``(F, M, 3)`` float64 mm: head frame (neck roles: neck frame); NaN = not valid.
    filled, valid
        ``(F, M)`` bool.
    head, neck
        The fits (``neck`` None without neck references).
    summary
        Figures for the utterance index.
    """

    utterance_id: str
    markers: tuple[str, ...]
    regions: tuple[str, ...]
    roles: tuple[str, ...]
    time_s: np.ndarray
    points_mm: np.ndarray
    filled: np.ndarray
    valid: np.ndarray
    head: PoseTrack
    neck: PoseTrack | None
    summary: UtteranceSummary


def _track(refs_lab: np.ndarray, group: RefGroup, config: NormalizeConfig) -> PoseTrack:
    """Fit a group's references in every frame and derive lab <-> frame transforms."""
    n = refs_lab.shape[0]
    fit = rigid.fit_frames(
        refs_lab,
        group.pose_lab_mm,
        method=config.method,  # type: ignore[arg-type]
        min_refs=config.min_refs,
        min_singular_mm=config.min_singular_mm,
        max_rms_mm=config.max_rms_mm,
    )
    reason = fit.reason.copy()
    ok = fit.valid
    to_head = (group.to_head_rotation, group.to_head_translation_mm)
    # lab -> reference pose -> head frame, then its inverse: the pose (head -> lab)
    pose_lin = np.full((n, 3, 3), np.nan)
    pose_t = np.full((n, 3), np.nan)
    if ok.any():
        lin, t = rigid.compose(to_head, (fit.linear[ok], fit.translation_mm[ok]))
        pose_lin[ok], pose_t[ok] = rigid.invert(lin, t)
    sigma = config.pose_smooth_s / MOCAP_FRAME_PERIOD_S
    rigid_method = config.method == "rigid"
    pose_lin, pose_t = rigid.smooth_transforms(
        pose_lin, pose_t, ok, sigma, rotation=rigid_method
    )
    to_lin = np.full((n, 3, 3), np.nan)
    to_t = np.full((n, 3), np.nan)
    if ok.any():
        to_lin[ok], to_t[ok] = rigid.invert(pose_lin[ok], pose_t[ok])
    # residual of the final pose against the reference pose (in the head frame: the
    # reference -> head registration is rigid, so distances are the same)
    mapped = rigid.apply_transform(to_lin, to_t, refs_lab)
    sq = np.sum((mapped - group.pose_head_mm) ** 2, axis=-1)
    seen = np.isfinite(sq)
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.sqrt(np.where(seen, sq, 0.0).sum(axis=1) / seen.sum(axis=1))
    rms[~ok] = np.nan
    if config.max_rms_mm is not None:
        worse = ok & ~(rms <= config.max_rms_mm)
        reason[worse] = rigid.REASONS.index("residual_too_high")
        for arr in (to_lin, to_t, pose_lin, pose_t):
            arr[worse] = np.nan
        rms[worse] = np.nan
    rotation = pose_lin if rigid_method else np.full_like(pose_lin, np.nan)
    if not rigid_method:
        good = reason == 0
        rotation[good] = rigid.nearest_rotation(pose_lin[good])
    return PoseTrack(
        to_frame_linear=to_lin,
        to_frame_translation_mm=to_t,
        rotation=rotation,
        translation_mm=pose_t,
        rms_mm=rms,
        n_refs=fit.n_refs,
        reason=reason,
    )


def _median_max(values: np.ndarray) -> tuple[float | None, float | None]:
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return None, None
    return float(np.median(finite)), float(finite.max())


def normalize_points(
    points: np.ndarray,
    layout: Layout,
    reference: ReferencePose,
    config: NormalizeConfig | None = None,
    *,
    utterance_id: str = "",
    subframes_per_frame: int = 4,
) -> NormalizedClip:
    """Normalize one clip given as an array.

    Parameters
    ----------
    points
        ``(n_frames, n_markers, 3)`` lab mm, NaN = occluded; columns are
        ``layout.names`` (the pattern's markers in layout order).
    layout
        The pattern's layout (``Layout.for_pattern``).
    reference
        The speaker and pattern's reference (:mod:`corpus_tools.headmotion.reference`).
    config
        Stage parameters (defaults: rigid, 0.1 s gaps, 5 mm conditioning bound).
    utterance_id
        Recorded in the summary.
    subframes_per_frame
        Mocap frames per video frame (4), for ``time_s``.

    Returns
    -------
    NormalizedClip
    """
    config = config or NormalizeConfig()
    points = np.asarray(points, dtype=np.float64)
    names = layout.names
    if points.ndim != 3 or points.shape[1:] != (len(names), 3):
        raise ValueError(
            f"points must have shape (n_frames, {len(names)}, 3), got {points.shape}"
        )
    n_frames = points.shape[0]
    roles = tuple(m.role for m in layout.markers)
    index = {n: i for i, n in enumerate(names)}
    out = np.full(points.shape, np.nan)
    filled = np.zeros((n_frames, len(names)), dtype=bool)
    valid = np.zeros((n_frames, len(names)), dtype=bool)
    tracks: dict[str, PoseTrack | None] = {"head": None, "neck": None}
    frame_period = 1001 / (30000 * subframes_per_frame)
    max_fill = gapfill.max_gap_frames(config.max_gap_s, frame_period)
    for key, group, group_roles in (
        ("head", reference.head, _HEAD_ROLES),
        ("neck", reference.neck, _NECK_ROLES),
    ):
        cols = np.array(
            [i for i, r in enumerate(roles) if r in group_roles], dtype=np.int64
        )
        if group is None:
            if cols.size:
                raise CorpusError(
                    f"the reference has no {key} references but the pattern has {key} "
                    "markers (reference built for another pattern?)"
                )
            continue
        missing = [n for n in group.markers if n not in index]
        if missing:
            raise CorpusError(
                f"reference {key} marker(s) {', '.join(missing)} are not in pattern "
                f"{reference.pattern!r} of the layout"
            )
        refs = points[:, [index[n] for n in group.markers], :]
        track = _track(refs, group, config)
        tracks[key] = track
        mapped = rigid.apply_transform(
            track.to_frame_linear, track.to_frame_translation_mm, points[:, cols, :]
        )
        if max_fill:
            mapped, was_filled = gapfill.fill_gaps(mapped, max_fill, blocked=~track.valid)
        else:
            was_filled = np.zeros(mapped.shape[:2], dtype=bool)
        out[:, cols] = mapped
        filled[:, cols] = was_filled
        valid[:, cols] = np.isfinite(mapped).all(axis=-1)
    head = tracks["head"]
    if head is None:
        raise CorpusError("the reference has no head references")
    face = np.array([r == "face" for r in roles], dtype=bool)
    n_face = int(face.sum()) * n_frames
    if n_face:
        before = int((~valid[:, face]).sum() + filled[:, face].sum())
        gap_fraction: float | None = before / n_face
        filled_fraction: float | None = float(filled[:, face].sum()) / n_face
    else:
        gap_fraction = filled_fraction = None
    rms, rms_max = _median_max(head.rms_mm)
    neck = tracks["neck"]
    summary = UtteranceSummary(
        utterance_id=utterance_id,
        norm_method=config.method,
        norm_rms_mm=rms,
        norm_rms_max_mm=rms_max,
        invalid_frames=int((~head.valid).sum()),
        invalid_reasons=head.reason_counts(),
        gap_fraction=gap_fraction,
        filled_fraction=filled_fraction,
        n_mocap_frames=n_frames,
        neck_rms_mm=None if neck is None else _median_max(neck.rms_mm)[0],
        neck_invalid_frames=None if neck is None else int((~neck.valid).sum()),
        neck_invalid_reasons={} if neck is None else neck.reason_counts(),
    )
    return NormalizedClip(
        utterance_id=utterance_id,
        markers=names,
        regions=tuple(m.region for m in layout.markers),
        roles=roles,
        time_s=frame_times_s(n_frames, subframes_per_frame),
        points_mm=out,
        filled=filled,
        valid=valid,
        head=head,
        neck=neck,
        summary=summary,
    )


def normalize_trial(
    path: str | os.PathLike[str],
    layout: Layout,
    reference: ReferencePose,
    config: NormalizeConfig | None = None,
    *,
    utterance_id: str,
) -> NormalizedClip:
    """Read a per-utterance C3D segment and normalize it.

    ``layout`` is the pattern's layout; the clip must carry every one of its markers
    (CorpusError naming the file otherwise).
    """
    from corpus_tools.io.c3d import read_c3d

    trial = read_c3d(path, marker_names=layout.names)
    if trial.n_frames == 0:
        raise CorpusError("the clip holds no mocap frames", path=path)
    spf = trial.subframes_per_frame or 4
    try:
        return normalize_points(
            trial.points,
            layout,
            reference,
            config,
            utterance_id=utterance_id,
            subframes_per_frame=spf,
        )
    except CorpusError as exc:
        raise CorpusError(exc.message, path=path, item=exc.item) from None


def write_products(
    clip: NormalizedClip,
    markers_path: str | os.PathLike[str] | None,
    headpose_path: str | os.PathLike[str],
) -> None:
    """Write the ``markers`` (unless None) and ``headpose`` Parquet files atomically."""
    from corpus_tools import products as tables

    if markers_path is not None:
        tables.write_table(
            tables.markers_table(
                clip.utterance_id,
                clip.markers,
                clip.regions,
                clip.points_mm,
                clip.filled,
                clip.valid,
                clip.time_s,
            ),
            markers_path,
        )
    neck = None
    if clip.neck is not None:
        n = clip.neck
        neck = (n.quaternion_wxyz, n.translation_mm, n.rms_mm, n.n_refs, n.valid)
    h = clip.head
    tables.write_table(
        tables.headpose_table(
            clip.utterance_id,
            clip.time_s,
            h.quaternion_wxyz,
            h.translation_mm,
            h.rms_mm,
            h.n_refs,
            h.valid,
            neck=neck,
        ),
        headpose_path,
    )
