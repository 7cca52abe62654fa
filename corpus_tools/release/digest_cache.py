"""A cache of file SHA-256 digests keyed by what ``stat`` says, for incremental releases.

Why: a release hashes every payload file (about 10 GB for one full-size session)
although an incremental rebuild changes one take. The
release hard-links staging files into the bag, so a file that was not rewritten is the
same inode with the same size and modification time as when it was last hashed. The cache
maps ``(device, inode, size, mtime_ns)`` to the digest: every stage writes a new file and
renames it into place (:mod:`corpus_tools.atomic`), which gives a new inode, and an
in-place write changes the modification time, so a stale entry cannot match by accident
(only a deliberate ``touch`` back to the old time after an in-place rewrite of the same
size would fool it; ``corpus-tools verify`` re-hashes everything from scratch).

The file is a TSV ``dev  ino  size  mtime_ns  sha256`` holding exactly the entries the
last run used, so it does not grow with old builds. It is a cache, not a product: a
missing, unreadable or malformed file is treated as empty, and it is written atomically.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable
from pathlib import Path

from corpus_tools.atomic import write_bytes_atomic
from corpus_tools.release.manifest import FileDigest, sha256_file

_LINE = re.compile(r"^(\d+)\t(\d+)\t(\d+)\t(\d+)\t([0-9a-f]{64})$")
_HEADER = "dev\tino\tsize\tmtime_ns\tsha256"

StatKey = tuple[int, int, int, int]


def _key(st: os.stat_result) -> StatKey:
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


class DigestCache:
    """Digests by stat key; :meth:`hash_files` hashes only what it does not know.

    ``hits`` and ``misses`` count the files of the last :meth:`hash_files` calls.
    """

    def __init__(self, path: str | os.PathLike[str] | None) -> None:
        self.path = None if path is None else Path(path)
        self._known: dict[StatKey, str] = {}
        self._used: dict[StatKey, str] = {}
        self.hits = 0
        self.misses = 0
        if self.path is not None:
            self._known = _load(self.path)

    def digest(self, path: str | os.PathLike[str]) -> FileDigest:
        """The file's digest, from the cache when its stat key is known."""
        try:
            key = _key(os.stat(path))
        except OSError:
            return sha256_file(path)  # raises CorpusError naming the file
        sha = self._known.get(key)
        if sha is None:
            digest = sha256_file(path)
            self.misses += 1
            # the file may have changed while it was read: keep it only if it did not
            try:
                if _key(os.stat(path)) == key:
                    self._used[key] = digest.sha256
            except OSError:
                pass
            return digest
        self.hits += 1
        self._used[key] = sha
        return FileDigest(sha256=sha, size_bytes=key[2])

    def hash_files(
        self, root: str | os.PathLike[str], rel_paths: Iterable[str]
    ) -> dict[str, FileDigest]:
        """Like :func:`corpus_tools.release.manifest.hash_files`, through the cache."""
        base = Path(root)
        return {rel: self.digest(base / rel) for rel in sorted(rel_paths)}

    def save(self) -> None:
        """Write the entries used since it was opened (no-op without a path)."""
        if self.path is None:
            return
        lines = [_HEADER] + [
            f"{d}\t{i}\t{s}\t{m}\t{sha}" for (d, i, s, m), sha in sorted(self._used.items())
        ]
        self.path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(self.path, ("\n".join(lines) + "\n").encode("ascii"))


def _load(path: Path) -> dict[StatKey, str]:
    try:
        text = path.read_text(encoding="ascii")
    except (OSError, UnicodeDecodeError):
        return {}
    out: dict[StatKey, str] = {}
    for line in text.splitlines()[1:]:
        m = _LINE.match(line)
        if m is None:
            return {}  # not ours, or damaged: start afresh
        out[(int(m[1]), int(m[2]), int(m[3]), int(m[4]))] = m[5]
    return out
