"""The dataset card, ``README.md`` at the top of the bag: the release explained to a person.

Read :func:`dataset_card`. The card is generated from the release itself (index counts
and durations, the manifest's files and sizes, tool versions), the marker layouts of its
speakers and the ``corpus:`` block of the config (description, licence, citation,
creators: :class:`corpus_tools.release.croissant.About`), plus fixed text on how the
corpus was made, its time base, frames and units (the same conventions as
``docs/DATA.md``, which holds the full detail). Like ``croissant.json`` it is a tag file:
the payload manifest and root hash do not depend on it, the tagmanifest covers it, and
the same release gives the same bytes (no dates unless the config sets one).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import pyarrow as pa

from corpus_tools.release.croissant import CROISSANT_NAME, KIND_DESCRIPTIONS, About

CARD_NAME = "README.md"
"""File name of the card, at the top of the bag."""

LAYOUT_COLUMNS = ("name", "region", "side", "role", "patterns", "x_mm", "y_mm", "z_mm")
"""Marker layout columns shown in the marker map (``config/layouts/*.tsv``)."""

_MADE = """\
Each speaker was recorded by three devices at once: a DV camera (NTSC, 29.97 fps, SMPTE
drop-frame timecode on every frame, camera-microphone sound), a DAT recorder (48 kHz,
the better microphone, no timecode) and a Vicon motion-capture system (C3D files,
genlocked to the video: 4 frames per video frame, stamped with the same timecode). The
pipeline (`corpus-tools`, one command per stage, run by Snakemake):

1. *probe*: checks every raw file and reads the DV's per-frame timecode;
2. *sync*: per take, the DAT's offset and clock drift against the video, from windowed
   cross-correlation with the camera sound and a robust line fit (`t_dat = offset +
   (1 + drift) * t_video`);
3. *segment*: cuts each utterance from its cut-list timecodes: the DV frames byte for
   byte, the DAT audio resampled onto the video clock (soxr), the C3D frames;
4. *normalize*: fits the head pose to the head reference markers per mocap frame
   (rigid Kabsch/Umeyama, smoothed), expresses every marker in the head frame, fills
   short gaps (cubic Hermite) and marks what is not known;
5. *facemap*: maps the marker motion onto a face mesh (Parquet and a glTF animation);
6. *proxy*: encodes each clip and its audio as an H.264 + AAC MP4 for playback;
7. *release*: the index, this card, `croissant.json` and the BagIt bag with SHA-256
   manifests."""
_MADE_NO_PROXY = _MADE.replace(
    "6. *proxy*: encodes each clip and its audio as an H.264 + AAC MP4 for playback;\n"
    "7. *release*",
    "6. *release*",
)
"""The steps of a release built without MP4 proxies (config ``proxy.enabled: false``)."""

_TIME = """\
* **Video** (`video/*.dv`, `video_mp4/*.mp4`): frame `k` of a clip is at
  `k * 1001 / 30000` s from the clip start (29.97 fps); a clip has `n_video_frames`
  frames from `tc_in` (inclusive) to `tc_out` (exclusive), drop-frame timecode
  `HH:MM:SS;FF`. The MP4 has exactly the DV's frames at the same instants.
* **Mocap** (`mocap`, `markers`, `headpose`, `face`): 4 frames per video frame, frame `k`
  at `k * 1001 / 120000` s (119.88 Hz, although a C3D header says 120); the `time_s`
  column of every Parquet table holds it.
* **Audio** (`audio/*.wav`, the MP4's sound): 48 kHz on the *video* clock, sample `i` at
  `i / 48000` s; a clip of `n` video frames has `floor(n * 8008 / 5 + 1/2)` samples.
  The MP4's AAC priming (1024 samples) is skipped by its edit list.
* Video frame 0, mocap frame 0 and audio sample 0 of a clip are the same instant."""
_TIME_NO_PROXY = (
    _TIME.replace("(`video/*.dv`, `video_mp4/*.mp4`)", "(`video/*.dv`)")
    .replace(
        "\n  `HH:MM:SS;FF`. The MP4 has exactly the DV's frames at the same instants.",
        "\n  `HH:MM:SS;FF`.",
    )
    .replace("(`audio/*.wav`, the MP4's sound)", "(`audio/*.wav`)")
    .replace("\n  The MP4's AAC priming (1024 samples) is skipped by its edit list.", "")
)
"""The time base of a release without MP4 proxies."""

_UNITS = """\
* Positions and translations in millimetres; the glTF face clips in metres.
* **Head frame** (`markers`): origin between the temple markers, +x to the speaker's
  left, +y up, +z forward (out of the face); the `neck` region is in the neck frame.
* **Head pose** (`headpose`): `lab = R(q) @ head + t`, quaternion `(qw, qx, qy, qz)`
  with `qw >= 0`, `t` in mm, `rms_mm` the residual of the reference markers; `valid`
  false where the pose is not known (then positions are NaN).
* `markers.filled`: the sample was missing and filled (gap of at most 0.1 s)."""


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _mb(n: int) -> str:
    return f"{n / 1e6:.1f} MB" if n >= 100_000 else f"{n / 1e3:.1f} kB"


def _contents(index: pa.Table) -> str:
    cols = index.select(["speaker", "pattern", "category", "duration_s"]).to_pylist()
    per: dict[tuple[str, str], list[float]] = {}
    cats: dict[tuple[str, str], set[str]] = {}
    for r in cols:
        key = (r["speaker"], r["pattern"])
        per.setdefault(key, []).append(r["duration_s"] or 0.0)
        cats.setdefault(key, set()).add(r["category"] or "?")
    rows = [
        (s, p, len(d), f"{sum(d) / 60:.2f}", ", ".join(sorted(cats[(s, p)])))
        for (s, p), d in sorted(per.items())
    ]
    total = sum(sum(d) for d in per.values())
    rows.append(("**all**", "", index.num_rows, f"{total / 60:.2f}", ""))
    return _table(("speaker", "pattern", "utterances", "minutes", "categories"), rows)


def _files(digests: Mapping[str, Any]) -> str:
    kinds: dict[tuple[str, str], list[int]] = {}
    for path, d in digests.items():
        parts = path.split("/")
        ext = path.rsplit(".", 1)[-1]
        key = (parts[3], ext) if len(parts) == 5 else (parts[-1], "")
        kinds.setdefault(key, []).append(d.size_bytes)
    rows = []
    for (kind, ext), sizes in sorted(kinds.items(), key=lambda kv: (kv[0][1] != "", kv[0])):
        where = (
            f"`data/<speaker>/<pattern>/{kind}/<item>.{ext}`" if ext else f"`data/{kind}`"
        )
        what = KIND_DESCRIPTIONS.get((kind, ext), "the utterance index" if not ext else "")
        rows.append((where, len(sizes), _mb(sum(sizes)), what))
    return _table(("files", "count", "size", "what"), rows)


def _marker_map(layouts: Mapping[str, Sequence[Mapping[str, str]]]) -> str:
    if not layouts:
        return "No marker layout was given to the release."
    parts = []
    by_table: dict[tuple, list[str]] = {}
    for speaker in sorted(layouts):
        key = tuple(
            tuple(row.get(c, "") for c in LAYOUT_COLUMNS) for row in layouts[speaker]
        )
        by_table.setdefault(key, []).append(speaker)
    for rows, speakers in by_table.items():
        parts.append(
            f"Speakers {', '.join(speakers)}: {len(rows)} markers. `patterns` lists the "
            "marker patterns that carry the marker; `role` `head_ref` markers define the "
            "head frame, `neck_ref` the neck frame; x, y, z are the template positions "
            "in the head frame (mm)."
        )
        parts.append(_table(LAYOUT_COLUMNS, rows))
    return "\n\n".join(parts)


def dataset_card(
    *,
    name: str,
    version: str,
    root_sha256: str,
    digests: Mapping[str, Any],
    index: pa.Table,
    about: About,
    layouts: Mapping[str, Sequence[Mapping[str, str]]] | None = None,
    tools: Mapping[str, str] | None = None,
) -> str:
    """The card's Markdown text.

    Parameters
    ----------
    name, version, root_sha256
        Corpus name, semantic version and the payload's root hash.
    digests
        ``data/...`` path -> object with ``sha256`` and ``size_bytes`` (the manifest).
    index
        The utterance index table (counts and durations per speaker and pattern).
    about
        Description, licence, citation, URL, creators, date.
    layouts
        Speaker id -> rows of its marker layout TSV (the marker map); None: not shown.
    tools
        Tool name -> version, as in ``bag-info.txt``.
    """
    title = about.title or name
    has_mp4 = any("/video_mp4/" in path for path in digests)
    head = [f"# {title} {version}", ""]
    if about.description:
        head += [about.description.strip(), ""]
    facts = [
        f"* Release: `{name}-{version}`, payload root SHA-256 `{root_sha256}`",
        f"* Utterances: {index.num_rows}; files: {len(digests)}; "
        f"size: {_mb(sum(d.size_bytes for d in digests.values()))}",
    ]
    if about.url:
        facts.append(f"* Home page: {about.url}")
    if about.creators:
        facts.append(f"* Made by: {', '.join(about.creators)}")
    if about.date:
        facts.append(f"* Published: {about.date}")
    facts.append(f"* Licence: {about.license or 'not stated'}")
    sections = [
        "\n".join(head + facts),
        "## What is in it\n\n" + _contents(index) + "\n\n" + _files(digests) + "\n\n"
        "`data/utterances.parquet` has one row per utterance (ids, category, timecodes, "
        "frame and sample counts, sync and quality figures) and the path of each of its "
        "files relative to `data/`. Open it with pandas, DuckDB or pyarrow and pick "
        f"utterances from it; `{CROISSANT_NAME}` (Croissant 1.0) describes the same "
        "files and tables for machine-learning tools.",
        "## How it was made\n\n" + (_MADE if has_mp4 else _MADE_NO_PROXY),
        "## Time base and frames\n\n" + (_TIME if has_mp4 else _TIME_NO_PROXY),
        "## Units and coordinate frames\n\n" + _UNITS,
        "## Marker map\n\n" + _marker_map(layouts or {}),
        "## Licence\n\n" + (about.license or "Not stated in the configuration."),
        "## Citation\n\n"
        + (f"```\n{about.citation.strip()}\n```" if about.citation else "Not stated."),
        "## Checking a copy\n\n"
        "The directory is a BagIt bag (RFC 8493): `bagit.py --validate DIR` or "
        "`corpus-tools verify DIR` checks every file against `manifest-sha256.txt`; "
        "this card and `croissant.json` are covered by `tagmanifest-sha256.txt`.",
    ]
    if tools:
        sections.append(
            "## Tool versions\n\n"
            + "\n".join(f"* {t} {v}" for t, v in sorted(tools.items()))
        )
    return "\n\n".join(sections) + "\n"
