"""SHA-256 digests of files, keyed by what ``stat`` says, and the table that keeps them.

A released corpus lists the SHA-256 of every payload file. Hashing is cheapest right
after a file is written, while its bytes are still in the page cache, so the take jobs
hash what they write (:class:`corpus_tools.reuse.ReuseStore`) and the release takes those
digests instead of reading about 10 GB again (:mod:`corpus_tools.release.digest_cache`).

A digest is trusted only for the file it was computed on: it is keyed by the file's
**stat key** ``(device, inode, size, mtime_ns)``. Every stage writes a new file and renames
it into place (:mod:`corpus_tools.atomic`), which gives a new inode, and an in-place write
changes the modification time, so a digest of older bytes cannot match by accident. A
hard link (the release's bag, a reuse store) shares the inode and so the digest.

The table is a TSV with the header ``dev  ino  size  mtime_ns  sha256`` and one line per
file, sorted. A missing, unreadable or malformed table reads as empty (it is a cache).
"""

from __future__ import annotations

import hashlib
import os
import re
from collections.abc import Mapping
from pathlib import Path

from corpus_tools.atomic import write_bytes_atomic

StatKey = tuple[int, int, int, int]

_LINE = re.compile(r"^(\d+)\t(\d+)\t(\d+)\t(\d+)\t([0-9a-f]{64})$")
_HEADER = "dev\tino\tsize\tmtime_ns\tsha256"


def stat_key(st: os.stat_result) -> StatKey:
    """``(device, inode, size, mtime_ns)`` of a ``stat`` result."""
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


def sha256_and_size(path: str | os.PathLike[str]) -> tuple[str, int]:
    """SHA-256 (lower-case hex) and size in bytes of a file, streamed
    (``hashlib.file_digest``: memory does not grow with the file). Raises ``OSError``."""
    with open(path, "rb") as fh:
        digest = hashlib.file_digest(fh, "sha256").hexdigest()
        return digest, os.fstat(fh.fileno()).st_size


def digest_if_unchanged(path: str | os.PathLike[str]) -> tuple[StatKey, str] | None:
    """The file's stat key and SHA-256, or None if it changed while it was read.

    Raises ``OSError`` when the file cannot be read.
    """
    key = stat_key(os.stat(path))
    sha, _ = sha256_and_size(path)
    return (key, sha) if stat_key(os.stat(path)) == key else None


def read_digest_table(path: str | os.PathLike[str]) -> dict[StatKey, str]:
    """The entries of a digest table (empty if missing, unreadable or malformed)."""
    try:
        text = Path(path).read_text(encoding="ascii")
    except (OSError, UnicodeDecodeError):
        return {}
    lines = text.splitlines()
    if not lines or lines[0] != _HEADER:
        return {}
    out: dict[StatKey, str] = {}
    for line in lines[1:]:
        m = _LINE.match(line)
        if m is None:
            return {}  # not ours, or damaged: start afresh
        out[(int(m[1]), int(m[2]), int(m[3]), int(m[4]))] = m[5]
    return out


def write_digest_table(
    path: str | os.PathLike[str], entries: Mapping[StatKey, str]
) -> None:
    """Write ``entries`` as a digest table, atomically (parent directories created)."""
    lines = [_HEADER] + [
        f"{d}\t{i}\t{s}\t{m}\t{sha}" for (d, i, s, m), sha in sorted(entries.items())
    ]
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(target, ("\n".join(lines) + "\n").encode("ascii"))
