"""The release's digest cache: reused only for files that were not rewritten."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from corpus_tools.atomic import write_bytes_atomic
from corpus_tools.release.digest_cache import DigestCache


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def test_cache_hits_unchanged_files_and_misses_rewritten_ones(tmp_path: Path) -> None:
    root = tmp_path / "staging"
    files = {f"a/{i}.bin": os.urandom(1000 + i) for i in range(5)}
    for rel, data in files.items():
        write_bytes_atomic(root / rel, data)
    cache_file = tmp_path / "digests.tsv"
    first = DigestCache(cache_file)
    got = first.hash_files(root, files)
    assert {r: d.sha256 for r, d in got.items()} == {r: _sha(d) for r, d in files.items()}
    assert (first.hits, first.misses) == (0, 5)
    first.save()

    # rewritten the way every stage writes (temp + rename: a new inode), same size
    new0 = os.urandom(1000)
    write_bytes_atomic(root / "a/0.bin", new0)
    # modified in place (same inode), same size: the modification time moves on
    path1 = root / "a/1.bin"
    st = path1.stat()
    new1 = os.urandom(1001)
    with open(path1, "r+b") as fh:
        fh.write(new1)
    os.utime(path1, ns=(st.st_atime_ns, st.st_mtime_ns + 1))
    again = DigestCache(cache_file)
    got = again.hash_files(root, files)
    assert got["a/0.bin"].sha256 == _sha(new0)
    assert got["a/1.bin"].sha256 == _sha(new1)
    assert all(got[r].sha256 == _sha(files[r]) for r in ("a/2.bin", "a/3.bin", "a/4.bin"))
    assert (again.hits, again.misses) == (3, 2)
    assert got["a/4.bin"].size_bytes == len(files["a/4.bin"])
    again.save()
    # the file keeps only the entries used: one per file
    assert len(cache_file.read_text().splitlines()) == 1 + len(files)


def test_damaged_cache_is_ignored(tmp_path: Path) -> None:
    root = tmp_path / "s"
    write_bytes_atomic(root / "x.bin", b"payload")
    cache_file = tmp_path / "digests.tsv"
    cache_file.write_text("dev\tino\tsize\tmtime_ns\tsha256\nnot a line\n")
    cache = DigestCache(cache_file)
    assert cache.hash_files(root, ["x.bin"])["x.bin"].sha256 == _sha(b"payload")
    assert cache.misses == 1
    cache.save()
    assert DigestCache(cache_file).hash_files(root, ["x.bin"])["x.bin"].sha256 == _sha(
        b"payload"
    )


def test_release_with_cache_equals_release_without(tmp_path: Path) -> None:
    from release.test_release import build, make_staging

    staging, records = make_staging(tmp_path)
    plain = build(tmp_path / "plain", staging, records)
    cache_file = tmp_path / "digests.tsv"
    cached = build(tmp_path / "c1", staging, records, digest_cache=cache_file)
    assert cache_file.is_file()
    # one file rewritten: the next version's manifest has its new digest
    rel = "F01/full/audio/a01.wav"
    write_bytes_atomic(staging / rel, b"new bytes")
    again = build(
        tmp_path / "c2", staging, records, version="1.0.1", digest_cache=cache_file
    )
    fresh = build(tmp_path / "c3", staging, records, version="1.0.1")
    assert plain.root_sha256 == cached.root_sha256
    assert again.root_sha256 == fresh.root_sha256 != plain.root_sha256


def test_seed_tables_are_used_only_for_the_same_file(tmp_path: Path) -> None:
    """A take job's table spares the release the hashing, but never for another file."""
    from corpus_tools.digests import stat_key, write_digest_table

    root = tmp_path / "staging"
    files = {f"a/{i}.bin": os.urandom(2000 + i) for i in range(4)}
    for rel, data in files.items():
        write_bytes_atomic(root / rel, data)
    seed = tmp_path / "take" / "digests.tsv"
    write_digest_table(
        seed, {stat_key(os.stat(root / r)): _sha(d) for r, d in files.items()}
    )
    # a.bin 0 rewritten after the take job hashed it: new inode, the seed must not match
    new0 = os.urandom(2000)
    write_bytes_atomic(root / "a/0.bin", new0)
    cache_file = tmp_path / "digests.tsv"
    cache = DigestCache(cache_file, [seed, tmp_path / "missing.tsv"])
    got = cache.hash_files(root, files)
    assert got["a/0.bin"].sha256 == _sha(new0)
    assert all(got[r].sha256 == _sha(files[r]) for r in ("a/1.bin", "a/2.bin", "a/3.bin"))
    assert (cache.hits, cache.misses) == (3, 1)
    cache.save()
    # the cache file now holds all four (the seed is only read)
    assert len(cache_file.read_text().splitlines()) == 1 + len(files)
    assert len(seed.read_text().splitlines()) == 1 + len(files)


def test_a_wrong_seed_digest_is_trusted_for_its_stat_key(tmp_path: Path) -> None:
    """What the seed is for: the release does not read the file (shown by a digest
    that is deliberately not the file's); `corpus-tools verify` is the check that reads."""
    from corpus_tools.digests import stat_key, write_digest_table

    root = tmp_path / "staging"
    write_bytes_atomic(root / "x.bin", b"payload")
    seed = tmp_path / "seed.tsv"
    write_digest_table(seed, {stat_key(os.stat(root / "x.bin")): "0" * 64})
    cache = DigestCache(None, [seed])
    assert cache.hash_files(root, ["x.bin"])["x.bin"].sha256 == "0" * 64
    assert (cache.hits, cache.misses) == (1, 0)
