"""Payload manifests: SHA-256 per file, subtree hashes, the root hash, and diffs.

A corpus release is identified by its semantic version *and* by a content hash, so that a
user can tell that two copies are the same corpus and a maintainer can tell what changed
between two builds. The hash is built in three levels, each defined exactly so that anyone
can recompute it with ``sha256sum`` and a text editor:

1. **Manifest lines.** Every payload file gets one line ``<sha256>  <path>\\n`` (lower-case
   hex digest, two spaces, the path relative to the bag with ``/`` separators, starting
   with ``data/``), sorted by path in code-point order. These are exactly the lines of the
   bag's ``manifest-sha256.txt`` (BagIt, RFC 8493) and of the copy committed under
   ``manifests/<name>-<version>/``.
2. **Subtree hashes.** A file's *subtree* is the first two directory levels below
   ``data/``: ``data/F01/full/audio/a01.wav`` belongs to ``F01/full`` (one speaker and
   marker pattern), ``data/F01/notes.txt`` to ``F01``, and files directly in ``data/``
   (``utterances.parquet``) to the subtree ``.``. A subtree hash is the SHA-256 of the
   subtree's manifest lines concatenated in manifest order (the same bytes as in the
   manifest file).
3. **Root hash.** The SHA-256 of the lines ``<subtree>\\t<subtree sha256>\\n`` sorted by
   subtree name, concatenated. An empty manifest has the hash of the empty string.

Only payload files enter the root hash. Tag files (``bag-info.txt`` with its tool versions)
are covered by ``tagmanifest-sha256.txt``, not by the payload manifest, so the root hash
does not depend on the environment the tools ran in, only on the bytes they wrote.

Payload names are restricted to ``[A-Za-z0-9._+=@,-]`` per path component, not starting
with a dot: such names need no escaping in a BagIt manifest (``%``, CR and LF would), and a
leftover temporary file (``.a01.wav.xyz.part``) is refused instead of being released.
"""

from __future__ import annotations

import hashlib
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from corpus_tools.digests import sha256_and_size
from corpus_tools.errors import CorpusError

MANIFEST_NAME = "manifest-sha256.txt"
"""File name of the payload manifest, in a release and in a version record."""

TOP_SUBTREE = "."
"""Subtree name of files directly in ``data/`` (the utterance index)."""

_SAFE_COMPONENT = re.compile(r"^[A-Za-z0-9_+=@,-][A-Za-z0-9._+=@,-]*$")
_HEX64 = re.compile(r"^[0-9a-f]{64}$")


@dataclass(frozen=True)
class FileDigest:
    """SHA-256 and size of one file.

    Attributes
    ----------
    sha256
        Lower-case hex digest (64 characters).
    size_bytes
        File size in bytes (for the BagIt ``Payload-Oxum`` and per-subtree counts).
    """

    sha256: str
    size_bytes: int


def sha256_file(path: str | os.PathLike[str]) -> FileDigest:
    """Hash one file by streaming it (:func:`corpus_tools.digests.sha256_and_size`)."""
    try:
        digest, size = sha256_and_size(path)
    except OSError as exc:
        raise CorpusError(f"cannot read file: {exc.strerror}", path=path) from exc
    return FileDigest(sha256=digest, size_bytes=size)


def check_payload_path(
    rel_path: str, *, where: str | os.PathLike[str] | None = None
) -> None:
    """Refuse a relative path that cannot go into a manifest unescaped.

    Parameters
    ----------
    rel_path
        ``/``-separated path (``data/F01/full/audio/a01.wav`` or ``F01/full/...``).
    where
        The directory the path was found in, for the error message.
    """
    for part in rel_path.split("/"):
        if not _SAFE_COMPONENT.match(part):
            why = (
                "hidden or temporary file (name starts with '.')"
                if part.startswith(".")
                else "characters outside [A-Za-z0-9._+=@,-]"
            )
            raise CorpusError(
                f"payload path {rel_path!r} is not allowed: {why}; remove or rename it",
                path=where,
            )


def list_files(root: str | os.PathLike[str]) -> list[str]:
    """Return every file below ``root`` as sorted ``/``-separated relative paths.

    Directories are walked in sorted order; symbolic links to files count as files (their
    target is hashed), symbolic links to directories are not followed.
    """
    base = Path(root)
    found: list[str] = []
    for dirpath, dirnames, filenames in os.walk(base):
        dirnames.sort()
        rel_dir = Path(dirpath).relative_to(base).as_posix()
        for fn in filenames:
            found.append(fn if rel_dir == "." else f"{rel_dir}/{fn}")
    return sorted(found)


def hash_files(
    root: str | os.PathLike[str], rel_paths: Iterable[str]
) -> dict[str, FileDigest]:
    """Hash the files ``root/<rel>`` for each relative path, in sorted order."""
    base = Path(root)
    return {rel: sha256_file(base / rel) for rel in sorted(rel_paths)}


def subtree_of(path: str) -> str:
    """Return the subtree of a manifest path (see the module docstring).

    ``data/F01/full/audio/a01.wav`` -> ``F01/full``; ``data/F01/x.txt`` -> ``F01``;
    ``data/utterances.parquet`` -> ``.``.
    """
    parts = path.split("/")
    if parts[0] == "data":
        parts = parts[1:]
    dirs = parts[:-1][:2]
    return "/".join(dirs) if dirs else TOP_SUBTREE


def manifest_line(path: str, sha256: str) -> str:
    """One manifest line, ``<sha256>  <path>\\n``."""
    return f"{sha256}  {path}\n"


def format_manifest(entries: Mapping[str, str]) -> str:
    """Render path -> sha256 entries as manifest text, sorted by path."""
    return "".join(manifest_line(p, entries[p]) for p in sorted(entries))


def parse_manifest(text: str, *, source: str | os.PathLike[str]) -> dict[str, str]:
    """Parse manifest text into path -> sha256.

    Lines are ``<hex>  <path>`` (any run of blanks; a leading ``*`` on the path, written by
    ``sha256sum -b``, is dropped). Blank lines and ``#`` comments are skipped. A malformed
    line, an upper-case or short digest, an unsafe path (absolute, ``..``) or a path listed
    twice is refused with its line number.
    """
    entries: dict[str, str] = {}
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = line.split(None, 1)
        where = f"line {lineno}"
        if len(fields) != 2 or not _HEX64.match(fields[0]):
            raise CorpusError(
                f"not a manifest line '<64 hex digits>  <path>': {raw!r}",
                path=source,
                item=where,
            )
        digest, path = fields[0], fields[1].lstrip("*")
        parts = path.split("/")
        if path.startswith("/") or ".." in parts or "" in parts:
            raise CorpusError(f"unsafe path {path!r}", path=source, item=where)
        if path in entries:
            raise CorpusError(f"path {path!r} is listed twice", path=source, item=where)
        entries[path] = digest
    return entries


def resolve_manifest_path(path: str | os.PathLike[str]) -> Path:
    """Find the manifest file of a release dir, a version-record dir, or a manifest file."""
    p = Path(path)
    if p.is_dir():
        candidate = p / MANIFEST_NAME
        if not candidate.is_file():
            raise CorpusError(
                f"no {MANIFEST_NAME} here: not a release or version-record directory",
                path=p,
            )
        return candidate
    if p.is_file():
        return p
    raise CorpusError("no such release, record directory or manifest file", path=p)


def read_manifest(path: str | os.PathLike[str]) -> dict[str, str]:
    """Read the manifest of a release dir, a version-record dir, or a manifest file."""
    mpath = resolve_manifest_path(path)
    try:
        text = mpath.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise CorpusError(f"cannot read manifest: {exc}", path=mpath) from exc
    return parse_manifest(text, source=mpath)


def subtree_hashes(entries: Mapping[str, str]) -> dict[str, str]:
    """SHA-256 per subtree over its manifest lines (sorted by subtree name)."""
    lines: dict[str, list[str]] = {}
    for path in sorted(entries):
        lines.setdefault(subtree_of(path), []).append(manifest_line(path, entries[path]))
    return {
        sub: hashlib.sha256("".join(lines[sub]).encode("utf-8")).hexdigest()
        for sub in sorted(lines)
    }


def root_hash(subtrees: Mapping[str, str]) -> str:
    """SHA-256 over the lines ``<subtree>\\t<hash>\\n`` sorted by subtree name."""
    text = "".join(f"{sub}\t{subtrees[sub]}\n" for sub in sorted(subtrees))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def manifest_root(entries: Mapping[str, str]) -> str:
    """Root hash of a manifest (subtree hashes, then the root)."""
    return root_hash(subtree_hashes(entries))


def group_by_subtree(paths: Iterable[str]) -> dict[str, list[str]]:
    """Sorted paths grouped by subtree, subtrees in sorted order."""
    groups: dict[str, list[str]] = {}
    for path in sorted(paths):
        groups.setdefault(subtree_of(path), []).append(path)
    return {sub: groups[sub] for sub in sorted(groups)}


def format_grouped(
    kinds: Sequence[tuple[str, Sequence[str]]], *, max_paths: int = 5, indent: str = "  "
) -> list[str]:
    """Lines listing paths of several kinds (``added``, ``missing``…) grouped by subtree.

    Each subtree gets a line with its counts, then at most ``max_paths`` paths per kind;
    the rest is summarised as ``… and N more``. Used by diff, verify and refusal messages
    so that all three read the same way.
    """
    by_sub: dict[str, dict[str, list[str]]] = {}
    for kind, paths in kinds:
        for sub, group in group_by_subtree(paths).items():
            by_sub.setdefault(sub, {})[kind] = group
    width = max((len(k) for k, _ in kinds), default=0)
    lines: list[str] = []
    for sub in sorted(by_sub):
        counts = ", ".join(
            f"{len(by_sub[sub][k])} {k}" for k, _ in kinds if k in by_sub[sub]
        )
        lines.append(f"{indent}{sub}: {counts}")
        for kind, _ in kinds:
            group = by_sub[sub].get(kind, [])
            for path in group[:max_paths]:
                lines.append(f"{indent}  {kind:<{width}} {path}")
            if len(group) > max_paths:
                lines.append(
                    f"{indent}  {kind:<{width}} ... and {len(group) - max_paths} more"
                )
    return lines


@dataclass(frozen=True)
class ManifestDiff:
    """What changed from manifest A to manifest B.

    Attributes
    ----------
    a_label, b_label
        Where A and B came from (paths), for the summary.
    a_root_sha256, b_root_sha256
        Root hashes of A and B.
    added
        Paths in B only, sorted.
    removed
        Paths in A only, sorted.
    changed
        Paths in both whose SHA-256 differs, sorted.
    """

    a_label: str
    b_label: str
    a_root_sha256: str
    b_root_sha256: str
    added: tuple[str, ...]
    removed: tuple[str, ...]
    changed: tuple[str, ...]

    @property
    def identical(self) -> bool:
        """True when A and B list the same files with the same hashes."""
        return not (self.added or self.removed or self.changed)

    def subtrees(self) -> list[str]:
        """Sorted names of the subtrees that differ."""
        paths = (*self.added, *self.removed, *self.changed)
        return sorted({subtree_of(p) for p in paths})

    def summary(self, *, max_paths: int = 5) -> str:
        """Human-readable summary, grouped by subtree."""
        lines = [
            f"A: {self.a_label} (root {self.a_root_sha256})",
            f"B: {self.b_label} (root {self.b_root_sha256})",
        ]
        if self.identical:
            lines.append("identical: same files, same SHA-256")
            return "\n".join(lines)
        n = len(self.added) + len(self.removed) + len(self.changed)
        lines.append(
            f"{n} files differ in {len(self.subtrees())} subtrees: "
            f"{len(self.added)} added, {len(self.removed)} removed, "
            f"{len(self.changed)} changed"
        )
        lines += format_grouped(
            [("added", self.added), ("removed", self.removed), ("changed", self.changed)],
            max_paths=max_paths,
        )
        return "\n".join(lines)


def diff_entries(
    a: Mapping[str, str], b: Mapping[str, str], *, a_label: str = "A", b_label: str = "B"
) -> ManifestDiff:
    """Compare two path -> sha256 mappings."""
    return ManifestDiff(
        a_label=a_label,
        b_label=b_label,
        a_root_sha256=manifest_root(a),
        b_root_sha256=manifest_root(b),
        added=tuple(sorted(set(b) - set(a))),
        removed=tuple(sorted(set(a) - set(b))),
        changed=tuple(sorted(p for p in set(a) & set(b) if a[p] != b[p])),
    )


def diff_manifests(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> ManifestDiff:
    """Compare two manifests given as release dirs, version-record dirs or manifest files.

    Only the payload manifests are compared (not ``bag-info.txt``), so two builds of the
    same content under different tool versions compare identical.
    """
    return diff_entries(
        read_manifest(a),
        read_manifest(b),
        a_label=str(resolve_manifest_path(a)),
        b_label=str(resolve_manifest_path(b)),
    )
