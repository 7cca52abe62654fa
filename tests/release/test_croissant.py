"""croissant.json and the dataset card of a release, read back by mlcroissant.

The release is assembled from a staging tree made here: markers and headpose Parquet
written from arrays the test knows, other payload files of random bytes. mlcroissant
(not our code) validates the metadata and reads the records back; they must equal the
arrays and the index, and every file object's SHA-256 must be the file's (hashlib).
"""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pyarrow.parquet as pq
import pytest

from corpus_tools.products import headpose_table, markers_table, write_table
from corpus_tools.release.assemble import assemble_release
from corpus_tools.release.bag import verify_release
from corpus_tools.release.croissant import About

mlc = pytest.importorskip("mlcroissant", reason="mlcroissant is in the dev extra")

ABOUT = About(
    title="Test corpus",
    description="A corpus made by a test.",
    license="https://creativecommons.org/publicdomain/zero/1.0/",
    citation="Test, T. (2026). A test corpus.",
    url="https://example.org/corpus",
    creators=("T. Test",),
)
MARKERS = ("lip_u", "lip_l", "jaw")
REGIONS = ("lips", "lips", "jaw")
LAYOUT = [
    {"name": m, "region": r, "side": "c", "role": "face", "patterns": "full",
     "x_mm": "0", "y_mm": str(-10 * i), "z_mm": "80"}
    for i, (m, r) in enumerate(zip(MARKERS, REGIONS, strict=True))
]  # fmt: skip
UTTERANCES = (("S1", "full", "a01", 5), ("S1", "full", "w001", 3), ("S1", "half", "a01", 4))


@pytest.fixture(scope="module")
def release(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("croissant")
    rng = np.random.default_rng(3)
    staging = tmp / "staging"
    records, truth = [], {"markers": [], "headpose": []}
    for speaker, pattern, item, frames in UTTERANCES:
        uid = f"{speaker}-{pattern}-{item}"
        base = staging / speaker / pattern
        for kind, ext in (("video", "dv"), ("video_mp4", "mp4"), ("audio", "wav")):
            (base / kind).mkdir(parents=True, exist_ok=True)
            (base / kind / f"{item}.{ext}").write_bytes(rng.bytes(100))
        (base / "mocap").mkdir(exist_ok=True)
        (base / "mocap" / f"{item}.c3d").write_bytes(rng.bytes(100))
        n = 4 * frames
        t = np.arange(n) * 1001 / 120000
        points = rng.normal(0, 20, (n, len(MARKERS), 3)).astype(np.float32)
        valid = rng.random((n, len(MARKERS))) > 0.1
        points[~valid] = np.nan
        filled = valid & (rng.random(valid.shape) > 0.8)
        mt = markers_table(uid, MARKERS, REGIONS, points, filled, valid, t)
        write_table(mt, base / "markers" / f"{item}.parquet")
        q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        ht = headpose_table(uid, t, q, rng.normal(0, 5, (n, 3)), np.full(n, 0.2),
                            np.full(n, 4), np.ones(n, bool))  # fmt: skip
        write_table(ht, base / "headpose" / f"{item}.parquet")
        truth["markers"].append(mt)
        truth["headpose"].append(ht)
        records.append(
            {"utterance_id": uid, "category": "word" if item[0] == "w" else "sentence",
             "take": f"{pattern}_t1", "n_video_frames": frames, "n_mocap_frames": n,
             "duration_s": frames * 1001 / 30000}
        )  # fmt: skip
    result = assemble_release(
        staging, records, corpus_root=tmp / "corpus", name="testcorpus", version="1.2.3",
        manifests_dir=tmp / "manifests", tools={"corpus_tools": "x"}, about=ABOUT,
        layouts={"S1": LAYOUT},
    )  # fmt: skip
    return result, truth


def test_mlcroissant_validates_it(release, tmp_path):
    # what `mlcroissant validate --jsonld FILE` does (mlcroissant/scripts/validate.py),
    # in process: the CLI's imports alone take ~40 s on a crowded machine
    result, _ = release
    ds = mlc.Dataset(jsonld=str(result.release_dir / "croissant.json"))
    issues = ds.metadata.ctx.issues
    assert not issues.errors
    # the one recommendation left: no publication date (none is set, for fixed bytes)
    assert all("datePublished" in w for w in issues.warnings), issues.warnings
    # the validator is not a rubber stamp: a field reading a missing file set fails
    doc = json.loads((result.release_dir / "croissant.json").read_text("utf-8"))
    doc["recordSet"][1]["field"][0]["source"]["fileSet"]["@id"] = "nothing-files"
    bad = tmp_path / "croissant.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(mlc.ValidationError, match="nothing-files"):
        mlc.Dataset(jsonld=str(bad))


def test_every_payload_file_has_its_sha256(release):
    result, _ = release
    doc = json.loads((result.release_dir / "croissant.json").read_text("utf-8"))
    objects = {
        d["contentUrl"]: d for d in doc["distribution"] if d["@type"] == "cr:FileObject"
    }
    payload = sorted(
        str(p.relative_to(result.release_dir))
        for p in (result.release_dir / "data").rglob("*")
        if p.is_file()
    )
    assert sorted(objects) == payload
    for rel, obj in objects.items():
        data = (result.release_dir / rel).read_bytes()
        assert obj["sha256"] == hashlib.sha256(data).hexdigest()
        assert obj["contentSize"] == f"{len(data)} B"
    sets = {d["includes"] for d in doc["distribution"] if d["@type"] == "cr:FileSet"}
    assert "data/*/*/video_mp4/*.mp4" in sets and "data/*/*/markers/*.parquet" in sets
    assert (doc["license"], doc["citeAs"]) == (ABOUT.license, ABOUT.citation)


def test_records_read_back_equal_the_tables(release):
    result, truth = release
    ds = mlc.Dataset(jsonld=str(result.release_dir / "croissant.json"))
    index = pq.read_table(result.release_dir / "data" / "utterances.parquet").to_pylist()
    got = list(ds.records("utterances"))
    assert len(got) == len(index) == len(UTTERANCES)
    for rec, row in zip(got, index, strict=True):
        assert rec["utterances/utterance_id"].decode() == row["utterance_id"]
        assert rec["utterances/n_video_frames"] == row["n_video_frames"]
        assert rec["utterances/video_mp4_path"].decode() == row["video_mp4_path"]
    for name in ("markers", "headpose"):
        want = {}
        for table in truth[name]:
            for row in table.to_pylist():
                key = (row["utterance_id"], row["frame"], row.get("marker"))
                want[key] = row
        seen = 0
        for rec in ds.records(name):
            fields = {k.split("/", 1)[1]: v for k, v in rec.items()}
            fields = {
                k: v.decode() if isinstance(v, bytes) else v for k, v in fields.items()
            }
            row = want[(fields["utterance_id"], fields["frame"], fields.get("marker"))]
            for col, value in row.items():
                if isinstance(value, float) and math.isnan(value):
                    # mlcroissant gives a missing value as None
                    assert fields[col] is None or math.isnan(fields[col]), (name, col)
                elif isinstance(value, float):
                    assert fields[col] == pytest.approx(value, rel=1e-6), (name, col)
                else:
                    assert fields[col] == value, (name, col)
            seen += 1
        assert seen == len(want)


def test_the_card_says_what_is_in_the_bag(release):
    result, _ = release
    card = (result.release_dir / "README.md").read_text("utf-8")
    assert card.startswith("# Test corpus 1.2.3\n")
    assert result.root_sha256 in card
    assert "| S1 | full | 2 |" in card and "| S1 | half | 1 |" in card
    assert "`data/<speaker>/<pattern>/video_mp4/<item>.mp4` | 3 |" in card
    assert "| lip_l | lips | c | face | full | 0 | -10 | 80 |" in card  # the marker map
    assert ABOUT.citation in card and ABOUT.license in card
    assert "k * 1001 / 120000" in card  # time base
    # both are tag files: the bag verifies, and they are in the tagmanifest
    assert verify_release(result.release_dir).ok
    tags = (result.release_dir / "tagmanifest-sha256.txt").read_text()
    assert "  README.md\n" in tags and "  croissant.json\n" in tags


def test_a_card_without_proxies_does_not_mention_mp4():
    """A release built with proxy.enabled false: the card names no MP4 step, file or
    sound, and keeps the DV/WAV time base."""
    from types import SimpleNamespace

    import pyarrow as pa

    from corpus_tools.release.card import dataset_card

    index = pa.table(
        {
            "speaker": ["S1"],
            "pattern": ["full"],
            "category": ["word"],
            "duration_s": [1.5],
        }
    )

    def card(kinds):
        digests = {
            f"data/S1/full/{kind}/w001.{ext}": SimpleNamespace(
                sha256="0" * 64, size_bytes=10
            )
            for kind, ext in kinds
        }
        return dataset_card(
            name="c", version="1.0.0", root_sha256="f" * 64, digests=digests,
            index=index, about=ABOUT,
        )  # fmt: skip

    studio = [("video", "dv"), ("audio", "wav"), ("markers", "parquet")]
    with_mp4 = card([*studio, ("video_mp4", "mp4")])
    without = card(studio)
    assert "*proxy*" in with_mp4 and "MP4" in with_mp4
    assert "mp4" not in without.lower(), [
        line for line in without.splitlines() if "mp4" in line.lower()
    ]
    assert "6. *release*" in without and "k * 1001 / 30000" in without
    assert "`data/<speaker>/<pattern>/video/<item>.dv` | 1 |" in without
