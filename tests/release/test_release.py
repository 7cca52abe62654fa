"""Release assembly: BagIt validity, determinism, verify, diff and the refusal rules."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import bagit
import numpy as np
import pyarrow.parquet as pq
import pytest

from corpus_tools import cli
from corpus_tools.errors import CorpusError
from corpus_tools.release import assemble as release_mod
from corpus_tools.release.assemble import assemble_release
from corpus_tools.release.bag import verify_release
from corpus_tools.release.manifest import (
    diff_manifests,
    list_files,
    manifest_root,
    read_manifest,
    sha256_file,
)

TOOLS = {"corpus_tools": "0.1.0", "numpy": "pinned", "ffmpeg": "pinned"}
SPEAKERS = {"F01": ("full", "half"), "M02": ("forehead",)}
ITEMS = ("a01", "a02", "w001")
KINDS = (("video", "dv"), ("audio", "wav"), ("mocap", "c3d"), ("markers", "parquet"))


def make_staging(root: Path, seed: int = 0) -> tuple[Path, list[dict]]:
    """A small staging tree (random bytes per file) and its per-utterance records."""
    rng = np.random.default_rng(seed)
    staging = root / "staging"
    records: list[dict] = []
    for speaker, patterns in SPEAKERS.items():
        for pattern in patterns:
            for n, item in enumerate(ITEMS):
                for kind, ext in KINDS:
                    path = staging / speaker / pattern / kind / f"{item}.{ext}"
                    path.parent.mkdir(parents=True, exist_ok=True)
                    path.write_bytes(rng.bytes(int(rng.integers(50, 400))))
                frames = 30 + n
                records.append(
                    {
                        "utterance_id": f"{speaker}-{pattern}-{item}",
                        "speaker": speaker,
                        "pattern": pattern,
                        "item_id": item,
                        "category": "word" if item.startswith("w") else "sentence",
                        "take": f"{pattern}_t1",
                        "tc_in": f"01:00:0{n};00",
                        "tc_out": f"01:00:0{n + 1};{n:02d}",
                        "n_video_frames": frames,
                        "n_mocap_frames": 4 * frames,
                        "n_audio_samples": frames * 8008 // 5,
                        "duration_s": frames * 1001 / 30000,
                        "sync_offset_s": 0.125,
                        "sync_drift_ppm": 20.0,
                    }
                )
    return staging, records


def build(tmp: Path, staging: Path, records: list[dict], version: str = "1.0.0", **kw):
    return assemble_release(
        staging,
        records,
        corpus_root=kw.pop("corpus_root", tmp / "corpus"),
        name="avcorpus",
        version=version,
        manifests_dir=kw.pop("manifests_dir", tmp / "manifests"),
        tools=TOOLS,
        **kw,
    )


def test_release_is_valid_bagit_and_matches_staging(tmp_path):
    staging, records = make_staging(tmp_path)
    res = build(tmp_path, staging, records, bag_info_extra={"Source-Organization": "Lab"})
    assert res.status == "created"
    bag = bagit.Bag(str(res.release_dir))
    assert bag.validate()  # raises BagValidationError on any problem
    assert bag.version_info == (1, 0)
    assert "Bagging-Date" not in bag.info
    assert bag.info["Corpus-Root-SHA256"] == res.root_sha256
    assert bag.info["Source-Organization"] == "Lab"
    # every staging file is in the payload, byte for byte, plus the index
    payload = list_files(res.release_dir / "data")
    assert payload == sorted([*list_files(staging), "utterances.parquet"])
    for rel in list_files(staging):
        got = sha256_file(res.release_dir / "data" / rel)
        assert got == sha256_file(staging / rel)
    n_files = sum(len(p) for p in SPEAKERS.values()) * len(ITEMS) * len(KINDS) + 1
    assert res.n_files == n_files
    assert res.total_bytes == sum(
        (res.release_dir / "data" / p).stat().st_size for p in payload
    )
    assert res.transfer == "hardlink"
    assert sorted(res.subtrees) == [".", "F01/full", "F01/half", "M02/forehead"]
    # record: manifest identical to the bag's, version.json consistent
    rec = tmp_path / "manifests" / "avcorpus-1.0.0"
    assert (rec / "manifest-sha256.txt").read_bytes() == (
        res.release_dir / "manifest-sha256.txt"
    ).read_bytes()
    info = json.loads((rec / "version.json").read_text())
    assert info["root_sha256"] == res.root_sha256 == manifest_root(read_manifest(rec))
    assert info["files"] == n_files
    assert info["utterances"]["total"] == len(records)
    assert info["subtrees"]["F01/full"]["files"] == len(ITEMS) * len(KINDS)
    assert info["tool_versions"] == TOOLS
    # the index points at files that exist, relative to data/
    table = pq.read_table(res.release_dir / "data" / "utterances.parquet")
    assert table.num_rows == len(records)
    for col in ("video_path", "audio_path", "mocap_path", "markers_path"):
        for rel in table.column(col).to_pylist():
            assert (res.release_dir / "data" / rel).is_file()
    assert table.column("headpose_path").null_count == len(records)


def test_bagit_command_line_validates(tmp_path):
    staging, records = make_staging(tmp_path)
    res = build(tmp_path, staging, records)
    proc = subprocess.run(
        [sys.executable, "-m", "bagit", "--validate", str(res.release_dir)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert "is valid" in proc.stderr


def test_two_clean_builds_are_byte_identical(tmp_path):
    staging, records = make_staging(tmp_path)
    a = build(tmp_path / "a", staging, records)
    b = build(tmp_path / "b", staging, list(reversed(records)))
    assert a.root_sha256 == b.root_sha256
    for name in (
        "bagit.txt",
        "bag-info.txt",
        "manifest-sha256.txt",
        "tagmanifest-sha256.txt",
        "data/utterances.parquet",
    ):
        assert (a.release_dir / name).read_bytes() == (b.release_dir / name).read_bytes()
    for name in ("manifest-sha256.txt", "version.json"):
        ra = tmp_path / "a" / "manifests" / "avcorpus-1.0.0" / name
        rb = tmp_path / "b" / "manifests" / "avcorpus-1.0.0" / name
        assert ra.read_bytes() == rb.read_bytes()


def test_copy_fallback_gives_same_manifest(tmp_path, monkeypatch):
    staging, records = make_staging(tmp_path)
    linked = build(tmp_path / "a", staging, records)

    def no_links(src, dst):
        raise OSError(18, "Invalid cross-device link")

    monkeypatch.setattr(release_mod.os, "link", no_links)
    copied = build(tmp_path / "b", staging, records)
    assert copied.transfer == "copy"
    assert copied.root_sha256 == linked.root_sha256
    rel = "data/F01/full/audio/a01.wav"
    assert (
        os.stat(copied.release_dir / rel).st_ino != os.stat(linked.release_dir / rel).st_ino
    )
    assert bagit.Bag(str(copied.release_dir)).validate()


def test_verify_finds_flipped_byte_missing_and_extra_file(tmp_path):
    staging, records = make_staging(tmp_path)
    res = build(tmp_path, staging, records, mode="release")
    rel_dir = res.release_dir
    ok = verify_release(rel_dir)
    assert ok.ok and ok.n_files_checked == res.n_files

    # break the release; copy first so that the staging (hard-linked) stays intact
    flipped = "data/F01/half/audio/a02.wav"
    target = rel_dir / flipped
    data = bytearray(target.read_bytes())
    target.unlink()
    data[17] ^= 0x01
    target.write_bytes(bytes(data))
    missing = "data/M02/forehead/mocap/w001.c3d"
    (rel_dir / missing).unlink()
    extra = "data/F01/full/video/zz99.dv"
    (rel_dir / extra).write_bytes(b"not in the manifest")

    report = verify_release(rel_dir)
    assert not report.ok
    assert report.changed == (flipped,)
    assert report.missing == (missing,)
    assert report.extra == (extra,)
    assert any("Payload-Oxum" in p for p in report.tag_problems)
    text = report.summary()
    for path in (flipped, missing, extra):
        assert path in text
    assert "F01/half: 1 changed" in text
    assert "M02/forehead: 1 missing" in text
    assert bagit.Bag(str(rel_dir)).is_valid() is False

    assert cli.main(["verify", str(rel_dir)]) == 1
    # staging was not touched by breaking the release
    assert (
        sha256_file(staging / "F01/half/audio/a02.wav").sha256
        == read_manifest(rel_dir)[flipped]
    )


def test_verify_finds_edited_tag_file(tmp_path):
    staging, records = make_staging(tmp_path)
    res = build(tmp_path, staging, records)
    info = res.release_dir / "bag-info.txt"
    info.write_text(info.read_text() + "Contact-Name: someone\n")
    report = verify_release(res.release_dir)
    assert report.tag_problems == ("bag-info.txt does not match tagmanifest-sha256.txt",)
    assert not (report.missing or report.extra or report.changed)


def test_diff_names_the_changed_subtree(tmp_path, capsys):
    staging, records = make_staging(tmp_path)
    a = build(tmp_path, staging, records, version="1.0.0")
    clip = staging / "F01" / "half" / "audio" / "a02.wav"
    replacement = clip.with_suffix(".new")
    replacement.write_bytes(clip.read_bytes()[:-1] + b"\x00")
    os.replace(replacement, clip)  # as the stages do: new inode, the release keeps the old
    b = build(tmp_path, staging, records, version="1.0.1")

    diff = diff_manifests(a.release_dir, b.release_dir)
    assert diff.changed == ("data/F01/half/audio/a02.wav",)
    assert diff.added == () and diff.removed == ()
    assert diff.subtrees() == ["F01/half"]
    assert "F01/half: 1 changed" in diff.summary()
    # the old release is intact (hard link kept the old bytes)
    assert verify_release(a.release_dir).ok
    # records and manifest files compare the same way
    recs = tmp_path / "manifests"
    d2 = diff_manifests(
        recs / "avcorpus-1.0.0", recs / "avcorpus-1.0.1" / "manifest-sha256.txt"
    )
    assert d2.changed == diff.changed
    assert cli.main(["diff", str(a.release_dir), str(b.release_dir)]) == 1
    assert "F01/half" in capsys.readouterr().out
    assert cli.main(["diff", str(a.release_dir), str(recs / "avcorpus-1.0.0")]) == 0


def test_refusal_when_released_version_changes(tmp_path):
    staging, records = make_staging(tmp_path)
    build(tmp_path, staging, records)
    record = tmp_path / "manifests" / "avcorpus-1.0.0"
    before = {p: (record / p).read_bytes() for p in ("manifest-sha256.txt", "version.json")}
    clip = staging / "M02" / "forehead" / "video" / "a01.dv"
    clip.unlink()
    clip.write_bytes(b"different video")
    (staging / "M02" / "forehead" / "video" / "a03.dv").write_bytes(b"a new clip")

    other_root = tmp_path / "elsewhere"  # no release dir there: the record alone refuses
    with pytest.raises(CorpusError) as err:
        build(tmp_path, staging, records, corpus_root=other_root)
    msg = str(err.value)
    assert "bump the version" in msg
    assert "M02/forehead: 1 added, 1 changed" in msg
    assert "data/M02/forehead/video/a01.dv" in msg
    assert "data/M02/forehead/video/a03.dv" in msg
    # nothing left behind: no release dir, no temp dir, record unchanged
    assert list(other_root.iterdir()) == []
    assert {p: (record / p).read_bytes() for p in before} == before
    with pytest.raises(CorpusError, match="bump the version"):
        build(tmp_path, staging, records, mode="record")

    # check-only reports the difference without writing
    res = build(tmp_path, staging, records, mode="check")
    assert res.status == "differs"
    assert res.record_diff is not None and res.record_diff.subtrees() == ["M02/forehead"]
    # a new version goes through
    assert build(tmp_path, staging, records, version="1.1.0").status == "created"


def test_existing_release_is_never_overwritten(tmp_path):
    staging, records = make_staging(tmp_path)
    first = build(tmp_path, staging, records)
    again = build(tmp_path, staging, records)
    assert again.status == "unchanged"
    assert again.root_sha256 == first.root_sha256

    # without the record, a changed build still cannot replace the release dir
    manifest_before = (first.release_dir / "manifest-sha256.txt").read_bytes()
    clip = staging / "F01" / "full" / "mocap" / "a01.c3d"
    clip.unlink()
    clip.write_bytes(b"changed mocap")
    with pytest.raises(CorpusError, match="never overwritten") as err:
        build(tmp_path, staging, records, manifests_dir=tmp_path / "fresh-manifests")
    assert "data/F01/full/mocap/a01.c3d" in str(err.value)
    assert (first.release_dir / "manifest-sha256.txt").read_bytes() == manifest_before
    assert verify_release(first.release_dir).ok
    assert sorted(p.name for p in (tmp_path / "corpus").iterdir()) == ["avcorpus-1.0.0"]
    assert not (tmp_path / "fresh-manifests" / "avcorpus-1.0.0").exists()

    # same payload, different tag files (tool versions) also counts as different content
    clip.unlink()
    clip.write_bytes((staging / "F01" / "full" / "mocap" / "a02.c3d").read_bytes())
    kw = dict(corpus_root=tmp_path / "corpus2", name="avcorpus", version="1.0.0")
    assemble_release(staging, records, manifests_dir=tmp_path / "m2", tools=TOOLS, **kw)
    with pytest.raises(CorpusError, match=r"bag-info\.txt differs") as err:
        assemble_release(
            staging,
            records,
            manifests_dir=tmp_path / "m3",
            tools={**TOOLS, "ffmpeg": "other"},
            **kw,
        )
    assert "Tool-Version: ffmpeg other" in str(err.value)


def test_failure_leaves_no_partial_release(tmp_path, monkeypatch):
    staging, records = make_staging(tmp_path)

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(release_mod, "write_tag_files", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        build(tmp_path, staging, records)
    assert list((tmp_path / "corpus").iterdir()) == []
    assert not (tmp_path / "manifests" / "avcorpus-1.0.0").exists()


def test_record_and_check_modes_write_no_release(tmp_path):
    staging, records = make_staging(tmp_path)
    with pytest.raises(CorpusError, match="release mode 'publish' is not one of release, "):
        build(tmp_path, staging, records, mode="publish", corpus_root=None)
    with pytest.raises(CorpusError, match="no version record"):
        build(tmp_path, staging, records, mode="check", corpus_root=None)
    rec = build(tmp_path, staging, records, mode="record", corpus_root=None)
    assert rec.status == "recorded" and rec.release_dir is None
    chk = build(tmp_path, staging, records, mode="check", corpus_root=None)
    assert chk.status == "matches" and chk.record_diff is None
    full = build(tmp_path / "b", staging, records)
    assert full.root_sha256 == rec.root_sha256
    assert (
        tmp_path / "manifests" / "avcorpus-1.0.0" / "manifest-sha256.txt"
    ).read_bytes() == (full.release_dir / "manifest-sha256.txt").read_bytes()
    assert not (tmp_path / "corpus").exists()


def test_bad_staging_and_arguments_are_refused(tmp_path):
    staging, records = make_staging(tmp_path)
    with pytest.raises(CorpusError, match="semantic version"):
        build(tmp_path, staging, records, version="1.0")
    with pytest.raises(CorpusError, match="YYYY-MM-DD"):
        build(tmp_path, staging, records, date="2024-13-01")
    with pytest.raises(CorpusError, match="set by the release"):
        build(tmp_path, staging, records, bag_info_extra={"Payload-Oxum": "1.1"})
    leftover = staging / "F01" / "full" / "audio" / ".a01.wav.x1y2.part"
    leftover.write_bytes(b"half-written")
    with pytest.raises(CorpusError, match="hidden or temporary"):
        build(tmp_path, staging, records)
    leftover.unlink()
    with pytest.raises(CorpusError, match="no utterance records"):
        build(tmp_path, staging, [])
    assert not (tmp_path / "corpus").exists() or list((tmp_path / "corpus").iterdir()) == []


def test_release_command_line(tmp_path, capsys):
    staging, records = make_staging(tmp_path)
    seg = tmp_path / "seg.json"
    seg.write_text(json.dumps(records))
    norm = tmp_path / "norm.json"
    norm.write_text(
        json.dumps(
            [{"utterance_id": r["utterance_id"], "gap_fraction": 0.01} for r in records]
        )
    )
    texts = tmp_path / "texts.tsv"
    texts.write_text("item_id\ttext\na01\tあらゆる現実を\n")
    args = [
        "release",
        "--staging", str(staging),
        "--records", str(seg), str(norm),
        "--corpus-root", str(tmp_path / "corpus"),
        "--name", "avcorpus",
        "--version", "2.0.0",
        "--manifests-dir", str(tmp_path / "manifests"),
        "--texts", str(texts),
        "--date", "2024-05-01",
        "--bag-info", "Source-Organization=Lab",
    ]  # fmt: skip
    assert cli.main(args) == 0
    out = capsys.readouterr().out
    assert out.startswith("created ")
    bag = bagit.Bag(str(tmp_path / "corpus" / "avcorpus-2.0.0"))
    assert bag.validate()
    assert bag.info["Bagging-Date"] == "2024-05-01"
    table = pq.read_table(
        tmp_path / "corpus" / "avcorpus-2.0.0" / "data" / "utterances.parquet"
    )
    rows = {r["utterance_id"]: r for r in table.to_pylist()}
    assert rows["F01-full-a01"]["text"] == "あらゆる現実を"
    assert rows["F01-full-a02"]["text"] is None
    assert rows["M02-forehead-w001"]["gap_fraction"] == 0.01
    assert cli.main([*args, "--check-only"]) == 0
    assert cli.main(["verify", str(tmp_path / "corpus" / "avcorpus-2.0.0")]) == 0
    capsys.readouterr()
    # a changed clip: check-only exits 1 with the diff, a release exits 2 (refused)
    clip = staging / "F01" / "half" / "markers" / "w001.parquet"
    clip.unlink()
    clip.write_bytes(b"changed")
    assert cli.main([*args, "--check-only"]) == 1
    assert "F01/half: 1 changed" in capsys.readouterr().out
    assert cli.main(args) == 2
    assert "bump the version" in capsys.readouterr().err


def test_damaged_existing_release_is_left_alone(tmp_path):
    staging, records = make_staging(tmp_path)
    first = build(tmp_path, staging, records)
    damaged = first.release_dir / "data" / "F01" / "full" / "video" / "a02.dv"
    damaged.unlink()  # break the link so that staging keeps the good bytes
    damaged.write_bytes(b"bit rot")
    with pytest.raises(CorpusError, match="no longer matches its own manifest") as err:
        build(tmp_path, staging, records)
    assert "changed data/F01/full/video/a02.dv" in str(err.value)
    assert damaged.read_bytes() == b"bit rot"  # reported, not repaired or replaced


def test_release_is_readable_and_deterministic_across_processes(tmp_path):
    staging, records = make_staging(tmp_path)
    private = staging / "F01" / "full" / "audio" / "a01.wav"
    private.chmod(0o600)  # as written by mkstemp in atomic_path
    seg = tmp_path / "seg.json"
    seg.write_text(json.dumps(records))
    inproc = build(tmp_path / "a", staging, records)
    umask = os.umask(0)
    os.umask(umask)
    assert (inproc.release_dir.stat().st_mode & 0o777) == 0o777 & ~umask
    rel = inproc.release_dir / "data" / "F01" / "full" / "audio" / "a01.wav"
    assert rel.stat().st_mode & 0o444 == 0o444 & ~umask
    # a second build in a fresh interpreter with another hash seed: same bytes
    receipt = tmp_path / "receipt.json"
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    cmd = [
        sys.executable, "-m", "corpus_tools.cli", "release",
        "--staging", str(staging), "--records", str(seg),
        "--corpus-root", str(tmp_path / "b" / "corpus"), "--name", "avcorpus",
        "--version", "1.0.0", "--manifests-dir", str(tmp_path / "b" / "manifests"),
        "--receipt", str(receipt),
    ]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    assert proc.returncode == 0, proc.stderr
    other = tmp_path / "b" / "corpus" / "avcorpus-1.0.0"
    for name in ("manifest-sha256.txt", "data/utterances.parquet"):
        assert (other / name).read_bytes() == (inproc.release_dir / name).read_bytes()
    done = json.loads(receipt.read_text())
    assert done["status"] == "created" and done["root_sha256"] == inproc.root_sha256


def test_release_refuses_a_payload_file_deleted_from_staging(tmp_path):
    """One utterance lacking a file the others of its pattern have: refused, named."""
    staging, records = make_staging(tmp_path)
    lost = staging / "F01" / "half" / "markers" / "a02.parquet"
    lost.unlink()
    with pytest.raises(CorpusError, match=r"F01-half-a02 has no markers \.parquet") as exc:
        build(tmp_path, staging, records)
    assert str(lost) in str(exc.value) and "half_t1" in str(exc.value)
    assert not (tmp_path / "corpus").exists() or not any((tmp_path / "corpus").iterdir())
    # a clip (video, audio, mocap) is needed even when no utterance of the pattern has it
    for item in ITEMS:
        (staging / "M02" / "forehead" / "audio" / f"{item}.wav").unlink()
    lost.parent.mkdir(parents=True, exist_ok=True)
    lost.write_bytes(b"back")
    with pytest.raises(CorpusError, match=r"M02-forehead-a01 has no audio \.wav"):
        build(tmp_path, staging, records)


def _leave_temp(target: Path, data: bytes) -> Path:
    """A temporary file named exactly as atomic_path names it, as a SIGKILL leaves it."""
    import tempfile

    fd, name = tempfile.mkstemp(
        prefix=f".{target.name}.", suffix=".part", dir=target.parent
    )
    os.write(fd, data)
    os.close(fd)
    return Path(name)


def test_temp_files_of_killed_jobs_never_wedge_the_release(tmp_path):
    """A killed writer's `.x.<random>.part` in staging, a killed release's `.part`
    directory and record temp: the next release drops them and is the same release;
    a foreign hidden file is still refused."""
    staging, records = make_staging(tmp_path)
    clean = build(tmp_path / "clean", staging, records)
    audio = staging / "F01" / "full" / "audio"
    leftover = _leave_temp(audio / "a01.wav", b"half-written")
    checked = build(tmp_path / "clean", staging, records, mode="check", corpus_root=None)
    assert checked.status == "matches" and leftover.exists()  # check mode writes nothing
    root = tmp_path / "corpus"
    root.mkdir()
    dead_release = root / ".avcorpus-1.0.0.0123456789ab.part"
    (dead_release / "data").mkdir(parents=True)
    record_dir = tmp_path / "manifests" / "avcorpus-1.0.0"
    record_dir.mkdir(parents=True)
    dead_record = _leave_temp(record_dir / "version.json", b"{")
    res = build(tmp_path, staging, records)
    assert res.status == "created" and res.root_sha256 == clean.root_sha256
    assert (res.release_dir / "manifest-sha256.txt").read_bytes() == (
        clean.release_dir / "manifest-sha256.txt"
    ).read_bytes()
    assert res.stale_temps == (leftover.relative_to(staging).as_posix(),)
    assert "temporary file(s) of killed jobs" in res.summary()
    assert not leftover.exists() and not dead_release.exists() and not dead_record.exists()
    assert sorted(p.name for p in root.iterdir()) == ["avcorpus-1.0.0"]
    assert verify_release(res.release_dir).ok
    for foreign in (".DS_Store", "._a01.wav", ".a01.wav.x1y2.part"):
        (audio / foreign).write_bytes(b"x")
        with pytest.raises(CorpusError, match="hidden or temporary") as info:
            build(tmp_path / "again", staging, records)
        assert foreign in str(info.value)
        (audio / foreign).unlink()
