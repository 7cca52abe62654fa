"""The reference pose of a speaker and pattern, and the head (and neck) frame it defines.

Why this module exists
----------------------
Every mocap frame of every utterance of one speaker and pattern is mapped into *one*
reference pose, so that utterances are comparable; and the reference pose itself is
registered once onto the layout's template, so that speakers are comparable too and the
output frame has meaningful axes (the *head frame*, below).

How the reference is chosen and built (``corpus-tools reference``):

1. The takes are read in the order given; the reference frame is the first frame of the
   first take in which every head reference (4 forehead, 2 temple, 2 nose; only the 4
   forehead markers in the ``forehead`` pattern) is visible, unless a frame is named.
   The neck is treated separately: the first frame with all 4 neck references visible.
2. The reference pose is refined: every frame of that take with a valid rigid fit is
   mapped onto the chosen frame's references and the mapped references are averaged
   (one Procrustes pass). This keeps the chosen frame's placement but removes its 0.2 mm
   marker noise from the shape every later frame is fitted to.
3. One rigid fit (no scale) registers the refined reference pose onto the template
   positions of the same references: the *reference -> template* transform. Its
   residual (``template_rms_mm``) says how far this speaker's marker placement is from
   the template.
4. Rest positions: the take is normalized (rigid, as
:mod:`corpus_tools.headmotion.normalize`
   does) and every marker's median position over the valid frames is stored (head frame;
   neck markers in the neck frame). Face mapping uses it as the neutral face.

The head frame
--------------
The template frame of the layout (:mod:`corpus_tools.session.layout`): origin at the
midpoint of the two temple markers, +x to the speaker's left, +y up, +z forward (out of the
face), millimetres. A marker of a speaker whose head matches the template sits, at rest, at
its layout position. The *neck frame* is the same template frame registered on the 4 neck
references instead (it moves with the torso, not the head).

The JSON file
-------------
``{"format": "corpus-tools/reference", "version": 1, "speaker", "pattern", "layout",
"head": GROUP, "neck": GROUP | null, "rest": {"frames": {"head": n, "neck": n},
"markers": {name: [x, y, z] | null}}}`` with ``GROUP = {"markers": [...], "source_file",
"frame_index", "frame_lab_mm", "pose_lab_mm", "to_head": {"rotation", "translation_mm"},
"template_rms_mm", "n_frames_averaged"}`` (lab = the mocap system's coordinates, mm).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from corpus_tools.atomic import write_text_atomic
from corpus_tools.errors import CorpusError
from corpus_tools.headmotion import rigid
from corpus_tools.textio import read_json

__all__ = [
    "FORMAT",
    "MAX_REST_FRAMES",
    "MarkerTrial",
    "RefGroup",
    "ReferencePose",
    "find_reference_frame",
    "load_reference",
    "register_group",
    "save_reference",
]

FORMAT = "corpus-tools/reference"
VERSION = 1
MAX_REST_FRAMES = 20000
"""Rest medians use at most this many frames (evenly strided) to bound memory."""


class MarkerTrial(Protocol):
    """What the reference needs of a mocap trial (``corpus_tools.io.c3d.MocapTrial``)."""

    @property
    def path(self) -> str: ...

    @property
    def labels(self) -> tuple[str, ...]: ...

    @property
    def points(self) -> np.ndarray: ...


@dataclass(frozen=True)
class RefGroup:
    """The reference pose of one group of references (head or neck).

    Attributes
    ----------
    markers
        Reference marker names, layout order.
    source_file
        File name (no directory) of the take holding the reference frame.
    frame_index
        0-based mocap frame of that take.
    frame_lab_mm
        ``(n_refs, 3)`` lab mm: the references as seen in that frame.
    pose_lab_mm
        ``(n_refs, 3)`` lab mm: the refined reference pose (what frames are fitted to).
    to_head_rotation, to_head_translation_mm
        ``(3, 3)``, ``(3,)``: rigid reference pose -> template (head or neck) frame.
    template_rms_mm
        Residual of that registration, mm.
    n_frames_averaged
        Frames averaged into ``pose_lab_mm``.
    """

    markers: tuple[str, ...]
    source_file: str
    frame_index: int
    frame_lab_mm: np.ndarray
    pose_lab_mm: np.ndarray
    to_head_rotation: np.ndarray
    to_head_translation_mm: np.ndarray
    template_rms_mm: float
    n_frames_averaged: int

    @property
    def pose_head_mm(self) -> np.ndarray:
        """``(n_refs, 3)``: the reference pose expressed in the head (neck) frame, mm."""
        return rigid.apply_transform(
            self.to_head_rotation, self.to_head_translation_mm, self.pose_lab_mm
        )


@dataclass(frozen=True)
class ReferencePose:
    """Reference pose, head/neck frames and rest positions of one speaker and pattern.

    Attributes
    ----------
    speaker, pattern, layout
        What it was built for (``layout`` is the layout's name, e.g. ``"atr137"``).
    head
        Head references' group.
    neck
        Neck references' group (None when the pattern has no neck references).
    rest_markers
        Marker names, layout order.
    rest_mm
        ``(n_markers, 3)`` median rest position, mm, head frame (neck markers: neck
        frame); NaN for a marker never seen in a valid frame.
    rest_frames
        ``{"head": n, "neck": n}`` frames the medians were taken over.
    """

    speaker: str
    pattern: str
    layout: str
    head: RefGroup
    neck: RefGroup | None
    rest_markers: tuple[str, ...]
    rest_mm: np.ndarray
    rest_frames: dict[str, int]


# --------------------------------------------------------------------------------------
# finding and building


def find_reference_frame(
    trials: Sequence[MarkerTrial], names: Sequence[str], *, start: tuple[int, int] = (0, 0)
) -> tuple[int, int] | None:
    """First ``(trial index, frame)`` at or after ``start`` with every ``names`` visible.

    Trials are searched in order; ``None`` if no frame qualifies.
    """
    t0, f0 = start
    for ti in range(t0, len(trials)):
        trial = trials[ti]
        cols = marker_columns(trial, names)
        visible = np.isfinite(trial.points[:, cols, :]).all(axis=(1, 2))
        if ti == t0:
            visible[: max(0, f0)] = False
        hits = np.flatnonzero(visible)
        if hits.size:
            return ti, int(hits[0])
    return None


def marker_columns(trial: MarkerTrial, names: Sequence[str]) -> list[int]:
    index = {label: i for i, label in enumerate(trial.labels)}
    missing = [n for n in names if n not in index]
    if missing:
        raise CorpusError(
            f"marker(s) {', '.join(missing)} not in the trial", path=trial.path
        )
    return [index[n] for n in names]


def register_group(
    trial: MarkerTrial,
    frame_index: int,
    names: Sequence[str],
    template_mm: np.ndarray,
    *,
    min_singular_mm: float = 5.0,
) -> RefGroup:
    """Build one reference group from the frame ``frame_index`` of ``trial``.

    Refines the frame's references by averaging the take's rigidly registered frames
    (one Procrustes pass) and registers the result rigidly onto ``template_mm``
    (``(n_refs, 3)`` mm, same order as ``names``).
    """
    cols = marker_columns(trial, names)
    refs = np.asarray(trial.points[:, cols, :], dtype=np.float64)
    frame = refs[frame_index]
    if not np.isfinite(frame).all():
        hidden = [
            n for n, ok in zip(names, np.isfinite(frame).all(axis=1), strict=True) if not ok
        ]
        raise CorpusError(
            f"reference frame {frame_index}: reference marker(s) {', '.join(hidden)} "
            "not visible",
            path=trial.path,
        )
    fit = rigid.fit_frames(refs, frame, method="rigid", min_singular_mm=min_singular_mm)
    ok = fit.valid
    mapped = rigid.apply_transform(fit.linear[ok], fit.translation_mm[ok], refs[ok])
    pose = np.nanmean(mapped, axis=0) if ok.any() else frame.copy()
    pose = np.where(np.isfinite(pose), pose, frame)
    rot, trans = rigid.fit_rigid(pose[None], template_mm)
    to_head = (rot[0], trans[0])
    resid = rigid.apply_transform(*to_head, pose) - template_mm
    rms = float(np.sqrt(np.mean(np.sum(resid**2, axis=1))))
    return RefGroup(
        markers=tuple(names),
        source_file=Path(trial.path).name,
        frame_index=int(frame_index),
        frame_lab_mm=frame.copy(),
        pose_lab_mm=pose,
        to_head_rotation=to_head[0],
        to_head_translation_mm=to_head[1],
        template_rms_mm=rms,
        n_frames_averaged=int(ok.sum()),
    )


def _floats(a: np.ndarray) -> Any:
    return [_floats(x) for x in a] if np.ndim(a) else float(a)


def _group_to_json(g: RefGroup) -> dict[str, Any]:
    return {
        "markers": list(g.markers),
        "source_file": g.source_file,
        "frame_index": g.frame_index,
        "frame_lab_mm": _floats(g.frame_lab_mm),
        "pose_lab_mm": _floats(g.pose_lab_mm),
        "to_head": {
            "rotation": _floats(g.to_head_rotation),
            "translation_mm": _floats(g.to_head_translation_mm),
        },
        "template_rms_mm": g.template_rms_mm,
        "n_frames_averaged": g.n_frames_averaged,
    }


def reference_to_json(ref: ReferencePose) -> str:
    """Serialise deterministically (fixed key order, full float precision)."""
    doc = {
        "format": FORMAT,
        "version": VERSION,
        "speaker": ref.speaker,
        "pattern": ref.pattern,
        "layout": ref.layout,
        "head": _group_to_json(ref.head),
        "neck": None if ref.neck is None else _group_to_json(ref.neck),
        "rest": {
            "frames": dict(sorted(ref.rest_frames.items())),
            "markers": {
                name: (_floats(xyz) if np.isfinite(xyz).all() else None)
                for name, xyz in zip(ref.rest_markers, ref.rest_mm, strict=True)
            },
        },
    }
    return json.dumps(doc, indent=1, allow_nan=False) + "\n"


def save_reference(ref: ReferencePose, path: str | os.PathLike[str]) -> None:
    """Write the reference JSON atomically."""
    write_text_atomic(path, reference_to_json(ref))


def _array(value: Any, shape: tuple[int, ...], what: str, path: Any) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise CorpusError(f"{what} is not numeric", path=path) from None
    if arr.shape != shape or not np.isfinite(arr).all():
        raise CorpusError(f"{what} must be finite with shape {shape}", path=path)
    return arr


def _group_from_json(doc: Any, what: str, path: Any) -> RefGroup:
    try:
        names = tuple(str(n) for n in doc["markers"])
        n = len(names)
        rotation = _array(
            doc["to_head"]["rotation"], (3, 3), f"{what}.to_head.rotation", path
        )
        if not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-9) or not (
            np.linalg.det(rotation) > 0
        ):
            raise CorpusError(f"{what}.to_head.rotation is not a rotation", path=path)
        return RefGroup(
            markers=names,
            source_file=str(doc["source_file"]),
            frame_index=int(doc["frame_index"]),
            frame_lab_mm=_array(doc["frame_lab_mm"], (n, 3), f"{what}.frame_lab_mm", path),
            pose_lab_mm=_array(doc["pose_lab_mm"], (n, 3), f"{what}.pose_lab_mm", path),
            to_head_rotation=rotation,
            to_head_translation_mm=_array(
                doc["to_head"]["translation_mm"],
                (3,),
                f"{what}.to_head.translation_mm",
                path,
            ),
            template_rms_mm=float(doc["template_rms_mm"]),
            n_frames_averaged=int(doc["n_frames_averaged"]),
        )
    except (KeyError, TypeError) as exc:
        raise CorpusError(f"{what}: missing or malformed entry {exc}", path=path) from None


def load_reference(path: str | os.PathLike[str]) -> ReferencePose:
    """Read a reference JSON written by :func:`save_reference` (CorpusError if bad)."""
    doc = read_json(path, "reference")
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise CorpusError(f"not a reference file (format must be {FORMAT!r})", path=path)
    if doc.get("version") != VERSION:
        raise CorpusError(
            f"unsupported reference version {doc.get('version')!r}", path=path
        )
    try:
        head = _group_from_json(doc["head"], "head", path)
        neck = None if doc["neck"] is None else _group_from_json(doc["neck"], "neck", path)
        rest_doc = doc["rest"]["markers"]
        names = tuple(rest_doc)
        rest = np.array(
            [
                [math.nan] * 3
                if rest_doc[n] is None
                else _array(rest_doc[n], (3,), n, path)
                for n in names
            ],
            dtype=np.float64,
        ).reshape(len(names), 3)
        frames = {str(k): int(v) for k, v in doc["rest"]["frames"].items()}
        return ReferencePose(
            speaker=str(doc["speaker"]),
            pattern=str(doc["pattern"]),
            layout=str(doc["layout"]),
            head=head,
            neck=neck,
            rest_markers=names,
            rest_mm=rest,
            rest_frames=frames,
        )
    except (KeyError, TypeError, AttributeError) as exc:
        raise CorpusError(f"missing or malformed entry {exc}", path=path) from None
