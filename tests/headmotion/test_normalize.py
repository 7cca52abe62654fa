"""Tests for the normalize stage: accuracy against synthetic ground truth, rules, products.

The data are generated here from the layout template: a speaker whose markers sit within
about 1 mm of their template positions, a head moving smoothly (several degrees, up to
2.5 Hz) and a torso moving less, face and neck markers articulating by a few mm at speech
rates, 0.2 mm Gaussian noise per coordinate, and occlusions (short and long gaps). The
truth is expressed in the frame the stage promises: the speaker's noise-free reference
pose registered rigidly onto the template.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest
from scipy.spatial.transform import Rotation

from corpus_tools import products as tables
from corpus_tools.errors import CorpusError
from corpus_tools.headmotion import rigid
from corpus_tools.headmotion.build_reference import build_reference
from corpus_tools.headmotion.normalize import (
    NormalizeConfig,
    normalize_points,
    write_products,
)
from corpus_tools.headmotion.reference import (
    ReferencePose,
    load_reference,
    reference_to_json,
    save_reference,
)
from corpus_tools.session.layout import Layout, read_layout
from corpus_tools.timecode import MOCAP_FRAME_PERIOD_S

REPO = Path(__file__).resolve().parents[2]
LAYOUT = read_layout(REPO / "config" / "layouts" / "atr137.tsv")
NOISE_MM = 0.2


# ------------------------------------------------------------------------ synthetic data


@dataclass(frozen=True)
class Speaker:
    """Fixed per speaker: marker placement, articulation modes, where the head is."""

    layout: Layout
    placed_mm: np.ndarray  # (M, 3) in the speaker's own head/neck frame
    modes_mm: np.ndarray  # (3, M, 3) articulation displacement per unit drive
    lab_rotation: np.ndarray  # (3, 3) head frame at rest -> lab
    lab_origin_mm: np.ndarray  # (3,)


@dataclass(frozen=True)
class Clip:
    """One generated clip: what the mocap saw and the truth."""

    lab_mm: np.ndarray  # (F, M, 3), noise and NaN gaps
    truth_mm: np.ndarray  # (F, M, 3), head frame (neck roles: neck frame), noise-free
    head_rotation: np.ndarray  # (F, 3, 3) head frame -> lab
    head_translation_mm: np.ndarray  # (F, 3)


def make_speaker(pattern: str = "full", seed: int = 1) -> Speaker:
    rng = np.random.default_rng(seed)
    lay = LAYOUT.for_pattern(pattern)
    template = lay.template()
    placed = template + rng.normal(0.0, 1.0, size=template.shape)
    roles = np.array([m.role for m in lay.markers])
    moving = np.isin(roles, ("face", "neck"))
    modes = rng.normal(0.0, 1.5, size=(3, len(roles), 3)) * moving[None, :, None]
    lab_rotation = Rotation.from_euler("xyz", [90.0, 0.0, 160.0], degrees=True).as_matrix()
    return Speaker(lay, placed, modes, lab_rotation, np.array([250.0, -400.0, 1450.0]))


def _sines(rng: np.random.Generator, t: np.ndarray, freqs_hz, amp: float, dims: int):
    out = np.zeros((t.size, dims))
    for f in freqs_hz:
        a = rng.normal(0.0, amp, size=dims)
        ph = rng.uniform(0.0, 2 * np.pi, size=dims)
        out += a * np.sin(2 * np.pi * f * t[:, None] + ph)
    return out


def _registration(placed_refs: np.ndarray, template_refs: np.ndarray):
    rot, t = rigid.fit_rigid(placed_refs[None], template_refs)
    return rot[0], t[0]


def make_clip(
    speaker: Speaker,
    n_frames: int,
    seed: int,
    *,
    head_deg: float = 3.0,
    gaps: bool = True,
) -> Clip:
    rng = np.random.default_rng(seed)
    lay = speaker.layout
    t = np.arange(n_frames) * MOCAP_FRAME_PERIOD_S
    roles = np.array([m.role for m in lay.markers])
    is_neck = np.isin(roles, ("neck_ref", "neck"))
    template = lay.template()
    drive = _sines(rng, t, (1.3, 2.9, 4.7), 0.5, 3)  # speech-rate articulation
    own = speaker.placed_mm[None] + np.einsum("fk,kmi->fmi", drive, speaker.modes_mm)

    # truth frame = noise-free reference pose registered on the template
    head_refs = roles == "head_ref"
    g_head = _registration(speaker.placed_mm[head_refs], template[head_refs])
    truth = rigid.apply_transform(*g_head, own)
    neck_refs = roles == "neck_ref"
    if neck_refs.any():
        g_neck = _registration(speaker.placed_mm[neck_refs], template[neck_refs])
        truth[:, is_neck] = rigid.apply_transform(*g_neck, own[:, is_neck])

    head_rv = np.radians(_sines(rng, t, (0.3, 0.9, 1.6, 2.5), head_deg / 2, 3))
    head_rot = speaker.lab_rotation @ Rotation.from_rotvec(head_rv).as_matrix()
    head_t = speaker.lab_origin_mm + _sines(rng, t, (0.4, 1.1), 6.0, 3)
    neck_rv = np.radians(_sines(rng, t, (0.2, 0.7), 0.5, 3))
    neck_rot = speaker.lab_rotation @ Rotation.from_rotvec(neck_rv).as_matrix()
    neck_t = speaker.lab_origin_mm + _sines(rng, t, (0.3,), 2.0, 3)

    lab = rigid.apply_transform(head_rot, head_t, own)
    lab[:, is_neck] = rigid.apply_transform(neck_rot, neck_t, own[:, is_neck])
    lab += rng.normal(0.0, NOISE_MM, size=lab.shape)
    if gaps:
        face = np.flatnonzero(np.isin(roles, ("face", "neck")))
        for m in face:
            for _ in range(rng.poisson(n_frames / 1500)):
                a = int(rng.integers(1, n_frames - 70))
                length = (
                    int(rng.integers(1, 12))
                    if rng.random() < 0.7
                    else int(rng.integers(20, 60))
                )
                lab[a : a + length, m] = np.nan
    # truth pose of the registered frame: lab = R_h G^-1 h + t_h
    rg, tg = g_head
    pose_rot = head_rot @ rg.T
    pose_t = head_t - np.einsum("fij,j->fi", pose_rot, tg)
    return Clip(lab, truth, pose_rot, pose_t)


@dataclass(frozen=True)
class FakeTrial:
    path: str
    labels: tuple[str, ...]
    points: np.ndarray


def make_reference(speaker: Speaker, *, pattern: str = "full") -> ReferencePose:
    take = make_clip(speaker, 1800, seed=99, gaps=False).lab_mm.copy()
    take[:7, speaker.layout.names.index(speaker.layout.names_with_role("head_ref")[0])] = (
        np.nan
    )
    trial = FakeTrial("take01.c3d", speaker.layout.names, take)
    return build_reference([trial], LAYOUT, speaker="F01", pattern=pattern)


# --------------------------------------------------------------------------- measurement


def face_errors(clip: Clip, result, roles=("face",)) -> tuple[np.ndarray, np.ndarray]:
    """Distances (mm) between output and truth: observed samples, filled samples."""
    sel = np.isin(result.roles, roles)
    d = np.linalg.norm(result.points_mm[:, sel] - clip.truth_mm[:, sel], axis=-1)
    observed = result.valid[:, sel] & ~result.filled[:, sel]
    return d[observed], d[result.filled[:, sel]]


def rotation_errors_deg(clip: Clip, result) -> np.ndarray:
    ok = result.head.valid
    rel = np.einsum("fji,fjk->fik", clip.head_rotation[ok], result.head.rotation[ok])
    return np.degrees(Rotation.from_matrix(rel).magnitude())


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


@pytest.fixture(scope="module")
def speaker() -> Speaker:
    return make_speaker()


@pytest.fixture(scope="module")
def reference(speaker: Speaker) -> ReferencePose:
    return make_reference(speaker)


@pytest.fixture(scope="module")
def clips(speaker: Speaker) -> list[Clip]:
    return [make_clip(speaker, 1200, seed=s) for s in (11, 12, 13)]


# ------------------------------------------------------------------------------ accuracy


def test_reference_frame_and_registration(
    speaker: Speaker, reference: ReferencePose
) -> None:
    # the first head reference is hidden in frames 0..6: frame 7 is the first complete one
    assert reference.head.frame_index == 7
    assert reference.head.source_file == "take01.c3d"
    assert reference.neck is not None and reference.neck.frame_index == 0
    # the registration residual is the speaker's placement error (about 1 mm per marker)
    lay = speaker.layout
    refs = np.array([m.role == "head_ref" for m in lay.markers])
    g = _registration(speaker.placed_mm[refs], lay.template()[refs])
    placed_in_head = rigid.apply_transform(*g, speaker.placed_mm[refs])
    expected = np.sqrt(np.mean(np.sum((placed_in_head - lay.template()[refs]) ** 2, 1)))
    assert abs(reference.head.template_rms_mm - expected) < 0.05
    # the refined reference shape is the placed shape up to averaged noise
    assert np.abs(reference.head.pose_head_mm - placed_in_head).max() < 0.1


def test_rest_positions_are_medians_in_head_frame(
    speaker: Speaker, reference: ReferencePose
) -> None:
    take = make_clip(speaker, 1800, seed=99, gaps=False)
    truth_median = np.median(take.truth_mm, axis=0)
    err = np.linalg.norm(reference.rest_mm - truth_median, axis=1)
    assert reference.rest_markers == speaker.layout.names
    assert err.max() < 0.15, err.max()


def test_rigid_accuracy(
    reference: ReferencePose, clips: list[Clip], speaker: Speaker
) -> None:
    obs, fil, rot, neck = [], [], [], []
    for clip in clips:
        res = normalize_points(clip.lab_mm, speaker.layout, reference)
        assert res.head.valid.all()
        o, f = face_errors(clip, res)
        obs.append(o)
        fil.append(f)
        rot.append(rotation_errors_deg(clip, res))
        neck.append(face_errors(clip, res, roles=("neck",))[0])
        # the head pose maps truth back to lab: translation agrees too
        dt = res.head.translation_mm - clip.head_translation_mm
        assert rms(np.linalg.norm(dt, axis=1)) < 0.3
    obs_rms = rms(np.concatenate(obs))
    fil_rms = rms(np.concatenate(fil))
    rot_rms = rms(np.concatenate(rot))
    neck_rms = rms(np.concatenate(neck))
    print(
        f"rigid: face RMS {obs_rms:.3f} mm observed, {fil_rms:.3f} mm filled "
        f"({np.concatenate(fil).size} samples), rotation RMS {rot_rms:.4f} deg, "
        f"neck RMS {neck_rms:.3f} mm"
    )
    assert obs_rms <= 0.5
    assert rms(np.concatenate([*obs, *fil])) <= 0.5
    assert rot_rms <= 0.1
    assert neck_rms <= 0.5


def test_unsmoothed_pose_is_at_the_single_frame_floor(
    reference: ReferencePose, clips: list[Clip], speaker: Speaker
) -> None:
    """Without smoothing the rotation error is the Cramer-Rao floor of 8 references."""
    refs = speaker.layout.template(speaker.layout.names_with_role("head_ref"))
    centred = refs - refs.mean(axis=0)
    info = sum(np.dot(r, r) * np.eye(3) - np.outer(r, r) for r in centred)
    floor_deg = np.degrees(np.sqrt(np.trace(NOISE_MM**2 * np.linalg.inv(info))))
    cfg = NormalizeConfig(pose_smooth_s=0.0)
    rot = np.concatenate(
        [
            rotation_errors_deg(
                c, normalize_points(c.lab_mm, speaker.layout, reference, cfg)
            )
            for c in clips
        ]
    )
    print(f"per-frame rotation RMS {rms(rot):.4f} deg (floor {floor_deg:.4f})")
    assert abs(rms(rot) - floor_deg) < 0.25 * floor_deg


def test_one_temple_occluded(reference: ReferencePose, clips: list[Clip], speaker) -> None:
    temple = speaker.layout.names.index("contour_l_temple")
    errs = {}
    for method in ("rigid", "affine"):
        obs = []
        for clip in clips:
            lab = clip.lab_mm.copy()
            lab[:, temple] = np.nan
            res = normalize_points(lab, speaker.layout, reference, NormalizeConfig(method))
            assert res.head.valid.all()
            assert (res.head.n_refs == 7).all()
            obs.append(face_errors(clip, res)[0])
        errs[method] = rms(np.concatenate(obs))
    print(f"temple occluded: rigid {errs['rigid']:.3f} mm, affine {errs['affine']:.3f} mm")
    assert errs["rigid"] <= 0.6
    assert errs["affine"] > errs["rigid"]


def test_affine_runs_and_is_reported(reference, clips, speaker) -> None:
    errs = {}
    for method in ("rigid", "affine"):
        obs = []
        for clip in clips:
            res = normalize_points(
                clip.lab_mm, speaker.layout, reference, NormalizeConfig(method)
            )
            assert res.summary.norm_method == method
            assert res.head.valid.all()
            obs.append(face_errors(clip, res)[0])
        errs[method] = rms(np.concatenate(obs))
    print(f"all references: rigid {errs['rigid']:.3f} mm, affine {errs['affine']:.3f} mm")
    assert errs["affine"] < 2.0
    assert errs["rigid"] <= errs["affine"]


# ------------------------------------------------------------------ validity and gap rules


def test_two_refs_visible_is_invalid_not_guessed(reference, clips, speaker) -> None:
    clip = clips[0]
    lay = speaker.layout
    refs = [lay.names.index(n) for n in lay.names_with_role("head_ref")]
    lab = clip.lab_mm.copy()
    lab[100:140][:, refs[2:]] = np.nan  # only two references visible
    res = normalize_points(lab, lay, reference)
    assert not res.head.valid[100:140].any()
    assert res.head.valid[:100].all() and res.head.valid[140:].all()
    assert res.summary.invalid_frames == 40
    assert res.summary.invalid_reasons == {"too_few_refs": 40}
    head_cols = np.isin(res.roles, ("face", "head_ref"))
    assert np.isnan(res.points_mm[100:140][:, head_cols]).all()
    assert not res.valid[100:140][:, head_cols].any()
    assert not res.filled[100:140].any()
    # neck markers have their own frame, unaffected
    neck_cols = np.isin(res.roles, ("neck",))
    assert res.neck is not None and res.neck.valid.all()
    assert res.valid[100:140][:, neck_cols].mean() > 0.9
    assert np.isnan(res.head.quaternion_wxyz[100:140]).all()


def test_near_collinear_refs_are_ill_conditioned(reference, clips, speaker) -> None:
    lay = speaker.layout
    names = lay.names_with_role("head_ref")
    template = lay.template(names)
    # the three references closest to a line
    import itertools

    best = min(
        itertools.combinations(range(len(names)), 3),
        key=lambda c: np.linalg.svd(template[list(c)] - template[list(c)].mean(0))[1][1],
    )
    lab = clips[0].lab_mm.copy()
    hide = [lay.names.index(n) for i, n in enumerate(names) if i not in best]
    lab[50:60][:, hide] = np.nan
    seen = lab[50:60][:, [lay.names.index(names[i]) for i in best]]
    _, singular = rigid.reference_conditioning(seen)
    s2 = singular[:, 1]
    assert s2.max() < 5.0  # the default bound refuses this configuration
    res = normalize_points(lab, lay, reference)
    assert res.summary.invalid_reasons == {"ill_conditioned": 10}
    assert res.summary.invalid_frames == 10
    res = normalize_points(
        lab, lay, reference, NormalizeConfig(min_singular_mm=s2.min() - 0.1)
    )
    assert res.summary.invalid_frames == 0


def test_gaps_short_filled_long_left_empty(reference, speaker) -> None:
    clip = make_clip(speaker, 600, seed=5, gaps=False)
    lay = speaker.layout
    m = (
        lay.names.index("lip_l_1")
        if "lip_l_1" in lay.names
        else lay.names.index(lay.names_with_role("face")[0])
    )
    lab = clip.lab_mm.copy()
    lab[100:111, m] = np.nan  # 11 frames = 91.8 ms: filled
    lab[200:212, m] = np.nan  # 12 frames = 100.1 ms: too long
    lab[0:3, m] = np.nan  # at the clip start: never extrapolated
    res = normalize_points(lab, lay, reference)
    assert res.filled[100:111, m].all() and res.valid[100:111, m].all()
    assert not res.filled[200:212, m].any() and not res.valid[200:212, m].any()
    assert np.isnan(res.points_mm[200:212, m]).all()
    assert not res.filled[0:3, m].any()
    assert res.filled.sum() == 11
    err = np.linalg.norm(res.points_mm[100:111, m] - clip.truth_mm[100:111, m], axis=-1)
    assert err.max() < 1.0, err.max()
    n_face = int(np.sum(np.array(res.roles) == "face")) * 600
    assert res.summary.gap_fraction == pytest.approx(26 / n_face)
    assert res.summary.filled_fraction == pytest.approx(11 / n_face)
    # max_gap_s = 0 disables filling
    res0 = normalize_points(lab, lay, reference, NormalizeConfig(max_gap_s=0.0))
    assert not res0.filled.any()


def test_forehead_pattern_head_pose_only() -> None:
    spk = make_speaker("forehead", seed=3)
    ref = make_reference(spk, pattern="forehead")
    assert ref.neck is None and len(ref.head.markers) == 4
    clip = make_clip(spk, 1200, seed=21)
    res = normalize_points(clip.lab_mm, spk.layout, ref)
    assert res.neck is None and res.summary.gap_fraction is None
    rot = rms(rotation_errors_deg(clip, res))
    print(f"forehead pattern (4 coplanar refs): rotation RMS {rot:.3f} deg")
    assert res.head.valid.all() and rot < 0.5
    # affine needs non-coplanar references: the forehead four are coplanar
    res = normalize_points(clip.lab_mm, spk.layout, ref, NormalizeConfig("affine"))
    assert res.summary.invalid_reasons == {"ill_conditioned": 1200}


def test_config_refusals() -> None:
    with pytest.raises(CorpusError, match="method"):
        NormalizeConfig(method="similarity")
    with pytest.raises(CorpusError, match="min_refs"):
        NormalizeConfig(method="affine", min_refs=3)
    with pytest.raises(CorpusError, match="max_gap_s"):
        NormalizeConfig(max_gap_s=-1)


def test_reference_for_another_pattern_is_refused(reference: ReferencePose) -> None:
    spk = make_speaker("forehead", seed=3)
    ref = make_reference(spk, pattern="forehead")
    full = LAYOUT.for_pattern("full")
    pts = np.zeros((10, len(full.names), 3))
    with pytest.raises(CorpusError, match="neck"):
        normalize_points(pts, full, ref)


# ------------------------------------------------------------------------- the reference


def test_reference_json_round_trip(reference: ReferencePose, tmp_path: Path) -> None:
    path = tmp_path / "ref.json"
    save_reference(reference, path)
    again = load_reference(path)
    assert reference_to_json(again) == path.read_text()
    np.testing.assert_array_equal(again.head.pose_lab_mm, reference.head.pose_lab_mm)
    np.testing.assert_array_equal(again.rest_mm, reference.rest_mm)
    doc = json.loads(path.read_text())
    doc["head"]["to_head"]["rotation"][0][0] = 2.0
    path.write_text(json.dumps(doc))
    with pytest.raises(CorpusError, match="rotation"):
        load_reference(path)
    path.write_text("{}")
    with pytest.raises(CorpusError, match="format"):
        load_reference(path)


def test_no_complete_reference_frame_is_refused(speaker: Speaker) -> None:
    take = make_clip(speaker, 50, seed=4, gaps=False).lab_mm.copy()
    temple = speaker.layout.names.index("contour_r_temple")
    take[:, temple] = np.nan
    trials = [FakeTrial(f"take0{i}.c3d", speaker.layout.names, take) for i in (1, 2)]
    with pytest.raises(CorpusError, match=r"take01\.c3d, take02\.c3d"):
        build_reference(trials, LAYOUT, speaker="F01", pattern="full")


# ------------------------------------------------------------------------------- products


def test_parquet_products_schema_and_determinism(
    reference, clips, speaker, tmp_path
) -> None:
    res = normalize_points(
        clips[0].lab_mm[:300], speaker.layout, reference, utterance_id="F01-full-a01"
    )
    paths = []
    for i in range(2):
        m, h = tmp_path / f"m{i}" / "a01.parquet", tmp_path / f"h{i}" / "a01.parquet"
        write_products(res, m, h)
        paths.append((m, h))
    assert paths[0][0].read_bytes() == paths[1][0].read_bytes()
    assert paths[0][1].read_bytes() == paths[1][1].read_bytes()

    mfile = pq.ParquetFile(paths[0][0])
    assert mfile.metadata.num_row_groups == 1
    assert mfile.metadata.row_group(0).column(0).compression == "ZSTD"
    assert mfile.schema_arrow.equals(tables.MARKERS_SCHEMA)
    table = pq.read_table(paths[0][0])
    assert table.num_rows == 300 * len(speaker.layout.names)
    frames = tables.read_markers(paths[0][0])
    names, pts, filled, valid = (
        frames.markers,
        frames.positions_mm,
        frames.filled,
        frames.valid,
    )
    assert names == speaker.layout.names
    np.testing.assert_array_equal(valid, res.valid)
    np.testing.assert_array_equal(filled, res.filled)
    np.testing.assert_allclose(pts[valid], res.points_mm[valid], atol=1e-4)
    assert np.isnan(pts[~valid]).all()
    times = table.column("time_s").to_numpy()[:: len(names)]
    np.testing.assert_allclose(times, np.arange(300) * 1001 / 120000, rtol=0, atol=1e-12)
    regions = table.column("region").combine_chunks()
    assert regions.dictionary.to_pylist()[0] == "forehead"

    pose = tables.read_headpose(paths[0][1])
    assert pose.schema.equals(tables.HEADPOSE_SCHEMA)
    q = np.stack([pose.column(c).to_numpy() for c in ("qw", "qx", "qy", "qz")], axis=1)
    assert (q[:, 0] >= 0).all()
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    r = Rotation.from_quat(q, scalar_first=True).as_matrix()
    np.testing.assert_allclose(r, res.head.rotation, atol=1e-12)
    assert pose.column("neck_valid").to_numpy().all()

    # predicate pushdown on the plain-string utterance_id
    dataset = ds.dataset([str(paths[0][0])], format="parquet")
    assert dataset.count_rows(filter=ds.field("utterance_id") == "F01-full-a01") == (
        table.num_rows
    )
    assert dataset.count_rows(filter=ds.field("utterance_id") == "F01-full-a02") == 0
    assert table.schema.field("utterance_id").type == "string"


def test_read_markers_refuses_other_tables(tmp_path: Path) -> None:
    import pyarrow as pa

    path = tmp_path / "x.parquet"
    pq.write_table(pa.table({"frame": [1, 2]}), path)
    with pytest.raises(CorpusError, match="missing column"):
        tables.read_markers(path)
    # every column the reader needs, one of the wrong kind (frame as text)
    n = 2
    columns = {
        "utterance_id": pa.array(["S-full-a01"] * n),
        "frame": pa.array(["0", "0"]),
        "time_s": pa.array([0.0, 0.0]),
        "marker": pa.array(["a", "b"]).dictionary_encode(),
        **{c: pa.array([0.0, 1.0], pa.float32()) for c in "xyz"},
        "filled": pa.array([False, False]),
        "valid": pa.array([True, True]),
    }
    pq.write_table(pa.table(columns), path)
    with pytest.raises(CorpusError, match=r"x\.parquet: markers column 'frame' has type"):
        tables.read_markers(path)
    columns["frame"] = pa.array([0, 0], pa.int64())  # any integer width is read
    pq.write_table(pa.table(columns), path)
    assert tables.read_markers(path).markers == ("a", "b")
    path.write_bytes(b"not parquet")
    with pytest.raises(CorpusError, match="cannot read"):
        tables.read_headpose(path)


# --------------------------------------------------------------------------- the commands


def _run(module, argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    module.add_parser(sub)
    args = parser.parse_args(argv)
    return args.func(args)


def test_commands_reference_and_normalize(speaker: Speaker, tmp_path: Path) -> None:
    from corpus_tools.commands import normalize as normalize_cmd
    from corpus_tools.commands import reference as reference_cmd
    from corpus_tools.io.c3d import write_c3d

    lay = speaker.layout
    take = make_clip(speaker, 900, seed=99, gaps=False)
    take_path = tmp_path / "raw" / "take01.c3d"
    take_path.parent.mkdir()
    write_c3d(
        take_path,
        lay.names,
        take.lab_mm,
        start_timecode="01:00:00;00",
        subject_prefix="F01",
    )
    layout_path = REPO / "config" / "layouts" / "atr137.tsv"
    ref_path = tmp_path / "ref.json"
    assert (
        _run(
            reference_cmd,
            [
                "reference",
                "--layout",
                str(layout_path),
                "--pattern",
                "full",
                "--speaker",
                "F01",
                "--out",
                str(ref_path),
                str(take_path),
            ],
        )
        == 0
    )
    ref = load_reference(ref_path)
    assert ref.head.source_file == "take01.c3d" and ref.speaker == "F01"

    clips = {}
    for item, seed in (("a01", 31), ("w001", 32)):
        clip = make_clip(speaker, 240, seed=seed)
        path = tmp_path / "seg" / f"{item}.c3d"
        path.parent.mkdir(exist_ok=True)
        write_c3d(path, lay.names, clip.lab_mm, start_timecode="01:00:10;00")
        clips[item] = (clip, path)
    summary = tmp_path / "summary.json"
    argv = [
        "normalize",
        "--layout",
        str(layout_path),
        "--pattern",
        "full",
        "--speaker",
        "F01",
        "--reference",
        str(ref_path),
        "--markers-dir",
        str(tmp_path / "markers"),
        "--headpose-dir",
        str(tmp_path / "headpose"),
        "--summary",
        str(summary),
        *[str(p) for _, p in clips.values()],
    ]
    assert _run(normalize_cmd, argv) == 0
    rows = json.loads(summary.read_text())
    assert [r["utterance_id"] for r in rows] == ["F01-full-a01", "F01-full-w001"]
    for row in rows:
        assert row["norm_method"] == "rigid" and row["n_mocap_frames"] == 240
        assert row["invalid_frames"] == 0 and row["invalid_reasons"] == {}
        assert 0 < row["norm_rms_mm"] < 0.5
    for item, (clip, _) in clips.items():
        frames = tables.read_markers(tmp_path / "markers" / f"{item}.parquet")
        pts, valid = frames.positions_mm, frames.valid
        face = np.array([m.role == "face" for m in lay.markers])
        err = np.linalg.norm(pts - clip.truth_mm, axis=-1)[:, face][valid[:, face]]
        assert rms(err) <= 0.5
        assert (tmp_path / "headpose" / f"{item}.parquet").is_file()
    first = (tmp_path / "markers" / "a01.parquet").read_bytes()
    assert _run(normalize_cmd, argv) == 0
    assert (tmp_path / "markers" / "a01.parquet").read_bytes() == first

    # a reference built for another speaker is refused, naming the file
    bad = [*argv]
    bad[bad.index("--speaker") + 1] = "M02"
    with pytest.raises(CorpusError, match="F01"):
        _run(normalize_cmd, bad)


def test_named_reference_frame(speaker: Speaker) -> None:
    take = make_clip(speaker, 120, seed=8, gaps=False).lab_mm.copy()
    temple = speaker.layout.names.index("contour_l_temple")
    take[40:50, temple] = np.nan
    trial = FakeTrial("take01.c3d", speaker.layout.names, take)
    ref = build_reference([trial], LAYOUT, speaker="F01", pattern="full", frame=60)
    assert ref.head.frame_index == 60
    assert ref.neck is not None and ref.neck.frame_index == 60
    np.testing.assert_array_equal(
        ref.head.frame_lab_mm,
        take[60][[speaker.layout.names.index(n) for n in ref.head.markers]],
    )
    with pytest.raises(CorpusError, match="frame 45"):
        build_reference([trial], LAYOUT, speaker="F01", pattern="full", frame=45)
    with pytest.raises(CorpusError, match="outside"):
        build_reference([trial], LAYOUT, speaker="F01", pattern="full", frame=500)


def test_forehead_command_writes_head_pose_only(tmp_path: Path) -> None:
    from corpus_tools.commands import normalize as normalize_cmd
    from corpus_tools.commands import reference as reference_cmd
    from corpus_tools.io.c3d import write_c3d

    spk = make_speaker("forehead", seed=3)
    names = spk.layout.names
    layout_path = REPO / "config" / "layouts" / "atr137.tsv"
    take = tmp_path / "take01.c3d"
    write_c3d(take, names, make_clip(spk, 400, seed=9).lab_mm, start_timecode="03:00:00;00")
    ref_path = tmp_path / "ref.json"
    common = ["--layout", str(layout_path), "--pattern", "forehead", "--speaker", "F01"]
    assert (
        _run(reference_cmd, ["reference", *common, "--out", str(ref_path), str(take)]) == 0
    )
    clip = make_clip(spk, 240, seed=41)
    path = tmp_path / "s001.c3d"
    write_c3d(path, names, clip.lab_mm, start_timecode="03:00:10;00")
    argv = [
        "normalize",
        *common,
        "--reference",
        str(ref_path),
        "--headpose-dir",
        str(tmp_path / "headpose"),
        "--summary",
        str(tmp_path / "s.json"),
        str(path),
    ]
    assert _run(normalize_cmd, argv) == 0
    assert not (tmp_path / "markers").exists()
    pose = tables.read_headpose(tmp_path / "headpose" / "s001.parquet")
    assert pose.column("utterance_id")[0].as_py() == "F01-forehead-s001"
    assert pose.column("valid").to_numpy().all()
    assert not pose.column("neck_valid").to_numpy().any()
    assert np.isnan(pose.column("neck_qw").to_numpy()).all()
    q = np.stack([pose.column(c).to_numpy() for c in ("qw", "qx", "qy", "qz")], axis=1)
    rot = Rotation.from_quat(q, scalar_first=True).as_matrix()
    rel = np.einsum("fji,fjk->fik", clip.head_rotation, rot)
    assert rms(np.degrees(Rotation.from_matrix(rel).magnitude())) < 0.5
    (summary,) = json.loads((tmp_path / "s.json").read_text())
    assert summary["gap_fraction"] is None and summary["invalid_frames"] == 0
