"""Manifests: hashing, the subtree/root hash definition, parsing and diffs."""

from __future__ import annotations

import hashlib
import shutil
import subprocess

import numpy as np
import pytest

from corpus_tools.errors import CorpusError
from corpus_tools.release.manifest import (
    TOP_SUBTREE,
    check_payload_path,
    diff_entries,
    diff_manifests,
    format_manifest,
    hash_files,
    list_files,
    manifest_root,
    parse_manifest,
    read_manifest,
    root_hash,
    subtree_hashes,
    subtree_of,
)

PATHS = (
    "data/utterances.parquet",
    "data/F01/notes.txt",
    "data/F01/full/audio/a01.wav",
    "data/F01/full/video/a01.dv",
    "data/F01/half/video/a01.dv",
    "data/M02/full/face/deep/x.glb",
)


def fake_entries(seed: int = 0) -> dict[str, str]:
    rng = np.random.default_rng(seed)
    return {p: hashlib.sha256(rng.bytes(16)).hexdigest() for p in PATHS}


def test_subtree_of():
    assert subtree_of("data/F01/full/audio/a01.wav") == "F01/full"
    assert subtree_of("data/M02/full/face/deep/x.glb") == "M02/full"
    assert subtree_of("data/F01/notes.txt") == "F01"
    assert subtree_of("data/utterances.parquet") == TOP_SUBTREE == "."


def test_root_hash_matches_its_written_definition():
    entries = fake_entries()
    text = format_manifest(entries)
    # recompute from the manifest text alone, as a user with sha256sum would
    lines = text.splitlines(keepends=True)
    assert [ln.split("  ", 1)[1].strip() for ln in lines] == sorted(PATHS)
    groups: dict[str, bytes] = {}
    for ln in lines:
        path = ln.split("  ", 1)[1].strip()
        rest = path.split("/")[1:-1][:2]
        key = "/".join(rest) or "."
        groups[key] = groups.get(key, b"") + ln.encode()
    subs = {k: hashlib.sha256(v).hexdigest() for k, v in groups.items()}
    root = hashlib.sha256(
        "".join(f"{k}\t{subs[k]}\n" for k in sorted(subs)).encode()
    ).hexdigest()
    assert subtree_hashes(entries) == subs
    assert sorted(subs) == [".", "F01", "F01/full", "F01/half", "M02/full"]
    assert root_hash(subs) == manifest_root(entries) == root
    assert manifest_root({}) == hashlib.sha256(b"").hexdigest()


def test_changing_one_file_changes_only_its_subtree():
    a = fake_entries()
    b = dict(a)
    b["data/F01/half/video/a01.dv"] = "0" * 64
    sa, sb = subtree_hashes(a), subtree_hashes(b)
    assert [k for k in sa if sa[k] != sb[k]] == ["F01/half"]
    assert manifest_root(a) != manifest_root(b)


def test_hashes_agree_with_sha256sum_and_parse_its_output(tmp_path):
    rng = np.random.default_rng(1)
    for rel, size in (
        ("F01/full/audio/a01.wav", 3_000_001),
        ("F01/x.txt", 0),
        ("i.bin", 7),
    ):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_bytes(rng.bytes(size))
    rels = list_files(tmp_path)
    assert rels == ["F01/full/audio/a01.wav", "F01/x.txt", "i.bin"]
    digests = hash_files(tmp_path, rels)
    assert digests["F01/full/audio/a01.wav"].size_bytes == 3_000_001
    assert digests["F01/x.txt"].sha256 == hashlib.sha256(b"").hexdigest()
    if shutil.which("sha256sum") is None:
        pytest.skip("no sha256sum on this machine")
    out = subprocess.run(
        ["sha256sum", "-b", *rels], cwd=tmp_path, capture_output=True, text=True, check=True
    ).stdout
    parsed = parse_manifest(out, source="sha256sum")
    assert parsed == {rel: d.sha256 for rel, d in digests.items()}


def test_format_parse_round_trip_and_errors(tmp_path):
    entries = fake_entries()
    text = format_manifest(entries)
    assert parse_manifest(text, source="m") == entries
    assert parse_manifest("# comment\n\n" + text, source="m") == entries
    h = "a" * 64
    with pytest.raises(CorpusError, match="line 2: not a manifest line"):
        parse_manifest(f"{h}  data/a\n{h[:-1]}  data/b\n", source="m")
    with pytest.raises(CorpusError, match="line 1: not a manifest line"):
        parse_manifest(f"{h.upper()}  data/a\n", source="m")
    with pytest.raises(CorpusError, match="line 2: path 'data/a' is listed twice"):
        parse_manifest(f"{h}  data/a\n{h}  data/a\n", source="m")
    with pytest.raises(CorpusError, match="unsafe path"):
        parse_manifest(f"{h}  data/../etc/passwd\n", source="m")
    (tmp_path / "manifest-sha256.txt").write_text(text)
    assert read_manifest(tmp_path) == entries
    with pytest.raises(CorpusError, match=r"no manifest-sha256\.txt here"):
        read_manifest(tmp_path / "..")
    with pytest.raises(CorpusError, match="no such release"):
        read_manifest(tmp_path / "nope")


def test_payload_path_check():
    check_payload_path("F01/full/audio/a01.wav")
    check_payload_path("F01/full/face/a01_v2+x.glb")
    for bad in ("F01/full/audio/.a01.wav.123.part", "F01/my file.wav", "F01/a%0A.wav"):
        with pytest.raises(CorpusError, match="is not allowed"):
            check_payload_path(bad)


def test_diff_groups_by_subtree_and_truncates(tmp_path):
    a = fake_entries()
    b = dict(a)
    del b["data/F01/notes.txt"]
    b["data/F01/full/audio/a01.wav"] = "1" * 64
    for i in range(8):
        b[f"data/M02/half/video/b{i:02d}.dv"] = "2" * 64
    d = diff_entries(a, b, a_label="old", b_label="new")
    assert d.removed == ("data/F01/notes.txt",)
    assert d.changed == ("data/F01/full/audio/a01.wav",)
    assert len(d.added) == 8
    assert d.subtrees() == ["F01", "F01/full", "M02/half"]
    text = d.summary(max_paths=3)
    assert "10 files differ in 3 subtrees: 8 added, 1 removed, 1 changed" in text
    assert "  M02/half: 8 added" in text
    assert "data/M02/half/video/b02.dv" in text
    assert "data/M02/half/video/b03.dv" not in text
    assert "... and 5 more" in text
    assert diff_entries(a, dict(a)).identical

    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "manifest-sha256.txt").write_text(format_manifest(a))
    (tmp_path / "b.txt").write_text(format_manifest(b))
    assert diff_manifests(tmp_path / "a", tmp_path / "b.txt").changed == d.changed
