"""Tests for corpus_tools.rigid: fits against independent implementations, conditioning.

Independent references: ``scipy.spatial.transform.Rotation.align_vectors`` (rigid),
``numpy.linalg.lstsq`` per frame (affine), ``scipy.linalg.polar`` (nearest rotation).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import polar
from scipy.spatial.transform import Rotation

from corpus_tools.headmotion import rigid


def _random_case(rng: np.random.Generator, n_frames: int, n_refs: int, noise: float = 0.2):
    src = rng.normal(0.0, 40.0, size=(n_frames, n_refs, 3)) + rng.normal(
        0, 500, (n_frames, 1, 3)
    )
    rot = Rotation.random(n_frames, random_state=rng).as_matrix()
    t = rng.normal(0.0, 800.0, size=(n_frames, 3))
    dst = np.einsum("fij,fnj->fni", rot, src) + t[:, None, :]
    dst += rng.normal(0.0, noise, size=dst.shape)
    mask = rng.random((n_frames, n_refs)) < 0.8
    mask[:, :3] = True
    return src, dst, mask


def _scipy_fit(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    r, _ = Rotation.align_vectors(dst - cd, src - cs)
    mat = r.as_matrix()
    return mat, cd - mat @ cs


def test_rigid_matches_scipy_align_vectors_on_random_cases() -> None:
    rng = np.random.default_rng(0)
    for n_refs in (3, 4, 8, 12):
        src, dst, mask = _random_case(rng, 200, n_refs)
        rot, t = rigid.fit_rigid(src, dst, mask)
        for f in range(src.shape[0]):
            ref_rot, ref_t = _scipy_fit(src[f, mask[f]], dst[f, mask[f]])
            np.testing.assert_allclose(rot[f], ref_rot, atol=1e-6, rtol=0)
            np.testing.assert_allclose(t[f], ref_t, atol=1e-6, rtol=0)
        np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-12)


def test_reflections_are_rejected() -> None:
    """Mirrored points: the best orthogonal map is a reflection; we return a rotation."""
    rng = np.random.default_rng(1)
    src = rng.normal(0.0, 40.0, size=(100, 6, 3))
    mirror = np.diag([-1.0, 1.0, 1.0])
    rot_true = Rotation.random(100, random_state=rng).as_matrix()
    dst = np.einsum("fij,jk,fnk->fni", rot_true, mirror, src) + rng.normal(
        0, 0.2, src.shape
    )
    rot, t = rigid.fit_rigid(src, dst)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-12)
    for f in range(100):
        ref_rot, ref_t = _scipy_fit(src[f], dst[f])
        np.testing.assert_allclose(rot[f], ref_rot, atol=1e-6, rtol=0)
        np.testing.assert_allclose(t[f], ref_t, atol=1e-6, rtol=0)
    # the unconstrained orthogonal (Procrustes) optimum would have det -1 here
    h = np.einsum(
        "fni,fnj->fij", src - src.mean(1, keepdims=True), dst - dst.mean(1, keepdims=True)
    )
    u, _, vt = np.linalg.svd(h)
    assert (np.linalg.det(np.swapaxes(vt, 1, 2) @ np.swapaxes(u, 1, 2)) < 0).all()


def test_rigid_recovers_exact_motion_and_ignores_nan() -> None:
    rng = np.random.default_rng(2)
    src, dst, mask = _random_case(rng, 50, 8, noise=0.0)
    src = src.copy()
    src[~mask] = np.nan  # hidden references: NaN, whatever the mask says
    rot, t = rigid.fit_rigid(src, dst)
    mapped = rigid.apply_transform(rot, t, np.nan_to_num(src))
    np.testing.assert_allclose(mapped[mask], dst[mask], atol=1e-8)


def test_affine_matches_lstsq_and_recovers_an_affine_map() -> None:
    rng = np.random.default_rng(3)
    src, dst, mask = _random_case(rng, 60, 8)
    mask[:, :4] = True
    lin, t = rigid.fit_affine(src, dst, mask)
    for f in range(src.shape[0]):
        a = np.c_[src[f, mask[f]], np.ones(mask[f].sum())]
        sol, *_ = np.linalg.lstsq(a, dst[f, mask[f]], rcond=None)
        np.testing.assert_allclose(lin[f], sol[:3].T, atol=1e-8)
        np.testing.assert_allclose(t[f], sol[3], atol=1e-6)
    # an exact affine map (shear + scale) is recovered
    true_lin = np.eye(3) + rng.normal(0, 0.1, (3, 3))
    exact = src @ true_lin.T + np.array([1.0, -2.0, 3.0])
    lin, t = rigid.fit_affine(src, exact)
    np.testing.assert_allclose(lin, np.broadcast_to(true_lin, lin.shape), atol=1e-9)


def test_conditioning_and_frame_reasons() -> None:
    rng = np.random.default_rng(4)
    base = rng.normal(0.0, 40.0, size=(6, 3))
    frames = np.repeat(base[None], 5, axis=0).copy()
    frames[1, 2:] = np.nan  # two references: too few
    line = np.outer(np.linspace(-50, 50, 6), [1.0, 2.0, 0.5])
    frames[2] = line + rng.normal(0, 0.01, (6, 3))  # collinear
    plane = np.c_[rng.normal(0, 40, (6, 2)), np.zeros(6)]
    frames[3] = plane  # coplanar: fine for rigid, not for affine
    frames[4, 3:] = np.nan  # three well-spread references
    n, singular = rigid.reference_conditioning(frames)
    assert n.tolist() == [6, 2, 6, 6, 3]
    assert singular[2, 1] < 0.1 and singular[3, 2] < 1e-9
    assert (np.diff(singular, axis=1) <= 0).all()

    fit = rigid.fit_frames(frames, base)
    assert [rigid.REASONS[r] for r in fit.reason] == [
        "ok", "too_few_refs", "ill_conditioned", "ok", "ok",
    ]  # fmt: skip
    assert np.isnan(fit.linear[1]).all() and np.isnan(fit.rms_mm[2])
    fit = rigid.fit_frames(frames, base, method="affine")
    assert [rigid.REASONS[r] for r in fit.reason] == [
        "ok", "too_few_refs", "ill_conditioned", "ill_conditioned", "too_few_refs",
    ]  # fmt: skip
    assert fit.reason_counts() == {"ill_conditioned": 2, "too_few_refs": 2}
    with pytest.raises(ValueError, match="at least 4"):
        rigid.fit_frames(frames, base, method="affine", min_refs=3)


def test_residual_bound_catches_a_swapped_label() -> None:
    rng = np.random.default_rng(5)
    base = rng.normal(0.0, 40.0, size=(8, 3))
    frames = np.repeat(base[None], 3, axis=0) + rng.normal(0, 0.2, (3, 8, 3))
    frames[1, [0, 1]] = frames[1, [1, 0]]
    fit = rigid.fit_frames(frames, base, max_rms_mm=2.0)
    assert fit.valid.tolist() == [True, False, True]
    assert rigid.REASONS[fit.reason[1]] == "residual_too_high"
    assert (fit.rms_mm[[0, 2]] < 0.4).all()


def test_quaternions_nearest_rotation_invert_compose() -> None:
    rng = np.random.default_rng(6)
    rot = Rotation.random(50, random_state=rng)
    mats = rot.as_matrix()
    q = rigid.quaternion_wxyz(np.concatenate([mats, np.full((1, 3, 3), np.nan)]))
    assert np.isnan(q[-1]).all()
    q = q[:-1]
    assert (q[:, 0] >= 0).all()
    np.testing.assert_allclose(
        Rotation.from_quat(q, scalar_first=True).as_matrix(), mats, atol=1e-12
    )

    noisy = mats + rng.normal(0, 0.05, mats.shape)
    near = rigid.nearest_rotation(noisy)
    for f in range(50):
        u, _ = polar(noisy[f])
        np.testing.assert_allclose(near[f], u, atol=1e-10)

    t = rng.normal(0, 100, (50, 3))
    inv = rigid.invert(mats, t)
    lin, tt = rigid.compose(inv, (mats, t))
    np.testing.assert_allclose(lin, np.broadcast_to(np.eye(3), lin.shape), atol=1e-12)
    np.testing.assert_allclose(tt, 0.0, atol=1e-9)


def test_smoothing_keeps_quadratic_motion_and_reduces_noise() -> None:
    rng = np.random.default_rng(7)
    n = 600
    k = np.arange(n, dtype=np.float64)
    # constant angular acceleration about a fixed axis, and a quadratic translation
    angle = 1e-4 * k + 2e-6 * k**2
    axis = np.array([0.3, 0.9, 0.1]) / np.linalg.norm([0.3, 0.9, 0.1])
    rot = Rotation.from_rotvec(angle[:, None] * axis).as_matrix()
    trans = np.c_[0.5 * k, -0.01 * k**2, 3.0 + 0 * k]
    valid = np.ones(n, dtype=bool)
    valid[300:310] = False
    lin_s, t_s = rigid.smooth_transforms(rot, trans, valid, 2.4)
    np.testing.assert_allclose(t_s[valid], trans[valid], atol=1e-8)
    assert np.isnan(t_s[~valid]).all()
    err = Rotation.from_matrix(
        np.einsum("fji,fjk->fik", rot[valid], lin_s[valid])
    ).magnitude()
    assert err.max() < 1e-6  # rotation matrices are not quadratic in time, nearly so here

    noise = rng.normal(0.0, 1.0, trans.shape)
    _, t_n = rigid.smooth_transforms(rot, trans + noise, valid, 2.4)
    ratio = np.std(t_n[valid] - trans[valid]) / np.std(noise[valid])
    assert 0.3 < ratio < 0.55, ratio
    # sigma 0: unchanged; a frame alone between invalid ones keeps its own estimate
    same = rigid.smooth_transforms(rot, trans, valid, 0.0)
    np.testing.assert_array_equal(same[1], trans)
    lonely = np.zeros(n, dtype=bool)
    lonely[[10, 200]] = True
    _, t_l = rigid.smooth_transforms(rot, trans + noise, lonely, 2.4)
    np.testing.assert_array_equal(t_l[lonely], (trans + noise)[lonely])
