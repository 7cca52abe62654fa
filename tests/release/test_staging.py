"""The payload from take directories: the same release as from a staging tree.

The workflow's take jobs write ``results/takes/<spk>/<pat>/<take>/<kind>/<item>.<ext>``;
the release links those files into ``data/<spk>/<pat>/<kind>/``. The reference here is
the staging tree of ``make_staging`` (the layout the release has always read): the same
files split over take directories must give the same manifest, root hash and inodes.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from release.test_release import TOOLS, build, make_staging

from corpus_tools.errors import CorpusError
from corpus_tools.release.assemble import assemble_release
from corpus_tools.release.manifest import list_files, read_manifest
from corpus_tools.release.staging import Staging


def _split_into_takes(staging: Path, records: list[dict], root: Path) -> list[Path]:
    """Move every staging file into its take's directory (by the records' take)."""
    take_of = {(r["speaker"], r["pattern"], r["item_id"]): r["take"] for r in records}
    # two takes per pattern: the last item goes to a second take
    for key in list(take_of):
        if key[2] == "w001":
            take_of[key] = f"{key[1]}_t2"
    dirs: set[Path] = set()
    for rel in list_files(staging):
        speaker, pattern, kind, name = rel.split("/")
        take = take_of[(speaker, pattern, name.rsplit(".", 1)[0])]
        dst = root / speaker / pattern / take / kind / name
        dst.parent.mkdir(parents=True, exist_ok=True)
        os.link(staging / rel, dst)
        dirs.add(dst.parent)
    return sorted(dirs)


def test_take_dirs_give_the_staging_trees_release(tmp_path: Path) -> None:
    staging, records = make_staging(tmp_path)
    dirs = _split_into_takes(staging, records, tmp_path / "takes dir")
    ref = build(tmp_path / "ref", staging, records)
    got = assemble_release(
        None, records, take_dirs=dirs, corpus_root=tmp_path / "takes" / "corpus",
        name="avcorpus", version="1.0.0", manifests_dir=tmp_path / "takes" / "manifests",
        tools=TOOLS,
    )  # fmt: skip
    assert got.status == "created" and got.transfer == "hardlink"
    assert got.root_sha256 == ref.root_sha256
    assert read_manifest(got.release_dir / "manifest-sha256.txt") == read_manifest(
        ref.release_dir / "manifest-sha256.txt"
    )
    # hard links: the payload file is the take directory's file
    one = next(d for d in dirs if d.name == "video")
    src = next(iter(sorted(one.iterdir())))
    speaker, pattern = one.parts[-4], one.parts[-3]
    dst = got.release_dir / "data" / speaker / pattern / "video" / src.name
    assert os.stat(dst).st_ino == os.stat(src).st_ino


def test_an_item_in_two_takes_is_refused(tmp_path: Path) -> None:
    staging, records = make_staging(tmp_path)
    dirs = _split_into_takes(staging, records, tmp_path / "takes")
    video = next(d for d in dirs if d.name == "video" and d.parts[-2].endswith("_t1"))
    twin = video.parent.parent / video.parts[-2].replace("_t1", "_t3") / "video"
    twin.mkdir(parents=True)
    clip = next(iter(sorted(video.iterdir())))
    os.link(clip, twin / clip.name)
    with pytest.raises(CorpusError, match="comes from two take directories"):
        Staging.from_take_dirs([*dirs, twin], remove_temps=False)


def test_a_missing_file_names_its_take_directory(tmp_path: Path) -> None:
    staging, records = make_staging(tmp_path)
    dirs = _split_into_takes(staging, records, tmp_path / "takes")
    audio = next(d for d in dirs if d.name == "audio" and d.parts[-2].endswith("_t1"))
    lost = next(iter(sorted(audio.iterdir())))
    lost.unlink()
    with pytest.raises(CorpusError, match=r"has no audio \.wav file") as err:
        assemble_release(
            None, records, take_dirs=dirs, corpus_root=tmp_path / "corpus",
            name="avcorpus", version="1.0.0", manifests_dir=tmp_path / "manifests",
            tools=TOOLS,
        )  # fmt: skip
    assert err.value.path == str(lost)


def test_one_source_only(tmp_path: Path) -> None:
    staging, records = make_staging(tmp_path)
    with pytest.raises(CorpusError, match="one of them"):
        assemble_release(
            staging, records, take_dirs=[staging], corpus_root=tmp_path / "corpus",
            name="avcorpus", version="1.0.0", manifests_dir=tmp_path / "manifests",
            tools=TOOLS,
        )  # fmt: skip
