"""The atomic writer: whole file or none, and its leftovers recognised exactly."""

from __future__ import annotations

import os
import tempfile

import pytest

from corpus_tools.atomic import atomic_path, is_temp_name, remove_stale_temps


def test_failed_write_leaves_nothing_and_success_renames(tmp_path):
    target = tmp_path / "sub" / "x.parquet"
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_bytes(b"half")
        assert is_temp_name(tmp.name)
        raise RuntimeError("killed")
    assert list(target.parent.iterdir()) == []
    with atomic_path(target) as tmp:
        tmp.write_bytes(b"whole")
    assert target.read_bytes() == b"whole" and list(target.parent.iterdir()) == [target]


def test_temp_names_are_exactly_the_writers_own(tmp_path):
    # every name mkstemp gives with the writer's prefix and suffix is recognised
    for _ in range(300):
        fd, name = tempfile.mkstemp(prefix=".s001.parquet.", suffix=".part", dir=tmp_path)
        os.close(fd)
        assert is_temp_name(os.path.basename(name)), name
    for foreign in (".DS_Store", "._s001.parquet", ".s001.parquet.x1y2.part",
                    "s001.parquet.abcdefgh.part", ".s001.parquet.abcdefgh.partial",
                    ".s001.parquet.ABCDEFGH.part", ".git"):  # fmt: skip
        assert not is_temp_name(foreign), foreign
    keep = tmp_path / "deep" / ".DS_Store"
    keep.parent.mkdir()
    keep.write_bytes(b"")
    removed = remove_stale_temps(tmp_path)
    assert len(removed) == 300 and os.listdir(tmp_path) == ["deep"] and keep.exists()
