"""Probe raw files before any stage trusts them: what they are, where they sit in time.

One probe per take reads the headers of its DV file, its C3D trial and its DAT tape
(through :func:`corpus_tools.io.dv.probe_dv`, :func:`corpus_tools.io.c3d.probe_c3d` and
:func:`corpus_tools.io.wav.probe_wav`, which refuse the bad files: DV cut mid-frame or PAL,
a WAV at 44.1 kHz or 24-bit, a C3D at another rate, without timecode or without a head
reference marker) and cross-checks them: the C3D trial must overlap the DV take on the
timecode timeline, with 4 mocap subframes per video frame, and the DV audio must be the
48 kHz 16-bit stereo track the sync stage listens to.

A file's type is judged by its content and by its extension; a file whose content is not
what its extension says (a WAV renamed ``.dv``, a text file named ``.c3d``) is refused by
name before the format reader sees it.

The take probe's JSON (``probe_take``) is what :mod:`corpus_tools.segment.plan` reads:
besides the readers' fields it lists the DV take's contiguous timecode ``runs`` (a take
with a timecode break has several), so a cut is mapped to DV frames through the frames' own
timecodes, and every ``break`` between them (the DV frame after it, the timecodes either
side, forward jump or restart; the probe command logs one line per break).

Timecode breaks and the C3D trial: a C3D carries one start timecode and counts its frames
from it (4 per video frame, genlocked), so it cannot show a break of its own; what is
checked is where its timecode puts it against each DV run: every run records how many
timeline frames it shares with the trial (``c3d_overlap_frames``), at least one run must
share some, and the plan refuses a cut whose ``[tc_in, tc_out)`` the trial does not cover.
Frames dropped from the DV capture leave the trial's mocap continuous across the gap; a
run whose timecode restarted on a new origin lies, by its labels, outside a trial recorded
on the shared generator's timecode, and its cuts are refused as outside the trial.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from corpus_tools.checks import check_option
from corpus_tools.errors import CorpusError
from corpus_tools.io.c3d import probe_c3d
from corpus_tools.io.dv import probe_dv_timecodes, timecode_step
from corpus_tools.io.dv import timecode_runs as dv_timecode_runs
from corpus_tools.io.wav import probe_wav
from corpus_tools.session.layout import PATTERNS, Layout, read_layout
from corpus_tools.timecode import format_timecode

DEFAULT_LAYOUT = Path("config/layouts/atr137.tsv")
"""Layout used when none is given (relative to the working directory)."""

SUBFRAMES_PER_FRAME = 4
"""Mocap frames per video frame (120 Hz genlocked to 29.97 fps)."""

MOCAP_RATE_HZ = 120.0
DV_AUDIO = (48000, 2, 16)  # rate (Hz), channels, bits: what the sync stage needs

KINDS = {".dv": "dv", ".c3d": "c3d", ".wav": "dat"}
"""File extension (lower case) -> kind of raw file."""

_DIRS = {"dv": "dv", "mocap": "c3d", "dat": "dat"}  # raw layout directory -> kind


def sniff_kind(path: str | os.PathLike[str]) -> str | None:
    """The kind of raw file its first bytes say it is: ``dv``, ``c3d``, ``dat`` or None.

    DV: a DIF header block of sequence 0 (ID bytes ``SCT=0``, ``Dseq=0``, ``DBN=0``);
    C3D: byte 2 is the parameter-section key 0x50; WAV: ``RIFF``/``RF64`` with ``WAVE``;
    DV in AVI is reported as ``avi``.
    """
    try:
        with open(path, "rb") as f:
            head = f.read(12)
    except OSError as exc:
        raise CorpusError(
            f"cannot read the file ({exc.strerror or exc})", path=path
        ) from exc
    if len(head) >= 12 and head[:4] in (b"RIFF", b"RF64"):
        if head[8:12] == b"WAVE":
            return "dat"
        if head[8:12] == b"AVI ":
            return "avi"
    dif_header = len(head) >= 3 and head[0] >> 5 == 0 and head[1] >> 4 == 0
    if dif_header and head[1] & 7 == 7 and head[2] == 0:
        return "dv"
    if len(head) >= 2 and head[1] == 0x50 and head[0] >= 1:
        return "c3d"
    return None


_KIND_NAMES = {
    "dv": "an NTSC DV file",
    "c3d": "a C3D file",
    "dat": "a WAV file",
    "avi": "an AVI file",
}


def check_kind(path: str | os.PathLike[str], expected: str | None = None) -> str:
    """The kind of ``path`` by extension and content; refuse when they disagree.

    Parameters
    ----------
    path
        The file.
    expected
        The kind the caller needs (``dv``, ``c3d``, ``dat``); None takes the extension's.

    Raises
    ------
    CorpusError
        Missing file, unknown extension with unrecognised content, or content that is not
        what the extension (or ``expected``) says.
    """
    if expected is not None:
        check_option("kind of raw file", expected, tuple(KINDS.values()))
    p = Path(path)
    if not p.is_file():
        raise CorpusError("file not found" if not p.exists() else "not a file", path=p)
    by_ext = KINDS.get(p.suffix.lower())
    want = expected or by_ext
    found = sniff_kind(p)
    if want is None:
        if found is not None and found in KINDS.values():
            return found
        raise CorpusError(
            f"unknown kind of file: extension {p.suffix!r} is none of "
            f"{', '.join(sorted(KINDS))} and the content is not recognised",
            path=p,
        )
    if found is not None and found != want:
        raise CorpusError(
            f"not what its extension says: expected {_KIND_NAMES[want]}, the content is "
            f"{_KIND_NAMES[found]}",
            path=p,
        )
    # found None: the content is unrecognised; the format reader refuses it in its words
    return want


def pattern_from_path(path: str | os.PathLike[str]) -> str | None:
    """A raw file's pattern from its place ``<raw>/<pattern>/{dv,mocap,dat}/<file>``."""
    p = Path(os.path.abspath(path))
    if p.parent.name in _DIRS and p.parent.parent.name in PATTERNS:
        return p.parent.parent.name
    return None


def _jsonable(value: Any) -> Any:
    if isinstance(value, Fraction):
        return f"{value.numerator}/{value.denominator}"
    if isinstance(value, tuple | list):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value


def timecode_runs(tc_frames: np.ndarray) -> list[dict[str, int]]:
    """Contiguous stretches of a DV file's per-frame timecodes.

    Returns
    -------
    list of dict
        ``dv_first_frame`` (index in the file), ``tc_first_frame`` (timeline frame
        number), ``n_frames``: :func:`corpus_tools.io.dv.timecode_runs` as dicts; a new
        run starts wherever a frame's timecode is not the previous one plus one (modulo
        24 hours).
    """
    return [
        {
            "dv_first_frame": r.dv_first_frame,
            "tc_first_frame": r.tc_first_frame,
            "n_frames": r.n_frames,
        }
        for r in dv_timecode_runs(tc_frames)
    ]


def timecode_breaks(tc_frames: np.ndarray) -> list[dict[str, Any]]:
    """Every discontinuity of a DV file's per-frame timecodes, in file order.

    Returns
    -------
    list of dict
        ``dv_frame`` (index of the first frame after the break), ``tc_before`` and
        ``tc_after`` (labels of the frames either side), ``tc_step_frames`` (signed
        timeline step between them, :func:`corpus_tools.io.dv.timecode_step`: 1 would be
        no break) and ``kind``: ``"forward"`` (the timecode skips ``tc_step_frames - 1``
        frames: frames dropped in capture, or a camera stopped on free-run timecode) or
        ``"restart"`` (it goes back or stands still: a new timecode origin).
    """
    tc = np.asarray(tc_frames, dtype=np.int64)
    out = []
    for run in dv_timecode_runs(tc)[1:]:
        k = run.dv_first_frame
        step = timecode_step(int(tc[k - 1]), int(tc[k]))
        out.append(
            {
                "dv_frame": k,
                "tc_before": format_timecode(int(tc[k - 1])),
                "tc_after": format_timecode(int(tc[k])),
                "tc_step_frames": step,
                "kind": "forward" if step > 1 else "restart",
            }
        )
    return out


def describe_break(brk: Mapping[str, Any]) -> str:
    """One line for a timecode break of :func:`timecode_breaks` (for logs and errors)."""
    what = (
        f"{brk['tc_step_frames'] - 1} frame(s) missing"
        if brk["kind"] == "forward"
        else "the timecode restarts"
    )
    return (
        f"timecode break before DV frame {brk['dv_frame']}: {brk['tc_before']} -> "
        f"{brk['tc_after']} ({what})"
    )


def probe_dv_json(path: str | os.PathLike[str]) -> dict[str, Any]:
    """:func:`probe_dv` as a JSON-ready dict, plus ``frame_rate_hz``, ``duration_s``, the
    contiguous timecode ``runs`` (:func:`timecode_runs`, with labels) and the timecode
    ``breaks`` between them (:func:`timecode_breaks`; empty for a continuous take)."""
    check_kind(path, "dv")
    info, tc = probe_dv_timecodes(path)
    out = _jsonable(dataclasses.asdict(info))
    out["path"] = os.fspath(path)
    out["frame_rate_hz"] = float(info.frame_rate)
    out["duration_s"] = info.duration_s
    runs: list[dict[str, Any]] = []
    for run in timecode_runs(tc):
        runs.append(
            {
                **run,
                "tc_first": format_timecode(run["tc_first_frame"]),
                "tc_end": format_timecode(run["tc_first_frame"] + run["n_frames"]),
            }
        )
    out["runs"] = runs
    out["breaks"] = timecode_breaks(tc)
    return out


def probe_wav_json(path: str | os.PathLike[str]) -> dict[str, Any]:
    """:func:`probe_wav` (48 kHz, 2 channels, 16-bit PCM) as a JSON-ready dict."""
    check_kind(path, "dat")
    out = _jsonable(dataclasses.asdict(probe_wav(path)))
    return {"path": os.fspath(path), **out}


def probe_c3d_json(
    path: str | os.PathLike[str], layout: Layout, pattern: str
) -> dict[str, Any]:
    """:func:`probe_c3d` against the pattern's markers of ``layout``, JSON-ready."""
    check_kind(path, "c3d")
    markers = layout.for_pattern(pattern)
    out = probe_c3d(
        path,
        required_markers=markers.names,
        head_ref_markers=markers.names_with_role("head_ref"),
        expected_rate_hz=MOCAP_RATE_HZ,
        subframes_per_frame=SUBFRAMES_PER_FRAME,
    )
    out = _jsonable(out)
    out["path"] = os.fspath(path)
    return {"pattern": pattern, "layout": layout.name, **out}


def probe_file(
    path: str | os.PathLike[str],
    *,
    pattern: str | None = None,
    layout: str | os.PathLike[str] = DEFAULT_LAYOUT,
) -> dict[str, Any]:
    """Probe one raw file, whatever its kind (``corpus-tools probe PATH``).

    Parameters
    ----------
    path
        A DV, C3D or WAV file.
    pattern
        Marker pattern for a C3D; default: from the file's place in the raw layout
        (``<raw>/<pattern>/mocap/<take>.c3d``).
    layout
        Marker layout table (used for a C3D only).

    Returns
    -------
    dict
        ``{"kind": "dv" | "c3d" | "dat", ...}`` plus the kind's probe fields.
    """
    kind = check_kind(path)
    if kind == "dv":
        return {"kind": kind, **probe_dv_json(path)}
    if kind == "dat":
        return {"kind": kind, **probe_wav_json(path)}
    pattern = pattern or pattern_from_path(path)
    if pattern is None:
        raise CorpusError(
            "cannot tell the marker pattern of this C3D: it is not under "
            "<raw>/<pattern>/mocap/; give --pattern",
            path=path,
        )
    return {"kind": kind, **probe_c3d_json(path, read_layout(layout), pattern)}


def probe_take(
    take: str,
    *,
    dv: str | os.PathLike[str],
    c3d: str | os.PathLike[str],
    dat: str | os.PathLike[str],
    pattern: str,
    layout: str | os.PathLike[str] = DEFAULT_LAYOUT,
) -> dict[str, Any]:
    """Probe the three files of one take and check that they belong together.

    Returns
    -------
    dict
        ``take``, ``pattern``, ``dv`` (:func:`probe_dv_json`), ``c3d``
        (:func:`probe_c3d_json`), ``dat`` (:func:`probe_wav_json`) and ``overlap``: the
        timeline frames ``[tc_first_frame, tc_end_frame)`` (and labels) covered by both
        the DV take and every mocap subframe of the C3D trial.

    Raises
    ------
    CorpusError
        Any refusal of the file probes; DV audio other than 48 kHz 16-bit stereo; a C3D
        trial that does not overlap the DV take on the timeline.
    """
    check_option("pattern", pattern, PATTERNS)
    dv_info = probe_dv_json(dv)
    audio = (dv_info["audio_rate_hz"], dv_info["audio_channels"], dv_info["audio_bits"])
    if audio != DV_AUDIO:
        raise CorpusError(
            f"DV audio is {audio[0]} Hz, {audio[1]} channel(s), {audio[2]}-bit; the sync "
            "needs the camera track at 48000 Hz, 2 channels, 16-bit",
            path=dv,
            item=f"take {take}",
        )
    c3d_info = probe_c3d_json(c3d, read_layout(layout), pattern)
    dat_info = probe_wav_json(dat)
    dv_first = dv_info["first_tc_frame"]
    dv_end = max(r["tc_first_frame"] + r["n_frames"] for r in dv_info["runs"])
    dv_start = min(r["tc_first_frame"] for r in dv_info["runs"])
    mo_first, mo_end = c3d_info["first_full_tc_frame"], c3d_info["end_tc_frame"]
    lo, hi = max(dv_start, mo_first), min(dv_end, mo_end)
    for run in dv_info["runs"]:
        a = max(run["tc_first_frame"], mo_first)
        b = min(run["tc_first_frame"] + run["n_frames"], mo_end)
        run["c3d_overlap_frames"] = max(0, b - a)
    if hi <= lo or not any(r["c3d_overlap_frames"] for r in dv_info["runs"]):
        raise CorpusError(
            f"the C3D trial [{format_timecode(mo_first)}, {format_timecode(mo_end)}) does "
            f"not overlap the DV take {dv} [{format_timecode(dv_first)}, "
            f"{format_timecode(dv_end)}) on the timecode timeline (wrong file in "
            "takes.tsv?)",
            path=c3d,
            item=f"take {take}",
        )
    return {
        "take": take,
        "pattern": pattern,
        "dv": dv_info,
        "c3d": c3d_info,
        "dat": dat_info,
        "overlap": {
            "tc_first_frame": lo,
            "tc_end_frame": hi,
            "tc_first": format_timecode(lo),
            "tc_end": format_timecode(hi),
            "n_frames": hi - lo,
        },
    }
