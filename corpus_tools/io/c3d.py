"""Read and write Vicon-style C3D motion capture trials (numpy, ezc3d for the rest).

Why this module exists
----------------------
Every stage that touches markers goes through one reader so that the same conventions hold
everywhere: labels lose the Vicon ``Subject:`` prefix, a gap (C3D residual < 0) is NaN, and
a mocap frame is placed on the video timeline through the ``TIMECODE`` group and the
subframe count, never through a nominal rate (the capture is genlocked: each 29.97 fps video
frame holds exactly ``SUBFRAMESPERFRAME`` = 4 mocap frames of a nominal "120 Hz" system).

Reading: Intel floating-point files (what Vicon Nexus and :func:`write_c3d` produce) are
read with numpy through a memory map (:mod:`corpus_tools.io.c3d_raw`), bit-identical to
ezc3d and with memory for the requested window only; other files (DEC, integer data,
rotations) go through ezc3d, which builds one C++ object per point and frame.

Writing produces the bytes ezc3d 1.7.2 writes (the released corpus holds those), but with
numpy (:mod:`corpus_tools.io.c3d_write`): ezc3d writes the header and parameters of a
1-frame file once per label set, rate, subject and TIMECODE presence (a cached
*template*), the per-file fields are patched and the frames encoded with numpy (without
ezc3d's leak per write; speed in ``benchmarks/README.md``). A template is used only after
the
numpy writer has reproduced a second ezc3d file byte for byte; otherwise (or with
``engine="ezc3d"`` in :func:`_write`) the file is written through ezc3d. Traps of ezc3d
1.7.2 that this module hides (measured):

* a truncated file reads "successfully" with fewer frames, and ezc3d rewrites the header
  frame range and ``POINT:FRAMES`` to what it read, so truncation is detected here from the
  raw header and parameter bytes;
* writing more than 65535 frames silently keeps only the first 65535 (refused here);
* residuals are stored as 8 bits times ``|POINT:SCALE|``, truncated, not rounded, and
  wrapped modulo 256 (we write ``POINT:SCALE = -0.01``: 0.01 mm steps up to 2.55 mm, and
  pass ``(k + 1/2)`` quanta so a re-written file keeps the same residuals);
* ezc3d writes the residual in the high byte of the fourth word of a point and reads it
  back from there, where the C3D user guide puts the camera mask (the residual belongs in
  the low byte). Gaps (a negative word) are unaffected; residual values of third-party
  files are therefore what ezc3d decodes, and we decode them the same way for
  consistency;
* a NaN point is written with residual 0 unless the residual is set to -1;
* Python int lists given to ``c3d.add_parameter`` become FLOAT parameters, so INT
  parameters are built as ``ezc3d.ezc3d.Parameter`` with ``VecInt``;
* ``write`` appends ``.c3d`` to a path that does not end with it (matters for temp names);
* ``header['points']['first_frame']`` is 0-based in Python and 1-based on disk.

The TIMECODE group
------------------
Written as Vicon Nexus lays it out, one entry per timecode (we write one)::

    USED              INT   (1,)  number of timecodes
    TIMECODES         CHAR  (1,)  "HH:MM:SS;FF" (";" drop-frame, ":" non-drop)
    DROP_FRAMES       INT   (1,)  1 = drop-frame
    SUBFRAMESPERFRAME INT   (1,)  mocap frames per video frame (4)
    FIELD_NUMBERS     INT   (1,)  1-based capture frame number at which the timecode was
                                  read (the file's first frame, header numbering)
    OFFSETS           INT   (1,)  subframe of that mocap frame within its video frame
    STANDARD          CHAR  (1,)  "NTSC"

plus Vicon's ``TRIAL`` group (``ACTUAL_START_FIELD``/``ACTUAL_END_FIELD`` as two 16-bit
words, ``CAMERA_RATE``) and, with a subject prefix, the ``SUBJECTS`` group. The real
``Vicon.c3d`` vendor file carries no TIMECODE group (it was captured without a timecode
generator), so the layout above follows the parameter names Nexus uses; the reader accepts
any subset that still places the trial (``TIMECODES`` is the one it cannot do without).
"""

from __future__ import annotations

import functools
import os
import re
import tempfile
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import ezc3d
import numpy as np

from corpus_tools.atomic import atomic_path
from corpus_tools.errors import CorpusError
from corpus_tools.io.c3d_raw import float_layout, read_float_points, read_raw_header
from corpus_tools.io.c3d_write import C3DTemplate, parse_template, write_frames
from corpus_tools.timecode import FRAME_RATE, format_timecode, parse_timecode

__all__ = [
    "MAX_FRAMES",
    "RESIDUAL_STEP_MM",
    "MocapTrial",
    "probe_c3d",
    "read_c3d",
    "write_c3d",
    "write_segment",
]

_E = ezc3d.ezc3d  # the SWIG layer: Parameter, VecInt, VecString, INT, FLOAT, CHAR

MAX_FRAMES = 65535
"""Most frames one C3D written by ezc3d can hold (16-bit header frame numbers)."""

RESIDUAL_STEP_MM = 0.01
"""Residual quantum: we write ``POINT:SCALE = -0.01`` (as Vicon Nexus does)."""

_RESIDUAL_MAX_Q = 255  # 8-bit residual field
_DEFAULT_RESIDUAL_MM = 1.0
_TC_LABEL = re.compile(r"^\s*(\d{1,2}):(\d{2}):(\d{2})[:;.,](\d{2})\s*$")
_VIDEO_FPS = float(FRAME_RATE)  # 29.97...


@dataclass(frozen=True, eq=False)
class MocapTrial:
    """One C3D trial: markers, residuals and where it sits on the video timeline.

    Attributes
    ----------
    path
        The file read.
    labels
        Marker names, subject prefix (``"Subject:"``) stripped, in file order
        (or in the order asked for with ``marker_names``).
    subject
        The prefix found (without the colon); several subjects are joined with ``","``;
        None when no label carried a prefix.
    points
        ``(n_frames, n_markers, 3)`` float64, mm, read-only; NaN where the residual is
        negative (a gap).
    residuals
        ``(n_frames, n_markers)`` float32, mm, as stored (quantized; -1 for gaps),
        read-only.
    rate_hz
        ``POINT:RATE`` (nominal; the true rate follows the video through the genlock).
    start_tc_frame
        Timeline frame number (drop-frame, :mod:`corpus_tools.timecode`) of the video frame
        that holds the trial's first mocap frame; None without a TIMECODE group.
    start_subframe
        Subframe of the first mocap frame within that video frame (0 normally).
    subframes_per_frame
        ``TIMECODE:SUBFRAMESPERFRAME`` (4 at 120 Hz with 29.97 fps video), or None.
    drop_frame
        ``TIMECODE:DROP_FRAMES`` as a bool, or None without a TIMECODE group.
    """

    path: str
    labels: tuple[str, ...]
    subject: str | None
    points: np.ndarray
    residuals: np.ndarray
    rate_hz: float
    start_tc_frame: int | None
    start_subframe: int
    subframes_per_frame: int | None
    drop_frame: bool | None

    @property
    def n_frames(self) -> int:
        """Number of mocap frames."""
        return int(self.points.shape[0])

    @property
    def n_markers(self) -> int:
        """Number of markers."""
        return int(self.points.shape[1])

    def _require_timecode(self) -> tuple[int, int]:
        if self.start_tc_frame is None or self.subframes_per_frame is None:
            raise CorpusError(
                "no TIMECODE group (or no SUBFRAMESPERFRAME): "
                "cannot place the trial on the video timeline",
                path=self.path,
            )
        return self.start_tc_frame, self.subframes_per_frame

    def mocap_index_at(self, tc_frame: int) -> int:
        """Index of the mocap frame at the start of timeline video frame ``tc_frame``.

        ``(tc_frame - start_tc_frame) * subframes_per_frame - start_subframe``: exact
        integer arithmetic through the genlock, never through ``rate_hz``. The result may
        lie outside ``[0, n_frames)``; callers check the range they need.
        """
        start, spf = self._require_timecode()
        return (int(tc_frame) - start) * spf - self.start_subframe

    def tc_frame_of(self, index: int) -> tuple[int, int]:
        """``(timeline video frame, subframe)`` of mocap frame ``index`` (the inverse)."""
        start, spf = self._require_timecode()
        q, sub = divmod(int(index) + self.start_subframe, spf)
        return start + q, sub

    def full_tc_range(self) -> tuple[int, int]:
        """``[first, end)`` video frames whose mocap subframes all lie inside the trial."""
        start, spf = self._require_timecode()
        first = start + (1 if self.start_subframe else 0)
        end = start + (self.start_subframe + self.n_frames) // spf
        return first, max(first, end)


# --------------------------------------------------------------------------------------
# reading


def _fail(path: str | os.PathLike[str], message: str) -> CorpusError:
    return CorpusError(message, path=path)


@dataclass(frozen=True)
class _Source:
    """An opened C3D: parameter values, header facts and a loader of frame windows."""

    path: Path
    params: dict[str, dict[str, Any]]  # group -> name -> value (arrays / lists of str)
    first_frame: int  # 0-based header first frame
    header_rate_hz: float
    n_points: int
    n_frames: int
    load: Callable[[np.ndarray, int, int], tuple[np.ndarray, np.ndarray]]


def _ezc3d_source(p: Path) -> _Source:
    try:
        c3d = ezc3d.c3d(str(p))
    except Exception as exc:  # ezc3d raises RuntimeError / OSError on foreign files
        raise _fail(p, f"not a readable C3D file (ezc3d: {exc})") from exc
    params = {
        group: {name: par["value"] for name, par in grp.items() if name != "__METADATA__"}
        for group, grp in c3d["parameters"].items()
    }
    pts = c3d["data"]["points"]  # (4, n_points, n_frames)
    res = c3d["data"]["meta_points"]["residuals"]  # (1, n_points, n_frames)

    def load(columns: np.ndarray, start: int, stop: int) -> tuple[np.ndarray, np.ndarray]:
        r = np.ascontiguousarray(res[0, columns, start:stop].T, dtype=np.float32)
        xyz = pts[:3, columns, start:stop].transpose(2, 1, 0)
        xyz = np.ascontiguousarray(xyz, dtype=np.float64)
        xyz[r < 0] = np.nan
        return xyz, r

    return _Source(
        path=p,
        params=params,
        first_frame=int(c3d["header"]["points"]["first_frame"]),
        header_rate_hz=float(c3d["header"]["points"]["frame_rate"]),
        n_points=int(pts.shape[1]),
        n_frames=int(pts.shape[2]),
        load=load,
    )


def _open(path: str | os.PathLike[str], *, engine: str = "auto") -> _Source:
    """Open ``path``; every failure becomes a :class:`CorpusError` naming the file.

    ``engine``: ``"auto"`` reads Intel float files with numpy (memory-mapped windows)
    and everything else with ezc3d; ``"ezc3d"`` forces ezc3d (tests compare the two).
    """
    p = Path(path)
    if not p.is_file():
        raise _fail(p, "no such C3D file" if not p.exists() else "not a file")
    raw = read_raw_header(p)
    layout = float_layout(p, raw) if engine == "auto" else None
    if layout is not None:
        params: dict[str, dict[str, Any]] = layout.params
        available = layout.n_frames
    else:
        src = _ezc3d_source(p)
        params, available = src.params, src.n_frames
    expected = raw.promised_frames
    trial = params.get("TRIAL", {})
    if "ACTUAL_START_FIELD" in trial and "ACTUAL_END_FIELD" in trial:
        start = _long_field(trial["ACTUAL_START_FIELD"])
        end = _long_field(trial["ACTUAL_END_FIELD"])
        if start is not None and end is not None and end >= start:
            expected = max(expected, end - start + 1)
    if raw.n_points > 0 and available < expected:
        raise _fail(
            p,
            f"truncated C3D file: it promises {expected} frames but holds only {available}",
        )
    if layout is None:
        return src
    n_frames = min(available, expected) if expected > 0 else available

    def load(columns: np.ndarray, start: int, stop: int) -> tuple[np.ndarray, np.ndarray]:
        return read_float_points(p, layout, columns, start, stop)

    return _Source(
        path=p,
        params=params,
        first_frame=layout.first_frame,
        header_rate_hz=layout.header_rate_hz,
        n_points=layout.n_points,
        n_frames=n_frames,
        load=load,
    )


def _long_field(value: Any) -> int | None:
    """Vicon's TRIAL fields: a 32-bit frame number stored as two 16-bit words."""
    words = np.asarray(value).ravel()
    if words.size == 0:
        return None
    low = int(words[0]) & 0xFFFF
    high = int(words[1]) & 0xFFFF if words.size > 1 else 0
    return low + (high << 16)


def _first_field(src: _Source) -> int:
    """1-based capture frame number of the file's first frame."""
    if "ACTUAL_START_FIELD" in src.params.get("TRIAL", {}):
        start = _long_field(src.params["TRIAL"]["ACTUAL_START_FIELD"])
        if start is not None and start > 0:
            return start
    return src.first_frame + 1


def _param(src: _Source, group: str, name: str) -> Any | None:
    return src.params.get(group, {}).get(name)


def _first_int(value: Any) -> int | None:
    arr = np.asarray(value).ravel() if value is not None else np.empty(0)
    if arr.size == 0:
        return None
    return round(float(arr[0]))


def _split_labels(labels: Sequence[str], path: Path) -> tuple[tuple[str, ...], str | None]:
    """Strip ``Subject:`` prefixes; refuse labels that collide once stripped."""
    stripped: list[str] = []
    subjects: list[str] = []
    for label in labels:
        prefix, sep, name = label.partition(":")
        if sep and prefix and name:
            stripped.append(name)
            if prefix not in subjects:
                subjects.append(prefix)
        else:
            stripped.append(label)
    seen: dict[str, str] = {}
    for original, name in zip(labels, stripped, strict=True):
        if name in seen:
            raise _fail(
                path,
                f"marker labels {seen[name]!r} and {original!r} are both {name!r} "
                "once the subject prefix is stripped",
            )
        seen[name] = original
    return tuple(stripped), (",".join(subjects) if subjects else None)


def _timecode_frame(label: str, drop: bool, path: Path) -> int:
    match = _TC_LABEL.match(label)
    if match is None:
        raise _fail(path, f"TIMECODE:TIMECODES {label!r} is not a HH:MM:SS:FF timecode")
    hh, mm, ss, ff = (int(g) for g in match.groups())
    if drop:
        return parse_timecode(f"{hh:02d}:{mm:02d}:{ss:02d};{ff:02d}", where=str(path))
    if mm > 59 or ss > 59 or ff > 29:
        raise _fail(path, f"TIMECODE:TIMECODES {label!r} has a field out of range")
    return ((hh * 60 + mm) * 60 + ss) * 30 + ff


def _read_timecode(src: _Source) -> tuple[int | None, int, int | None, bool | None]:
    """``(start_tc_frame, start_subframe, subframes_per_frame, drop_frame)``."""
    path = src.path
    if "TIMECODE" not in src.params:
        return None, 0, None, None
    codes = _param(src, "TIMECODE", "TIMECODES")
    codes = [str(c).strip() for c in (codes or []) if str(c).strip()]
    spf = _first_int(_param(src, "TIMECODE", "SUBFRAMESPERFRAME"))
    if spf is not None and spf < 1:
        raise _fail(path, f"TIMECODE:SUBFRAMESPERFRAME is {spf}; it must be at least 1")
    drop_value = _first_int(_param(src, "TIMECODE", "DROP_FRAMES"))
    if not codes:
        return None, 0, spf, None if drop_value is None else bool(drop_value)
    label = codes[0]
    drop = bool(drop_value) if drop_value is not None else (";" in label)
    tc0 = _timecode_frame(label, drop, path)
    field = _first_int(_param(src, "TIMECODE", "FIELD_NUMBERS"))
    offset = _first_int(_param(src, "TIMECODE", "OFFSETS")) or 0
    if spf is None:
        # without subframes we can only say which video frame the file starts in
        return tc0, 0, None, drop
    if not 0 <= offset < spf:
        raise _fail(
            path,
            f"TIMECODE:OFFSETS is {offset}: not a subframe index 0..{spf - 1}",
        )
    # FIELD_NUMBERS holds the low 16 bits of the 32-bit field number (ezc3d writes INT
    # parameters as 16-bit words, read back signed): unwrap it next to the file's first
    # field, which TRIAL gives in full (a lead of more than +-32767 frames is not real)
    lead = 0 if field is None else (field - _first_field(src) + 32768) % 65536 - 32768
    q = offset - lead  # subframe of mocap index 0, counted from the start of tc0
    start_tc = tc0 + q // spf
    if start_tc < 0:
        raise _fail(path, f"TIMECODE places the first frame before 00:00:00;00 ({label})")
    return start_tc, q % spf, spf, drop


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


def _labels_of(src: _Source) -> list[str]:
    labels = [str(s) for s in (_param(src, "POINT", "LABELS") or [])]
    i = 2  # LABELS2, LABELS3 ... hold labels beyond the 255th
    while len(labels) < src.n_points:
        more = _param(src, "POINT", f"LABELS{i}")
        if more is None:
            break
        labels += [str(s) for s in more]
        i += 1
    if len(labels) != src.n_points:
        raise _fail(src.path, f"{len(labels)} POINT:LABELS for {src.n_points} points")
    return labels


def _require_points(src: _Source) -> None:
    if src.n_points == 0 or src.n_frames == 0:
        raise _fail(
            src.path,
            f"no 3D points ({src.n_points} markers, {src.n_frames} frames): "
            "not a marker capture",
        )


def _trial(
    src: _Source,
    marker_names: Sequence[str] | None,
    frames: tuple[int, int] | None,
    tc_range: tuple[int, int] | None,
) -> MocapTrial:
    path = src.path
    labels, subject = _split_labels(_labels_of(src), path)
    rate = _param(src, "POINT", "RATE")
    rate_arr = np.asarray(rate if rate is not None else [], dtype=np.float64).ravel()
    rate_hz = float(rate_arr[0]) if rate_arr.size else 0.0
    if rate_hz <= 0:
        rate_hz = src.header_rate_hz

    columns = np.arange(len(labels), dtype=np.intp)
    if marker_names is not None:
        wanted = list(marker_names)
        dupes = sorted({m for m in wanted if wanted.count(m) > 1})
        if dupes:
            raise _fail(path, f"markers asked for more than once: {', '.join(dupes)}")
        index = {name: i for i, name in enumerate(labels)}
        missing = [m for m in wanted if m not in index]
        if missing:
            raise _fail(
                path,
                f"{len(missing)} marker(s) not in the file: {', '.join(missing)}",
            )
        columns = np.array([index[m] for m in wanted], dtype=np.intp)
        labels = tuple(wanted)

    start_tc, start_sub, spf, drop = _read_timecode(src)
    first, stop = 0, src.n_frames
    if tc_range is not None:
        if frames is not None:
            raise _fail(path, "give frames or tc_range, not both")
        if start_tc is None or spf is None:
            raise _fail(
                path,
                "no TIMECODE group: cannot place the trial on the video timeline",
            )
        tc_in, tc_out = (int(t) for t in tc_range)
        first = (tc_in - start_tc) * spf - start_sub
        stop = (tc_out - start_tc) * spf - start_sub
        what = f"mocap frames of video frames [{tc_in}, {tc_out}):"
    elif frames is not None:
        first, stop = (int(f) for f in frames)
        what = "mocap frames"
    if tc_range is not None or frames is not None:
        if not 0 <= first < stop <= src.n_frames:
            raise _fail(
                path,
                f"{what} [{first}, {stop}) are outside the trial's [0, {src.n_frames})",
            )
        if start_tc is not None and spf is not None:
            q, start_sub = divmod(start_sub + first, spf)
            start_tc += q
        elif first:
            start_tc = None

    points, residuals = src.load(columns, first, stop)
    return MocapTrial(
        path=str(path),
        labels=tuple(labels),
        subject=subject,
        points=_frozen(points),
        residuals=_frozen(residuals),
        rate_hz=rate_hz,
        start_tc_frame=start_tc,
        start_subframe=start_sub,
        subframes_per_frame=spf,
        drop_frame=drop,
    )


def read_c3d(
    path: str | os.PathLike[str],
    *,
    marker_names: Sequence[str] | None = None,
    frames: tuple[int, int] | None = None,
    tc_range: tuple[int, int] | None = None,
) -> MocapTrial:
    """Read a C3D trial, or a window of it.

    Parameters
    ----------
    path
        The C3D file.
    marker_names
        If given, return only these markers (names without subject prefix), in this order;
        markers absent from the file are refused, all named in one message.
    frames
        ``(first, stop)``: only mocap frames ``[first, stop)`` of the file.
    tc_range
        ``(tc_in, tc_out)`` timeline video frames (``tc_out`` exclusive): exactly the
        mocap frames of those video frames, through the TIMECODE group. The returned
        trial's timecode fields describe its own first frame.

    Intel floating-point files (what Vicon Nexus and :func:`write_c3d` produce) are read
    through a memory map, so a window costs memory for the window only; other files go
    through ezc3d, which loads the whole file (about 15x its size in memory).

    Returns
    -------
    MocapTrial
        Points ``(n_frames, n_markers, 3)`` mm with NaN gaps, residuals, rate and the
        trial's place on the video timeline.

    Raises
    ------
    CorpusError
        The file is missing, not a C3D, truncated, holds no 3D points, has colliding
        labels, a malformed TIMECODE group, lacks a requested marker, or the window
        lies outside the trial.
    """
    src = _open(path)
    _require_points(src)
    return _trial(src, marker_names, frames, tc_range)


# --------------------------------------------------------------------------------------
# writing


def _int_param(name: str, values: Sequence[int], description: str = "") -> Any:
    param = _E.Parameter(name, description)
    param.set(_E.VecInt([int(v) for v in values]), [len(values)])
    return param


def _float_param(name: str, values: Sequence[float], description: str = "") -> Any:
    param = _E.Parameter(name, description)
    param.set(_E.VecDouble([float(v) for v in values]), [len(values)])
    return param


def _char_param(name: str, values: Sequence[str], description: str = "") -> Any:
    param = _E.Parameter(name, description)
    param.set(_E.VecString([str(v) for v in values]), [len(values)])
    return param


def _quantized_residuals(
    points: np.ndarray, residuals: np.ndarray | None, path: str | os.PathLike[str]
) -> np.ndarray:
    """Residuals as ezc3d must receive them so that the stored quanta are exact.

    Returns ``(n_frames, n_markers)`` float64: -1 at gaps (a NaN coordinate or a negative
    residual given), else ``(k + 1/2) * RESIDUAL_STEP_MM`` with ``k`` the nearest quantum
    in ``0..255`` (ezc3d truncates, so the half step survives float32 round-off).
    """
    finite = np.isfinite(points[..., 0])  # per coordinate: cheaper than .all(axis=2)
    finite &= np.isfinite(points[..., 1])
    finite &= np.isfinite(points[..., 2])
    gap = ~finite
    if residuals is None:
        given = np.full(gap.shape, _DEFAULT_RESIDUAL_MM)
    else:
        given = np.asarray(residuals, dtype=np.float64)
        if given.shape != gap.shape:
            raise _fail(
                path,
                f"residuals have shape {given.shape}, expected {gap.shape} "
                "(n_frames, n_markers)",
            )
        if np.isnan(given).any():
            raise _fail(path, "residuals contain NaN; mark gaps with NaN points instead")
    gap = gap | (given < 0)
    k = np.clip(np.rint(given / RESIDUAL_STEP_MM), 0, _RESIDUAL_MAX_Q)
    out = (k + 0.5) * RESIDUAL_STEP_MM
    out[gap] = -1.0
    return out


def _build_c3d(
    labels: Sequence[str],
    points: np.ndarray,
    residuals_q: np.ndarray,
    *,
    rate_hz: float,
    start_tc_frame: int | None,
    start_subframe: int,
    subframes_per_frame: int,
    subject_prefix: str | None,
    first_frame: int,
) -> ezc3d.c3d:
    n_frames, n_markers, _ = points.shape
    c3d = ezc3d.c3d()
    params = c3d["parameters"]
    point = params["POINT"]
    written_labels = [
        f"{subject_prefix}:{name}" if subject_prefix else name for name in labels
    ]
    point["RATE"]["value"] = np.array([float(rate_hz)])
    point["LABELS"]["value"] = written_labels
    point["DESCRIPTIONS"]["value"] = [""] * n_markers
    point["UNITS"]["value"] = ["mm"]
    point["SCALE"]["value"] = np.array([-RESIDUAL_STEP_MM])
    c3d["header"]["points"]["first_frame"] = int(first_frame)

    data = np.zeros((4, n_markers, n_frames))
    gap = residuals_q < 0  # (n_frames, n_markers)
    xyz = np.where(gap[:, :, None], 0.0, points)  # gaps stored the C3D way: 0, 0, 0, -1
    data[:3] = xyz.transpose(2, 1, 0)
    data[3] = 1.0
    c3d["data"]["points"] = data
    c3d["data"]["meta_points"]["residuals"] = residuals_q.T[None, :, :].copy()

    first_field = int(first_frame) + 1
    last_field = first_field + n_frames - 1
    params.add_parameter(
        "TRIAL",
        _int_param("ACTUAL_START_FIELD", [first_field & 0xFFFF, first_field >> 16]),
    )
    params.add_parameter(
        "TRIAL", _int_param("ACTUAL_END_FIELD", [last_field & 0xFFFF, last_field >> 16])
    )
    params.add_parameter("TRIAL", _float_param("CAMERA_RATE", [rate_hz]))
    if subject_prefix:
        params.add_parameter("SUBJECTS", _int_param("USED", [1]))
        params.add_parameter("SUBJECTS", _int_param("IS_STATIC", [0]))
        params.add_parameter("SUBJECTS", _int_param("USES_PREFIXES", [1]))
        params.add_parameter("SUBJECTS", _char_param("NAMES", [subject_prefix]))
        params.add_parameter(
            "SUBJECTS", _char_param("LABEL_PREFIXES", [f"{subject_prefix}:"])
        )
        params.add_parameter("SUBJECTS", _char_param("MARKER_SETS", [subject_prefix]))
    if start_tc_frame is not None:
        tc = "TIMECODE"
        params.add_parameter(tc, _int_param("USED", [1]))
        params.add_parameter(
            tc, _char_param("TIMECODES", [format_timecode(start_tc_frame)])
        )
        params.add_parameter(tc, _int_param("DROP_FRAMES", [1]))
        params.add_parameter(tc, _int_param("SUBFRAMESPERFRAME", [subframes_per_frame]))
        params.add_parameter(tc, _int_param("FIELD_NUMBERS", [first_field]))
        params.add_parameter(tc, _int_param("OFFSETS", [start_subframe]))
        params.add_parameter(tc, _char_param("STANDARD", ["NTSC"]))
    params.add_parameter("MANUFACTURER", _char_param("COMPANY", ["corpus_tools"]))
    params.add_parameter("MANUFACTURER", _char_param("SOFTWARE", ["corpus_tools.io.c3d"]))
    return c3d


def _save(c3d: ezc3d.c3d, path: str | os.PathLike[str]) -> None:
    """Write through a temp name (ezc3d appends ``.c3d`` to names without it)."""
    with atomic_path(path) as tmp:
        tmp_c3d = tmp.with_name(tmp.name + ".c3d")
        try:
            c3d.write(str(tmp_c3d))
            os.replace(tmp_c3d, tmp)
        finally:
            tmp_c3d.unlink(missing_ok=True)


_TEMPLATES_CACHED = 16  # label sets x rates x subjects kept (a few KB each)
_TEMPLATE_CHECK_TC = "23:59:59;29"  # the check file's fields differ from the template's


def _ezc3d_bytes(
    directory: Path,
    labels: Sequence[str],
    points: np.ndarray,
    residuals_q: np.ndarray,
    **kwargs: Any,
) -> bytes:
    path = directory / "ezc3d.c3d"
    _build_c3d(labels, points, residuals_q, **kwargs).write(str(path))
    return path.read_bytes()


@functools.lru_cache(maxsize=_TEMPLATES_CACHED)
def _template(
    labels: tuple[str, ...], rate_hz: float, subject_prefix: str | None, timecode: bool
) -> C3DTemplate | None:
    """The numpy writer's template for files of these labels, rate, subject, TIMECODE.

    ezc3d writes a 1-frame file, :func:`corpus_tools.io.c3d_write.parse_template` finds
    the per-file fields in it; then ezc3d writes a check file of 32 frames (the frames end
    on a block boundary) with a gap, the extreme residuals and other values in every
    per-file field (first frame 40000, subframe 3 of 5, timecode 23:59:59;29), and the
    template is used only if the numpy writer gives the same bytes. None (write through
    ezc3d, with a warning) if not: a different ezc3d, or a parameter layout not foreseen.
    Two ezc3d writes per template, cached, so the ezc3d leak stays a few MB per job.
    """
    n = len(labels)
    common = {"rate_hz": rate_hz, "subject_prefix": subject_prefix}
    with tempfile.TemporaryDirectory(prefix="c3d-template-") as tmp:
        tmp_dir = Path(tmp)
        one = _ezc3d_bytes(
            tmp_dir,
            labels,
            np.ones((1, n, 3)),
            np.full((1, n), 0.5 * RESIDUAL_STEP_MM),
            start_tc_frame=0 if timecode else None,
            start_subframe=0,
            subframes_per_frame=4,
            first_frame=0,
            **common,
        )
        template = parse_template(one)
        if template is None:
            warnings.warn(
                "ezc3d's C3D layout is not the one the numpy writer knows; "
                "writing through ezc3d (slow)",
                RuntimeWarning,
                stacklevel=3,
            )
            return None
        rng = np.random.default_rng(0)
        points = rng.uniform(-2000.0, 2000.0, size=(32, n, 3))
        points[0, 0] = 0.0  # a valid point at the origin
        points[1, 0] = np.nan  # a gap
        given = rng.uniform(0.0, 2.55, size=(32, n))
        given[2] = 0.0
        given[3] = 2.55
        residuals_q = _quantized_residuals(points, given, "template check")
        tc = parse_timecode(_TEMPLATE_CHECK_TC) if timecode else None
        fields = {"start_subframe": 3, "subframes_per_frame": 5, "first_frame": 40000}
        want = _ezc3d_bytes(
            tmp_dir, labels, points, residuals_q, start_tc_frame=tc, **fields, **common
        )
        mine = tmp_dir / "numpy.c3d"
        write_frames(
            mine,
            template,
            points,
            residuals_q,
            first_frame=40000,
            timecode=_TEMPLATE_CHECK_TC if timecode else None,
            subframes_per_frame=5,
            start_subframe=3,
        )
        if mine.read_bytes() != want:
            warnings.warn(
                "the numpy C3D writer does not reproduce ezc3d's bytes for "
                f"{n} labels; writing through ezc3d (slow)",
                RuntimeWarning,
                stacklevel=3,
            )
            return None
    return template


def _write(
    path: str | os.PathLike[str],
    labels: Sequence[str],
    points: np.ndarray,
    residuals_q: np.ndarray,
    *,
    rate_hz: float,
    start_tc_frame: int | None,
    start_subframe: int,
    subframes_per_frame: int,
    subject_prefix: str | None,
    first_frame: int,
    engine: str = "auto",
) -> None:
    """Write checked arrays atomically: numpy writer (``"auto"``) or ``"ezc3d"``.

    Both write the same bytes (tested, and checked per template at run time); ``"auto"``
    falls back to ezc3d when no template passes its check.
    """
    kwargs: dict[str, Any] = {
        "rate_hz": float(rate_hz),
        "start_tc_frame": start_tc_frame,
        "start_subframe": int(start_subframe),
        "subframes_per_frame": int(subframes_per_frame),
        "subject_prefix": subject_prefix,
        "first_frame": int(first_frame),
    }
    template = None
    if engine == "auto":
        template = _template(
            tuple(labels), float(rate_hz), subject_prefix, start_tc_frame is not None
        )
    elif engine != "ezc3d":
        raise ValueError(f"engine {engine!r}: expected 'auto' or 'ezc3d'")
    if template is None:
        _save(_build_c3d(labels, points, residuals_q, **kwargs), path)
        return
    with atomic_path(path) as tmp:
        write_frames(
            tmp,
            template,
            points,
            residuals_q,
            first_frame=int(first_frame),
            timecode=None if start_tc_frame is None else format_timecode(start_tc_frame),
            subframes_per_frame=int(subframes_per_frame),
            start_subframe=int(start_subframe),
        )


def write_c3d(
    path: str | os.PathLike[str],
    labels: Sequence[str],
    points: np.ndarray,
    *,
    rate_hz: float = 120.0,
    start_timecode: str | None,
    subframes_per_frame: int = 4,
    subject_prefix: str | None = None,
    residuals: np.ndarray | None = None,
    first_frame: int = 0,
    start_subframe: int = 0,
) -> None:
    """Write a Vicon-style C3D trial, atomically and with deterministic bytes.

    Parameters
    ----------
    path
        Output file (any name; written via a temp name and renamed).
    labels
        Marker names (unprefixed), ``n_markers`` of them, unique.
    points
        ``(n_frames, n_markers, 3)`` mm; NaN (in any coordinate) marks a gap, written as
        ``0, 0, 0`` with residual -1.
    rate_hz
        ``POINT:RATE``.
    start_timecode
        Drop-frame label ``HH:MM:SS;FF`` of the video frame holding the first mocap frame;
        None writes no TIMECODE group.
    subframes_per_frame
        ``TIMECODE:SUBFRAMESPERFRAME``.
    subject_prefix
        If given, labels are written ``f"{subject_prefix}:{label}"`` and a SUBJECTS group
        is added (Vicon style).
    residuals
        ``(n_frames, n_markers)`` mm; default 1.0. Stored in 0.01 mm steps, clipped to
        0..2.55 mm; a negative residual marks a gap.
    first_frame
        0-based capture frame number of the first frame (1-based on disk).
    start_subframe
        Subframe of the first mocap frame within the ``start_timecode`` video frame.

    Raises
    ------
    CorpusError
        Shapes that disagree, duplicate or empty labels, more than 65535 frames, a bad
        timecode.
    """
    where = str(path)
    pts = np.asarray(points, dtype=np.float64)
    labels = [str(s) for s in labels]
    if pts.ndim != 3 or pts.shape[2] != 3:
        raise _fail(
            where, f"points have shape {pts.shape}, expected (n_frames, n_markers, 3)"
        )
    n_frames, n_markers, _ = pts.shape
    if len(labels) != n_markers:
        raise _fail(where, f"{len(labels)} labels for {n_markers} markers")
    bad = sorted({s for s in labels if labels.count(s) > 1 or not s or ":" in s})
    if bad:
        raise _fail(where, f"marker labels must be unique, non-empty, without ':': {bad}")
    if subject_prefix is not None and (not subject_prefix or ":" in subject_prefix):
        raise _fail(
            where, f"subject prefix {subject_prefix!r} must be non-empty, without ':'"
        )
    if n_frames == 0 or n_markers == 0:
        raise _fail(where, "nothing to write: no frames or no markers")
    if first_frame < 0 or first_frame + n_frames > MAX_FRAMES:
        raise _fail(
            where,
            f"frames {first_frame}..{first_frame + n_frames - 1} do not fit a C3D written "
            f"by ezc3d (at most {MAX_FRAMES} frames, 16-bit frame numbers); split the take",
        )
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        raise _fail(where, f"rate {rate_hz} Hz is not a positive number")
    if subframes_per_frame < 1 or not 0 <= start_subframe < subframes_per_frame:
        raise _fail(
            where,
            f"start subframe {start_subframe} with {subframes_per_frame} subframes "
            "per frame",
        )
    tc_frame = None
    if start_timecode is not None:
        tc_frame = parse_timecode(start_timecode, where=f"{where}: start_timecode")
    res_q = _quantized_residuals(pts, residuals, where)
    _write(
        path,
        labels,
        pts,
        res_q,
        rate_hz=float(rate_hz),
        start_tc_frame=tc_frame,
        start_subframe=int(start_subframe),
        subframes_per_frame=int(subframes_per_frame),
        subject_prefix=subject_prefix,
        first_frame=int(first_frame),
    )


def write_segment(
    trial: MocapTrial,
    path: str | os.PathLike[str],
    first_index: int,
    n_frames: int,
    *,
    start_tc_frame: int,
) -> None:
    """Write mocap frames ``[first_index, first_index + n_frames)`` of ``trial`` as a clip.

    Values and residuals are copied as stored (gaps keep residual -1), labels are written
    unprefixed, the TIMECODE group gives the clip's start ``start_tc_frame`` with subframe
    0, and the rate is the trial's. When the trial carries a timecode, ``first_index`` must
    be the first mocap frame of video frame ``start_tc_frame`` (so that video, audio and
    markers of a clip start at the same instant).

    Raises
    ------
    CorpusError
        A range outside the trial (naming the file and range), or a start that disagrees
        with the trial's timecode.
    """
    first_index = int(first_index)
    n_frames = int(n_frames)
    last = first_index + n_frames
    if n_frames <= 0 or first_index < 0 or last > trial.n_frames:
        raise CorpusError(
            f"mocap frames [{first_index}, {last}) are outside the trial's "
            f"[0, {trial.n_frames})",
            path=trial.path,
        )
    if n_frames > MAX_FRAMES:
        raise CorpusError(
            f"a segment of {n_frames} frames does not fit a C3D (at most {MAX_FRAMES})",
            path=trial.path,
        )
    spf = trial.subframes_per_frame or 4
    if trial.start_tc_frame is not None and trial.subframes_per_frame is not None:
        expected = trial.mocap_index_at(start_tc_frame)
        if expected != first_index:
            raise CorpusError(
                f"segment start index {first_index} is not the first mocap frame of video "
                f"frame {format_timecode(start_tc_frame)} (index {expected} by the "
                "trial's timecode)",
                path=trial.path,
            )
    window = slice(first_index, last)
    points = np.asarray(trial.points[window])
    stored = np.asarray(trial.residuals[window], dtype=np.float64)
    _write(
        path,
        trial.labels,
        points,
        _quantized_residuals(points, stored, trial.path),
        rate_hz=trial.rate_hz,
        start_tc_frame=int(start_tc_frame),
        start_subframe=0,
        subframes_per_frame=spf,
        subject_prefix=None,
        first_frame=0,
    )


# --------------------------------------------------------------------------------------
# probing


def probe_c3d(
    path: str | os.PathLike[str],
    *,
    required_markers: Sequence[str],
    head_ref_markers: Sequence[str],
    expected_rate_hz: float = 120.0,
    subframes_per_frame: int = 4,
) -> dict[str, Any]:
    """Check that a C3D is a facial capture this pipeline can place and use.

    Returns
    -------
    dict
        JSON-ready: ``rate_hz``, ``n_frames``, ``n_markers``, ``labels`` (stripped),
        ``subject``, ``start_timecode`` (label), ``start_tc_frame``, ``start_subframe``,
        ``subframes_per_frame``, ``drop_frame``, ``first_full_tc_frame`` and
        ``end_tc_frame`` (``[first, end)`` video frames fully covered), ``gap_fraction``
        (over all markers and frames), ``gap_fraction_per_marker`` (label -> fraction),
        ``missing`` (required markers absent), ``extra`` (labels in neither
        ``required_markers`` nor ``head_ref_markers``).

    Raises
    ------
    CorpusError
        Not a C3D / truncated, no points, a rate other than ``expected_rate_hz``, no
        TIMECODE group, non-drop-frame timecode, SUBFRAMESPERFRAME inconsistent with the
        rate, or a head reference marker missing.
    """
    src = _open(path)
    p = src.path
    _require_points(src)
    trial = _trial(src, None, None, None)
    if abs(trial.rate_hz - expected_rate_hz) > 1e-6 * expected_rate_hz:
        raise _fail(p, f"rate {trial.rate_hz:g} Hz, expected {expected_rate_hz:g} Hz")
    if "TIMECODE" not in src.params or trial.start_tc_frame is None:
        raise _fail(p, "no TIMECODE group: cannot place the trial on the video timeline")
    if trial.drop_frame is False:
        raise _fail(
            p,
            "timecode is non-drop-frame; the session timeline is 29.97 fps drop-frame",
        )
    implied = round(trial.rate_hz / _VIDEO_FPS)
    spf = trial.subframes_per_frame
    if spf is None or spf != implied or spf != subframes_per_frame:
        raise _fail(
            p,
            f"TIMECODE:SUBFRAMESPERFRAME is {spf}, but {trial.rate_hz:g} Hz / 29.97 fps "
            f"= {implied} (expected {subframes_per_frame})",
        )
    present = set(trial.labels)
    missing_refs = [m for m in head_ref_markers if m not in present]
    if missing_refs:
        raise _fail(
            p,
            f"head reference marker(s) missing: {', '.join(missing_refs)} "
            "(not a facial capture of the configured layout?)",
        )
    layout = set(required_markers) | set(head_ref_markers)
    gap = trial.residuals < 0
    per_marker = gap.mean(axis=0)
    first_full, end = trial.full_tc_range()
    return {
        "path": str(p),
        "rate_hz": trial.rate_hz,
        "n_frames": trial.n_frames,
        "n_markers": trial.n_markers,
        "labels": list(trial.labels),
        "subject": trial.subject,
        "start_timecode": format_timecode(trial.start_tc_frame),
        "start_tc_frame": trial.start_tc_frame,
        "start_subframe": trial.start_subframe,
        "subframes_per_frame": spf,
        "drop_frame": trial.drop_frame,
        "first_full_tc_frame": first_full,
        "end_tc_frame": end,
        "end_timecode": format_timecode(end),
        "gap_fraction": round(float(gap.mean()), 6),
        "gap_fraction_per_marker": {
            name: round(float(f), 6)
            for name, f in zip(trial.labels, per_marker, strict=True)
        },
        "missing": [m for m in required_markers if m not in present],
        "extra": [name for name in trial.labels if name not in layout],
    }
