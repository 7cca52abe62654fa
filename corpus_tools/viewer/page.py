"""Write the viewer pages: one HTML file per speaker and pattern.

:func:`write_pages` groups a release's utterances by speaker and pattern and writes
``<out>/<speaker>-<pattern>.html`` for each; :func:`page_html` is the page itself: the
bundled three.js, ``viewer.js`` and ``viewer.css`` from ``assets/`` inline, and a JSON
block with, per utterance, its index facts, its MP4 as a data URI, its ``.glb`` and its
markers (``(frames, markers, 3)`` float32 little-endian, NaN where invalid) in base64.
A page holds every byte it shows, so its size is about the sum of its utterances' MP4
and glb files plus a third for base64: pick a subset (``items``) for a large pattern.
"""

from __future__ import annotations

import base64
import html
import json
import re
from collections.abc import Iterable
from importlib import resources
from pathlib import Path

import numpy as np

from corpus_tools.atomic import write_bytes_atomic
from corpus_tools.dataset import Release, Utterance
from corpus_tools.errors import CorpusError
from corpus_tools.timecode import MOCAP_FRAME_PERIOD_S
from corpus_tools.viewer.media import mp4_bytes

BUNDLE = "three-gltf.min.js"


def _asset(name: str) -> str:
    return (
        resources.files("corpus_tools.viewer").joinpath("assets", name).read_text("utf-8")
    )


def _b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


def utterance_payload(utt: Utterance) -> dict[str, object]:
    """What the page needs for one utterance (JSON-serialisable)."""
    markers = utt.markers()
    video, source = mp4_bytes(utt)
    glb = utt.path("face_glb")
    if not glb.is_file():
        raise CorpusError("face clip not found", path=glb, item=utt.utterance_id)
    xyz = np.ascontiguousarray(markers.points_mm, dtype="<f4")
    return {
        "id": utt.utterance_id,
        "item": utt.item_id,
        "category": utt.category,
        "text": utt.record.get("text"),
        "n_video_frames": int(utt.n_video_frames),
        "duration_s": float(utt.duration_s),
        "mocap_period_s": MOCAP_FRAME_PERIOD_S,
        "video_source": source,
        "video": "data:video/mp4;base64," + _b64(video),
        "glb": _b64(glb.read_bytes()),
        "markers": {
            "names": list(markers.names),
            "regions": list(markers.regions),
            "n_frames": int(xyz.shape[0]),
            "xyz": _b64(xyz.tobytes()),
        },
    }


def page_html(title: str, payloads: list[dict[str, object]]) -> str:
    """The self-contained page for these utterances."""
    doc = json.dumps({"title": title, "utterances": payloads}, separators=(",", ":"))
    # JSON inside <script>: "</" must not end the element early
    doc = doc.replace("</", "<\\/")
    bundle = _asset(BUNDLE).replace("</script", "<\\/script")
    parts = {
        "@TITLE@": html.escape(title),
        "@CSS@": _asset("viewer.css"),
        "@DATA@": doc,
        "@BUNDLE@": bundle,
        "@VIEWER@": _asset("viewer.js"),
    }
    template = _asset("page.html")
    # one pass over the template: a placeholder inside the data is never replaced
    return re.sub("|".join(parts), lambda m: parts[m.group(0)], template)


def write_pages(
    release: Release,
    out_dir: str | Path,
    *,
    speaker: str | Iterable[str] | None = None,
    pattern: str | Iterable[str] | None = None,
    item: str | Iterable[str] | None = None,
    skipped: list[str] | None = None,
) -> list[Path]:
    """Write ``<out_dir>/<speaker>-<pattern>.html`` per speaker and pattern selected.

    Utterances without markers or a face clip (the forehead pattern) have nothing for
    the page's face and marker panels: they are left out, and their ids appended to
    ``skipped`` when a list is given.
    """
    out = Path(out_dir)
    groups: dict[tuple[str, str], list[Utterance]] = {}
    selected = release.utterances(speaker=speaker, pattern=pattern, item=item)
    if not selected:
        raise CorpusError("no utterance matches the selection", path=release.root)
    for utt in selected:
        if not (utt.record.get("markers_path") and utt.record.get("face_glb_path")):
            if skipped is not None:
                skipped.append(utt.utterance_id)
            continue
        groups.setdefault((utt.speaker, utt.pattern), []).append(utt)
    written = []
    for (spk, pat), utts in sorted(groups.items()):
        title = f"{release.root.name}: {spk} / {pat}"
        text = page_html(title, [utterance_payload(u) for u in utts])
        path = out / f"{spk}-{pat}.html"
        path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(path, text.encode("utf-8"))
        written.append(path)
    return written
