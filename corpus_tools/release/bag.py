"""BagIt (RFC 8493) tag files for a release, and verification of a release directory.

A release directory is a BagIt bag so that archives and users can check it with standard
tools (``bagit.py --validate``) without our code. We write the four tag files ourselves
rather than through ``bagit.make_bag`` because that always stamps a ``Bagging-Date`` (the
wall clock) and declares BagIt 0.97; writing them here keeps the bag byte-identical across
rebuilds and declares ``BagIt-Version: 1.0``.

Files written (all UTF-8, ``\\n`` line ends, no byte-order mark):

``bagit.txt``
    ``BagIt-Version: 1.0`` and ``Tag-File-Character-Encoding: UTF-8``.
``bag-info.txt``
    ``Label: value`` lines in the order given (``Payload-Oxum`` = payload bytes, a dot,
    payload file count).
``manifest-sha256.txt``
    The payload manifest, sorted by path (:mod:`corpus_tools.release.manifest`).
``tagmanifest-sha256.txt``
    SHA-256 of the three files above, sorted by name.

``bag-info.txt`` may carry tool versions; it is a tag file, covered by the tagmanifest and
not by the payload manifest, so the payload manifest and the corpus root hash do not depend
on the environment (a different ffmpeg build changes ``bag-info.txt`` only).
"""

from __future__ import annotations

import hashlib
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from corpus_tools.errors import CorpusError
from corpus_tools.release.manifest import (
    MANIFEST_NAME,
    format_grouped,
    format_manifest,
    list_files,
    manifest_root,
    parse_manifest,
    sha256_file,
)

BAGIT_NAME = "bagit.txt"
BAG_INFO_NAME = "bag-info.txt"
TAGMANIFEST_NAME = "tagmanifest-sha256.txt"
TAG_FILES = (BAGIT_NAME, BAG_INFO_NAME, MANIFEST_NAME)
"""Tag files listed in the tagmanifest."""

BAGIT_TXT = "BagIt-Version: 1.0\nTag-File-Character-Encoding: UTF-8\n"

ROOT_LABEL = "Corpus-Root-SHA256"
"""bag-info label carrying the corpus root hash (checked by :func:`verify_release`)."""

_OXUM = re.compile(r"^(\d+)\.(\d+)$")


def payload_oxum(total_bytes: int, n_files: int) -> str:
    """``Payload-Oxum`` value: ``<octets>.<streams>`` (RFC 8493, section 2.2.2)."""
    return f"{total_bytes}.{n_files}"


def check_bag_info_label(label: str) -> None:
    """Refuse a bag-info label that would not parse back (colon, blanks, line breaks)."""
    if not label or label != label.strip() or ":" in label or re.search(r"\s", label):
        raise CorpusError(f"bad bag-info label {label!r}: no colons or white space")


def format_bag_info(items: Sequence[tuple[str, str]]) -> str:
    """Render ``(label, value)`` pairs as bag-info text, in the order given.

    Values must be single lines; a label may repeat (``Tool-Version``).
    """
    lines = []
    for label, value in items:
        check_bag_info_label(label)
        text = str(value)
        if "\n" in text or "\r" in text or text != text.strip():
            raise CorpusError(
                f"bag-info value for {label!r} must be one line without leading or "
                f"trailing blanks: {text!r}"
            )
        lines.append(f"{label}: {text}\n")
    return "".join(lines)


def parse_bag_info(text: str, *, source: str | os.PathLike[str]) -> list[tuple[str, str]]:
    """Parse bag-info text into ``(label, value)`` pairs (folded lines are joined)."""
    items: list[tuple[str, str]] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        if line[0] in " \t" and items:
            label, value = items[-1]
            items[-1] = (label, f"{value} {line.strip()}")
            continue
        if ":" not in line:
            raise CorpusError(
                f"not a 'Label: value' line: {line!r}", path=source, item=f"line {lineno}"
            )
        label, value = line.split(":", 1)
        items.append((label.strip(), value.strip()))
    return items


def tag_file_texts(
    entries: Mapping[str, str],
    bag_info: Sequence[tuple[str, str]],
    extra: Mapping[str, bytes] | None = None,
) -> dict:
    """The four tag files of a bag (and ``extra`` ones), name -> bytes, ready to write.

    Parameters
    ----------
    entries
        Payload manifest, ``data/...`` path -> sha256.
    bag_info
        ``(label, value)`` pairs for ``bag-info.txt`` (including ``Payload-Oxum``).
    extra
        More tag files at the top of the bag (the dataset card, ``croissant.json``),
        listed in the tagmanifest like the others.
    """
    files: dict[str, bytes] = {
        BAGIT_NAME: BAGIT_TXT.encode("utf-8"),
        BAG_INFO_NAME: format_bag_info(bag_info).encode("utf-8"),
        MANIFEST_NAME: format_manifest(entries).encode("utf-8"),
    }
    for name in sorted(extra or {}):
        if name in files or name in (TAGMANIFEST_NAME, "data") or "/" in name:
            raise CorpusError(f"extra tag file name {name!r} is taken or not a plain name")
        files[name] = (extra or {})[name]
    tagmanifest = "".join(
        f"{hashlib.sha256(files[name]).hexdigest()}  {name}\n" for name in sorted(files)
    )
    files[TAGMANIFEST_NAME] = tagmanifest.encode("utf-8")
    return files


def write_tag_files(bag_dir: str | os.PathLike[str], files: Mapping[str, bytes]) -> None:
    """Write tag files into ``bag_dir`` (a directory still being assembled)."""
    for name in sorted(files):
        (Path(bag_dir) / name).write_bytes(files[name])


@dataclass(frozen=True)
class VerifyReport:
    """Result of checking a release directory against its own manifests.

    Attributes
    ----------
    release_dir
        The directory checked.
    n_files_checked
        Payload files listed in the manifest and hashed.
    root_sha256
        Root hash recomputed from the manifest file.
    missing
        Manifest paths with no file on disk.
    extra
        Files under ``data/`` that the manifest does not list.
    changed
        Files whose SHA-256 differs from the manifest.
    tag_problems
        Problems with the tag files: Payload-Oxum, tagmanifest, bagit.txt, root hash.
    """

    release_dir: str
    n_files_checked: int
    root_sha256: str
    missing: tuple[str, ...]
    extra: tuple[str, ...]
    changed: tuple[str, ...]
    tag_problems: tuple[str, ...]

    @property
    def ok(self) -> bool:
        """True when every file and tag file matches."""
        return not (self.missing or self.extra or self.changed or self.tag_problems)

    def summary(self, *, max_paths: int = 5) -> str:
        """Human-readable summary, payload problems grouped by subtree."""
        if self.ok:
            return (
                f"OK {self.release_dir}: {self.n_files_checked} files match "
                f"{MANIFEST_NAME}; Payload-Oxum and {TAGMANIFEST_NAME} agree; "
                f"root {self.root_sha256}"
            )
        lines = [
            f"FAILED {self.release_dir}: {len(self.missing)} missing, "
            f"{len(self.extra)} extra, {len(self.changed)} changed, "
            f"{len(self.tag_problems)} tag-file problems"
        ]
        lines += format_grouped(
            [("missing", self.missing), ("extra", self.extra), ("changed", self.changed)],
            max_paths=max_paths,
        )
        lines += [f"  tag files: {p}" for p in self.tag_problems]
        return "\n".join(lines)


def _check_tag_files(
    bag: Path, entries: Mapping[str, str], disk: Mapping[str, int]
) -> list:
    """Problems with bagit.txt, bag-info.txt (Oxum, root) and the tagmanifest."""
    problems: list[str] = []
    bagit_txt = bag / BAGIT_NAME
    text = bagit_txt.read_bytes() if bagit_txt.is_file() else b""
    if not text:
        problems.append(f"{BAGIT_NAME} is missing or empty")
    elif text.startswith(b"\xef\xbb\xbf") or b"BagIt-Version:" not in text:
        problems.append(f"{BAGIT_NAME} lacks 'BagIt-Version' or starts with a BOM")

    info_path = bag / BAG_INFO_NAME
    info: dict[str, list[str]] = {}
    if info_path.is_file():
        for label, value in parse_bag_info(info_path.read_text("utf-8"), source=info_path):
            info.setdefault(label, []).append(value)
    else:
        problems.append(f"{BAG_INFO_NAME} is missing")
    oxum_now = payload_oxum(sum(disk.values()), len(disk))
    oxum = info.get("Payload-Oxum", [])
    if len(oxum) != 1 or not _OXUM.match(oxum[0]):
        problems.append(f"Payload-Oxum missing or malformed: {oxum}")
    elif oxum[0] != oxum_now:
        problems.append(f"Payload-Oxum says {oxum[0]} (bytes.files), data/ has {oxum_now}")
    root_now = manifest_root(entries)
    for value in info.get(ROOT_LABEL, []):
        if value != root_now:
            problems.append(f"{ROOT_LABEL} says {value}, the manifest gives {root_now}")

    tm_path = bag / TAGMANIFEST_NAME
    if not tm_path.is_file():
        problems.append(f"{TAGMANIFEST_NAME} is missing")
        return problems
    tags = parse_manifest(tm_path.read_text("utf-8"), source=tm_path)
    for name in TAG_FILES:
        if name not in tags:
            problems.append(f"{TAGMANIFEST_NAME} does not list {name}")
    for name in sorted(tags):
        if not (bag / name).is_file():
            problems.append(f"{name} is listed in {TAGMANIFEST_NAME} but missing")
        elif sha256_file(bag / name).sha256 != tags[name]:
            problems.append(f"{name} does not match {TAGMANIFEST_NAME}")
    return problems


def verify_release(release_dir: str | os.PathLike[str]) -> VerifyReport:
    """Check every file of a release against its manifest, plus the tag files.

    Every payload file is re-hashed (streaming), so the cost is one read of the release.
    Raises :class:`CorpusError` when the directory is not a release at all (no
    ``data/`` or no ``manifest-sha256.txt``); everything else is reported, not raised.
    """
    bag = Path(release_dir)
    mpath = bag / MANIFEST_NAME
    if not bag.is_dir() or not mpath.is_file():
        raise CorpusError(f"not a release: no {MANIFEST_NAME}", path=bag)
    if not (bag / "data").is_dir():
        raise CorpusError("not a release: no data/ directory", path=bag)
    entries = parse_manifest(mpath.read_text("utf-8"), source=mpath)
    on_disk = [f"data/{p}" for p in list_files(bag / "data")]
    sizes = {p: (bag / p).stat().st_size for p in on_disk}
    present = set(on_disk)
    changed = [
        p
        for p in sorted(entries)
        if p in present and sha256_file(bag / p).sha256 != entries[p]
    ]
    return VerifyReport(
        release_dir=str(bag),
        n_files_checked=len(set(entries) & present),
        root_sha256=manifest_root(entries),
        missing=tuple(sorted(set(entries) - present)),
        extra=tuple(sorted(present - set(entries))),
        changed=tuple(changed),
        tag_problems=tuple(_check_tag_files(bag, entries, sizes)),
    )
