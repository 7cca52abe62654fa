"""Per-utterance reuse inside a take job: keep the files whose inputs did not change.

A take job (segment, normalize, facemap, proxy) re-runs as a whole when anything of its
take changes (one cut, a sync, a setting), and the workflow deletes its output
directories before it runs. A :class:`ReuseStore` keeps a hard link to every file the
job wrote, named by the utterance's **fingerprint**: the SHA-256 of everything the
utterance's bytes depend on (its plan entry or input file identity, the settings, the
code: :func:`code_fingerprint`). On the next run an utterance whose fingerprint is in
the store gets its files linked back (same inode, same bytes, no work) and only the
changed utterances are computed again.

Store layout: ``<store>/<kind>/<item>.<fingerprint>.<ext>`` (and
``<store>/record/<item>.<fingerprint>.json``, the utterance's record when the job's
record is computed from the data); the job's own store (one per
take and stage, outside the declared outputs, like the release's digest cache). After a
successful run :meth:`ReuseStore.prune` removes what this run did not use, so the store
holds one version of each utterance. Links are made from complete files only (the
caller's :mod:`corpus_tools.atomic` writes), and a link is atomic, so a killed job
leaves a store that is merely incomplete. File identities (:func:`file_identity`) are
device, inode, size and modification time: every stage writes a new file by rename,
so changed bytes mean a new identity.

The store also hashes (SHA-256) each file it keeps, right after the job wrote it and
while its bytes are in the page cache, and keeps the digests by stat key in
``<store>/digests.tsv`` (:mod:`corpus_tools.digests`); a file linked back keeps its
inode and so its digest. The release reads these tables instead of hashing the payload
again (:mod:`corpus_tools.release.digest_cache`).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from corpus_tools.atomic import write_text_atomic
from corpus_tools.digests import (
    StatKey,
    digest_if_unchanged,
    read_digest_table,
    stat_key,
    write_digest_table,
)

#: the digest table of a store (one per take job), beside its kind directories
DIGESTS_NAME = "digests.tsv"

_CODE: str | None = None


def code_fingerprint() -> str:
    """SHA-256 of every ``corpus_tools`` source file and the numeric libraries' versions.

    Any code change, or another version of numpy, pyarrow, ezc3d, soxr or soundfile,
    makes every fingerprint new (nothing is reused across code versions).
    """
    global _CODE
    if _CODE is None:
        import importlib.metadata

        root = Path(__file__).resolve().parent
        h = hashlib.sha256()
        for path in sorted(root.rglob("*.py")):
            h.update(path.relative_to(root).as_posix().encode() + b"\0")
            h.update(path.read_bytes() + b"\0")
        for dist in ("numpy", "pyarrow", "ezc3d", "soxr", "soundfile", "imageio-ffmpeg"):
            try:
                version = importlib.metadata.version(dist)
            except importlib.metadata.PackageNotFoundError:
                version = "-"
            h.update(f"{dist}={version}\0".encode())
        _CODE = h.hexdigest()
    return _CODE


def file_identity(path: str | os.PathLike[str]) -> list[int] | None:
    """``[device, inode, size, mtime_ns]`` of a file (its stat key,
    :func:`corpus_tools.digests.stat_key`): a new file has a new identity.

    None for a missing file (nothing is stored under it: the stage then reads the file
    and reports it missing in its own words).
    """
    try:
        return list(stat_key(os.stat(path)))
    except FileNotFoundError:
        return None


def file_sha256(path: str | os.PathLike[str]) -> str:
    """SHA-256 of a small file's bytes (a settings table, a reference, a mesh)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def fingerprint(*parts: Any) -> str:
    """SHA-256 of the JSON of ``parts`` (sorted keys) and :func:`code_fingerprint`."""
    text = json.dumps([code_fingerprint(), *parts], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


class ReuseStore:
    """Hard links to a take job's files by utterance fingerprint (see the module).

    ``root`` None is a store that never has anything (reuse off). ``digests`` False: no
    digest table (files that never enter a release, e.g. the viewer's pages).
    """

    def __init__(
        self, root: str | os.PathLike[str] | None, *, digests: bool = True
    ) -> None:
        self.root = None if root is None else Path(root)
        self._used: set[Path] = set()
        self.reused = 0
        self._hashing = digests and self.root is not None
        self._digests_known: dict[StatKey, str] = {}
        if self._hashing:
            assert self.root is not None
            self._digests_known = read_digest_table(self.root / DIGESTS_NAME)
        self._digests: dict[StatKey, str] = {}

    def _entry(self, kind: str, final: Path, key: str) -> Path:
        assert self.root is not None
        stem, dot, ext = final.name.partition(".")
        return self.root / kind / f"{stem}.{key[:32]}{dot}{ext}"

    def fetch(self, key: str, finals: Mapping[str, Path]) -> bool:
        """Link the stored files of ``key`` to ``finals`` (kind -> path); False (and
        nothing linked) unless every kind is stored."""
        if self.root is None:
            return False
        entries = {k: self._entry(k, p, key) for k, p in finals.items()}
        if not all(e.is_file() for e in entries.values()):
            return False
        for kind, final in finals.items():
            final.parent.mkdir(parents=True, exist_ok=True)
            final.unlink(missing_ok=True)
            os.link(entries[kind], final)
            if self._hashing:
                linked = stat_key(os.stat(final))
                if linked in self._digests_known:
                    self._digests[linked] = self._digests_known[linked]
        self._used.update(entries.values())
        self.reused += 1
        return True

    def keep(self, key: str, finals: Mapping[str, Path]) -> None:
        """Store links to the complete files ``finals`` (kind -> path) under ``key``."""
        if self.root is None:
            return
        if self._hashing:
            for final in finals.values():
                digest = digest_if_unchanged(final)
                if digest is not None:
                    self._digests[digest[0]] = digest[1]
        for kind, final in finals.items():
            entry = self._entry(kind, final, key)
            entry.parent.mkdir(parents=True, exist_ok=True)
            entry.unlink(missing_ok=True)
            try:
                os.link(final, entry)
            except OSError:
                return  # no hard links here: no reuse, the job is still right
            self._used.add(entry)

    def fetch_record(self, key: str, item: str) -> dict[str, Any] | None:
        """The record stored with :meth:`keep_record` under ``key`` (None if absent)."""
        if self.root is None:
            return None
        entry = self.root / "record" / f"{item}.{key[:32]}.json"
        try:
            record = json.loads(entry.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        self._used.add(entry)
        return record if isinstance(record, dict) else None

    def keep_record(self, key: str, item: str, record: Mapping[str, Any]) -> None:
        """Store a JSON record of the utterance (e.g. its summary) under ``key``."""
        if self.root is None:
            return
        entry = self.root / "record" / f"{item}.{key[:32]}.json"
        write_text_atomic(entry, json.dumps(record))
        self._used.add(entry)

    def prune(self) -> None:
        """Remove every stored file this run neither fetched nor kept, and write the
        digest table of the files it fetched or kept."""
        if self.root is None:
            return
        if self._hashing:
            write_digest_table(self.root / DIGESTS_NAME, self._digests)
        if not self.root.is_dir():
            return
        for kind_dir in self.root.iterdir():
            if not kind_dir.is_dir():
                continue
            for entry in kind_dir.iterdir():
                if entry not in self._used:
                    entry.unlink(missing_ok=True)
