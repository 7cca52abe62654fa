"""Write the viewer pages: one HTML file per speaker and pattern.

:func:`write_pages` groups a release's utterances by speaker and pattern and writes
``<out>/<speaker>-<pattern>.html`` for each; :func:`page_html` is the page itself: the
bundled three.js, ``viewer.js`` and ``viewer.css`` from ``assets/`` inline, and a JSON
block with, per utterance, its index facts and its media: the MP4, the ``.glb`` and the
markers (``(frames, markers, 3)`` float32 little-endian, NaN where invalid) in base64.

A page is written in one of two modes, chosen by the size of what it shows:

* **embedded** (up to ``embed_max_mb``): the page holds every byte it shows, the MP4 as
  a data URI; one file, which a Snakemake report can carry;
* **linked** (a larger pattern: 875 utterances hold some 600 MB of MP4): the page holds
  the index facts only, and each utterance's media are files in
  ``<out>/<speaker>-<pattern>_files/``: its MP4 (copied from the release) and a script
  ``<id>.js`` that hands the page the ``.glb`` and markers when the utterance is picked
  (a classic ``<script>`` loads from ``file://``, where ``fetch`` is refused). Keep the
  page and its ``_files`` directory together.

With a reuse directory (:class:`corpus_tools.reuse.ReuseStore`, the workflow's
``results/reuse/viewer/``) an utterance whose release files are the same files as at
the last run (same identity: a new release version links unchanged files) gets its
``_files`` entries linked back instead of copied and re-read, so a rebuild after one
changed cut writes the page and that utterance's media only.
"""

from __future__ import annotations

import base64
import html
import json
import re
import shutil
import urllib.parse
from collections.abc import Iterable
from importlib import resources
from pathlib import Path

import numpy as np

from corpus_tools.atomic import write_bytes_atomic
from corpus_tools.dataset import Release, Utterance
from corpus_tools.errors import CorpusError
from corpus_tools.reuse import ReuseStore, file_identity, fingerprint
from corpus_tools.timecode import MOCAP_FRAME_PERIOD_S
from corpus_tools.viewer import EMBED_MAX_MB
from corpus_tools.viewer.media import mp4_bytes, mp4_sources, write_mp4

BUNDLE = "three-gltf.min.js"


def _asset(name: str) -> str:
    return (
        resources.files("corpus_tools.viewer").joinpath("assets", name).read_text("utf-8")
    )


def _b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


def utterance_facts(utt: Utterance) -> dict[str, object]:
    """The index facts the page lists and times an utterance by (JSON-serialisable)."""
    return {
        "id": utt.utterance_id,
        "item": utt.item_id,
        "category": utt.category,
        "text": utt.record.get("text"),
        "n_video_frames": int(utt.n_video_frames),
        "duration_s": float(utt.duration_s),
        "mocap_period_s": MOCAP_FRAME_PERIOD_S,
    }


def utterance_media(utt: Utterance) -> dict[str, object]:
    """The face clip and head-frame markers of an utterance, base64 (JSON-serialisable)."""
    markers = utt.markers()
    glb = utt.path("face_glb")
    if not glb.is_file():
        raise CorpusError("face clip not found", path=glb, item=utt.utterance_id)
    xyz = np.ascontiguousarray(markers.points_mm, dtype="<f4")
    return {
        "glb": _b64(glb.read_bytes()),
        "markers": {
            "names": list(markers.names),
            "regions": list(markers.regions),
            "n_frames": int(xyz.shape[0]),
            "xyz": _b64(xyz.tobytes()),
        },
    }


def utterance_payload(utt: Utterance) -> dict[str, object]:
    """Everything the embedded page needs for one utterance (JSON-serialisable)."""
    video, source = mp4_bytes(utt)
    return {
        **utterance_facts(utt),
        "video_source": source,
        "video": "data:video/mp4;base64," + _b64(video),
        **utterance_media(utt),
    }


def _script_json(value: object) -> str:
    """JSON for inside a ``<script>`` element: ``</`` must not end the element early."""
    return json.dumps(value, separators=(",", ":")).replace("</", "<\\/")


def linked_payload(
    utt: Utterance, files: Path, store: ReuseStore | None = None
) -> dict[str, object]:
    """Write one utterance's media into ``files`` and return what the linked page lists.

    ``<id>.mp4`` is the release's proxy, copied (or one encoded from the DV clip);
    ``<id>.js`` calls ``corpusViewerMedia(id, media)`` with :func:`utterance_media`.
    The page refers to both by URLs relative to itself. With a ``store``, both are
    linked from it when the utterance's release files have the identities they had
    when they were stored (:func:`corpus_tools.reuse.fingerprint` of the id and of the
    identities of the MP4, or DV and WAV, the glb and the markers).
    """
    uid = utt.utterance_id
    finals = {"video_mp4": files / f"{uid}.mp4", "media": files / f"{uid}.js"}
    sources, source = mp4_sources(utt)
    inputs = [*sources, utt.path("face_glb"), utt.path("markers")]
    key = fingerprint("viewer", uid, [file_identity(p) for p in inputs])
    store = store or ReuseStore(None)
    if not store.fetch(key, finals):
        write_mp4(utt, finals["video_mp4"])
        media = _script_json(utterance_media(utt))
        script = f"corpusViewerMedia({_script_json(uid)},{media});\n"
        write_bytes_atomic(finals["media"], script.encode("utf-8"))
        store.keep(key, finals)
    base = urllib.parse.quote(files.name)
    name = urllib.parse.quote(uid)
    return {
        **utterance_facts(utt),
        "video_source": source,
        "video": f"{base}/{name}.mp4",
        "media": f"{base}/{name}.js",
    }


def media_bytes(utts: Iterable[Utterance]) -> int:
    """Bytes of media (MP4 proxies, face clips, markers files) the utterances show."""
    total = 0
    for utt in utts:
        for path in (utt.mp4_path, utt.path("face_glb"), utt.path("markers")):
            if path is not None and path.is_file():
                total += path.stat().st_size
    return total


def page_html(title: str, payloads: list[dict[str, object]]) -> str:
    """The self-contained page for these utterances."""
    doc = _script_json({"title": title, "utterances": payloads})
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
    embed_max_mb: float = EMBED_MAX_MB,
    reuse_dir: str | Path | None = None,
) -> list[Path]:
    """Write ``<out_dir>/<speaker>-<pattern>.html`` per speaker and pattern selected.

    A page whose media (:func:`media_bytes`) exceed ``embed_max_mb`` megabytes (1e6
    bytes) is written linked, with its media in ``<speaker>-<pattern>_files/`` beside
    it; a smaller one embeds them (``embed_max_mb=0``: every page linked). A
    ``_files`` directory left by an earlier page of the same name is replaced.
    ``reuse_dir``: a linked page's media are kept there by fingerprint (a cache, one
    store per page, ``<reuse_dir>/<speaker>-<pattern>``) and linked back when the
    utterance's release files are unchanged (see the module).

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
        path = out / f"{spk}-{pat}.html"
        files = out / f"{spk}-{pat}_files"
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(files, ignore_errors=True)
        if media_bytes(utts) > embed_max_mb * 1e6:
            files.mkdir()
            store = ReuseStore(
                None if reuse_dir is None else Path(reuse_dir) / files.stem, digests=False
            )
            payloads = [linked_payload(u, files, store) for u in utts]
            store.prune()
        else:
            payloads = [utterance_payload(u) for u in utts]
        write_bytes_atomic(path, page_html(title, payloads).encode("utf-8"))
        written.append(path)
    return written
