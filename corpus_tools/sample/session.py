"""Generate the synthetic raw session (DV, C3D, DAT, cut lists) and its ground truth.

:func:`generate_session` writes, for each marker pattern, exactly the raw contract of
DESIGN.md plus ``truth/`` (see :mod:`corpus_tools.sample.truth`)::

    <out>/<pattern>/dv/<take>.dv          NTSC DV, camera-mic audio on both channels
    <out>/<pattern>/mocap/<take>.c3d      "<speaker>:<marker>" labels, TIMECODE group
    <out>/<pattern>/dat/<pattern>_tape1.wav   48 kHz 16-bit stereo, drifting clock
    <out>/<pattern>/takes.tsv             take, dv, c3d, dat (relative to the pattern dir)
    <out>/<pattern>/cuts.tsv              item_id, take, tc_in, tc_out (drop-frame)
    <out>/<pattern>/script.tsv            take, item_id, text in reading order (text: kana,
                                          corpus_tools.sample.text)
    <out>/truth/...

Timing. Each pattern is one timecode timeline (frame ``n`` at ``n * 1001 / 30000`` s).
Take ``k`` has DV frames ``[S_k, S_k + N_k)``; its C3D trial starts ``pre_k`` video frames
earlier (``TIMECODE`` = ``S_k - pre_k``) and ends ``post_k`` after, with 4 mocap frames per
video frame, so mocap frame ``i`` lies at ``(S_k - pre_k) * 1001/30000 + i * 1001/120000``
s (119.88 Hz; the header says 120). The DAT's sample ``j`` lies at timeline time
``tape.start_s + j / (48000 * (1 + drift_ppm * 1e-6))``; the tape starts 3-8 s before the
first take and ends 2-5 s after the last. The truth offset of a take is
``(S_k * 1001/30000 - tape.start_s) * (1 + drift_ppm * 1e-6)``: the DAT time of its first
DV frame. No acoustic delay between the microphones (the truth is the lag itself).

Motion, frames and the lab placement are described in :mod:`corpus_tools.sample.motion`;
the picture in :mod:`corpus_tools.sample.render`.

Determinism: every random draw comes from a generator seeded by ``(seed, pattern, stream,
index)``, so the same arguments give the same bytes, and a pattern's files do not depend on
which other patterns are generated with it.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import wave
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any, TypedDict

import numpy as np

from corpus_tools.atomic import atomic_path
from corpus_tools.checks import check_option
from corpus_tools.errors import CorpusError
from corpus_tools.io.c3d import write_c3d
from corpus_tools.io.dv import write_dv
from corpus_tools.sample import motion as mo
from corpus_tools.sample.acoustics import (
    active_rms,
    dat_offset_s,
    iter_camera_mic,
    iter_dat,
)
from corpus_tools.sample.plan import (
    FRAME_S,
    PATTERN_CODES,
    RATE_HZ,
    STREAM_CAMERA,
    STREAM_DAT,
    STREAM_GAPS,
    STREAM_MOTION,
    STREAM_NOISE,
    SUBFRAMES,
    Drives,
    PatternPlan,
    TakePlan,
    open_source,
    plan_pattern,
    rng_for,
)
from corpus_tools.sample.render import FaceRenderer
from corpus_tools.sample.truth import (
    NOISES_COLUMNS,
    READINGS_COLUMNS,
    MarkerTruthWriter,
    pose_table,
    write_json,
    write_table,
    write_tsv,
)
from corpus_tools.session.inventory import read_inventory
from corpus_tools.session.layout import PATTERNS, Layout, read_layout
from corpus_tools.timecode import audio_samples_for_frames, format_timecode

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_INVENTORY = REPO_ROOT / "config" / "inventory.tsv"
DEFAULT_LAYOUT = REPO_ROOT / "config" / "layouts" / "atr137.tsv"
ITEMS_CHOICES = ("sample", "all")
NOISE_MM = 0.2
"""Measurement noise, standard deviation per coordinate (mm)."""


class _MicSettings(TypedDict):
    """Keywords of :func:`~corpus_tools.sample.acoustics.iter_camera_mic`."""

    snr_db: float
    band_hz: tuple[float, float]
    gain: float
    rt60_s: float


CAMERA_MIC: _MicSettings = {
    "snr_db": 20.0,
    "band_hz": (150.0, 5000.0),
    "gain": 0.25,
    "rt60_s": 0.2,
}
CAMERA_MIC_DRR_DB = 8.0
DAT_SNR_DB = 40.0
_CHUNK_FRAMES = 4800  # mocap frames per processing chunk (40 s)
_RECORDING_DAY = datetime(2004, 3, 1, tzinfo=UTC)


@dataclass(frozen=True)
class SessionTruth:
    """What :func:`generate_session` made.

    Attributes
    ----------
    out_dir
        The session directory.
    seed, speaker, items
        The arguments it was made with.
    plans
        One :class:`~corpus_tools.sample.plan.PatternPlan` per pattern (the timeline).
    offsets_s
        ``{take: offset_s}``: DAT time of each take's first DV frame.
    """

    out_dir: Path
    seed: int
    speaker: str
    items: str
    plans: tuple[PatternPlan, ...]
    offsets_s: dict[str, float]

    @property
    def patterns(self) -> tuple[str, ...]:
        return tuple(p.pattern for p in self.plans)

    def plan(self, pattern: str) -> PatternPlan:
        return next(p for p in self.plans if p.pattern == pattern)


def _check_args(
    out_dir: Path, items: str, patterns: Sequence[str], speaker: str
) -> tuple[str, ...]:
    check_option("--items", items, ITEMS_CHOICES)
    if isinstance(patterns, str):
        patterns = patterns.split(",")
    chosen = [p.strip() for p in patterns if p.strip()]
    unknown = [p for p in chosen if p not in PATTERNS]
    if unknown or not chosen:
        raise CorpusError(
            f"patterns {','.join(chosen) or '(none)'}: expected a comma list of "
            f"{', '.join(PATTERNS)}"
        )
    if not speaker or not speaker.replace("_", "").isalnum() or not speaker.isascii():
        raise CorpusError(
            f"speaker {speaker!r} must be ASCII letters, digits or '_' (it becomes the "
            "C3D subject prefix and the first field of '-'-separated utterance ids)"
        )
    if out_dir.exists() and (not out_dir.is_dir() or _holds_files(out_dir)):
        raise CorpusError(
            "output directory exists and is not empty; choose a new directory or remove it",
            path=out_dir,
        )
    return tuple(sorted(set(chosen), key=PATTERN_CODES.__getitem__))


def _holds_files(directory: Path) -> bool:
    """Whether anything but (empty) directories lies under ``directory``.

    Snakemake creates the parent directories of a rule's outputs before the job runs, so
    an output tree of empty directories counts as empty.
    """
    return any(not p.is_dir() or p.is_symlink() for p in directory.rglob("*"))


def generate_session(
    out_dir: str | os.PathLike[str],
    *,
    seed: int = 2004,
    items: str = "sample",
    patterns: Sequence[str] = PATTERNS,
    speaker: str = "SAMPLE",
    inventory_path: str | os.PathLike[str] = DEFAULT_INVENTORY,
    layout_path: str | os.PathLike[str] = DEFAULT_LAYOUT,
) -> SessionTruth:
    """Write a synthetic raw session and its ground truth into ``out_dir``.

    Parameters
    ----------
    out_dir
        New directory, or one holding only empty directories (as Snakemake prepares
        it); the session is built in a temporary directory beside it and renamed into
        place at the end, so a failure leaves nothing behind.
    seed
        Seed of every random draw (same seed, same bytes).
    items
        ``"sample"``: two takes of three items per pattern (all four categories, about
        8 s of DV per take); ``"all"``: the whole inventory per pattern in takes of
        7.5-9 minutes (about 45 minutes of DV per pattern).
    patterns
        Marker patterns to generate (``full``, ``half``, ``forehead``): a sequence or a
        comma list; generated in that canonical order whatever the order given.
    speaker
        Speaker id: the C3D subject prefix and the ``speaker`` of the truth.
    inventory_path, layout_path
        The prompt inventory and marker layout tables.

    Returns
    -------
    SessionTruth
        The plan of every pattern and the truth sync offsets.

    Raises
    ------
    CorpusError
        Bad arguments, unreadable tables, or an ``out_dir`` that already holds files.
    """
    out = Path(out_dir)
    chosen = _check_args(out, items, patterns, speaker)
    inventory = read_inventory(inventory_path)
    layout = read_layout(layout_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".part", dir=out.parent))
    try:
        scratch = tmp / ".scratch"
        scratch.mkdir()
        plans: list[PatternPlan] = []
        offsets: dict[str, float] = {}
        for pattern in chosen:
            plan = _generate_pattern(
                tmp, scratch, pattern, seed, inventory, layout, items, speaker
            )
            plans.append(plan)
            for take in plan.takes:
                offsets[take.name] = dat_offset_s(
                    take.dv_start_frame * FRAME_S, plan.tape.start_s, plan.tape.drift_ppm
                )
        shutil.rmtree(scratch)
        truth = SessionTruth(out, int(seed), speaker, items, tuple(plans), offsets)
        _write_session_truth(tmp, truth, layout)
        if out.exists():
            if _holds_files(out):  # someone wrote into it meanwhile: keep their files
                raise CorpusError("output directory filled up while generating", path=out)
            shutil.rmtree(out)  # only empty directories (see _holds_files)
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return truth


# ------------------------------------------------------------------------ per pattern


def _generate_pattern(
    root: Path,
    scratch: Path,
    pattern: str,
    seed: int,
    inventory: dict[str, Any],
    layout: Layout,
    items: str,
    speaker: str,
) -> PatternPlan:
    source_path = scratch / f"{pattern}_source.f32"
    plan, drives = plan_pattern(pattern, seed, inventory, items, source_path)
    source = open_source(source_path, plan.n_source_samples)
    ref_rms = active_rms(source, RATE_HZ)
    pdir = root / pattern
    for j, take in enumerate(plan.takes):
        _generate_take(
            root,
            pdir,
            plan,
            take,
            drives[take.name],
            j,
            seed,
            layout,
            speaker,
            source,
            ref_rms,
        )
    _write_dat(pdir / "dat" / f"{plan.tape.name}.wav", plan, seed, source, ref_rms)
    del source
    tape_rel = f"dat/{plan.tape.name}.wav"
    write_tsv(
        pdir / "takes.tsv",
        ("take", "dv", "c3d", "dat"),
        [(t.name, f"dv/{t.name}.dv", f"mocap/{t.name}.c3d", tape_rel) for t in plan.takes],
    )
    write_tsv(
        pdir / "cuts.tsv",
        ("item_id", "take", "tc_in", "tc_out"),
        [
            (it.item_id, it.take, format_timecode(it.tc_in), format_timecode(it.tc_out))
            for t in plan.takes
            for it in t.items
        ],
    )
    write_tsv(
        pdir / "script.tsv",
        ("take", "item_id", "text"),
        [
            (t.name, item_id, text)
            for t in plan.takes
            for item_id, text in zip(t.script, t.script_texts, strict=True)
        ],
    )
    _write_reading_truth(root / "truth" / pattern, plan)
    return plan


def _write_reading_truth(truth_dir: Path, plan: PatternPlan) -> None:
    """``readings.tsv`` and ``noises.tsv`` of a pattern (see :mod:`.truth`)."""
    readings: list[tuple[object, ...]] = []
    noises: list[tuple[object, ...]] = []
    for take in plan.takes:
        t0 = plan.take_start_rel_s(take)
        for r in take.readings:
            skipped = r.kind == "skipped"
            readings.append(
                (
                    take.name,
                    r.script_index,
                    r.item_id,
                    r.kind,
                    "" if skipped else r.onset_sample / RATE_HZ - t0,
                    "" if skipped else r.offset_sample / RATE_HZ - t0,
                    int(r.valid),
                )
            )
        for n in take.noises:
            noises.append(
                (
                    take.name,
                    n.kind,
                    n.onset_sample / RATE_HZ - t0,
                    n.offset_sample / RATE_HZ - t0,
                )
            )
    write_tsv(truth_dir / "readings.tsv", READINGS_COLUMNS, readings)
    write_tsv(truth_dir / "noises.tsv", NOISES_COLUMNS, noises)


def _generate_take(
    root: Path,
    pdir: Path,
    plan: PatternPlan,
    take: TakePlan,
    drives: Drives,
    j: int,
    seed: int,
    layout: Layout,
    speaker: str,
    source: np.ndarray,
    ref_rms: float,
) -> None:
    pattern = plan.pattern
    pat_layout = layout.for_pattern(pattern)
    names = pat_layout.names
    roles = tuple(m.role for m in pat_layout.markers)
    full_index = {n: i for i, n in enumerate(layout.names)}
    sel = np.array([full_index[n] for n in names], np.int64)
    model = mo.marker_model(layout)

    n_mocap = take.n_mocap_frames
    t_all = take.mocap_time_s(np.arange(n_mocap))
    motion = mo.draw_take_motion(
        rng_for(seed, pattern, STREAM_MOTION, j), float(t_all[0]), float(t_all[-1])
    )
    gaps = mo.draw_gaps(
        rng_for(seed, pattern, STREAM_GAPS, j),
        n_mocap,
        roles,
        names,
        protect_first=10 if j == 0 else 0,
    )
    occluded = mo.gap_mask(gaps, n_mocap, len(names))
    noise_rng = rng_for(seed, pattern, STREAM_NOISE, j)

    points = np.empty((n_mocap, len(names), 3), np.float64)
    head_r = np.empty((n_mocap, 3, 3))
    head_t = np.empty((n_mocap, 3))
    torso_r = np.empty((n_mocap, 3, 3))
    torso_t = np.empty((n_mocap, 3))
    dv_first = SUBFRAMES * take.pre_frames  # mocap frame at DV frame 0
    dv_lab = np.empty((take.n_video_frames, len(layout.names), 3), np.float32)
    truth_dir = root / "truth" / pattern
    with atomic_path(truth_dir / f"{take.name}_markers.parquet") as tmp_markers:
        writer = MarkerTruthWriter(tmp_markers, names)
        try:
            for a in range(0, n_mocap, _CHUNK_FRAMES):
                b = min(a + _CHUNK_FRAMES, n_mocap)
                t = t_all[a:b]
                pose = mo.poses(motion, t)
                local = mo.face_positions(
                    model,
                    drives.opening[a:b],
                    drives.rounding[a:b],
                    motion.blinks(t),
                    motion.brows(t),
                    pose.pitch_rad,
                )
                lab = mo.to_lab(model, local, pose)
                meas = lab[:, sel] + noise_rng.normal(0.0, NOISE_MM, (b - a, len(names), 3))
                meas[occluded[a:b]] = np.nan
                points[a:b] = meas
                head_r[a:b], head_t[a:b] = pose.head_r, pose.head_t_mm
                torso_r[a:b], torso_t[a:b] = pose.torso_r, pose.torso_t_mm
                writer.write(a, local[:, sel], occluded[a:b])
                rel = np.arange(a, b) - dv_first
                on_dv = (rel >= 0) & (rel % SUBFRAMES == 0)
                on_dv &= rel // SUBFRAMES < take.n_video_frames
                dv_lab[rel[on_dv] // SUBFRAMES] = lab[on_dv]
        finally:
            writer.close()
    write_table(
        truth_dir / f"{take.name}_pose.parquet",
        pose_table(head_r, head_t, torso_r, torso_t),
    )
    write_c3d(
        pdir / "mocap" / f"{take.name}.c3d",
        names,
        points,
        rate_hz=120.0,
        start_timecode=format_timecode(take.c3d_start_frame),
        subframes_per_frame=SUBFRAMES,
        subject_prefix=speaker,
    )
    del points
    # DV: camera-mic audio on both channels, picture from the true lab markers.
    n_audio = audio_samples_for_frames(take.n_video_frames)
    mic = np.concatenate(
        list(
            iter_camera_mic(
                source,
                RATE_HZ,
                rng_for(seed, pattern, STREAM_CAMERA, j),
                start_s=plan.take_start_rel_s(take),
                duration_s=n_audio / RATE_HZ,
                drr_db=CAMERA_MIC_DRR_DB,
                reference_rms=ref_rms,
                **CAMERA_MIC,
            )
        )
    )
    pcm = _to_int16(mic)
    audio = np.repeat(pcm[:, None], 2, axis=1)
    del mic, pcm
    dv_idx = dv_first + SUBFRAMES * np.arange(take.n_video_frames)
    renderer = FaceRenderer(layout, names)

    def frames() -> Iterator[np.ndarray]:
        for f, k in enumerate(dv_idx):
            yield renderer.frame(dv_lab[f], head_r[k], head_t[k], torso_r[k], torso_t[k])

    recorded = _RECORDING_DAY + timedelta(
        days=PATTERN_CODES[pattern], seconds=int(take.dv_start_frame * FRAME_S)
    )
    write_dv(
        pdir / "dv" / f"{take.name}.dv",
        frames(),
        audio,
        format_timecode(take.dv_start_frame),
        n_frames=take.n_video_frames,
        recorded_at=recorded,
    )


def _to_int16(x: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(np.asarray(x, np.float64) * 32767.0), -32767, 32767).astype(
        "<i2"
    )


def _write_dat(
    path: Path, plan: PatternPlan, seed: int, source: np.ndarray, ref_rms: float
) -> None:
    tape = plan.tape
    with atomic_path(path) as tmp, wave.open(str(tmp), "wb") as w:
        w.setnchannels(2)
        w.setsampwidth(2)
        w.setframerate(RATE_HZ)
        for block in iter_dat(
            source,
            RATE_HZ,
            rng_for(seed, plan.pattern, STREAM_DAT),
            start_s=tape.start_s - plan.origin_s,
            drift_ppm=tape.drift_ppm,
            duration_s=tape.duration_s,
            snr_db=DAT_SNR_DB,
            reference_rms=ref_rms,
        ):
            w.writeframesraw(_to_int16(block).tobytes())


# --------------------------------------------------------------------------- truth


def _write_session_truth(root: Path, truth: SessionTruth, layout: Layout) -> None:
    rows = []
    takes_json = []
    tapes_json = []
    for plan in truth.plans:
        tape = plan.tape
        tapes_json.append(
            {
                "pattern": plan.pattern,
                "tape": tape.name,
                "file": f"{plan.pattern}/dat/{tape.name}.wav",
                "start_s": tape.start_s,
                "end_s": tape.end_s,
                "duration_s": tape.duration_s,
                "n_samples": tape.n_samples,
                "drift_ppm": tape.drift_ppm,
            }
        )
        for take in plan.takes:
            offset = truth.offsets_s[take.name]
            rows.append((plan.pattern, take.name, tape.name, offset, tape.drift_ppm))
            items = []
            for it in take.items:
                start_s = plan.origin_s + it.start_sample / RATE_HZ
                items.append(
                    {
                        "item_id": it.item_id,
                        "category": it.category,
                        "tc_in": format_timecode(it.tc_in),
                        "tc_out": format_timecode(it.tc_out),
                        "speech_start_s": start_s,
                        "speech_end_s": start_s + it.n_samples / RATE_HZ,
                        "speech_start_take_s": start_s - take.dv_start_frame * FRAME_S,
                        "n_speech_samples": it.n_samples,
                    }
                )
            takes_json.append(
                {
                    "pattern": plan.pattern,
                    "take": take.name,
                    "dv_start_tc": format_timecode(take.dv_start_frame),
                    "dv_start_frame": take.dv_start_frame,
                    "n_video_frames": take.n_video_frames,
                    "dv_duration_s": take.n_video_frames * FRAME_S,
                    "c3d_start_tc": format_timecode(take.c3d_start_frame),
                    "c3d_start_frame": take.c3d_start_frame,
                    "n_mocap_frames": take.n_mocap_frames,
                    "pre_frames": take.pre_frames,
                    "post_frames": take.post_frames,
                    "tape": tape.name,
                    "offset_s": offset,
                    "items": items,
                    "script": list(take.script),
                }
            )
    write_tsv(
        root / "truth" / "sync.tsv",
        ("pattern", "take", "dat", "offset_s", "drift_ppm"),
        rows,
    )
    data = {
        "generator": "corpus_tools.sample",
        "seed": truth.seed,
        "speaker": truth.speaker,
        "items": truth.items,
        "patterns": list(truth.patterns),
        "layout": layout.name,
        "conventions": {
            "timeline": "drop-frame timecode; frame n at n*1001/30000 s",
            "mocap": "mocap frame i of a take at "
            "c3d_start_frame*1001/30000 + i*1001/120000 s",
            "dat_clock": "DAT sample j at start_s + j/(48000*(1+drift_ppm*1e-6)) s",
            "offset_s": "DAT time of the take's first DV frame: "
            "(dv_start_frame*1001/30000 - start_s)*(1+drift_ppm*1e-6)",
            "pose": "lab = R(q) @ p + t (mm); q = (qw,qx,qy,qz), qw >= 0",
            "head_frame": "template frame: origin temple midpoint, +x speaker's left, "
            "+y up, +z forward",
            "lab_frame": "+X speaker's left, +Y away from the camera, +Z up; "
            "head origin at rest (0, 0, 1600) mm",
            "noise_mm": NOISE_MM,
            "acoustic_delay_s": 0.0,
        },
        "takes": takes_json,
        "tapes": tapes_json,
    }
    write_json(root / "truth" / "session.json", data)
