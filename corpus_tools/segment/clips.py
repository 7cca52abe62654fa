"""Cut one take's utterances into the corpus: video, audio and mocap clips of equal span.

For every item of a take in the plan (:mod:`corpus_tools.segment.plan`), three files are
written under ``<out-dir>`` (``data/<speaker>/<pattern>`` of the release layout). Each is
written through a temporary name, and the three are renamed into place only when all three
are complete, so a failure leaves neither a partial file nor an item with one clip missing:

``video/<item>.dv``
    The DV frames ``[dv_first_frame, dv_first_frame + n)`` of the take, byte for byte
    (:func:`corpus_tools.io.dv.cut_dv`): no re-encode, no remux, so every frame keeps its
    own timecode and recording date. Before cutting, the frames' own timecodes are checked
    to run from ``tc_in`` without a break.
``audio/<item>.wav``
    ``audio_samples_for_frames(n)`` samples at 48 kHz, 16-bit, both DAT channels, cut from
    the DAT through the sync model and resampled onto the video clock
    (:func:`corpus_tools.segment.audio.cut_dat_audio`): sample 0 is the instant of the first
    video frame.
``mocap/<item>.c3d``
    Mocap frames ``[mocap_first_index, mocap_first_index + 4 n)`` of the take's trial
    (:func:`corpus_tools.io.c3d.write_segment`): labels unprefixed, gaps kept as residual
    -1, a ``TIMECODE`` group whose start is ``tc_in`` with subframe 0.

Memory does not grow with the take: the DAT is read per clip (a seek, the clip's span plus
margins); the DV is copied by byte ranges and its per-frame timecodes are read through a
memory map; the C3D is read per clip as a window of mocap frames
(:func:`corpus_tools.io.c3d.read_c3d` with ``frames=``, memory-mapped for Intel float
files such as Vicon's; other C3D flavours go through ezc3d, which loads the whole trial,
about 15 times the file size, once per clip) and written in this process by the numpy
C3D writer (:mod:`corpus_tools.io.c3d_write`: the bytes ezc3d 1.7.2 writes, without its
~3 MB leak per write, so no writer process is needed).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from corpus_tools.errors import CorpusError
from corpus_tools.io.c3d import read_c3d, write_segment
from corpus_tools.io.dv import cut_dv, read_frame_timecodes
from corpus_tools.reuse import ReuseStore, file_identity, fingerprint
from corpus_tools.segment.audio import cut_dat_audio, write_clip_wav
from corpus_tools.timecode import FRAMES_PER_DAY, format_timecode

RECORD_KEYS = (
    "utterance_id",
    "speaker",
    "pattern",
    "item_id",
    "category",
    "take",
    "tc_in",
    "tc_out",
    "n_video_frames",
    "n_mocap_frames",
    "n_audio_samples",
    "duration_s",
    "sync_offset_s",
    "sync_drift_ppm",
)
"""Fields of a segment record (one per utterance) for the release index."""


def clip_paths(out_dir: str | os.PathLike[str], item_id: str) -> dict[str, Path]:
    """``video``/``audio``/``mocap`` clip paths of an item under ``out_dir``."""
    out = Path(out_dir)
    return {
        "video": out / "video" / f"{item_id}.dv",
        "audio": out / "audio" / f"{item_id}.wav",
        "mocap": out / "mocap" / f"{item_id}.c3d",
    }


def find_take(plan: Mapping[str, Any], take: str, plan_path: Any = None) -> dict[str, Any]:
    """The entry of ``take`` in a plan document."""
    for entry in plan["takes"]:
        if entry["take"] == take:
            return entry
    raise CorpusError(
        f"take {take!r} is not in the plan (takes: "
        f"{', '.join(e['take'] for e in plan['takes'])})",
        path=plan_path,
    )


def _check_dv_timecodes(tc: np.ndarray, item: Mapping[str, Any], dv_path: Path) -> None:
    first, n = item["dv_first_frame"], item["n_video_frames"]
    got = tc[first : first + n]
    want = (item["tc_in_frame"] + np.arange(n, dtype=np.int64)) % FRAMES_PER_DAY
    if got.shape != want.shape or not np.array_equal(got, want):
        bad = (
            int(np.flatnonzero(got != want[: got.shape[0]])[0])
            if got.shape[0] and not np.array_equal(got, want[: got.shape[0]])
            else got.shape[0]
        )
        found = format_timecode(int(got[bad])) if bad < got.shape[0] else "end of file"
        raise CorpusError(
            f"DV frame {first + bad} carries {found}, the plan expects "
            f"{format_timecode(int(want[bad]))} (plan and DV disagree: re-run the probe "
            "and plan)",
            path=dv_path,
            item=item["item_id"],
        )


def _write_mocap_clip(
    c3d_path: Path, out_path: Path, first: int, n_mocap: int, tc_in_frame: int
) -> None:
    """Read the clip's window of the trial and write it as a C3D clip."""
    window = read_c3d(c3d_path, frames=(first, first + n_mocap))
    # the window's own timecode must put its frame 0 at tc_in (write_segment checks)
    write_segment(window, out_path, 0, n_mocap, start_tc_frame=tc_in_frame)


def _write_item(
    item: Mapping[str, Any],
    dv_path: Path,
    c3d_path: Path,
    dat_path: Path,
    out_dir: Any,
) -> None:
    """Write an item's three clips: staged under hidden names, renamed when all are done.

    So an item is either complete (video, audio and mocap) or absent; a failure removes
    the staged files of the item.
    """
    final = clip_paths(out_dir, item["item_id"])
    staged = {k: p.with_name(f".{p.name}.staged") for k, p in final.items()}
    try:
        cut_dv(dv_path, staged["video"], item["dv_first_frame"], item["n_video_frames"])
        audio = cut_dat_audio(
            dat_path,
            item["dat_first_sample"],
            item["sync_drift_ppm"],
            item["n_audio_samples"],
        )
        write_clip_wav(staged["audio"], audio)
        del audio
        _write_mocap_clip(
            c3d_path,
            staged["mocap"],
            item["mocap_first_index"],
            item["n_mocap_frames"],
            item["tc_in_frame"],
        )
        for kind in ("video", "audio", "mocap"):
            os.replace(staged[kind], final[kind])
    except BaseException:
        for path in staged.values():
            path.unlink(missing_ok=True)
        raise


def segment_take(
    plan: Mapping[str, Any],
    take: str,
    raw_dir: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    plan_path: Any = None,
    reuse: ReuseStore | None = None,
) -> list[dict[str, Any]]:
    """Write the video, audio and mocap clips of every item of ``take``.

    With a ``reuse`` store, an item whose fingerprint (its plan entry, the identity of
    the take's DV, C3D and DAT files, the code: :mod:`corpus_tools.reuse`) is stored
    gets its three clips linked from there instead of cut again.

    Parameters
    ----------
    plan
        The plan document (:func:`corpus_tools.segment.plan.read_plan`).
    take
        The take to cut.
    raw_dir
        The pattern's raw directory (paths in the plan are relative to it).
    out_dir
        The take's directory; ``video/``, ``audio/``, ``mocap/`` are created.
    plan_path
        For messages.
    reuse
        Where unchanged items' clips are kept between runs (None: cut every item).

    Returns
    -------
    list of dict
        One record per utterance (:data:`RECORD_KEYS`), in the plan's order.
    """
    entry = find_take(plan, take, plan_path)
    raw = Path(raw_dir)
    items = entry["items"]
    if not items:
        return []
    dv_path, c3d_path, dat_path = (raw / entry[k] for k in ("dv", "c3d", "dat"))
    tc = read_frame_timecodes(dv_path)
    for item in items:
        _check_dv_timecodes(tc, item, dv_path)
    store = ReuseStore(None) if reuse is None else reuse
    raw_ids = [file_identity(p) for p in (dv_path, c3d_path, dat_path)]
    records = []
    for item in items:
        key = fingerprint("segment", item, raw_ids)
        final = clip_paths(out_dir, item["item_id"])
        if not store.fetch(key, final):
            _write_item(item, dv_path, c3d_path, dat_path, out_dir)
            store.keep(key, final)
        records.append(_record(plan, item))
    store.prune()
    return records


def _record(plan: Mapping[str, Any], item: Mapping[str, Any]) -> dict[str, Any]:
    """The item's segment record for the release index."""
    record = {
        "speaker": plan["speaker"],
        "pattern": plan["pattern"],
        **{k: item[k] for k in RECORD_KEYS if k in item},
    }
    return {k: record[k] for k in RECORD_KEYS}
