"""A cache of file SHA-256 digests keyed by what ``stat`` says, for the release.

Why: a release hashes every payload file (about 10 GB for one full-size session),
although an incremental rebuild changes one take, and although the take jobs have
already hashed each file they wrote while its bytes were in the page cache
(:class:`corpus_tools.reuse.ReuseStore` keeps those digests beside its links). The
release hard-links the take files into the bag, so a file that was not rewritten is the
same inode with the same size and modification time as when it was hashed. The cache
maps that stat key ``(device, inode, size, mtime_ns)`` to the digest
(:mod:`corpus_tools.digests`): every stage writes a new file and renames it into place,
which gives a new inode, and an in-place write changes the modification time, so a stale
entry cannot match by accident (only a deliberate ``touch`` back to the old time after an
in-place rewrite of the same size would fool it; ``corpus-tools verify`` re-hashes
everything from scratch).

The cache file holds exactly the entries the last run used, so it does not grow with old
builds; the *seed* tables (the take jobs' digests) are read, never written. All are
caches, not products: a missing, unreadable or malformed file is treated as empty, and
the cache file is written atomically.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from corpus_tools.digests import StatKey, read_digest_table, stat_key, write_digest_table
from corpus_tools.release.manifest import FileDigest, sha256_file


class DigestCache:
    """Digests by stat key; :meth:`hash_files` hashes only what it does not know.

    ``path`` is the cache file (read, and written by :meth:`save`); ``seeds`` are more
    digest tables that are only read (the take jobs' digests). ``hits`` and ``misses``
    count the files of the :meth:`digest` calls so far.
    """

    def __init__(
        self,
        path: str | os.PathLike[str] | None,
        seeds: Iterable[str | os.PathLike[str]] = (),
    ) -> None:
        self.path = None if path is None else Path(path)
        self._known: dict[StatKey, str] = {}
        for seed in seeds:
            self._known.update(read_digest_table(seed))
        if self.path is not None:
            self._known.update(read_digest_table(self.path))
        self._used: dict[StatKey, str] = {}
        self.hits = 0
        self.misses = 0

    def digest(self, path: str | os.PathLike[str]) -> FileDigest:
        """The file's digest, from the cache when its stat key is known."""
        try:
            key = stat_key(os.stat(path))
        except OSError:
            return sha256_file(path)  # raises CorpusError naming the file
        sha = self._known.get(key)
        if sha is None:
            digest = sha256_file(path)
            self.misses += 1
            # the file may have changed while it was read: keep it only if it did not
            try:
                if stat_key(os.stat(path)) == key:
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
        if self.path is not None:
            write_digest_table(self.path, self._used)
