"""``croissant.json``: the release described in Croissant 1.0 (MLCommons), for discovery.

Croissant is schema.org ``Dataset`` JSON-LD plus a vocabulary for files and record sets;
Hugging Face, Kaggle and OpenML read and write it, and ``mlcroissant`` validates it and
reads records from it. Read :func:`croissant_document` first. What it describes:

* ``distribution``: one ``cr:FileObject`` per payload file (``data/...`` path as id and
  ``contentUrl``, relative to the bag directory where ``croissant.json`` lies), with its
  ``sha256`` and ``contentSize`` from the release manifest; and one ``cr:FileSet`` per
  file kind (``data/*/*/markers/*.parquet``…), which the record sets read through.
* ``recordSet``: ``utterances`` over ``data/utterances.parquet`` (every index column,
  keyed by ``utterance_id``), ``markers`` and ``headpose`` over the per-utterance Parquet
  files (their fixed schemas from :mod:`corpus_tools.products`), whose ``utterance_id``
  references the index.
* Name, version, description, licence, citation, URL and creators from the ``corpus:``
  block of the config (:class:`About`).

The file is a tag file beside ``bagit.txt`` (covered by the tagmanifest), so adding it
does not change the payload manifest or the root hash. It is plain JSON written by
:func:`croissant_bytes` (fixed key order, UTF-8): the same release gives the same bytes.
The JSON-LD context is Croissant 1.0's, as ``mlcroissant`` writes it.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import pyarrow as pa

from corpus_tools.products import HEADPOSE_SCHEMA, MARKERS_SCHEMA

CROISSANT_NAME = "croissant.json"
"""File name of the metadata, at the top of the bag."""

CONFORMS_TO = "http://mlcommons.org/croissant/1.0"

CONTEXT: dict[str, Any] = {
    "@language": "en",
    "@vocab": "https://schema.org/",
    "citeAs": "cr:citeAs",
    "column": "cr:column",
    "conformsTo": "dct:conformsTo",
    "cr": "http://mlcommons.org/croissant/",
    "rai": "http://mlcommons.org/croissant/RAI/",
    "data": {"@id": "cr:data", "@type": "@json"},
    "dataType": {"@id": "cr:dataType", "@type": "@vocab"},
    "dct": "http://purl.org/dc/terms/",
    "equivalentProperty": "cr:equivalentProperty",
    "examples": {"@id": "cr:examples", "@type": "@json"},
    "extract": "cr:extract",
    "field": "cr:field",
    "fileProperty": "cr:fileProperty",
    "fileObject": "cr:fileObject",
    "fileSet": "cr:fileSet",
    "format": "cr:format",
    "includes": "cr:includes",
    "isLiveDataset": "cr:isLiveDataset",
    "jsonPath": "cr:jsonPath",
    "key": "cr:key",
    "md5": "cr:md5",
    "parentField": "cr:parentField",
    "path": "cr:path",
    "recordSet": "cr:recordSet",
    "references": "cr:references",
    "regex": "cr:regex",
    "repeated": "cr:repeated",
    "replace": "cr:replace",
    "samplingRate": "cr:samplingRate",
    "sc": "https://schema.org/",
    "separator": "cr:separator",
    "source": "cr:source",
    "subField": "cr:subField",
    "transform": "cr:transform",
}
"""The Croissant 1.0 JSON-LD context (as mlcroissant 1.1 writes it)."""

ENCODING_FORMATS = {
    "dv": "video/x-dv",
    "mp4": "video/mp4",
    "wav": "audio/wav",
    "c3d": "application/x-c3d",
    "parquet": "application/x-parquet",
    "glb": "model/gltf-binary",
}
"""File extension -> MIME type written as ``encodingFormat``."""

KIND_DESCRIPTIONS = {
    ("video", "dv"): "DV video clips, the source frames byte for byte (NTSC, 29.97 fps)",
    ("video_mp4", "mp4"): "MP4 proxies: H.264 + AAC, the clip's frames and synced audio",
    ("audio", "wav"): "DAT audio on the video clock, 48 kHz 16-bit stereo",
    ("mocap", "c3d"): "raw motion-capture markers of the segment, 119.88 Hz",
    ("markers", "parquet"): "markers with head motion removed, head frame, mm",
    ("headpose", "parquet"): "head and neck pose per mocap frame",
    ("face", "parquet"): "per-vertex motion of the face mesh, mm",
    ("face", "glb"): "the face motion as a glTF 2.0 animation",
}


@dataclass(frozen=True)
class About:
    """Who made the corpus and how to cite and use it (config ``corpus:``).

    Attributes
    ----------
    title
        Human-readable name (default: the corpus name).
    description
        A paragraph: what the corpus is.
    license
        Licence URL or SPDX identifier.
    citation
        How to cite the corpus (free text or BibTeX).
    url
        Home page of the corpus.
    creators
        Names of the people or organisations who made it.
    date
        Publication date ``YYYY-MM-DD`` (None: not stated, the bytes stay reproducible).
    """

    title: str | None = None
    description: str = ""
    license: str = ""
    citation: str = ""
    url: str = ""
    creators: Sequence[str] = field(default_factory=tuple)
    date: str | None = None


def _kind(path: str) -> tuple[str, str] | None:
    """(kind, ext) of ``data/<speaker>/<pattern>/<kind>/<item>.<ext>``, else None."""
    parts = path.split("/")
    if len(parts) != 5 or "." not in parts[-1]:
        return None
    return parts[3], parts[-1].rsplit(".", 1)[1]


def _data_type(typ: pa.DataType) -> str:
    """Croissant data type of an Arrow column type."""
    if pa.types.is_dictionary(typ):
        typ = typ.value_type
    if pa.types.is_boolean(typ):
        return "sc:Boolean"
    if pa.types.is_integer(typ):
        return "sc:Integer"
    if pa.types.is_floating(typ):
        return "sc:Float"
    return "sc:Text"


def _fields(
    record_set: str,
    schema: pa.Schema,
    source: dict[str, Any],
    references: Mapping[str, str] | None = None,
) -> list[dict[str, Any]]:
    out = []
    for f in schema:
        entry: dict[str, Any] = {
            "@type": "cr:Field",
            "@id": f"{record_set}/{f.name}",
            "name": f.name,
        }
        meta = f.metadata or {}
        if b"description" in meta:
            entry["description"] = meta[b"description"].decode("utf-8")
        entry["dataType"] = _data_type(f.type)
        entry["source"] = {**source, "extract": {"column": f.name}}
        if references and f.name in references:
            entry["references"] = {"field": {"@id": references[f.name]}}
        out.append(entry)
    return out


def croissant_document(
    *,
    name: str,
    version: str,
    root_sha256: str,
    digests: Mapping[str, Any],
    index_schema: pa.Schema,
    about: About,
) -> dict[str, Any]:
    """The Croissant JSON-LD document of a release, as a dict.

    Parameters
    ----------
    name, version
        Corpus name and semantic version.
    root_sha256
        The payload's root hash (:mod:`corpus_tools.release.manifest`), quoted in the
        description so the metadata names the exact content.
    digests
        ``data/...`` path -> object with ``sha256`` and ``size_bytes`` (the manifest).
    index_schema
        Schema of ``data/utterances.parquet`` (its columns become the ``utterances``
        record set's fields).
    about
        Description, licence, citation, URL and creators.
    """
    index_path = "data/utterances.parquet"
    distribution: list[dict[str, Any]] = []
    kinds: dict[tuple[str, str], int] = {}
    for path in sorted(digests):
        digest = digests[path]
        ext = path.rsplit(".", 1)[-1]
        distribution.append(
            {
                "@type": "cr:FileObject",
                "@id": path,
                "name": path,
                "contentUrl": path,
                "contentSize": f"{digest.size_bytes} B",
                "encodingFormat": ENCODING_FORMATS.get(ext, "application/octet-stream"),
                "sha256": digest.sha256,
            }
        )
        key = _kind(path)
        if key is not None:
            kinds[key] = kinds.get(key, 0) + 1
    for (kind, ext), count in sorted(kinds.items()):
        distribution.append(
            {
                "@type": "cr:FileSet",
                "@id": f"{kind}-{ext}-files",
                "name": f"{kind}-{ext}-files",
                "description": (
                    f"{KIND_DESCRIPTIONS.get((kind, ext), kind)} ({count} files)"
                ),
                "encodingFormat": ENCODING_FORMATS.get(ext, "application/octet-stream"),
                "includes": f"data/*/*/{kind}/*.{ext}",
            }
        )
    record_sets = [
        {
            "@type": "cr:RecordSet",
            "@id": "utterances",
            "name": "utterances",
            "description": "one record per utterance: ids, timing, counts, quality "
            "figures and the paths of its files (relative to data/)",
            "key": {"@id": "utterances/utterance_id"},
            "field": _fields(
                "utterances", index_schema, {"fileObject": {"@id": index_path}}
            ),
        }
    ]
    per_frame = (
        ("markers", MARKERS_SCHEMA, "one record per mocap frame and marker: position "
         "in the head frame (mm), gap filling and validity"),
        ("headpose", HEADPOSE_SCHEMA, "one record per mocap frame: head pose "
         "(lab = R(q) head + t, mm) and the neck's"),
    )  # fmt: skip
    for rs, schema, text in per_frame:
        if (rs, "parquet") not in kinds:
            continue
        record_sets.append(
            {
                "@type": "cr:RecordSet",
                "@id": rs,
                "name": rs,
                "description": text,
                "field": _fields(
                    rs,
                    schema,
                    {"fileSet": {"@id": f"{rs}-parquet-files"}},
                    references={"utterance_id": "utterances/utterance_id"},
                ),
            }
        )
    description = (
        f"{about.description.strip()} Release {name}-{version}, payload root SHA-256 "
        f"{root_sha256} (see manifest-sha256.txt)."
    ).strip()
    doc: dict[str, Any] = {
        "@context": CONTEXT,
        "@type": "sc:Dataset",
        "name": about.title or name,
        "description": description,
        "conformsTo": CONFORMS_TO,
        "citeAs": about.citation,
        "license": about.license,
        "version": version,
    }
    if about.url:
        doc["url"] = about.url
    if about.creators:
        doc["creator"] = [{"@type": "sc:Person", "name": c} for c in about.creators]
    if about.date:
        doc["datePublished"] = about.date
    doc["distribution"] = distribution
    doc["recordSet"] = record_sets
    return doc


def croissant_bytes(doc: Mapping[str, Any]) -> bytes:
    """The document as UTF-8 JSON: keys in the order built, indent 1, final newline."""
    return (json.dumps(doc, indent=1, ensure_ascii=False) + "\n").encode("utf-8")
