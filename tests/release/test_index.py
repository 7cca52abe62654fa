"""The utterance index: merging records, schema, paths, texts, deterministic Parquet."""

from __future__ import annotations

import json
import random

import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest

from corpus_tools.errors import CorpusError
from corpus_tools.release.index import (
    DECLARED_COLUMNS,
    PATH_COLUMNS,
    ROW_GROUP_ROWS,
    build_utterance_index,
    load_records,
    load_texts,
    write_utterance_index,
)


def seg_record(speaker: str, pattern: str, item: str, frames: int = 60) -> dict:
    return {
        "utterance_id": f"{speaker}-{pattern}-{item}",
        "speaker": speaker,
        "pattern": pattern,
        "item_id": item,
        "category": "sentence",
        "take": "t01",
        "tc_in": "01:00:00;00",
        "tc_out": "01:00:02;00",
        "n_video_frames": frames,
        "n_mocap_frames": 4 * frames,
        "n_audio_samples": frames * 8008 // 5,
        "duration_s": frames * 1001 / 30000,
        "sync_offset_s": -0.25,
        "sync_drift_ppm": 31.5,
    }


def norm_record(uid: str) -> dict:
    return {
        "utterance_id": uid,
        "invalid_frames": 2,
        "gap_fraction": 0.015,
        "filled_fraction": 0.01,
        "head_rms_mm_median": 0,  # an int in JSON: the unit suffix still makes it float64
        "n_refs_min": 6,
    }


def test_merge_types_paths_and_order(tmp_path):
    data = tmp_path / "data"
    for rel in ("F01/full/video/a02.dv", "F01/full/audio/a02.wav", "F01/full/face/a02.glb"):
        (data / rel).parent.mkdir(parents=True, exist_ok=True)
        (data / rel).write_bytes(b"x")
    segs = [seg_record("F01", "full", i) for i in ("b01", "a02", "a01")]
    norms = [norm_record(r["utterance_id"]) for r in segs[:2]]
    table = build_utterance_index([*norms, *segs], data_dir=data, texts={"a02": "text a02"})

    assert table.column("utterance_id").to_pylist() == [
        "F01-full-a01",
        "F01-full-a02",
        "F01-full-b01",
    ]
    names = table.schema.names
    declared = [n for n, _, _ in DECLARED_COLUMNS]
    assert names[: len(declared)] == declared
    assert names[len(declared) : len(declared) + 2] == ["head_rms_mm_median", "n_refs_min"]
    assert names[-len(PATH_COLUMNS) :] == [c for c, _, _ in PATH_COLUMNS]
    for name, typ, _ in DECLARED_COLUMNS:
        assert table.schema.field(name).type == typ
    assert table.schema.field("head_rms_mm_median").type == pa.float64()
    assert table.schema.field("n_refs_min").type == pa.int64()

    rows = table.to_pylist()
    a01, a02, b01 = rows
    assert a02["video_path"] == "F01/full/video/a02.dv"
    assert a02["audio_path"] == "F01/full/audio/a02.wav"
    assert a02["face_glb_path"] == "F01/full/face/a02.glb"
    assert a02["mocap_path"] is None and a01["video_path"] is None
    assert a02["text"] == "text a02" and a01["text"] is None
    assert a02["gap_fraction"] == 0.015 and b01["invalid_frames"] == 2
    assert a01["invalid_frames"] is None  # no normalization record for a01
    assert a01["head_rms_mm_median"] is None and b01["head_rms_mm_median"] == 0.0
    assert a01["n_audio_samples"] == 60 * 8008 // 5


def test_missing_ids_are_derived_and_checked():
    table = build_utterance_index([{"utterance_id": "M-02-half-w001", "category": "word"}])
    row = table.to_pylist()[0]
    assert (row["speaker"], row["pattern"], row["item_id"]) == ("M-02", "half", "w001")
    bad = {"utterance_id": "F01-full-a01", "speaker": "F01", "pattern": "half"}
    with pytest.raises(CorpusError, match="disagrees with speaker/pattern/item_id"):
        build_utterance_index([bad])
    with pytest.raises(CorpusError, match="not <speaker>-<pattern>-<item_id>"):
        build_utterance_index([{"utterance_id": "F01a01"}])


def test_conflicting_records_are_refused():
    a = seg_record("F01", "full", "a01", frames=60)
    b = {"utterance_id": a["utterance_id"], "n_video_frames": 61}
    with pytest.raises(CorpusError, match="records disagree on n_video_frames: 60 and 61"):
        build_utterance_index([a, b])
    same = {"utterance_id": a["utterance_id"], "speaker": "F01", "n_video_frames": 60}
    assert build_utterance_index([a, same]).num_rows == 1


def test_load_records_names_file_and_entry(tmp_path):
    good = tmp_path / "seg.json"
    good.write_text(json.dumps([seg_record("F01", "full", "a01")]))
    assert load_records([good])[0]["n_video_frames"] == 60

    bad_type = tmp_path / "bad.json"
    rec = seg_record("F01", "full", "a02")
    rec["n_video_frames"] = "60"
    bad_type.write_text(json.dumps([seg_record("F01", "full", "a01"), rec]))
    with pytest.raises(CorpusError) as err:
        load_records([good, bad_type])
    assert str(bad_type) in str(err.value) and "F01-full-a02" in str(err.value)
    assert "n_video_frames must be int32" in str(err.value)

    no_id = tmp_path / "noid.json"
    no_id.write_text(json.dumps([{"speaker": "F01"}]))
    with pytest.raises(CorpusError, match="entry 0: record has no string 'utterance_id'"):
        load_records([no_id])
    not_list = tmp_path / "obj.json"
    not_list.write_text("{}")
    with pytest.raises(CorpusError, match="JSON list"):
        load_records([not_list])
    broken = tmp_path / "broken.json"
    broken.write_text("[{")
    with pytest.raises(CorpusError, match="not valid JSON"):
        load_records([broken])
    reserved = tmp_path / "reserved.json"
    reserved.write_text(json.dumps([{"utterance_id": "F01-full-a01", "video_path": "x"}]))
    with pytest.raises(CorpusError, match="filled in by the index"):
        load_records([reserved])


def test_load_texts(tmp_path):
    path = tmp_path / "texts.tsv"
    path.write_text(
        "item_id\ttext\na01\tあらゆる現実を\n\nw001\tさかな\tx\n", encoding="utf-8"
    )
    assert load_texts(path) == {"a01": "あらゆる現実を", "w001": "さかな\tx"}
    # as a spreadsheet saves it: BOM, CRLF, spaces around cells
    path.write_bytes(
        "\ufeffitem_id\ttext\r\na01 \t あらゆる現実を \r\n\r\nw001\tさかな\tx\r\n".encode()
    )
    assert load_texts(path) == {"a01": "あらゆる現実を", "w001": "さかな\tx"}
    path.write_bytes(b"item_id\ttext\n\na01\t\xff\n")
    with pytest.raises(CorpusError, match=r"line 3, column 5: byte 0xff is not UTF-8"):
        load_texts(path)
    path.write_text("a01\tone\na01\ttwo\n")
    with pytest.raises(CorpusError, match="line 2: item 'a01' given twice"):
        load_texts(path)
    path.write_text("a01 no tab\n")
    with pytest.raises(CorpusError, match="line 1: expected"):
        load_texts(path)


def test_mixed_extra_column_types_are_refused():
    a = {"utterance_id": "F01-full-a01", "note": "x"}
    b = {"utterance_id": "F01-full-a02", "note": 3}
    with pytest.raises(CorpusError, match="mixes value types"):
        build_utterance_index([a, b])


def test_parquet_is_deterministic_plain_and_prunable(tmp_path):
    items = [f"s{i:03d}" for i in range(1, 102)] + [f"w{i:03d}" for i in range(1, 217)]
    subtrees = [(spk, pat) for spk in ("F01", "M02") for pat in ("full", "half")]
    records = [seg_record(spk, pat, it) for spk, pat in subtrees for it in items]
    records += [norm_record(r["utterance_id"]) for r in records]
    shuffled = records[:]
    random.Random(7).shuffle(shuffled)
    a, b = tmp_path / "a.parquet", tmp_path / "b.parquet"
    write_utterance_index(build_utterance_index(records), a)
    write_utterance_index(build_utterance_index(shuffled), b)
    assert a.read_bytes() == b.read_bytes()

    n = len(items) * 4
    meta = pq.ParquetFile(a).metadata
    assert meta.num_rows == n
    assert meta.num_row_groups == -(-n // ROW_GROUP_ROWS)
    uid_col = meta.schema.names.index("utterance_id")
    for g in range(meta.num_row_groups):
        chunk = meta.row_group(g).column(uid_col)
        assert "RLE_DICTIONARY" not in chunk.encodings
        assert "PLAIN_DICTIONARY" not in chunk.encodings
        assert chunk.compression == "ZSTD"
        assert chunk.statistics.has_min_max
    # statistics let a reader skip all row groups but the one holding the id
    frag = next(iter(ds.dataset(a).get_fragments()))
    wanted = "M02-half-w100"
    groups = list(frag.split_by_row_group(filter=pc.field("utterance_id") == wanted))
    assert len(groups) == 1
    assert pq.read_table(a, filters=[("utterance_id", "==", wanted)]).num_rows == 1

    df = pd.read_parquet(a)
    assert not isinstance(df["utterance_id"].dtype, pd.CategoricalDtype)
    assert df["utterance_id"].is_monotonic_increasing
    assert df["n_video_frames"].dtype == "int32"


def test_nested_record_values_become_json_text():
    uid = "F01-full-a01"
    records = [
        seg_record("F01", "full", "a01"),
        {**norm_record(uid), "invalid_reasons": {"too_few_refs": 3, "ok": 1}},
    ]
    table = build_utterance_index(records)
    (text,) = table.column("invalid_reasons").to_pylist()
    assert json.loads(text) == {"ok": 1, "too_few_refs": 3}
