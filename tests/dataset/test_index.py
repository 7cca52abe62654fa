"""The loader without a built corpus: the index, filters, bad input."""

from __future__ import annotations

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from corpus_tools.dataset import open_release
from corpus_tools.errors import CorpusError


def _index(root, rows):
    (root / "data").mkdir(parents=True)
    pq.write_table(pa.Table.from_pylist(rows), root / "data" / "utterances.parquet")
    return root


ROWS = [
    {"utterance_id": f"{s}-{p}-{i}", "speaker": s, "pattern": p, "item_id": i,
     "category": "word" if i.startswith("w") else "sentence"}
    for s in ("F01", "M02") for p in ("full", "half") for i in ("a01", "w001", "w002")
]  # fmt: skip


def test_filters_by_speaker_pattern_category_and_item_glob(tmp_path):
    release = open_release(_index(tmp_path / "rel", ROWS))
    assert len(release) == 12
    assert release.speakers == ("F01", "M02") and release.patterns == ("full", "half")
    got = [u.utterance_id for u in release.utterances(speaker="M02", item="w*")]
    assert got == ["M02-full-w001", "M02-full-w002", "M02-half-w001", "M02-half-w002"]
    got = release.utterances(pattern=["half"], category="sentence")
    assert [u.utterance_id for u in got] == ["F01-half-a01", "M02-half-a01"]
    assert release["F01-full-w002"].item_id == "w002"
    assert release.utterances(speaker="X*") == []


def test_bad_input_names_the_file_or_item(tmp_path):
    with pytest.raises(CorpusError, match="not a release"):
        open_release(tmp_path)
    release = open_release(_index(tmp_path / "rel", ROWS))
    with pytest.raises(CorpusError, match="no such utterance") as err:
        release["F01-full-zz"]
    assert err.value.item == "F01-full-zz"
    with pytest.raises(CorpusError, match="markers"):
        release["F01-full-a01"].markers()
    with pytest.raises(
        CorpusError, match="video source 'film' is not one of auto, mp4, dv"
    ):
        release["F01-full-a01"].video("film")
    bad = tmp_path / "bad"
    (bad / "data").mkdir(parents=True)
    (bad / "data" / "utterances.parquet").write_bytes(b"not parquet")
    with pytest.raises(CorpusError, match="cannot read the utterance index") as err:
        open_release(bad)
    assert err.value.path.endswith("utterances.parquet")
