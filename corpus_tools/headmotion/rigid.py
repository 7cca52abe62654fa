"""Rigid (Kabsch/Umeyama) and 12-parameter affine fits, batched over mocap frames.

Read first: :func:`fit_frames` (fit every frame of a take, refuse the frames whose
visible references cannot pin the head down), then :func:`fit_rigid`. Every function
works on stacks of frames (``(n_frames, n_refs, 3)``, mm) with a boolean ``mask``
``(n_frames, n_refs)`` of the references each frame may use (NaN is never used). A
transform is a pair ``(linear, translation_mm)`` acting as ``y = linear @ x + t``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from corpus_tools.checks import check_option

__all__ = [
    "METHODS",
    "MIN_REFS",
    "REASONS",
    "FrameFit",
    "apply_transform",
    "compose",
    "count_reasons",
    "fit_affine",
    "fit_frames",
    "fit_rigid",
    "invert",
    "nearest_rotation",
    "quaternion_wxyz",
    "reference_conditioning",
    "smooth_transforms",
]

Method = Literal["rigid", "affine"]
METHODS: tuple[str, ...] = ("rigid", "affine")

MIN_REFS: dict[str, int] = {"rigid": 3, "affine": 4}
"""Fewest references each method can fit at all."""

REASONS: tuple[str, ...] = ("ok", "too_few_refs", "ill_conditioned", "residual_too_high")
"""Per-frame fit status codes (index = code): why a frame is invalid."""

OK, TOO_FEW, ILL_CONDITIONED, RESIDUAL_TOO_HIGH = range(4)


def _masked(
    points: np.ndarray, mask: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Zero-filled points, float weights and the effective boolean mask.

    ``points`` (F, N, 3); ``mask`` (F, N) or None. A point with any NaN coordinate is
    excluded whatever the mask says.
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 3 or points.shape[-1] != 3:
        raise ValueError(
            f"points must have shape (n_frames, n_refs, 3), got {points.shape}"
        )
    finite = np.isfinite(points).all(axis=-1)
    use = finite if mask is None else finite & np.asarray(mask, dtype=bool)
    filled = np.where(use[..., None], points, 0.0)
    return filled, use.astype(np.float64), use


def _broadcast_dst(dst: np.ndarray, n_frames: int) -> np.ndarray:
    dst = np.asarray(dst, dtype=np.float64)
    if dst.ndim == 2:
        dst = np.broadcast_to(dst, (n_frames, *dst.shape))
    return dst


def _centre(
    filled: np.ndarray, weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted centroids (F, 3), centred points (F, N, 3, zero where unused), counts."""
    count = weights.sum(axis=1)
    safe = np.maximum(count, 1.0)
    centroid = (weights[:, None, :] @ filled)[:, 0, :] / safe[:, None]
    centred = (filled - centroid[:, None, :]) * weights[..., None]
    return centroid, centred, count


def reference_conditioning(
    points: np.ndarray, mask: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Count and spread of the usable references in every frame.

    Parameters
    ----------
    points
        ``(n_frames, n_refs, 3)`` mm; NaN = not visible.
    mask
        ``(n_frames, n_refs)`` bool, optional: references allowed in each frame.

    Returns
    -------
    n_refs
        ``(n_frames,)`` int: usable references.
    singular_mm
        ``(n_frames, 3)`` singular values of the centred usable references, mm,
        descending (``s1 >= s2 >= s3``). ``s2 ~ 0``: collinear; ``s3 ~ 0``: coplanar.

    Notes
    -----
    The singular values measure how well the configuration pins a transform down: the
    rotation about the weakest axis is determined to about ``noise_mm / s`` radians.
    :func:`fit_frames` therefore refuses frames whose ``s2`` (rigid: the references
    must span a plane) or ``s3`` (affine: they must span space) is below a bound; such
    frames are invalid, never guessed. Computed as the square roots of the
    eigenvalues of the 3x3 scatter matrix of the centred references.
    """
    filled, weights, _ = _masked(points, mask)
    _, centred, count = _centre(filled, weights)
    scatter = np.swapaxes(centred, -1, -2) @ centred
    eig = np.linalg.eigvalsh(scatter)  # ascending
    singular = np.sqrt(np.clip(eig, 0.0, None))[:, ::-1]
    return count.astype(np.int64), singular


def fit_rigid(
    src: np.ndarray, dst: np.ndarray, mask: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rotation and translation carrying ``src`` onto ``dst``, per frame.

    Minimises ``sum_i |R @ src_i + t - dst_i|^2`` over proper rotations
    (``det R = +1``) and translations; no scale is fitted (the head does not change
    size).

    Parameters
    ----------
    src
        ``(n_frames, n_refs, 3)`` mm (the frame's references); NaN = not visible.
    dst
        ``(n_refs, 3)`` or ``(n_frames, n_refs, 3)`` mm (their reference pose).
    mask
        ``(n_frames, n_refs)`` bool, optional: references to use in each frame.

    Returns
    -------
    rotation
        ``(n_frames, 3, 3)``.
    translation_mm
        ``(n_frames, 3)``. Frames with fewer than 3 usable references get a
        meaningless result; check :func:`reference_conditioning` (or use
        :func:`fit_frames`, which does).

    Notes
    -----
    Kabsch's method: centre both point sets on their (masked) centroids, form the
    cross-covariance ``H = sum_i src_c,i dst_c,i^T`` and take its SVD ``H = U S V^T``;
    the best orthogonal matrix is ``V U^T``. When that is a reflection
    (``det(V U^T) < 0``, possible with noisy, nearly planar references) Umeyama's
    correction flips the sign of the last singular direction,
    ``R = V diag(1, 1, det(V U^T)) U^T``, which is the best proper rotation. Then
    ``t = mean(dst) - R mean(src)``. All frames are solved with one batched SVD.

    References
    ----------
    .. [1] W. Kabsch, "A solution for the best rotation to relate two sets of
       vectors", Acta Crystallographica A 32(5), 922-923, 1976.
    .. [2] S. Umeyama, "Least-squares estimation of transformation parameters
       between two point patterns", IEEE Trans. PAMI 13(4), 376-380, 1991.

    Examples
    --------
    Four references turned 90 degrees about z and moved 10 mm along x:

    >>> import numpy as np
    >>> dst = np.array([[0.0, 0, 0], [50, 0, 0], [0, 40, 0], [0, 0, 30]])
    >>> turn = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    >>> src = dst @ turn.T + [10.0, 0, 0]
    >>> rotation, t = fit_rigid(src[None], dst)
    >>> np.round(rotation[0] @ turn, 9) + 0.0  # R undoes the turn
    array([[1., 0., 0.],
           [0., 1., 0.],
           [0., 0., 1.]])
    >>> np.round(t[0], 9) + 0.0  # t = -R @ [10, 0, 0]
    array([ 0., 10.,  0.])
    """
    filled, weights, _ = _masked(src, mask)
    n_frames = filled.shape[0]
    dst_b = _broadcast_dst(dst, n_frames)
    src_c, src_centred, _ = _centre(filled, weights)
    dst_c, dst_centred, _ = _centre(np.where(weights[..., None] > 0, dst_b, 0.0), weights)
    cov = np.swapaxes(src_centred, -1, -2) @ dst_centred  # sum src_c dst_c^T
    u, _, vt = np.linalg.svd(cov)
    v = np.swapaxes(vt, -1, -2)
    ut = np.swapaxes(u, -1, -2)
    sign = np.sign(np.linalg.det(v @ ut))
    sign[sign == 0] = 1.0
    d = np.ones((n_frames, 3))
    d[:, 2] = sign
    rotation = (v * d[:, None, :]) @ ut
    translation = dst_c - (rotation @ src_c[..., None])[..., 0]
    return rotation, translation


def fit_affine(
    src: np.ndarray, dst: np.ndarray, mask: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares 12-parameter affine transform carrying ``src`` onto ``dst``, per frame.

    Parameters and returns as :func:`fit_rigid` (``linear`` is a general 3x3 matrix).
    Frames with fewer than 4 usable or coplanar references get a minimum-norm,
    meaningless result; check :func:`reference_conditioning`.

    Notes
    -----
    The head-motion removal of the ATR corpus [1]_: minimise
    ``sum_i |A @ src_i + b - dst_i|^2`` over all 3x3 ``A`` and ``b``. With both sets
    centred, ``src_c @ A^T = dst_c`` is solved by the SVD pseudo-inverse,
    ``A^T = pinv(src_c) @ dst_c``, then ``b = mean(dst) - A mean(src)``. It needs four
    non-coplanar references and absorbs shear, so with near-coplanar references (the
    four forehead markers are exactly coplanar) or an occluded one it degrades badly;
    :func:`fit_rigid` is the default.

    References
    ----------
    .. [1] T. Yotsukura, S. Morishima, S. Nakamura, "Construction of audio-visual
       speech corpus using motion capture system" (モーションキャプチャシステムを用いた
       マルチモーダル音声コーパスの構築), ATR, 2004 (``shared/reference/``).
    """
    filled, weights, _ = _masked(src, mask)
    n_frames = filled.shape[0]
    dst_b = _broadcast_dst(dst, n_frames)
    src_c, src_centred, _ = _centre(filled, weights)
    dst_c, dst_centred, _ = _centre(np.where(weights[..., None] > 0, dst_b, 0.0), weights)
    # src_centred @ A^T = dst_centred  ->  A^T = pinv(src_centred) @ dst_centred
    linear_t = np.linalg.pinv(src_centred, rcond=1e-12) @ dst_centred
    linear = np.swapaxes(linear_t, -1, -2)
    translation = dst_c - (linear @ src_c[..., None])[..., 0]
    return linear, translation


def apply_transform(
    linear: np.ndarray, translation_mm: np.ndarray, points: np.ndarray
) -> np.ndarray:
    """``linear @ p + translation`` for every point of every frame.

    ``linear`` (F, 3, 3) or (3, 3), ``translation_mm`` (F, 3) or (3,), ``points``
    (F, M, 3) or (M, 3) mm; returns (F, M, 3) (NaN stays NaN).
    """
    return (
        np.asarray(points) @ np.swapaxes(linear, -1, -2)
        + np.asarray(translation_mm)[..., None, :]
    )


def invert(linear: np.ndarray, translation_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse transform: ``x = L^-1 @ (y - t)``. Shapes (..., 3, 3), (..., 3)."""
    inv = np.linalg.inv(linear)
    return inv, -(inv @ np.asarray(translation_mm)[..., None])[..., 0]


def compose(
    outer: tuple[np.ndarray, np.ndarray], inner: tuple[np.ndarray, np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """``outer(inner(x))`` as one transform (broadcasting over leading axes)."""
    lo, to = outer
    li, ti = inner
    return lo @ li, (lo @ np.asarray(ti)[..., None])[..., 0] + to


def nearest_rotation(linear: np.ndarray) -> np.ndarray:
    """Closest proper rotation to each 3x3 matrix (polar decomposition, Frobenius norm).

    Used to project smoothed rotations back onto SO(3) and to report the rotation part
    of an affine head pose.
    """
    u, _, vt = np.linalg.svd(linear)
    sign = np.sign(np.linalg.det(u @ vt))
    sign = np.where(sign == 0, 1.0, sign)
    d = np.ones((*linear.shape[:-2], 3))
    d[..., 2] = sign
    return (u * d[..., None, :]) @ vt


def quaternion_wxyz(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(F, 4)``, ``w, x, y, z`` with ``w >= 0``, of rotations (F, 3, 3).

    Non-finite rotations give NaN rows.
    """
    rotation = np.asarray(rotation, dtype=np.float64)
    out = np.full((*rotation.shape[:-2], 4), np.nan)
    ok = np.isfinite(rotation).all(axis=(-1, -2))
    if ok.any():
        from scipy.spatial.transform import Rotation  # imported when used (start-up)

        xyzw = Rotation.from_matrix(rotation[ok]).as_quat(canonical=False)
        wxyz = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1)
        wxyz *= np.where(wxyz[:, :1] < 0, -1.0, 1.0)
        out[ok] = wxyz
    return out


def _residual_rms(
    linear: np.ndarray,
    translation: np.ndarray,
    src: np.ndarray,
    dst: np.ndarray,
    weights: np.ndarray,
) -> np.ndarray:
    mapped = apply_transform(linear, translation, src)
    sq = ((mapped - dst) ** 2).sum(axis=-1) * weights
    count = weights.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.sqrt(sq.sum(axis=1) / count)


@dataclass(frozen=True)
class FrameFit:
    """Per-frame fits of the references onto their reference pose.

    Attributes
    ----------
    linear
        ``(n_frames, 3, 3)``: rotation (rigid) or general matrix (affine); NaN where
        invalid.
    translation_mm
        ``(n_frames, 3)`` mm; NaN where invalid. ``dst ~ linear @ src + translation``.
    rms_mm
        ``(n_frames,)`` RMS distance between the mapped visible references and their
        reference pose, mm (NaN where invalid).
    n_refs
        ``(n_frames,)`` usable references.
    singular_mm
        ``(n_frames, 3)`` conditioning (see :func:`reference_conditioning`).
    reason
        ``(n_frames,)`` int8 codes into :data:`REASONS` (0 = valid).
    """

    linear: np.ndarray
    translation_mm: np.ndarray
    rms_mm: np.ndarray
    n_refs: np.ndarray
    singular_mm: np.ndarray
    reason: np.ndarray

    @property
    def valid(self) -> np.ndarray:
        """``(n_frames,)`` bool: the fit is usable."""
        return self.reason == OK

    def reason_counts(self) -> dict[str, int]:
        """``{reason: n_frames}`` for the invalid frames, sorted by reason name."""
        return count_reasons(self.reason)


def count_reasons(reason: np.ndarray) -> dict[str, int]:
    """``{reason: n_frames}`` of the invalid codes in ``reason``, sorted by name."""
    counts = np.bincount(np.asarray(reason, dtype=np.int64), minlength=len(REASONS))
    return {
        REASONS[i]: int(counts[i])
        for i in sorted(range(1, len(REASONS)), key=REASONS.__getitem__)
        if counts[i]
    }


def fit_frames(
    src: np.ndarray,
    dst: np.ndarray,
    *,
    method: Method = "rigid",
    mask: np.ndarray | None = None,
    min_refs: int | None = None,
    min_singular_mm: float = 5.0,
    max_rms_mm: float | None = None,
) -> FrameFit:
    """Fit every frame, refusing the frames whose references cannot pin the head down.

    Two models: ``"rigid"`` (:func:`fit_rigid`, rotation + translation, at least three
    non-collinear references) and ``"affine"`` (:func:`fit_affine`, the ATR 2004
    12-parameter fit, at least four non-coplanar references). A frame is invalid
    (NaN, with its reason in ``reason``) with too few references, an ill-conditioned
    configuration (:func:`reference_conditioning`) or, if asked, a residual too high.

    Parameters
    ----------
    src
        ``(n_frames, n_refs, 3)`` mm, the frame's references; NaN = occluded.
    dst
        ``(n_refs, 3)`` mm, the references' reference pose.
    method
        ``"rigid"`` or ``"affine"``.
    mask
        ``(n_frames, n_refs)`` bool, optional extra exclusion.
    min_refs
        Fewest usable references (default and lower limit: 3 rigid, 4 affine).
    min_singular_mm
        Bound on ``s2`` (rigid) or ``s3`` (affine) of the centred usable references, mm.
    max_rms_mm
        If given, a frame whose fit residual exceeds it (a swapped label, a loose
        marker) is invalid.

    Returns
    -------
    FrameFit
    """
    check_option("rigid-fit method", method, METHODS)
    floor = MIN_REFS[method]
    min_refs = floor if min_refs is None else int(min_refs)
    if min_refs < floor:
        raise ValueError(f"min_refs must be at least {floor} for a {method} fit")
    filled, weights, use = _masked(src, mask)
    n_refs, singular = reference_conditioning(filled, use)
    axis = 1 if method == "rigid" else 2
    reason = np.full(filled.shape[0], OK, dtype=np.int8)
    reason[singular[:, axis] < min_singular_mm] = ILL_CONDITIONED
    reason[n_refs < min_refs] = TOO_FEW
    fit = fit_rigid if method == "rigid" else fit_affine
    linear, translation = fit(filled, dst, use)
    dst_b = _broadcast_dst(dst, filled.shape[0])
    rms = _residual_rms(linear, translation, filled, dst_b, weights)
    if max_rms_mm is not None:
        reason[(reason == OK) & ~(rms <= max_rms_mm)] = RESIDUAL_TOO_HIGH
    bad = reason != OK
    linear[bad] = np.nan
    translation[bad] = np.nan
    rms[bad] = np.nan
    return FrameFit(linear, translation, rms, n_refs, singular, reason)


def _local_quadratic(values: np.ndarray, weights: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian-weighted local quadratic regression along axis 0.

    ``values`` (F, K), ``weights`` (F,) in {0, 1}. Returns the fitted value at every
    frame (NaN where the local system is singular: fewer than ~5 weighted frames).
    """
    radius = max(1, int(np.ceil(4.0 * sigma)))
    k = np.arange(-radius, radius + 1, dtype=np.float64)
    kernel = np.exp(-0.5 * (k / sigma) ** 2)
    vals = np.where(weights[:, None] > 0, values, 0.0)
    from scipy import ndimage  # imported when used (facemap loads this module, not this)

    def corr(x: np.ndarray, power: int) -> np.ndarray:
        # sum_k K(k) k^power x[f + k]
        return ndimage.correlate1d(x, kernel * k**power, axis=0, mode="constant", cval=0.0)

    s = [corr(weights, p) for p in range(5)]
    b = [corr(vals * weights[:, None], p) for p in range(3)]
    m = np.stack(
        [np.stack([s[i + j] for j in range(3)], axis=-1) for i in range(3)], axis=-2
    )  # (F, 3, 3)
    rhs = np.stack(b, axis=1)  # (F, 3, K)
    det = np.linalg.det(m)
    scale = s[0] * s[2] * s[4]
    ok = np.abs(det) > 1e-6 * np.maximum(scale, 1e-300)
    out = np.full(values.shape, np.nan)
    if ok.any():
        coef = np.linalg.solve(m[ok], rhs[ok])
        out[ok] = coef[:, 0, :]
    return out


def smooth_transforms(
    linear: np.ndarray,
    translation_mm: np.ndarray,
    valid: np.ndarray,
    sigma_frames: float,
    *,
    rotation: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Smooth a pose trajectory in time (Gaussian-weighted local quadratic regression).

    Why: with 0.2 mm marker noise and 8 references, a single-frame rigid fit determines
    the head rotation only to about 0.17 degree RMS (the Cramer-Rao floor of the
    configuration); the head is a massive body whose motion is smooth at 120 Hz, so a
    short local fit in time removes most of that jitter without lagging the motion
    (a local quadratic has no delay and follows constant acceleration exactly). Only
    valid frames are used and only valid frames are returned; invalid stretches are not
    bridged, and a frame whose neighbourhood holds too few valid frames keeps its
    single-frame estimate.

    Parameters
    ----------
    linear, translation_mm
        ``(F, 3, 3)`` and ``(F, 3)``: a pose per frame (best expressed so that the
        translation is a point near the references, e.g. head frame to lab).
    valid
        ``(F,)`` bool.
    sigma_frames
        Gaussian width in frames (0 = no smoothing).
    rotation
        Project the smoothed linear part back onto SO(3) (rigid poses).

    Returns
    -------
    linear, translation_mm
        Smoothed copies (NaN where ``valid`` is false).
    """
    linear = np.array(linear, dtype=np.float64)
    translation = np.array(translation_mm, dtype=np.float64)
    valid = np.asarray(valid, dtype=bool)
    if sigma_frames <= 0 or not valid.any():
        return linear, translation
    n = linear.shape[0]
    params = np.concatenate([linear.reshape(n, 9), translation], axis=1)
    smooth = _local_quadratic(params, valid.astype(np.float64), float(sigma_frames))
    keep = ~np.isfinite(smooth).all(axis=1) & valid
    smooth[keep] = params[keep]
    smooth[~valid] = np.nan
    out_linear = smooth[:, :9].reshape(n, 3, 3)
    if rotation:
        out_linear[valid] = nearest_rotation(out_linear[valid])
    return out_linear, smooth[:, 9:]
