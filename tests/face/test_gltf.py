"""The face clip as glTF: PCA morph targets, file structure, loading with pygltflib."""

from __future__ import annotations

import json
import struct

import numpy as np
import pygltflib
import pytest

from corpus_tools.errors import CorpusError
from corpus_tools.face import gltf

PERIOD_S = 1001 / 120000


def low_rank_clip(n_frames, n_vertices, rank, seed, noise_mm=0.0):
    """Displacements (F, V, 3) mm: a mean + ``rank`` smooth modes (+ optional noise)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) * PERIOD_S
    modes = rng.normal(0.0, 2.0, size=(rank, n_vertices * 3))
    drive = np.stack(
        [np.sin(2 * np.pi * (1 + k) * t + rng.uniform(0, 6)) for k in range(rank)]
    )
    mean = rng.normal(0.0, 0.5, size=n_vertices * 3)
    d = (mean + drive.T @ modes).reshape(n_frames, n_vertices, 3)
    return t, d + rng.normal(0.0, noise_mm, d.shape)


def small_mesh(n_vertices, seed=0):
    rng = np.random.default_rng(seed)
    rest_mm = rng.uniform(-50, 50, size=(n_vertices, 3))
    tri = np.stack([np.arange(n_vertices - 2), np.arange(1, n_vertices - 1),
                    np.arange(2, n_vertices)], axis=1)  # fmt: skip
    return rest_mm, tri


def test_pca_keeps_the_fewest_components_within_the_bound():
    _, d = low_rank_clip(200, 60, rank=4, seed=1)
    clip = gltf.pca_morph_clip(d, max_error_mm=0.01, max_components=16)
    assert clip.n_components == 4  # the data's rank, no more
    assert clip.max_mm <= 0.01
    # one component fewer breaks the bound: K is the smallest that meets it
    fewer = gltf.pca_morph_clip(d, max_error_mm=0.01, max_components=3)
    assert fewer.n_components == 3 and fewer.max_mm > 0.01
    # the reported errors are those of the stored float32 data
    err = np.linalg.norm(clip.displacements_mm() - d, axis=2)
    assert clip.max_mm == pytest.approx(err.max(), rel=1e-9, abs=1e-12)
    assert clip.rms_mm == pytest.approx(np.sqrt((err**2).mean()), rel=1e-9, abs=1e-12)


def test_pca_cap_reports_the_error_it_reaches():
    _, d = low_rank_clip(150, 40, rank=3, seed=2, noise_mm=0.2)
    clip = gltf.pca_morph_clip(d, max_error_mm=0.01, max_components=5)
    assert clip.n_components == 5
    err = np.linalg.norm(clip.displacements_mm() - d, axis=2)
    assert clip.max_mm == pytest.approx(err.max(), rel=1e-9) and clip.max_mm > 0.01
    # noise of 0.2 mm per axis is what is left: rms about 0.2 * sqrt(3) at most
    assert clip.rms_mm < 0.2 * np.sqrt(3)


def test_weights_stay_in_unit_range_and_rest_is_the_default():
    _, d = low_rank_clip(120, 30, rank=3, seed=3)
    clip = gltf.pca_morph_clip(d, max_error_mm=0.001)
    assert clip.target_names[0] == "offset"
    assert (clip.weights[:, 0] == 1.0).all()
    assert clip.weights.min() >= 0.0 and clip.weights.max() <= 1.0
    # all-zero weights (mesh.weights) give no displacement: the rest face
    zero = gltf.reconstruct_mm(clip.targets_m, np.zeros((1, clip.targets_m.shape[0])))
    assert np.abs(zero).max() == 0.0


def test_constant_clip_still_makes_a_valid_animation():
    d = np.zeros((10, 5, 3))
    clip = gltf.pca_morph_clip(d)
    assert clip.n_components == 1 and clip.max_mm == 0.0
    assert np.isfinite(clip.weights).all() and np.isfinite(clip.targets_m).all()


def test_glb_loads_with_pygltflib_and_lasts_as_long_as_the_clip(tmp_path):
    n_frames, n_vertices = 240, 50
    t, d = low_rank_clip(n_frames, n_vertices, rank=5, seed=4, noise_mm=0.01)
    rest_mm, tri = small_mesh(n_vertices)
    clip = gltf.pca_morph_clip(d, max_error_mm=0.05, max_components=8)
    data = gltf.glb_bytes(rest_mm / 1000, tri, clip, t, period_s=PERIOD_S, name="u1",
                          extras={"face_recon_max_mm": clip.max_mm})  # fmt: skip
    path = tmp_path / "u1.glb"
    gltf.write_glb(path, data)
    # container: header length, 4-byte aligned chunks, JSON then BIN
    magic, version, length = struct.unpack_from("<4sII", data)
    assert (magic, version, length) == (b"glTF", 2, len(data))
    json_len, json_type = struct.unpack_from("<I4s", data, 12)
    assert json_type == b"JSON" and json_len % 4 == 0
    doc = json.loads(data[20 : 20 + json_len])
    assert doc["asset"]["version"] == "2.0" and "copyright" not in doc["asset"]
    # pygltflib parses it, and its accessors decode to what was written
    g = pygltflib.GLTF2().load_binary(str(path))
    assert len(g.meshes[0].primitives[0].targets) == clip.targets_m.shape[0]
    assert g.animations[0].channels[0].target.path == "weights"
    loaded = gltf.load_glb_clip(path)
    assert loaded.interpolation == "LINEAR"
    assert loaded.target_names == clip.target_names
    np.testing.assert_array_equal(loaded.triangles, tri)
    np.testing.assert_allclose(loaded.rest_m, rest_mm / 1000, rtol=1e-6)
    # one key per frame at its time, and a hold key: duration = n_frames * period
    np.testing.assert_allclose(loaded.key_times_s[:n_frames], t, atol=1e-6)
    assert loaded.duration_s == pytest.approx(n_frames * PERIOD_S, abs=1e-6)
    acc = g.accessors[g.animations[0].samplers[0].input]
    assert acc.max[0] == pytest.approx(n_frames * PERIOD_S, abs=1e-6) and acc.min[0] == 0.0
    # the displacements it plays are within the reported error of the source
    shown = gltf.reconstruct_mm(loaded.targets_m, loaded.key_weights[:n_frames])
    err = np.linalg.norm(shown - d, axis=2)
    assert err.max() <= clip.max_mm + 1e-6
    assert err.max() <= 0.05
    np.testing.assert_array_equal(loaded.key_weights[-1], loaded.key_weights[-2])


def test_morph_position_accessors_declare_min_and_max(tmp_path):
    t, d = low_rank_clip(30, 12, rank=2, seed=5)
    rest_mm, tri = small_mesh(12)
    clip = gltf.pca_morph_clip(d)
    data = gltf.glb_bytes(rest_mm / 1000, tri, clip, t, period_s=PERIOD_S)
    json_len = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + json_len])
    prim = doc["meshes"][0]["primitives"][0]
    for index in [prim["attributes"]["POSITION"]] + [
        tg["POSITION"] for tg in prim["targets"]
    ]:
        acc = doc["accessors"][index]
        assert len(acc["min"]) == 3 and len(acc["max"]) == 3
    for view in doc["bufferViews"]:
        assert view["byteOffset"] % 4 == 0
    assert doc["meshes"][0]["weights"] == [0.0] * len(prim["targets"])


def test_glb_bytes_are_deterministic():
    t, d = low_rank_clip(50, 20, rank=3, seed=6)
    rest_mm, tri = small_mesh(20)
    a = gltf.glb_bytes(rest_mm / 1000, tri, gltf.pca_morph_clip(d), t, period_s=PERIOD_S)
    b = gltf.glb_bytes(rest_mm / 1000, tri, gltf.pca_morph_clip(d), t, period_s=PERIOD_S)
    assert a == b


def test_large_meshes_use_32_bit_indices(tmp_path):
    n = 70_000
    rest_mm, tri = small_mesh(n)
    clip = gltf.MorphClip(
        np.zeros((2, n, 3), np.float32), np.array([[1.0, 0.5]], np.float32),
        ("offset", "pc01"), 1, 0.0, 0.0,
    )  # fmt: skip
    path = tmp_path / "big.glb"
    gltf.write_glb(
        path, gltf.glb_bytes(rest_mm / 1000, tri, clip, np.zeros(1), period_s=0.01)
    )
    loaded = gltf.load_glb_clip(path)
    assert loaded.triangles.max() == n - 1
    np.testing.assert_array_equal(loaded.triangles, tri)
    assert loaded.duration_s == pytest.approx(0.01)


def test_refusals(tmp_path):
    with pytest.raises(CorpusError, match="finite"):
        gltf.pca_morph_clip(np.full((3, 2, 3), np.nan))
    t, d = low_rank_clip(5, 4, rank=1, seed=7)
    rest_mm, tri = small_mesh(4)
    clip = gltf.pca_morph_clip(d)
    with pytest.raises(CorpusError, match="increase"):
        gltf.glb_bytes(rest_mm, tri, clip, t[::-1], period_s=PERIOD_S)
    bad = tmp_path / "bad.glb"
    bad.write_bytes(b"not a glb at all")
    with pytest.raises(CorpusError, match=r"bad\.glb: cannot load"):
        gltf.load_glb_clip(bad)
    # a valid glTF that is not a face clip (no morph targets, no animation)
    plain = gltf.glb_bytes(rest_mm / 1000, tri, clip, t, period_s=PERIOD_S)
    doc_len = struct.unpack_from("<I", plain, 12)[0]
    doc = json.loads(plain[20 : 20 + doc_len])
    del doc["animations"]
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    binary = plain[20 + doc_len :]
    other = tmp_path / "other.glb"
    other.write_bytes(
        struct.pack("<4sII", b"glTF", 2, 20 + len(js) + len(binary))
        + struct.pack("<I4s", len(js), b"JSON")
        + js
        + binary
    )
    with pytest.raises(CorpusError, match="not a face clip"):
        gltf.load_glb_clip(other)


def brute_force_rank(d, max_error_mm, cap):
    """The smallest K whose rank-K PCA has max error <= bound, searched K by K.

    The search the module did before it had a lower bound: the same singular triplets,
    the residual formed for every K, so the chosen K must agree exactly."""
    x = d.reshape(d.shape[0], -1)
    xc = x - x.mean(axis=0)
    u, s, vt, _ = gltf._leading_svd(xc, cap)
    residual = xc.copy()
    errs = []
    for k in range(cap):
        residual -= np.outer(u[:, k] * s[k], vt[k])
        errs.append(np.sqrt((residual.reshape(d.shape) ** 2).sum(axis=2)).max())
    for k, e in enumerate(errs, start=1):
        if e <= max_error_mm:
            return k, errs
    return cap, errs


def spiky_clip(seed):
    """Low-rank motion, small noise, and one vertex with a burst the first PCs miss:
    its RMS error is far below the bound while its maximum is above it."""
    _, d = low_rank_clip(180, 40, rank=3, seed=seed, noise_mm=0.005)
    rng = np.random.default_rng(seed)
    d[60:70, 7] += rng.normal(0.0, 1.5, size=(10, 3))
    return d


def uniform_residual_clip(seed):
    """Three smooth modes plus a smaller square-wave mode that moves every vertex by
    0.05 mm, orthogonal to the smooth modes in time and in space: after three
    components the error is 0.05 mm everywhere, its maximum equals its RMS (the lower
    bound is tight)."""
    rng = np.random.default_rng(seed)
    n_frames, n_vertices = 160, 30
    t = np.arange(n_frames) * PERIOD_S
    square = np.where((np.arange(n_frames) // 16) % 2 == 0, 1.0, -1.0)  # mean 0
    basis = [np.ones(n_frames) / np.sqrt(n_frames), square / np.sqrt(n_frames)]
    drive = []
    for k in range(3):
        w = np.sin(2 * np.pi * (1 + k) * t + rng.uniform(0, 6))
        for b in basis:
            w = w - (w @ b) * b
        basis.append(w / np.linalg.norm(w))
        drive.append(w)
    direction = rng.normal(size=(n_vertices, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    c = (0.05 * direction).ravel()
    modes = rng.normal(0.0, 2.0, size=(3, n_vertices * 3))
    modes -= np.outer(modes @ c, c) / (c @ c)
    x = np.array(drive).T @ modes + np.outer(square, c)
    return (x + rng.normal(0.0, 0.5, n_vertices * 3)).reshape(n_frames, n_vertices, 3)


@pytest.mark.parametrize(
    "d",
    [
        low_rank_clip(200, 60, rank=4, seed=1)[1],
        low_rank_clip(150, 40, rank=3, seed=2, noise_mm=0.2)[1],
        low_rank_clip(120, 30, rank=6, seed=8, noise_mm=0.01)[1],
        spiky_clip(9),
        uniform_residual_clip(11),
    ],
    ids=["exact-rank", "noisy", "rank6-small-noise", "spike", "uniform-residual"],
)
def test_rank_choice_equals_a_search_over_every_k(d):
    """The RMS lower bound only skips K that a K-by-K search would refuse too.

    Bounds are put half-way between successive errors of the search and just above
    each (the errors of an exactly low-rank clip beyond its rank are rounding noise,
    and get bounds too), exactly at each, plus one below and one above every error."""
    cap = 10
    _, errs = brute_force_rank(d, np.inf, cap)
    levels = np.unique(errs)
    bounds = [levels[0] * 0.5, levels[-1] * 2.0, *((levels[:-1] + levels[1:]) / 2)]
    bounds += list(levels * (1 + 1e-3))
    bounds += list(levels)  # ties: the error equals the bound to the last bit
    for bound in bounds:
        expected, _ = brute_force_rank(d, bound, cap)
        clip = gltf.pca_morph_clip(d, max_error_mm=bound, max_components=cap)
        assert clip.n_components == expected, bound
        err = np.linalg.norm(clip.displacements_mm() - d, axis=2)
        assert clip.max_mm == pytest.approx(err.max(), rel=1e-9, abs=1e-12)
        if expected < cap:
            # float32 storage of ~10 mm values adds about a micrometre to the bound
            assert clip.max_mm <= bound + 1e-5


def test_rank_choice_near_full_rank_equals_a_search_over_every_k():
    """Full-rank noise, as measured markers have: K near n_frames, most K refused by
    their maximum after the RMS bound has let them through (the witness and full-check
    path). Bounds at the search's own errors for a spread of K (ties to the last bit),
    half-way between, and just above."""
    _, d = low_rank_clip(90, 40, rank=4, seed=21, noise_mm=0.2)
    cap = 89
    _, errs = brute_force_rank(d, np.inf, cap)
    errs = np.array(errs)
    picks = errs[[20, 40, 55, 60, 70, 80, 86]]
    mids = (errs[[30, 50, 65, 75]] + errs[[31, 51, 66, 76]]) / 2
    chosen = set()
    for bound in [*picks, *mids, *(picks * (1 + 1e-9)), errs.min() * 0.5]:
        within = np.flatnonzero(errs <= bound)  # the search's verdict for every K
        expected = int(within[0]) + 1 if within.size else cap
        clip = gltf.pca_morph_clip(d, max_error_mm=bound, max_components=cap)
        assert clip.n_components == expected, bound
        chosen.add(expected)
    assert len(chosen) >= 6  # K spread out, the cap among them


def test_noise_above_the_bound_reaches_the_cap_with_optimal_error():
    """Real markers: 0.2 mm noise, a 0.1 mm bound; every K fails, the cap is kept, and
    its error is that of the optimal rank-K approximation (numpy's full SVD)."""
    _, d = low_rank_clip(300, 80, rank=5, seed=10, noise_mm=0.2)
    clip = gltf.pca_morph_clip(d, max_error_mm=0.1, max_components=16)
    assert clip.n_components == 16
    x = d.reshape(d.shape[0], -1)
    xc = x - x.mean(axis=0)
    u, s, vt = np.linalg.svd(xc, full_matrices=False)
    best = np.linalg.norm((xc - (u[:, :16] * s[:16]) @ vt[:16]).reshape(d.shape), axis=2)
    best_rms = np.sqrt((best**2).mean())
    # the stored float32 targets/weights add well under a micrometre
    assert clip.rms_mm == pytest.approx(best_rms, abs=1e-6)
    assert clip.max_mm == pytest.approx(best.max(), abs=1e-5)


def test_sequential_residual_is_the_rank_one_updates_bit_for_bit():
    """The residual at chosen entries, formed in blocks of entries by a running
    difference, is the K-by-K search's ``r -= a_i·vt_i`` loop to the last bit."""
    rng = np.random.default_rng(31)
    n_frames, n_vertices, k = 60, 400, 50
    xc = rng.normal(0.0, 3.0, (n_frames, 3 * n_vertices))
    a = np.asfortranarray(rng.normal(0.0, 2.0, (n_frames, k)))
    vt = rng.normal(0.0, 0.1, (k, 3 * n_vertices))
    frames = rng.integers(0, n_frames, 3000)
    vertices = rng.integers(0, n_vertices, 3000)
    cols = 3 * vertices[:, None] + np.arange(3)
    for rank in (0, 1, 17, k):
        expected = xc[frames[:, None], cols]
        for i in range(rank):
            expected -= a[frames, i][:, None] * vt[i, cols]
        got = gltf._sequential(xc, a, vt, frames, vertices, rank)
        assert np.array_equal(got, expected), rank
    assert gltf._SEQUENTIAL_ENTRIES // k < 3000  # more than one block of entries


def test_witnesses_pass_at_the_first_rank_none_of_them_exceeds():
    """Against the per-rank loop: the first rank >= k where every witness is within
    the bound, its residual bit for bit, and cap + 1 when none is."""
    rng = np.random.default_rng(32)
    n_frames, n_vertices, cap = 40, 50, 120
    a = rng.normal(0.0, 1.0, (n_frames, cap)) / np.arange(1, cap + 1)
    vt = rng.normal(0.0, 1.0, (cap, 3 * n_vertices))
    xc = a @ vt
    wf = rng.integers(0, n_frames, 30)
    wc = 3 * rng.integers(0, n_vertices, 30)[:, None] + np.arange(3)
    at = 5
    wr0 = xc[wf[:, None], wc]
    for i in range(at):
        wr0 -= a[wf, i][:, None] * vt[i, wc]
    residuals, r = {}, wr0.copy()
    for i in range(at, cap):
        r -= a[wf, i][:, None] * vt[i, wc]
        residuals[i + 1] = (r.copy(), np.sqrt((r**2).sum(axis=1)).max())
    for bound in (np.inf, 0.5, 0.2, 0.05, 0.0):
        for k in (at + 1, at + 40):
            within = [rk for rk in range(k, cap + 1) if residuals[rk][1] <= bound]
            rank, wr = gltf._witnesses_pass(a, vt, wf, wc, wr0.copy(), at, k, bound)
            if within:
                assert rank == within[0], (bound, k)
                assert np.array_equal(wr, residuals[rank][0])
            else:
                assert rank == cap + 1
                assert np.array_equal(wr, residuals[cap][0])


def test_target_bounds_equal_each_targets_own_to_the_sign_of_zero():
    """The accessors' min/max of all targets at once: the values of a per-column
    search, and where a bound is zero, the zero (+0 or -0) of one target's own
    ``min(axis=0)``/``max(axis=0)``, as the writer did target by target."""
    rng = np.random.default_rng(33)
    targets = rng.normal(0.0, 1e-3, (40, 25, 3)).astype(np.float32)
    targets[3] = np.abs(targets[3])
    targets[3, ::2, 1] = 0.0
    targets[3, 1::2, 1] = -0.0  # min of column 1 is a zero of either sign
    targets[7] = -np.abs(targets[7])
    targets[7, :5, 2] = -0.0
    targets[7, 5:10, 2] = 0.0
    targets[9] = 0.0
    got = gltf._target_bounds(targets)
    for t, (lo, hi) in zip(targets, got, strict=True):
        cols = [[float(v) for v in t[:, c]] for c in range(3)]
        assert lo == [min(c) for c in cols] and hi == [max(c) for c in cols]
        own_lo, own_hi = t.min(axis=0), t.max(axis=0)
        assert np.signbit(lo).tolist() == np.signbit(own_lo).tolist()
        assert np.signbit(hi).tolist() == np.signbit(own_hi).tolist()
