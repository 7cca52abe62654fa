"""`snakemake -c2` on the default config, in a scratch copy, measured against the truth.

One build serves every test here (``conftest.sample_build``, shared with the loader's,
the viewer's and the config-input tests): the workflow runs on a copy of the suite's
sample session (the generator with the sample rule's settings; the rule itself, on a
fresh clone, is built by test_kill.py), the corpus is released, and then the products
are compared with the generator's ground truth and the release with the committed record.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import bagit
import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from scipy.spatial.transform import Rotation

from conftest import REPO, planned_jobs
from corpus_tools.release.manifest import diff_manifests

pytestmark = pytest.mark.slow

CONFIG = yaml.safe_load((REPO / "config/config.yaml").read_text())
RELEASE = f"{CONFIG['corpus']['name']}-{CONFIG['corpus']['version']}"


@pytest.fixture(scope="module")
def build(sample_build) -> Path:
    """The shared sample build (``conftest.sample_build``)."""
    return sample_build


def _truth(build: Path):
    spk = yaml.safe_load((build / "config/speakers/SAMPLE.yaml").read_text())
    return build / spk["raw"]


def test_release_is_a_valid_bag_and_verifies(build):
    bag = bagit.Bag(str(build / "corpus" / RELEASE))
    bag.validate()
    receipt = json.loads((build / "results/release" / f"{RELEASE}.json").read_text())
    assert receipt["status"] in ("created", "unchanged")


def test_release_matches_the_committed_record(build):
    committed = REPO / "manifests" / RELEASE / "manifest-sha256.txt"
    if not committed.exists():
        pytest.fail(
            f"no committed record {committed.relative_to(REPO)}: build the sample and "
            "commit manifests/ (see README, 'Updating the sample record')"
        )
    built = build / "corpus" / RELEASE / "manifest-sha256.txt"
    diff = diff_manifests(committed, built)
    assert diff.identical, "the sample corpus changed:\n" + diff.summary()


def test_release_takes_the_digests_the_take_jobs_made(build):
    """The take jobs hash what they write; the release hashes only its index. The
    digests are checked by hashlib on the released files here, and by bagit above."""
    import hashlib
    import os

    from corpus_tools.digests import read_digest_table, stat_key

    log = (build / "logs/release" / f"{RELEASE}.log").read_text()
    manifest = (build / "corpus" / RELEASE / "manifest-sha256.txt").read_text()
    lines = [line.split("  ", 1) for line in manifest.splitlines()]
    assert f"file digests: {len(lines) - 1} known" in log and "1 hashed here" in log
    tables: dict = {}
    for table in (build / "results/reuse").glob("*/*/*/*/digests.tsv"):
        tables.update(read_digest_table(table))
    released = 0
    for sha, rel in lines:
        path = build / "corpus" / RELEASE / rel
        if rel == "data/utterances.parquet":
            continue
        entry = tables.get(stat_key(os.stat(path)))
        assert entry == hashlib.sha256(path.read_bytes()).hexdigest() == sha, rel
        released += 1
    assert released == len(lines) - 1


def test_sync_offsets_within_a_quarter_millisecond_at_both_ends(build):
    truth_dir = _truth(build) / "truth"
    with open(truth_dir / "sync.tsv", newline="") as handle:
        truth = list(csv.DictReader(handle, delimiter="\t"))
    assert len(truth) >= 6
    for row in truth:
        pattern, take = row["pattern"], row["take"]
        fit = json.loads((build / f"results/SAMPLE/{pattern}/sync/{take}.json").read_text())
        probe = json.loads(
            (build / f"results/SAMPLE/{pattern}/probe/{take}.json").read_text()
        )
        duration = probe["dv"]["n_frames"] * 1001 / 30000
        true_off, true_drift = float(row["offset_s"]), float(row["drift_ppm"]) * 1e-6
        est_off, est_drift = fit["offset_s"], fit["drift_ppm"] * 1e-6
        start_err = abs(est_off - true_off)
        end_err = abs(
            est_off + (1 + est_drift) * duration - true_off - (1 + true_drift) * duration
        )
        assert start_err <= 0.25e-3, (take, start_err)
        assert end_err <= 0.25e-3, (take, end_err)
        assert abs(fit["drift_ppm"] - float(row["drift_ppm"])) <= 3 * fit["drift_se_ppm"], (
            take
        )


def _product(build: Path, pattern: str, item: dict, kind: str) -> Path:
    """A per-utterance Parquet product in its take's directory."""
    take = item["take"]
    return build / f"results/takes/SAMPLE/{pattern}/{take}/{kind}/{item['item_id']}.parquet"


def _plan_items(build: Path, pattern: str):
    plan = json.loads((build / f"results/SAMPLE/{pattern}/plan.json").read_text())
    return [item for take in plan["takes"] for item in take["items"]]


def test_normalized_markers_and_head_pose_against_truth(build):
    raw = _truth(build)
    face_err, filled_err, rot_err = [], [], []
    for pattern in ("full", "half"):
        for item in _plan_items(build, pattern):
            take, first = item["take"], item["mocap_first_index"]
            n = item["n_mocap_frames"]
            truth = pq.read_table(
                raw / f"truth/{pattern}/{take}_markers.parquet"
            ).to_pandas()
            truth = truth[(truth.mocap_frame >= first) & (truth.mocap_frame < first + n)]
            truth = truth.assign(frame=truth.mocap_frame - first)
            ours = pq.read_table(_product(build, pattern, item, "markers")).to_pandas()
            assert len(ours) == n * ours.marker.nunique()
            both = ours.merge(truth, on=["frame", "marker"], suffixes=("", "_true"))
            face = both[both.valid & ~both.filled & (both.region != "neck")]
            d = face[["x", "y", "z"]].to_numpy(float) - face[
                ["x_true", "y_true", "z_true"]
            ].to_numpy(float)
            face_err.append(d)
            filled = both[both.valid & both.filled & (both.region != "neck")]
            filled_err.append(
                filled[["x", "y", "z"]].to_numpy(float)
                - filled[["x_true", "y_true", "z_true"]].to_numpy(float)
            )
            pose = pq.read_table(raw / f"truth/{pattern}/{take}_pose.parquet").to_pandas()
            pose = pose[(pose.mocap_frame >= first) & (pose.mocap_frame < first + n)]
            head = pq.read_table(_product(build, pattern, item, "headpose")).to_pandas()
            valid = head.valid.to_numpy()
            r_est = Rotation.from_quat(head[["qx", "qy", "qz", "qw"]].to_numpy()[valid])
            r_true = Rotation.from_quat(pose[["qx", "qy", "qz", "qw"]].to_numpy()[valid])
            rot_err.append(np.degrees((r_est * r_true.inv()).magnitude()))
    d = np.concatenate(face_err)
    rms = float(np.sqrt(np.mean(np.sum(d**2, axis=1))))
    rot = float(np.sqrt(np.mean(np.concatenate(rot_err) ** 2)))
    print(
        f"face-marker RMS error {rms:.3f} mm over {len(d)} samples; "
        f"head rotation RMS {rot:.4f} deg"
    )
    assert rms <= 0.5
    assert rot <= 0.1
    # the gap samples filled by spline, on their own (not diluted among observed ones):
    # a gap of at most max_gap_s = 0.1 s is bridged by a cubic Hermite through the
    # observed ends, which speech movements (a few mm over ~0.2 s) follow to ~1 mm
    f = np.concatenate(filled_err)
    filled_rms = float(np.sqrt(np.mean(np.sum(f**2, axis=1))))
    print(f"filled gap samples: RMS error {filled_rms:.3f} mm over {len(f)} samples")
    assert len(f) >= 30, "the sample must have filled gaps to measure"
    assert filled_rms <= 1.5


def test_face_motion_is_the_true_marker_motion_mapped_onto_the_mesh(build):
    """Each vertex's motion in face/<item>.parquet against the generator's true marker
    positions (head frame) mapped the same way: minus the reference's rest positions,
    inverse-distance weighted over the vertex's markers (the weights depend only on the
    mesh, placement and pattern), with the samples the pipeline had no data for left
    out on both sides. The error is then the markers' own, averaged by the weights."""
    from corpus_tools.face.facemap import (
        assignment_for_pattern,
        map_motion,
        read_rest_positions,
    )
    from corpus_tools.face.mesh import read_obj, read_placement
    from corpus_tools.session.layout import read_layout

    raw = _truth(build)
    mesh = read_obj(build / "config/face/template.obj")
    placement = read_placement(build / "config/face/template_placement.tsv")
    layout = read_layout(build / "config/layouts/atr137.tsv")
    errors, n_items = [], 0
    for pattern in ("full", "half"):
        assignment = assignment_for_pattern(mesh, placement, layout, pattern)
        names = list(assignment.markers)
        rest = read_rest_positions(build / f"results/SAMPLE/{pattern}/reference.json")
        rest_mm = np.array([rest.get(n, np.full(3, np.nan)) for n in names])
        for item in _plan_items(build, pattern):
            take, first = item["take"], item["mocap_first_index"]
            n = item["n_mocap_frames"]
            truth = pq.read_table(
                raw / f"truth/{pattern}/{take}_markers.parquet"
            ).to_pandas()
            truth = truth[(truth.mocap_frame >= first) & (truth.mocap_frame < first + n)]
            true_xyz = np.stack(
                [
                    truth.pivot(index="mocap_frame", columns="marker", values=c)[
                        names
                    ].to_numpy(float)
                    for c in ("x", "y", "z")
                ],
                axis=-1,
            )
            ours = pq.read_table(_product(build, pattern, item, "markers")).to_pandas()
            valid = ours.pivot(index="frame", columns="marker", values="valid")[names]
            motion = true_xyz - rest_mm[None]
            motion[~valid.to_numpy(bool)] = np.nan
            expected = map_motion(assignment, motion)
            face = pq.read_table(_product(build, pattern, item, "face")).to_pandas()
            got = face[["dx", "dy", "dz"]].to_numpy(float).reshape(n, -1, 3)
            assert got.shape == expected.shape
            known = np.isfinite(got).all(axis=-1)
            assert np.array_equal(known, np.isfinite(expected).all(axis=-1))
            assert known.mean() > 0.5
            errors.append((got - expected)[known])
            n_items += 1
    d = np.concatenate(errors)
    rms = float(np.sqrt(np.mean(np.sum(d**2, axis=1))))
    print(f"face vertices: RMS error {rms:.3f} mm over {len(d)} samples, {n_items} items")
    assert n_items >= 6
    assert rms <= 0.5


def test_every_utterance_has_its_files_and_lengths_agree(build):
    index = pq.read_table(
        build / "corpus" / RELEASE / "data/utterances.parquet"
    ).to_pandas()
    n_items = sum(len(_plan_items(build, p)) for p in ("full", "half", "forehead"))
    assert len(index) == n_items
    assert set(index.category) == {"sentence", "word", "syllable", "digit_alpha"}
    assert (index.n_mocap_frames == 4 * index.n_video_frames).all()
    expected = np.floor(index.n_video_frames * 8008 / 5 + 0.5).astype(int)
    assert (index.n_audio_samples == expected).all()
    data = build / "corpus" / RELEASE / "data"
    for row in index.itertuples():
        assert (data / row.video_path).stat().st_size == 120_000 * row.n_video_frames
        if row.pattern != "forehead":
            assert (data / row.face_glb_path).is_file()


def test_one_changed_cut_reruns_only_its_take(build):
    """Jobs are per take: a changed cut re-runs that take's jobs (its QC summary too),
    the plan, the pattern's QC and the release."""
    cuts = _truth(build) / "full" / "cuts.tsv"
    original = cuts.read_text()
    lines = original.splitlines()
    item, take, tc_in, tc_out = lines[-1].split("\t")
    frames = int(tc_out[-2:])
    tc_out = tc_out[:-2] + f"{frames - 1 if frames > 2 else frames + 1:02d}"
    lines[-1] = "\t".join((item, take, tc_in, tc_out))
    try:
        cuts.write_text("\n".join(lines) + "\n")
        jobs = planned_jobs(build)
    finally:
        cuts.write_text(original)
    per_take = {
        j for j in jobs if j.startswith(("segment ", "normalize ", "facemap ", "qc_take "))
    }
    assert per_take == {
        f"segment SAMPLE/full/{take}",
        f"normalize SAMPLE/full/{take}",
        f"facemap SAMPLE/full/{take}",
        f"qc_take SAMPLE/full/{take}",
    }
    assert {"plan", "qc", "release"} <= set(jobs)


def test_committed_sample_tables_match_the_generator(build):
    """The workflow plans the sample from config/sample/ before it exists: same tables."""
    raw = _truth(build)
    for pattern in ("full", "half", "forehead"):
        for table in ("takes.tsv", "cuts.tsv"):
            committed = REPO / "config/sample/SAMPLE" / pattern / table
            assert (raw / pattern / table).read_bytes() == committed.read_bytes(), (
                f"{committed.relative_to(REPO)} differs from what the generator wrote: "
                "copy the generated table there"
            )
