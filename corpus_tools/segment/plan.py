"""Plan a pattern's segmentation: every cut item -> DV frames, mocap frames, DAT samples.

One plan per speaker and pattern reads ``takes.tsv`` and ``cuts.tsv``
(:mod:`corpus_tools.session.cutlist`), the inventory, and the per-take probes
(:func:`corpus_tools.session.probe.probe_take`) and syncs (:mod:`corpus_tools.sync`), and
maps
each cut ``[tc_in, tc_out)`` of ``n`` video frames onto the three recordings:

* **DV**: through the DV file's own per-frame timecodes (the probe's contiguous ``runs``):
  ``dv_first_frame`` is the index of the frame whose timecode is ``tc_in``; all ``n``
  frames must lie in one run (no timecode break inside a cut).
* **Mocap**: through the C3D's ``TIMECODE`` group and subframes, never a nominal rate:
  ``mocap_first_index = (tc_in - start_tc_frame) * 4 - start_subframe`` and
  ``n_mocap_frames = 4 * n``, all inside the trial.
* **DAT**: through the sync model ``t_dat = offset_s + (1 + drift_ppm * 1e-6) * t_video``
  with ``t_video = dv_first_frame * 1001 / 30000`` (s from the take's first DV frame):
  ``dat_first_sample = t_dat * 48000`` (a fractional DAT sample position), and
  ``n_audio_samples = audio_samples_for_frames(n)``; the clip's span on the DAT must lie
  inside the tape.

The sync model is used as the sync stage reports it: its ``offset_s`` already refers to
the picture (the per-speaker acoustic delay between the camera mic and the DAT mics is
applied there, :mod:`corpus_tools.sync`), so nothing is added here.

Every refusal names the file, the line and the item. A cut that crosses midnight
(``23:59:59;29`` to ``00:00:00;00``) is refused as ``tc_out`` not after ``tc_in``: a
session recorded across midnight would need its timecodes unwrapped first.

Coverage of the inventory (items not cut) is reported per category; whether missing items
are an error (a real session) or a warning (the sample session) is the caller's choice
(:func:`check_coverage`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Collection, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from corpus_tools.checks import check_option
from corpus_tools.errors import CorpusError
from corpus_tools.session.cutlist import Cut, Take, check_cuts, read_cuts, read_takes
from corpus_tools.session.inventory import CATEGORIES, Item
from corpus_tools.textio import read_json, read_tsv
from corpus_tools.timecode import audio_samples_for_frames, format_timecode

AUDIO_RATE_HZ = 48000
SUBFRAMES_PER_FRAME = 4
FRAME_NUM, FRAME_DEN = 1001, 30000  # seconds per video frame = 1001/30000
PLAN_VERSION = 1


@dataclass(frozen=True)
class PlannedItem:
    """One utterance's place in the three recordings of its take.

    Attributes
    ----------
    item_id, utterance_id, category, take
        Ids (``utterance_id = f"{speaker}-{pattern}-{item_id}"``).
    tc_in, tc_out
        Drop-frame labels, ``tc_out`` exclusive.
    tc_in_frame
        Timeline frame number of ``tc_in``.
    n_video_frames
        ``tc_out - tc_in``.
    dv_first_frame
        Index of the clip's first frame in the take's DV file.
    mocap_first_index
        Index of the clip's first mocap frame in the take's C3D trial.
    n_mocap_frames
        ``4 * n_video_frames``.
    dat
        The tape file (relative to the pattern's raw directory).
    dat_first_sample
        Fractional DAT sample position (48 kHz, DAT clock) of the first frame's instant.
    n_audio_samples
        ``audio_samples_for_frames(n_video_frames)`` at 48 kHz on the video clock.
    sync_offset_s, sync_drift_ppm
        The take's sync model (DAT time of the take's first DV frame, s; DAT clock
        drift, ppm).
    duration_s
        ``n_video_frames * 1001 / 30000``.
    """

    item_id: str
    utterance_id: str
    category: str
    take: str
    tc_in: str
    tc_out: str
    tc_in_frame: int
    n_video_frames: int
    dv_first_frame: int
    mocap_first_index: int
    n_mocap_frames: int
    dat: str
    dat_first_sample: float
    n_audio_samples: int
    sync_offset_s: float
    sync_drift_ppm: float
    duration_s: float


@dataclass(frozen=True)
class CoverageRow:
    """Inventory coverage of one category (or ``all``) for a speaker and pattern."""

    speaker: str
    pattern: str
    category: str
    n_inventory: int
    n_cut: int
    n_missing: int
    missing: tuple[str, ...]


@dataclass(frozen=True)
class Plan:
    """A pattern's plan: takes (in ``takes.tsv`` order) with their items (by ``tc_in``)."""

    speaker: str
    pattern: str
    takes: tuple[tuple[Take, tuple[PlannedItem, ...]], ...]
    coverage: tuple[CoverageRow, ...]

    def to_json(self) -> dict[str, Any]:
        """The ``plan.json`` document (see :func:`write_plan`)."""
        return {
            "plan_version": PLAN_VERSION,
            "speaker": self.speaker,
            "pattern": self.pattern,
            "audio_rate_hz": AUDIO_RATE_HZ,
            "subframes_per_frame": SUBFRAMES_PER_FRAME,
            "takes": [
                {
                    "take": take.take,
                    "dv": take.dv,
                    "c3d": take.c3d,
                    "dat": take.dat,
                    "items": [asdict(item) for item in items],
                }
                for take, items in self.takes
            ],
        }


# ------------------------------------------------------------------------------ inputs


def _read_object(path: str | os.PathLike[str], what: str) -> dict[str, Any]:
    """A JSON object from ``path`` (:func:`~corpus_tools.textio.read_json`)."""
    data = read_json(path, what)
    if not isinstance(data, dict):
        raise CorpusError(f"the {what} must be a JSON object", path=path)
    return data


def _require(doc: Mapping[str, Any], keys: Sequence[str], path: Any, what: str) -> None:
    missing = [k for k in keys if k not in doc]
    if missing:
        raise CorpusError(f"the {what} lacks {', '.join(missing)}", path=path)


def index_by_take(
    paths: Sequence[str | os.PathLike[str]], what: str, keys: Sequence[str]
) -> dict[str, tuple[dict[str, Any], str]]:
    """Load per-take JSON files: take -> (document, path); refuse two files for one take."""
    out: dict[str, tuple[dict[str, Any], str]] = {}
    for path in paths:
        doc = _read_object(path, what)
        _require(doc, ("take", *keys), path, what)
        take = str(doc["take"])
        if take in out:
            raise CorpusError(
                f"a second {what} for take {take!r} (the first is {out[take][1]})",
                path=path,
            )
        out[take] = (doc, os.fspath(path))
    return out


# ------------------------------------------------------------------------------ mapping


def _same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return Path(a).name == Path(b).name


def _check_probe(
    take: Take, probe: dict[str, Any], probe_path: str, raw_dir: Path, pattern: str
) -> None:
    if probe.get("pattern") != pattern:
        raise CorpusError(
            f"probe of take {take.take!r} is for pattern {probe.get('pattern')!r}, "
            f"planning {pattern!r}",
            path=probe_path,
        )
    for column in ("dv", "c3d", "dat"):
        probed = probe[column]["path"]
        listed = raw_dir / getattr(take, column)
        if not _same_file(probed, listed):
            raise CorpusError(
                f"take {take.take!r}: the probe read {column} {probed}, takes.tsv (line "
                f"{take.line}) lists {listed}",
                path=probe_path,
            )


def _break_text(dv: Mapping[str, Any], i: int) -> str:
    """The timecode break between runs ``i - 1`` and ``i`` of a probed DV take."""
    before, after = dv["runs"][i - 1], dv["runs"][i]
    last = format_timecode(before["tc_first_frame"] + before["n_frames"] - 1)
    return (
        f"the timecode break {last} -> {format_timecode(after['tc_first_frame'])} "
        f"before DV frame {after['dv_first_frame']} of {dv['path']}"
    )


def _dv_first_frame(cut: Cut, dv: dict[str, Any], where: str, cuts_path: Path) -> int:
    """Index in the DV file of the frame with timecode ``tc_in``; all frames in one run.

    The take's frames are found through their own timecodes (the probe's runs), never
    by counting frames from the take's start. Refused, naming the item, the break's
    timecodes and the file: a cut across a timecode break (its frames are not one
    recording), a cut inside the frames a break skips, and a ``tc_in`` that two runs
    both carry (the timecode restarted: the label is ambiguous).
    """
    runs = dv["runs"]
    holding = [
        i
        for i, r in enumerate(runs)
        if r["tc_first_frame"] <= cut.tc_in_frame < r["tc_first_frame"] + r["n_frames"]
    ]
    if len(holding) > 1:
        at = ", ".join(
            str(runs[i]["dv_first_frame"] + cut.tc_in_frame - runs[i]["tc_first_frame"])
            for i in holding
        )
        raise CorpusError(
            f"cut [{cut.tc_in}, {cut.tc_out}): timecode {cut.tc_in} occurs "
            f"{len(holding)} times in its DV take {dv['path']} (DV frames {at}: the "
            "timecode restarts), so the cut list cannot say which is meant",
            path=cuts_path,
            item=where,
        )
    if holding:
        i = holding[0]
        first, n = runs[i]["tc_first_frame"], runs[i]["n_frames"]
        if cut.tc_out_frame <= first + n:
            return int(runs[i]["dv_first_frame"] + cut.tc_in_frame - first)
        if i + 1 < len(runs):
            raise CorpusError(
                f"cut [{cut.tc_in}, {cut.tc_out}) spans {_break_text(dv, i + 1)}: its "
                "frames are not one recording; cut it on one side of the break",
                path=cuts_path,
                item=where,
            )
        raise CorpusError(
            f"cut [{cut.tc_in}, {cut.tc_out}) runs past the end of its DV take "
            f"{dv['path']} at {format_timecode(first + n)}",
            path=cuts_path,
            item=where,
        )
    for i in range(1, len(runs)):
        prev, run = runs[i - 1], runs[i]
        gap_lo = prev["tc_first_frame"] + prev["n_frames"]
        if gap_lo <= cut.tc_in_frame < run["tc_first_frame"]:
            inside = cut.tc_out_frame <= run["tc_first_frame"]
            raise CorpusError(
                f"cut [{cut.tc_in}, {cut.tc_out}) "
                + ("lies in the frames missing at " if inside else "spans ")
                + _break_text(dv, i)
                + ("" if inside else ": its frames are not one recording"),
                path=cuts_path,
                item=where,
            )
    spans = ", ".join(f"[{r['tc_first']}, {r['tc_end']})" for r in runs)
    raise CorpusError(
        f"cut [{cut.tc_in}, {cut.tc_out}) is outside its DV take {dv['path']}, "
        f"which covers {spans}",
        path=cuts_path,
        item=where,
    )


def _mocap_first_index(cut: Cut, c3d: dict[str, Any], where: str, cuts_path: Path) -> int:
    """First mocap frame of video frame ``tc_in`` (C3D timecode and subframes)."""
    spf = c3d["subframes_per_frame"]
    if spf != SUBFRAMES_PER_FRAME:
        raise CorpusError(
            f"C3D has {spf} subframes per frame, expected {SUBFRAMES_PER_FRAME}",
            path=c3d["path"],
        )
    first = (cut.tc_in_frame - c3d["start_tc_frame"]) * spf - c3d["start_subframe"]
    if first < 0 or first + spf * cut.n_frames > c3d["n_frames"]:
        raise CorpusError(
            f"cut [{cut.tc_in}, {cut.tc_out}) is outside its C3D trial {c3d['path']}, "
            f"which fully covers [{format_timecode(c3d['first_full_tc_frame'])}, "
            f"{format_timecode(c3d['end_tc_frame'])})",
            path=cuts_path,
            item=where,
        )
    return first


def _segment_offset(
    sync: dict[str, Any], t0: float, duration: float, cut: Cut, where: str, path: Path
) -> float:
    """The sync offset of the lag-line segment holding video ``[t0, t0 + duration)``.

    A take whose DAT jumps (a dropout, a pause of the deck) is synced as segments of one
    drift, each with its own offset (the sync result's ``jumps``); a cut is taken from
    the segment it lies in. A cut across a jump (or across the interval a jump is known
    to lie in) is refused: its DAT audio is not one piece.
    """
    offset = float(sync["offset_s"])
    for j in sync.get("jumps") or ():
        lo = float(j["t_video_s"]) - float(j["located_within_s"])
        hi = float(j["t_video_s"]) + float(j["located_within_s"])
        if t0 < hi and t0 + duration > lo:
            raise CorpusError(
                f"cut [{cut.tc_in}, {cut.tc_out}) spans a jump of "
                f"{float(j['size_s']) * 1e3:.1f} ms in the DAT's lag line at video "
                f"time {float(j['t_video_s']):.4f} s "
                f"(+-{float(j['located_within_s']):.4f} s) of take {cut.take}: its DAT "
                "audio is not one piece",
                path=path,
                item=where,
            )
        if t0 >= hi:
            offset = float(j["offset_s"])
    return offset


def _plan_item(
    cut: Cut,
    item: Item,
    take: Take,
    probe: dict[str, Any],
    sync: dict[str, Any],
    *,
    speaker: str,
    pattern: str,
    cuts_path: Path,
) -> PlannedItem:
    where = f"line {cut.line}, item {cut.item_id}"
    dv_first = _dv_first_frame(cut, probe["dv"], where, cuts_path)
    mocap_first = _mocap_first_index(cut, probe["c3d"], where, cuts_path)
    n = cut.n_frames
    n_audio = audio_samples_for_frames(n, AUDIO_RATE_HZ)
    drift_ppm = float(sync["drift_ppm"])
    ratio = 1.0 + drift_ppm * 1e-6
    t_video = dv_first * FRAME_NUM / FRAME_DEN
    duration = n * FRAME_NUM / FRAME_DEN
    offset_s = _segment_offset(sync, t_video, duration, cut, where, cuts_path)
    first_sample = (offset_s + ratio * t_video) * AUDIO_RATE_HZ
    last_sample = first_sample + ratio * n_audio
    tape_n = probe["dat"]["n_samples"]
    if first_sample < 0 or last_sample > tape_n:
        raise CorpusError(
            f"cut [{cut.tc_in}, {cut.tc_out}) maps to DAT samples "
            f"[{first_sample:.1f}, {last_sample:.1f}) through the sync model, outside its "
            f"tape {take.dat} of {tape_n} samples",
            path=cuts_path,
            item=where,
        )
    return PlannedItem(
        item_id=cut.item_id,
        utterance_id=f"{speaker}-{pattern}-{cut.item_id}",
        category=item.category,
        take=take.take,
        tc_in=format_timecode(cut.tc_in_frame),
        tc_out=format_timecode(cut.tc_out_frame),
        tc_in_frame=cut.tc_in_frame,
        n_video_frames=n,
        dv_first_frame=dv_first,
        mocap_first_index=mocap_first,
        n_mocap_frames=SUBFRAMES_PER_FRAME * n,
        dat=take.dat,
        dat_first_sample=first_sample,
        n_audio_samples=n_audio,
        sync_offset_s=offset_s,
        sync_drift_ppm=drift_ppm,
        duration_s=n * FRAME_NUM / FRAME_DEN,
    )


def coverage(
    speaker: str, pattern: str, inventory: Mapping[str, Item], cuts: Sequence[Cut]
) -> tuple[CoverageRow, ...]:
    """Inventory coverage: one row for ``all``, then one per category, missing ids in
    inventory order."""
    cut_ids = {c.item_id for c in cuts}
    rows = []
    for category in ("all", *CATEGORIES):
        ids = [i for i, it in inventory.items() if category in ("all", it.category)]
        missing = tuple(i for i in ids if i not in cut_ids)
        rows.append(
            CoverageRow(
                speaker,
                pattern,
                category,
                len(ids),
                len(ids) - len(missing),
                len(missing),
                missing,
            )
        )
    return tuple(rows)


def check_coverage(rows: Sequence[CoverageRow], mode: str) -> list[str]:
    """Warnings for missing items (``mode="warn"``), or refuse them (``mode="error"``)."""
    check_option("coverage mode", mode, ("warn", "error"))
    total = next(r for r in rows if r.category == "all")
    if total.n_missing == 0:
        return []
    detail = "; ".join(
        f"{r.category} {r.n_missing}/{r.n_inventory}"
        for r in rows
        if r.category != "all" and r.n_missing
    )
    shown = ", ".join(total.missing[:10]) + (", ..." if total.n_missing > 10 else "")
    message = (
        f"speaker {total.speaker} pattern {total.pattern}: {total.n_missing} of "
        f"{total.n_inventory} inventory items are not cut ({detail}): {shown}"
    )
    if mode == "error":
        raise CorpusError(message + " (coverage is an error for this speaker)")
    return [message]


def make_plan(
    raw_dir: str | os.PathLike[str],
    *,
    speaker: str,
    pattern: str,
    inventory: Mapping[str, Item],
    probes: Mapping[str, tuple[dict[str, Any], str]],
    syncs: Mapping[str, tuple[dict[str, Any], str]],
    only_takes: Collection[str] | None = None,
    cuts_path: str | os.PathLike[str] | None = None,
) -> Plan:
    """Validate the tables against each other and the probes, and map every cut.

    Parameters
    ----------
    raw_dir
        The pattern's raw directory (``<raw>/<pattern>``) holding ``takes.tsv`` and
        ``cuts.tsv``.
    speaker, pattern
        Ids for the utterance ids.
    inventory
        :func:`corpus_tools.session.inventory.read_inventory`.
    probes, syncs
        take -> (document, path) (:func:`index_by_take`) of the take probes and syncs.
        Every take with a cut needs both.
    only_takes
        Map only these takes (a take job plans its own take: the whole cut list is still
        validated, the probe and sync checks are those of the takes mapped).
    cuts_path
        The cut table to read instead of ``<raw_dir>/cuts.tsv`` (e.g. a proposed cut
        list written by another job).

    Raises
    ------
    CorpusError
        Any refusal of :mod:`corpus_tools.session.cutlist`, a probe or sync missing or not
        matching ``takes.tsv``, a cut outside its DV take, C3D trial or DAT tape.
    """
    raw = Path(raw_dir)
    takes = read_takes(raw / "takes.tsv")
    cuts_path = raw / "cuts.tsv" if cuts_path is None else Path(cuts_path)
    cuts = read_cuts(cuts_path)
    check_cuts(cuts, takes, inventory, cuts_path=cuts_path)
    for what, docs in (("probe", probes), ("sync", syncs)):
        for name, (_, path) in docs.items():
            if name not in takes:
                raise CorpusError(
                    f"{what} for take {name!r}, which {raw / 'takes.tsv'} does not list",
                    path=path,
                )
    by_take: dict[str, list[Cut]] = {}
    for cut in cuts:
        by_take.setdefault(cut.take, []).append(cut)
    planned: list[tuple[Take, tuple[PlannedItem, ...]]] = []
    for name, take in takes.items():
        if only_takes is not None and name not in only_takes:
            continue
        take_cuts = sorted(by_take.get(name, []), key=lambda c: c.tc_in_frame)
        if not take_cuts:
            planned.append((take, ()))
            continue
        for what, docs in (("probe", probes), ("sync", syncs)):
            if name not in docs:
                raise CorpusError(
                    f"no {what} JSON given for take {name!r} (it has "
                    f"{len(take_cuts)} cut(s) in cuts.tsv)",
                    path=raw / "takes.tsv",
                    item=f"line {take.line}",
                )
        probe, probe_path = probes[name]
        _require(probe, ("pattern", "dv", "c3d", "dat"), probe_path, "probe")
        _check_probe(take, probe, probe_path, raw, pattern)
        sync, sync_path = syncs[name]
        _require(sync, ("offset_s", "drift_ppm"), sync_path, "sync")
        if "dat" in sync and Path(str(sync["dat"])).stem != Path(take.dat).stem:
            raise CorpusError(
                f"sync of take {name!r} is against tape {sync['dat']!r}, takes.tsv (line "
                f"{take.line}) lists {take.dat}",
                path=sync_path,
            )
        items = tuple(
            _plan_item(
                cut,
                inventory[cut.item_id],
                take,
                probe,
                sync,
                speaker=speaker,
                pattern=pattern,
                cuts_path=cuts_path,
            )
            for cut in take_cuts
        )
        planned.append((take, items))
    return Plan(
        speaker,
        pattern,
        tuple(planned),
        coverage(speaker, pattern, inventory, cuts),
    )


# ------------------------------------------------------------------------------ outputs

COVERAGE_COLUMNS = (
    "speaker",
    "pattern",
    "category",
    "n_inventory",
    "n_cut",
    "n_missing",
    "missing",
)


def coverage_tsv(rows: Sequence[CoverageRow]) -> str:
    """The coverage table: one row for ``all`` then one per category; ``missing`` is a
    comma-separated id list (empty when complete)."""
    lines = ["\t".join(COVERAGE_COLUMNS)]
    for r in rows:
        values = (r.speaker, r.pattern, r.category, r.n_inventory, r.n_cut, r.n_missing)
        lines.append("\t".join([*map(str, values), ",".join(r.missing)]))
    return "\n".join(lines) + "\n"


def read_coverage(path: str | os.PathLike[str]) -> list[CoverageRow]:
    """Read a coverage table written from :func:`coverage_tsv`, rows in file order."""
    rows = []
    for row in read_tsv(Path(path), COVERAGE_COLUMNS):
        try:
            n_inventory, n_cut, n_missing = (
                int(row[k]) for k in ("n_inventory", "n_cut", "n_missing")
            )
        except ValueError:
            raise CorpusError(
                "n_inventory, n_cut and n_missing must be integers",
                path=path,
                item=f"line {row['_line']}",
            ) from None
        missing = tuple(m for m in row["missing"].split(",") if m)
        rows.append(
            CoverageRow(
                row["speaker"],
                row["pattern"],
                row["category"],
                n_inventory,
                n_cut,
                n_missing,
                missing,
            )
        )
    return rows


def plan_json_text(plan: Plan) -> str:
    """``plan.json`` as text (deterministic: fixed key order, ``repr`` floats)."""
    return json.dumps(plan.to_json(), indent=1) + "\n"


def read_plan(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a ``plan.json`` written by :func:`plan_json_text`."""
    doc = _read_object(path, "plan")
    _require(doc, ("speaker", "pattern", "takes"), path, "plan")
    if doc.get("plan_version") != PLAN_VERSION:
        raise CorpusError(
            f"plan version {doc.get('plan_version')!r}, this tool reads {PLAN_VERSION}",
            path=path,
        )
    return doc
