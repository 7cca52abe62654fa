"""QC tables of one speaker and pattern: the numbers the ``snakemake --report`` shows.

Why this module exists
----------------------
A corpus build runs for hours and writes thousands of files; a reviewer should not read
logs to learn whether it can be trusted. This module turns the stages' own products into
small tables a person reads in a browser (rendered by :mod:`corpus_tools.qc.figures`):

* **sync**: per take the fitted offset and drift of the DAT against the video, their
  standard errors, the residual and how many windows were used and rejected
  (from the sync JSON files, :class:`corpus_tools.sync.SyncResult`);
* **normalization**: per utterance the head-fit residual (median and maximum), the
  invalid frames and why, the gap and filled fractions and, on face patterns, the face
  clip's reconstruction error (from the per-take record JSON files);
* **gaps**: per marker region the occlusions as recorded (runs of NaN in the clip C3D,
  lab coordinates) against what normalization made of them (``filled`` and ``valid`` in
  the markers Parquet): how many gaps, how long, how much was filled and how much stays
  missing;
* **head motion and trajectories**: for one utterance (by default the one whose head
  moved most), the head pose relative to its first valid frame and a few marker
  trajectories before and after head-motion removal.

Everything here is a pure function of its inputs: same files, same tables. Per-utterance
data are read one utterance at a time and reduced to additive counts
(:class:`GapCounts`), so memory does not grow with the session.

"Before" head-motion removal
----------------------------
Lab coordinates (the clip C3D) are in the mocap system's axes, the normalized markers in
the head frame (+x speaker's left, +y up, +z forward;
:mod:`corpus_tools.headmotion.normalize`). To compare like with like, the "before"
trajectory is the lab trajectory carried into the head frame by **one fixed transform**:
the head pose of the utterance's first valid frame (``head = R0^T (lab - t0)``). At that
frame before and after coincide; later, their difference is exactly the head's motion since
then, which normalization removed.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from corpus_tools.errors import CorpusError
from corpus_tools.headmotion.gapfill import find_gaps, max_gap_frames
from corpus_tools.session.layout import Layout
from corpus_tools.textio import read_json, read_records
from corpus_tools.timecode import MOCAP_FRAME_PERIOD_S

__all__ = [
    "TRAJECTORY_MARKERS",
    "GapCounts",
    "HeadMotion",
    "HeadPose",
    "SyncRow",
    "Trajectories",
    "UtteranceData",
    "UtteranceRow",
    "fillable_frames",
    "fixed_pose_head_frame",
    "head_motion_mm",
    "load_sync_rows",
    "load_utterance_rows",
    "merge_gap_counts",
    "pick_trajectory_markers",
    "pose_head_frame",
    "read_head_pose",
    "read_utterance",
    "region_gap_counts",
    "relative_head_motion",
    "trajectories",
]

TRAJECTORY_MARKERS: tuple[str, ...] = ("lip_lower_mid", "jaw_l_1", "cheek_l_07")
"""Default markers of the trajectory figure: lower lip, jaw, cheek (all on the speaker's
left or midline, so the half pattern has them too)."""

_FALLBACK_REGIONS = ("lip", "jaw", "cheek")


# ----------------------------------------------------------------------------- records


@dataclass(frozen=True)
class SyncRow:
    """The sync of one take, as the report table shows it.

    Attributes
    ----------
    take, dat
        Take and DAT tape names.
    offset_s, offset_se_s
        DAT time of the take's first DV frame and its standard error, s.
    drift_ppm, drift_se_ppm
        DAT clock rate error against the video clock and its standard error, ppm.
    residual_rms_ms
        RMS of the used windows' lags about the fitted line, ms.
    windows_used, windows_rejected
        Windows in the fit and windows left out.
    confidence
        Median peak-to-sidelobe ratio of the used windows.
    coarse_psr
        Peak-to-sidelobe ratio of the coarse position check (None if not measured).
    video_duration_s
        Length of the take's audio, s.
    jumps
        One line per jump of the take's lag line, in time order (:func:`jump_lines`):
        DAT jumps (a dropout, a pause of the deck) and DV timecode breaks; empty for a
        continuous take.
    tape_drift_ppm, drift_vs_tape_se, drift_flagged
        The take's tape (``corpus-tools tape-drift``): the tape's drift (ppm), how many
        of the take's own standard errors its drift lies from it, and whether that is
        beyond :data:`corpus_tools.sync.DISAGREE_SE` (None: no tape fit given).
    """

    take: str
    dat: str
    offset_s: float
    offset_se_s: float
    drift_ppm: float
    drift_se_ppm: float
    residual_rms_ms: float
    windows_used: int
    windows_rejected: int
    confidence: float
    coarse_psr: float | None
    video_duration_s: float
    jumps: tuple[str, ...] = ()
    tape_drift_ppm: float | None = None
    drift_vs_tape_se: float | None = None
    drift_flagged: bool | None = None

    @property
    def drift_over_take_ms(self) -> float:
        """How far the DAT clock walks over the take at that drift, ms."""
        return self.drift_ppm * 1e-6 * self.video_duration_s * 1e3


_SYNC_NUMBERS = (
    "offset_s",
    "offset_se_s",
    "drift_ppm",
    "drift_se_ppm",
    "residual_rms_ms",
    "confidence",
    "video_duration_s",
)


def _number(value: Any, key: str, path: Any, item: str | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise CorpusError(f"{key} must be a number, got {value!r}", path=path, item=item)
    return float(value)


def _count(value: Any, key: str, path: Any, item: str | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise CorpusError(
            f"{key} must be a count (integer >= 0), got {value!r}", path=path, item=item
        )
    return value


def jump_lines(data: dict[str, Any], path: Any) -> tuple[str, ...]:
    """The jumps of a sync result (``jumps``, ``runs``) as one line each, in time order.

    A DAT jump: ``DAT +50.00 ms at 3.4700 s (+-0.02 ms)`` (size, video time, the
    interval it is known to lie in). A timecode break: ``timecode break at DV frame 104
    (01:28:28;08), tape +333.68 ms, timecode off by 0.00 ms`` (the run after it, the
    lag line's step there, and how far the run lies from where the timecode puts it).
    """
    jumps = data.get("jumps") or []
    runs = {int(r["dv_first_frame"]): r for r in data.get("runs") or []}
    if not isinstance(jumps, list):
        raise CorpusError("jumps must be a list", path=path)
    out = []
    for j in jumps:
        t = _number(j.get("t_video_s"), "jumps: t_video_s", path)
        size_ms = _number(j.get("size_s"), "jumps: size_s", path) * 1e3
        if j.get("cause") == "timecode":
            frame = round(t * 30000 / 1001)
            run = runs.get(frame, {})
            error = run.get("timecode_error_ms")
            out.append(
                f"timecode break at DV frame {frame} ({run.get('tc_first', '?')}), tape "
                f"{size_ms:+.2f} ms"
                + ("" if error is None else f", timecode off by {float(error):.2f} ms")
            )
        else:
            within = _number(j.get("located_within_s"), "jumps: located_within_s", path)
            out.append(f"DAT {size_ms:+.2f} ms at {t:.4f} s (+-{within * 1e3:.2f} ms)")
    return tuple(out)


def load_sync_rows(paths: Iterable[str | os.PathLike[str]]) -> list[SyncRow]:
    """Read sync JSON files (``corpus-tools sync --out``), one row per take, by take.

    Raises
    ------
    CorpusError
        A file is missing, not JSON, lacks a field or holds a wrong type (naming the
        file and the field).
    """
    rows = []
    for path in paths:
        data = read_json(path, "sync")
        if not isinstance(data, dict):
            raise CorpusError("a sync file must hold a JSON object", path=path)
        missing = [
            k
            for k in ("take", "dat", *_SYNC_NUMBERS, "windows_used", "windows_rejected")
            if k not in data
        ]
        if missing:
            raise CorpusError(
                f"not a sync result: missing field(s) {', '.join(missing)}", path=path
            )
        numbers: dict[str, Any] = {k: _number(data[k], k, path) for k in _SYNC_NUMBERS}
        coarse = data.get("coarse_psr")
        rows.append(
            SyncRow(
                take=str(data["take"]),
                dat=str(data["dat"]),
                windows_used=_count(data["windows_used"], "windows_used", path),
                windows_rejected=_count(data["windows_rejected"], "windows_rejected", path),
                coarse_psr=None if coarse is None else _number(coarse, "coarse_psr", path),
                jumps=jump_lines(data, path),
                **numbers,
            )
        )
    return sorted(rows, key=lambda r: r.take)


def with_tape_fits(
    rows: Sequence[SyncRow], paths: Iterable[str | os.PathLike[str]]
) -> list[SyncRow]:
    """``rows`` with their tape's drift check from tape fits (``corpus-tools
    tape-drift --out``); a take on no given tape keeps None.

    Raises
    ------
    CorpusError
        A tape fit that is not JSON, lacks a field, or lists a take twice.
    """
    by_take: dict[str, tuple[float, dict[str, Any]]] = {}
    for path in paths:
        data = read_json(path, "tape fit")
        if not isinstance(data, dict) or not isinstance(data.get("takes"), list):
            raise CorpusError("not a tape fit: no list of takes", path=path)
        drift = _number(data.get("drift_ppm"), "drift_ppm", path)
        for t in data["takes"]:
            take = str(t.get("take"))
            if take in by_take:
                raise CorpusError(f"take {take!r} is in two tape fits", path=path)
            by_take[take] = (drift, t)
    out = []
    for r in rows:
        if r.take not in by_take:
            out.append(r)
            continue
        drift, t = by_take[r.take]
        out.append(
            replace(
                r,
                tape_drift_ppm=drift,
                drift_vs_tape_se=_number(
                    t.get("disagreement_se"), "disagreement_se", r.take
                ),
                drift_flagged=bool(t.get("flagged")),
            )
        )
    return out


@dataclass(frozen=True)
class UtteranceRow:
    """Normalization (and face-mapping) figures of one utterance.

    Attributes
    ----------
    utterance_id, item_id, take, category, tc_in
        Identity and place in the session (``category``/``tc_in`` None if unknown).
    n_mocap_frames
        Mocap frames of the clip.
    norm_rms_mm, norm_rms_max_mm
        Median and largest per-frame head-fit residual over valid frames, mm (None: no
        valid frame).
    invalid_frames
        Frames whose head fit is invalid.
    invalid_reasons
        ``((reason, frames), ...)`` sorted by reason.
    gap_fraction, filled_fraction
        Face-marker samples missing before filling / filled by spline, fractions (None
        without face markers).
    neck_rms_mm, neck_invalid_frames
        The neck fit's median residual (mm) and invalid frames (None without neck).
    face_recon_rms_mm, face_recon_max_mm, face_missing_fraction
        The face clip: ``.glb`` reconstruction error (mm) and the fraction of mapped
        vertex samples without motion (None without a facemap record).
    """

    utterance_id: str
    item_id: str
    take: str
    category: str | None
    tc_in: str | None
    n_mocap_frames: int
    norm_rms_mm: float | None
    norm_rms_max_mm: float | None
    invalid_frames: int
    invalid_reasons: tuple[tuple[str, int], ...]
    gap_fraction: float | None
    filled_fraction: float | None
    neck_rms_mm: float | None = None
    neck_invalid_frames: int | None = None
    face_recon_rms_mm: float | None = None
    face_recon_max_mm: float | None = None
    face_missing_fraction: float | None = None

    @property
    def invalid_fraction(self) -> float:
        """Invalid frames as a fraction of the clip's frames."""
        return self.invalid_frames / self.n_mocap_frames if self.n_mocap_frames else 0.0

    @property
    def reasons_text(self) -> str:
        """``"too_few_refs 3, ill_conditioned 1"`` (empty when every frame is valid)."""
        return ", ".join(f"{k} {v}" for k, v in self.invalid_reasons)


def _optional(entry: Mapping[str, Any], key: str, path: Any, uid: str) -> float | None:
    value = entry.get(key)
    return None if value is None else _number(value, key, path, uid)


def load_utterance_rows(paths: Iterable[str | os.PathLike[str]]) -> list[UtteranceRow]:
    """Merge per-take record files into one row per utterance, in recording order.

    ``paths`` are the ``segment``, ``normalize`` and (face patterns) ``facemap`` record
    files of every take (each a JSON list of per-utterance objects). Rows are sorted by
    take, then ``tc_in``, then id: the order they were spoken, so a trend over a
    session (a marker coming loose) shows in the figure.

    Raises
    ------
    CorpusError
        A file is missing or not JSON, an entry lacks ``utterance_id``, two files
        disagree on a value, an utterance lacks its segment or normalize record, or a
        field has a wrong type; the message names the file (or utterance) and field.
    """
    merged: dict[str, dict[str, Any]] = {}
    source: dict[tuple[str, str], str] = {}
    for path in paths:
        for entry in read_records(path):
            uid = entry["utterance_id"]
            row = merged.setdefault(uid, {})
            for key in sorted(entry):
                value = entry[key]
                if key in row and row[key] != value:
                    raise CorpusError(
                        f"records disagree on {key}: {row[key]!r} in "
                        f"{source[(uid, key)]}, {value!r} here",
                        path=path,
                        item=uid,
                    )
                row[key] = value
                source[(uid, key)] = str(path)
    rows = []
    for uid, rec in merged.items():
        where = source.get((uid, "utterance_id"))
        for key, stage in (("take", "segment"), ("norm_method", "normalize")):
            if key not in rec:
                raise CorpusError(
                    f"no {stage} record for this utterance (it is in {where})", item=uid
                )
        src = source[(uid, "norm_method")]
        reasons = rec.get("invalid_reasons") or {}
        if not isinstance(reasons, dict):
            raise CorpusError("invalid_reasons must be an object", path=src, item=uid)
        neck_invalid = rec.get("neck_invalid_frames")
        rows.append(
            UtteranceRow(
                utterance_id=uid,
                item_id=str(rec.get("item_id") or uid.rsplit("-", 1)[-1]),
                take=str(rec["take"]),
                category=rec.get("category"),
                tc_in=rec.get("tc_in"),
                n_mocap_frames=_count(
                    rec.get("n_mocap_frames"), "n_mocap_frames", src, uid
                ),
                norm_rms_mm=_optional(rec, "norm_rms_mm", src, uid),
                norm_rms_max_mm=_optional(rec, "norm_rms_max_mm", src, uid),
                invalid_frames=_count(
                    rec.get("invalid_frames"), "invalid_frames", src, uid
                ),
                invalid_reasons=tuple(
                    (str(k), _count(v, f"invalid_reasons.{k}", src, uid))
                    for k, v in sorted(reasons.items())
                ),
                gap_fraction=_optional(rec, "gap_fraction", src, uid),
                filled_fraction=_optional(rec, "filled_fraction", src, uid),
                neck_rms_mm=_optional(rec, "neck_rms_mm", src, uid),
                neck_invalid_frames=None
                if neck_invalid is None
                else _count(neck_invalid, "neck_invalid_frames", src, uid),
                face_recon_rms_mm=_optional(rec, "face_recon_rms_mm", src, uid),
                face_recon_max_mm=_optional(rec, "face_recon_max_mm", src, uid),
                face_missing_fraction=_optional(rec, "face_missing_fraction", src, uid),
            )
        )
    return sorted(rows, key=lambda r: (r.take, r.tc_in or "", r.utterance_id))


# --------------------------------------------------------------------------------- gaps


@dataclass(frozen=True)
class GapCounts:
    """Occlusion counts of one marker region, additive over utterances.

    Attributes
    ----------
    region
        Layout region (``lip``, ``cheek``, ...).
    n_markers
        Markers of the region in the pattern.
    n_samples
        Marker samples (frames x markers).
    raw_missing
        Samples missing in the clip C3D (residual -1: occluded), lab coordinates.
    n_gaps
        Runs of consecutive missing frames of one marker (a run touching a clip's start
        or end counts too).
    longest_gap_frames
        Longest run, mocap frames.
    gap_lengths
        ``((length_frames, n_gaps), ...)``: how many runs of each length, by length.
    filled, missing_after
        From the markers Parquet: samples filled by spline, and samples still missing
        (``valid`` false: long gaps, and every marker of a frame whose head fit is
        invalid). None without a markers product (forehead pattern).
    """

    region: str
    n_markers: int
    n_samples: int
    raw_missing: int
    n_gaps: int
    longest_gap_frames: int
    gap_lengths: tuple[tuple[int, int], ...]
    filled: int | None = None
    missing_after: int | None = None

    def _fraction(self, count: int | None) -> float | None:
        if count is None:
            return None
        return count / self.n_samples if self.n_samples else 0.0

    @property
    def raw_gap_fraction(self) -> float:
        """Raw missing samples / samples."""
        return self._fraction(self.raw_missing) or 0.0

    @property
    def filled_fraction(self) -> float | None:
        """Filled samples / samples (None without markers product)."""
        return self._fraction(self.filled)

    @property
    def missing_fraction(self) -> float | None:
        """Samples still missing after normalization / samples."""
        return self._fraction(self.missing_after)

    @property
    def longest_gap_s(self) -> float:
        """Longest gap, s (``frames * 1001 / 120000``)."""
        return self.longest_gap_frames * MOCAP_FRAME_PERIOD_S

    def gaps_up_to(self, frames: int) -> int:
        """Gaps of at most ``frames`` frames (short enough to be filled)."""
        return sum(n for length, n in self.gap_lengths if length <= frames)

    def __add__(self, other: GapCounts) -> GapCounts:
        """Counts of both (same region and marker count)."""
        if (other.region, other.n_markers) != (self.region, self.n_markers):
            raise ValueError(
                f"cannot add gap counts of {other.region} ({other.n_markers} markers) to "
                f"{self.region} ({self.n_markers} markers)"
            )
        lengths: dict[int, int] = dict(self.gap_lengths)
        for length, n in other.gap_lengths:
            lengths[length] = lengths.get(length, 0) + n

        def add(a: int | None, b: int | None) -> int | None:
            return None if a is None or b is None else a + b

        return GapCounts(
            region=self.region,
            n_markers=self.n_markers,
            n_samples=self.n_samples + other.n_samples,
            raw_missing=self.raw_missing + other.raw_missing,
            n_gaps=self.n_gaps + other.n_gaps,
            longest_gap_frames=max(self.longest_gap_frames, other.longest_gap_frames),
            gap_lengths=tuple(sorted(lengths.items())),
            filled=add(self.filled, other.filled),
            missing_after=add(self.missing_after, other.missing_after),
        )


def region_gap_counts(
    regions: Sequence[str],
    raw_missing: np.ndarray,
    filled: np.ndarray | None = None,
    valid: np.ndarray | None = None,
) -> dict[str, GapCounts]:
    """Gap counts per region of one utterance.

    Parameters
    ----------
    regions
        ``n_markers`` region names (layout order).
    raw_missing
        ``(n_frames, n_markers)`` bool: the sample is NaN in the clip C3D.
    filled, valid
        ``(n_frames, n_markers)`` bool from the markers Parquet, or None (no markers
        product).

    Returns
    -------
    dict
        ``{region: GapCounts}`` in order of first appearance in ``regions``.
    """
    raw_missing = np.asarray(raw_missing, dtype=bool)
    n_frames, n_markers = raw_missing.shape
    if len(regions) != n_markers:
        raise ValueError(f"{len(regions)} regions for {n_markers} marker columns")
    for name, arr in (("filled", filled), ("valid", valid)):
        if arr is not None and np.shape(arr) != raw_missing.shape:
            raise ValueError(f"{name} has shape {np.shape(arr)}, not {raw_missing.shape}")
    marker, start, stop = find_gaps(raw_missing)
    length = stop - start
    region_arr = np.asarray(regions, dtype=object)
    out: dict[str, GapCounts] = {}
    for region in dict.fromkeys(regions):
        cols = region_arr == region
        in_region = cols[marker]
        lengths, counts = np.unique(length[in_region], return_counts=True)
        out[region] = GapCounts(
            region=region,
            n_markers=int(cols.sum()),
            n_samples=int(cols.sum()) * n_frames,
            raw_missing=int(raw_missing[:, cols].sum()),
            n_gaps=int(in_region.sum()),
            longest_gap_frames=int(length[in_region].max()) if in_region.any() else 0,
            gap_lengths=tuple(
                (int(a), int(b)) for a, b in zip(lengths, counts, strict=True)
            ),
            filled=None if filled is None else int(np.asarray(filled)[:, cols].sum()),
            missing_after=None
            if valid is None
            else int((~np.asarray(valid)[:, cols]).sum()),
        )
    return out


def merge_gap_counts(
    total: Mapping[str, GapCounts], more: Mapping[str, GapCounts]
) -> dict[str, GapCounts]:
    """Add ``more`` into ``total`` region by region (regions new to ``total`` appended)."""
    out = dict(total)
    for region, counts in more.items():
        out[region] = out[region] + counts if region in out else counts
    return out


def fillable_frames(max_gap_s: float) -> int:
    """Longest gap normalization fills at ``max_gap_s``, mocap frames."""
    return max_gap_frames(max_gap_s, MOCAP_FRAME_PERIOD_S)


# ---------------------------------------------------------------------- per utterance


@dataclass(frozen=True)
class HeadPose:
    """The ``headpose`` product of one utterance as arrays.

    Attributes
    ----------
    time_s
        ``(F,)`` s from the clip start.
    quat_wxyz
        ``(F, 4)`` head frame -> lab rotation as unit quaternions (NaN where invalid);
        :attr:`rotation` gives the matrices (computed when first asked for: a take's QC
        summary needs only the translations, and scipy.spatial is slow to import).
    translation_mm
        ``(F, 3)`` head-frame origin in the lab, mm (NaN where invalid).
    rms_mm
        ``(F,)`` reference fit residual, mm (NaN where invalid).
    n_refs
        ``(F,)`` references used.
    valid
        ``(F,)`` bool.
    """

    time_s: np.ndarray
    quat_wxyz: np.ndarray
    translation_mm: np.ndarray
    rms_mm: np.ndarray
    n_refs: np.ndarray
    valid: np.ndarray

    @functools.cached_property
    def rotation(self) -> np.ndarray:
        """``(F, 3, 3)`` head frame -> lab rotation (identity where invalid)."""
        from scipy.spatial.transform import Rotation

        rotation = np.broadcast_to(np.eye(3), (len(self.valid), 3, 3)).copy()
        if self.valid.any():
            q = self.quat_wxyz[self.valid]
            rotation[self.valid] = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
        return rotation

    @property
    def first_valid(self) -> int | None:
        """Index of the first valid frame, or None."""
        idx = np.flatnonzero(self.valid)
        return int(idx[0]) if idx.size else None


def read_head_pose(path: str | os.PathLike[str]) -> HeadPose:
    """Read a ``headpose`` Parquet file (columns checked; CorpusError naming it)."""
    from corpus_tools import products as tables

    table = tables.read_headpose(path)
    col = {n: table.column(n).to_numpy(zero_copy_only=False) for n in table.column_names}
    q_wxyz = np.stack([col[k].astype(np.float64) for k in ("qw", "qx", "qy", "qz")], axis=1)
    valid = col["valid"].astype(bool) & np.isfinite(q_wxyz).all(axis=1)
    q_wxyz[~valid] = np.nan
    translation = np.stack([col[k].astype(np.float64) for k in ("tx", "ty", "tz")], axis=1)
    translation[~valid] = np.nan
    return HeadPose(
        time_s=col["time_s"].astype(np.float64),
        quat_wxyz=q_wxyz,
        translation_mm=translation,
        rms_mm=col["rms_mm"].astype(np.float64),
        n_refs=col["n_refs"].astype(np.int64),
        valid=valid,
    )


@dataclass(frozen=True)
class UtteranceData:
    """What the QC reads of one utterance (one at a time, then dropped).

    Attributes
    ----------
    utterance_id, item_id
        Identity.
    markers, regions
        The pattern's markers in layout order and their regions.
    lab_mm
        ``(F, M, 3)`` the clip C3D, lab mm, NaN = occluded.
    head_mm, filled, valid
        ``(F, M, 3)`` mm and ``(F, M)`` bool from the markers Parquet (None for the
        forehead pattern, which has no markers product).
    pose
        The head pose.
    """

    utterance_id: str
    item_id: str
    markers: tuple[str, ...]
    regions: tuple[str, ...]
    lab_mm: np.ndarray
    head_mm: np.ndarray | None
    filled: np.ndarray | None
    valid: np.ndarray | None
    pose: HeadPose

    def gap_counts(self) -> dict[str, GapCounts]:
        """:func:`region_gap_counts` of this utterance."""
        raw = ~np.isfinite(self.lab_mm).all(axis=-1)
        return region_gap_counts(self.regions, raw, self.filled, self.valid)


def utterance_paths(data_dir: str | os.PathLike[str], item_id: str) -> dict[str, Path]:
    """Per-utterance products under ``<data_dir>`` (a take's directory,
    ``results/takes/<spk>/<pattern>/<take>``, or a release's ``data/<spk>/<pattern>``)."""
    base = Path(data_dir)
    return {
        "mocap": base / "mocap" / f"{item_id}.c3d",
        "markers": base / "markers" / f"{item_id}.parquet",
        "headpose": base / "headpose" / f"{item_id}.parquet",
    }


def read_utterance(
    data_dir: str | os.PathLike[str],
    row: UtteranceRow,
    layout: Layout,
    *,
    has_markers: bool,
) -> UtteranceData:
    """Read one utterance's clip C3D, head pose and (``has_markers``) markers Parquet.

    ``layout`` is the pattern's layout (``Layout.for_pattern``). Frame counts must agree
    with each other and with the record (CorpusError naming the file otherwise).
    """
    from corpus_tools.io.c3d import read_c3d
    from corpus_tools.products import read_markers

    paths = utterance_paths(data_dir, row.item_id)
    for kind in ("mocap", "headpose", *(("markers",) if has_markers else ())):
        if not paths[kind].is_file():
            raise CorpusError(
                f"{kind} file of {row.utterance_id} not found", path=paths[kind]
            )
    trial = read_c3d(paths["mocap"], marker_names=layout.names)
    pose = read_head_pose(paths["headpose"])
    n_frames = trial.points.shape[0]
    if n_frames != row.n_mocap_frames:
        raise CorpusError(
            f"clip has {n_frames} mocap frames, the record says {row.n_mocap_frames}",
            path=paths["mocap"],
        )
    if pose.valid.shape[0] != n_frames:
        raise CorpusError(
            f"head pose has {pose.valid.shape[0]} frames, the clip {n_frames}",
            path=paths["headpose"],
        )
    head = filled = valid = None
    if has_markers:
        frames = read_markers(paths["markers"])
        names, head, filled, valid = (
            frames.markers,
            frames.positions_mm,
            frames.filled,
            frames.valid,
        )
        if names != layout.names:
            raise CorpusError(
                "markers table does not hold the pattern's markers in layout order",
                path=paths["markers"],
            )
        if head.shape[0] != n_frames:
            raise CorpusError(
                f"markers table has {head.shape[0]} frames, the clip {n_frames}",
                path=paths["markers"],
            )
    return UtteranceData(
        utterance_id=row.utterance_id,
        item_id=row.item_id,
        markers=layout.names,
        regions=tuple(m.region for m in layout.markers),
        lab_mm=np.asarray(trial.points, dtype=np.float64),
        head_mm=head,
        filled=filled,
        valid=valid,
        pose=pose,
    )


def head_motion_mm(pose: HeadPose) -> float:
    """Largest distance of the head-frame origin from its first valid position, mm.

    The origin is the temples' midpoint, so this is how far the head moved during the
    utterance (0 with fewer than two valid frames). Used to pick the utterance whose
    figure shows head-motion removal best.
    """
    t = pose.translation_mm[pose.valid]
    if t.shape[0] < 2:
        return 0.0
    return float(np.max(np.linalg.norm(t - t[0], axis=1)))


def fixed_pose_head_frame(lab_mm: np.ndarray, pose: HeadPose) -> np.ndarray:
    """Lab points carried into the head frame by the first valid frame's pose.

    Parameters
    ----------
    lab_mm
        ``(F, K, 3)`` lab mm.
    pose
        The utterance's head pose.

    Returns
    -------
    numpy.ndarray
        ``(F, K, 3)`` mm, ``R0^T (lab - t0)`` for every frame (all NaN if no frame is
        valid).
    """
    lab_mm = np.asarray(lab_mm, dtype=np.float64)
    k0 = pose.first_valid
    if k0 is None:
        return np.full_like(lab_mm, np.nan)
    r0, t0 = pose.rotation[k0], pose.translation_mm[k0]
    return (lab_mm - t0) @ r0


@dataclass(frozen=True)
class Trajectories:
    """A few markers of one utterance before and after head-motion removal.

    Attributes
    ----------
    utterance_id
        The utterance shown.
    markers
        ``K`` marker names.
    time_s
        ``(F,)`` s from the clip start.
    before_mm
        ``(F, K, 3)`` head-frame mm through one fixed pose
        (:func:`fixed_pose_head_frame`).
    after_mm
        ``(F, K, 3)`` head-frame mm from the markers Parquet.
    filled
        ``(F, K)`` bool: the after sample was filled.
    head_motion_mm
        :func:`head_motion_mm` of the utterance.
    """

    utterance_id: str
    markers: tuple[str, ...]
    time_s: np.ndarray
    before_mm: np.ndarray
    after_mm: np.ndarray
    filled: np.ndarray
    head_motion_mm: float

    @property
    def removed_mm(self) -> np.ndarray:
        """``(K,)`` largest distance between before and after per marker, mm."""
        d = np.linalg.norm(self.before_mm - self.after_mm, axis=-1)
        with np.errstate(invalid="ignore"):
            return np.array([np.nanmax(c) if np.isfinite(c).any() else np.nan for c in d.T])


def pick_trajectory_markers(
    layout: Layout, preferred: Sequence[str] = TRAJECTORY_MARKERS
) -> tuple[str, ...]:
    """The markers of the trajectory figure.

    The ``preferred`` markers the pattern has; if none, the first lip, jaw and cheek
    markers of its layout (a speaker's own layout may use other names); if it has none
    of those either (the forehead pattern), its first three markers (head references).
    """
    names = set(layout.names)
    chosen = tuple(m for m in preferred if m in names)
    if chosen:
        return chosen
    out = []
    for region in _FALLBACK_REGIONS:
        first = next((m.name for m in layout.markers if m.region == region), None)
        if first is not None:
            out.append(first)
    return tuple(out) or layout.names[:3]


def pose_head_frame(lab_mm: np.ndarray, pose: HeadPose) -> np.ndarray:
    """Lab points carried into the head frame by each frame's own pose.

    ``(F, K, 3)`` lab mm -> ``(F, K, 3)`` head mm, ``R_f^T (lab_f - t_f)``; NaN in
    invalid frames. This is what normalization does (without gap filling): the QC uses
    it where no markers product exists (the forehead pattern's head references).
    """
    lab_mm = np.asarray(lab_mm, dtype=np.float64)
    out = np.einsum("fkj,fji->fki", lab_mm - pose.translation_mm[:, None, :], pose.rotation)
    out[~pose.valid] = np.nan
    return out


def trajectories(data: UtteranceData, markers: Sequence[str]) -> Trajectories:
    """Before/after trajectories of ``markers`` in one utterance.

    "After" is the markers product; without one (forehead pattern) it is
    :func:`pose_head_frame` of the clip, so the head references' remaining motion is
    the fit's scatter.
    """
    index = {n: i for i, n in enumerate(data.markers)}
    unknown = [m for m in markers if m not in index]
    if unknown:
        raise CorpusError(
            f"marker(s) {', '.join(unknown)} not in the pattern", item=data.utterance_id
        )
    cols = [index[m] for m in markers]
    lab = data.lab_mm[:, cols]
    if data.head_mm is None or data.filled is None:
        after = pose_head_frame(lab, data.pose)
        filled = np.zeros(after.shape[:2], dtype=bool)
    else:
        after, filled = data.head_mm[:, cols], data.filled[:, cols]
    return Trajectories(
        utterance_id=data.utterance_id,
        markers=tuple(markers),
        time_s=data.pose.time_s,
        before_mm=fixed_pose_head_frame(lab, data.pose),
        after_mm=after,
        filled=filled,
        head_motion_mm=head_motion_mm(data.pose),
    )


@dataclass(frozen=True)
class HeadMotion:
    """The head pose of one utterance relative to its first valid frame.

    Attributes
    ----------
    utterance_id
        The utterance shown.
    time_s
        ``(F,)`` s.
    translation_mm
        ``(F, 3)`` head-frame origin minus its first valid position, lab axes, mm.
    rotation_deg
        ``(F, 3)`` rotation since the first valid frame as a rotation vector in the head
        frame, degrees: about x (pitch, nodding), y (yaw, turning), z (roll, tilting).
    rms_mm
        ``(F,)`` reference fit residual, mm.
    n_refs
        ``(F,)`` references used.
    valid
        ``(F,)`` bool.
    """

    utterance_id: str
    time_s: np.ndarray
    translation_mm: np.ndarray
    rotation_deg: np.ndarray
    rms_mm: np.ndarray
    n_refs: np.ndarray
    valid: np.ndarray


def relative_head_motion(pose: HeadPose, utterance_id: str = "") -> HeadMotion:
    """:class:`HeadMotion` of ``pose`` (NaN where invalid)."""
    from scipy.spatial.transform import Rotation

    n = pose.valid.shape[0]
    trans = np.full((n, 3), np.nan)
    rot = np.full((n, 3), np.nan)
    k0 = pose.first_valid
    if k0 is not None:
        ok = pose.valid
        trans[ok] = pose.translation_mm[ok] - pose.translation_mm[k0]
        rel = np.einsum("ji,fjk->fik", pose.rotation[k0], pose.rotation[ok])
        rot[ok] = Rotation.from_matrix(rel).as_rotvec(degrees=True)
    rms = np.where(pose.valid, pose.rms_mm, np.nan)
    return HeadMotion(
        utterance_id=utterance_id,
        time_s=pose.time_s,
        translation_mm=trans,
        rotation_deg=rot,
        rms_mm=rms,
        n_refs=pose.n_refs,
        valid=pose.valid,
    )
