"""The reuse store: links by fingerprint, all kinds or none, one version per item."""

from __future__ import annotations

import os
from pathlib import Path

from corpus_tools.atomic import write_bytes_atomic
from corpus_tools.reuse import ReuseStore, file_identity, fingerprint


def _files(root: Path, item: str, data: bytes) -> dict[str, Path]:
    finals = {
        "video": root / "video" / f"{item}.dv",
        "audio": root / "audio" / f"{item}.wav",
    }
    for path in finals.values():
        write_bytes_atomic(path, data + path.suffix.encode())
    return finals


def test_kept_files_come_back_as_the_same_files(tmp_path: Path) -> None:
    store = ReuseStore(tmp_path / "store")
    first = _files(tmp_path / "run1", "a01", b"clip")
    key = fingerprint("segment", {"item_id": "a01", "tc_out": 40})
    store.keep(key, first)
    store.keep_record(key, "a01", {"utterance_id": "S-full-a01", "rms_mm": 0.5})
    again = {k: tmp_path / "run2" / p.parent.name / p.name for k, p in first.items()}
    store2 = ReuseStore(tmp_path / "store")
    assert store2.fetch_record(key, "a01") == {"utterance_id": "S-full-a01", "rms_mm": 0.5}
    assert store2.fetch(key, again)
    for kind, path in again.items():
        assert path.read_bytes() == first[kind].read_bytes()
        assert file_identity(path) == file_identity(first[kind])  # the same file
    # another fingerprint (the cut moved) finds nothing and links nothing
    other = fingerprint("segment", {"item_id": "a01", "tc_out": 39})
    assert other != key
    fresh = {k: tmp_path / "run3" / p.parent.name / p.name for k, p in first.items()}
    assert not store2.fetch(other, fresh) and store2.fetch_record(other, "a01") is None
    assert not any(p.exists() for p in fresh.values())


def test_all_kinds_or_nothing_and_prune(tmp_path: Path) -> None:
    store = ReuseStore(tmp_path / "store")
    a = _files(tmp_path / "run1", "a01", b"a")
    b = _files(tmp_path / "run1", "a02", b"b")
    ka, kb = fingerprint("a01"), fingerprint("a02")
    store.keep(ka, a)
    store.keep(kb, b)
    # one kind of a02 lost from the store: a02 is not reused at all
    (next((tmp_path / "store" / "audio").glob("a02.*"))).unlink()
    out = {k: tmp_path / "run2" / p.parent.name / p.name for k, p in b.items()}
    store2 = ReuseStore(tmp_path / "store")
    assert not store2.fetch(kb, out) and not any(p.exists() for p in out.values())
    assert store2.fetch(
        ka, {k: tmp_path / "run2" / p.parent.name / p.name for k, p in a.items()}
    )
    store2.prune()  # what this run did not use goes
    left = sorted(
        p.relative_to(tmp_path / "store").as_posix()
        for p in (tmp_path / "store").rglob("*.*")
        if p.parent != tmp_path / "store"  # the kind directories, not digests.tsv
    )
    assert [p.split(".")[0] for p in left] == ["audio/a01", "video/a01"]
    assert store2.reused == 1


def test_no_store_reuses_nothing(tmp_path: Path) -> None:
    store = ReuseStore(None)
    finals = _files(tmp_path, "a01", b"x")
    store.keep("k", finals)
    assert not store.fetch("k", finals) and store.fetch_record("k", "a01") is None
    store.prune()
    assert sorted(os.listdir(tmp_path)) == ["audio", "video"]


def _sha(data: bytes) -> str:
    import hashlib

    return hashlib.sha256(data).hexdigest()


def test_store_keeps_the_digests_of_kept_and_fetched_files(tmp_path: Path) -> None:
    from corpus_tools.digests import read_digest_table, stat_key
    from corpus_tools.reuse import DIGESTS_NAME

    store_dir = tmp_path / "store"
    store = ReuseStore(store_dir)
    a = _files(tmp_path / "run1", "a01", b"a")
    b = _files(tmp_path / "run1", "a02", b"b")
    ka, kb = fingerprint("a01"), fingerprint("a02")
    store.keep(ka, a)
    store.keep(kb, b)
    store.prune()
    table = read_digest_table(store_dir / DIGESTS_NAME)
    # one entry per kept file, keyed by its stat, the SHA-256 of its bytes (hashlib)
    want = {stat_key(os.stat(p)): _sha(p.read_bytes()) for p in [*a.values(), *b.values()]}
    assert table == want

    # next run: a01 linked back (its digest carried over), a02 written anew
    store2 = ReuseStore(store_dir)
    a2 = {k: tmp_path / "run2" / p.parent.name / p.name for k, p in a.items()}
    assert store2.fetch(ka, a2)
    b2 = _files(tmp_path / "run2", "a02", b"B, changed")
    kb2 = fingerprint("a02 changed")
    store2.keep(kb2, b2)
    store2.prune()
    table2 = read_digest_table(store_dir / DIGESTS_NAME)
    want2 = {
        stat_key(os.stat(p)): _sha(p.read_bytes()) for p in [*a2.values(), *b2.values()]
    }
    assert table2 == want2
    # the old a02 files' entries are gone with them
    assert not any(stat_key(os.stat(p)) in table2 for p in b.values())


def test_store_without_digests_writes_no_table(tmp_path: Path) -> None:
    from corpus_tools.reuse import DIGESTS_NAME

    store = ReuseStore(tmp_path / "store", digests=False)
    store.keep(fingerprint("a01"), _files(tmp_path / "run1", "a01", b"a"))
    store.prune()
    assert not (tmp_path / "store" / DIGESTS_NAME).exists()
