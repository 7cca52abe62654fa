"""A face clip as binary glTF 2.0 (``.glb``): rest mesh, PCA morph targets, animation.

Why this shape: a ``.glb`` plays in Blender (File > Import > glTF 2.0), in three.js-based
browser viewers and in game engines without any plug-in, and morph targets are the one
kind of per-vertex animation they all support. Storing every frame's vertex positions
would be large; the vertex displacements of speech are low-rank, so a few principal
components (numpy SVD) reproduce them within a stated error, and the file holds the
components as morph targets and their per-frame weights as the animation.

Layout of the file (one scene, one node, one mesh, one animation):

- ``POSITION``: the rest mesh, metres (the template head frame in mm / 1000; glTF's +Y up
  and +Z front match the head frame's axes, so no rotation is needed); triangle indices;
  one double-sided material.
- morph targets (``mesh.extras.targetNames``): ``offset`` then ``pc01``… ``pcK``, each a
  ``POSITION`` displacement in metres. The displacement at a frame is
  ``offset + Σ_k w_k(t)·pc_k``; ``mesh.weights`` are all 0, so a viewer that does not play
  the animation shows the rest face.
- the animation ``clip``: one ``weights`` channel, LINEAR interpolation, keyed at the
  mocap frame times (seconds from the clip start) plus one final key one mocap period
  after the last frame that holds its weights, so the animation lasts
  ``n_frames × period``: the clip's duration, the same as its audio and video.
  The ``offset`` weight is 1 at every key; every weight lies in [0, 1] (each component's
  weight range is shifted and scaled into it, the shift going into ``offset``), because
  Blender clamps shape-key values to their slider range (default [0, 1]) and its
  importer widens that range from the first key only.

The writer is deterministic: JSON with sorted keys and no timestamps, every buffer view
4-byte aligned, little-endian float32 / uint16 / uint32 data.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.linalg

from corpus_tools.atomic import write_bytes_atomic
from corpus_tools.errors import CorpusError

MM_PER_M = 1000.0
GENERATOR = "corpus-tools facemap"

_FLOAT, _USHORT, _UINT = 5126, 5123, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


@dataclass(frozen=True, eq=False)
class MorphClip:
    """A displacement clip as morph targets and weights, ready for :func:`glb_bytes`.

    Attributes
    ----------
    targets_m
        Shape (n_targets, n_vertices, 3), float32, metres: ``offset`` first, then the
        scaled principal components.
    weights
        Shape (n_frames, n_targets), float32, in [0, 1]; column 0 (``offset``) is 1.
    target_names
        ``("offset", "pc01", …)``.
    n_components
        Principal components kept (n_targets - 1).
    rms_mm, max_mm
        Reconstruction error of the stored (float32) targets and weights against the
        displacements they encode: RMS and maximum over frames and vertices of the
        Euclidean error, mm.
    """

    targets_m: np.ndarray
    weights: np.ndarray
    target_names: tuple[str, ...]
    n_components: int
    rms_mm: float
    max_mm: float

    def displacements_mm(self) -> np.ndarray:
        """What a player shows at the frame times: shape (n_frames, n_vertices, 3), mm."""
        return reconstruct_mm(self.targets_m, self.weights)


def reconstruct_mm(targets_m: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Σ_k weights[:, k] · targets_m[k], in mm; shape (n_frames, n_vertices, 3)."""
    t = np.asarray(targets_m, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    out = w @ t.reshape(t.shape[0], -1)
    out *= MM_PER_M
    return out.reshape(w.shape[0], t.shape[1], 3)


def pca_morph_clip(
    displacements_mm: np.ndarray, *, max_error_mm: float = 0.1, max_components: int = 512
) -> MorphClip:
    """Compress a displacement clip into a few principal components.

    K is the smallest number of components whose reconstruction has a maximum error
    (over frames and vertices, Euclidean, mm) of at most ``max_error_mm``, but at least 1
    and at most ``max_components``; when the cap is reached the error can exceed the
    bound, and the returned ``max_mm`` says by how much. Measured marker noise is full
    rank, so a sub-millimetre bound on the maximum takes most of a clip's frames as
    components (K = n_frames - 1 reproduces any clip up to float32 rounding): the file
    then holds about K × n_vertices × 12 bytes of targets, the size of the per-frame
    positions, and every frame within the bound.

    Parameters
    ----------
    displacements_mm
        Shape (n_frames, n_vertices, 3), finite, mm.
    """
    d = np.asarray(displacements_mm, dtype=np.float64)
    if d.ndim != 3 or d.shape[2] != 3 or d.shape[0] < 1:
        raise CorpusError(f"displacements must be (n_frames, n_vertices, 3), got {d.shape}")
    if not np.isfinite(d).all():
        raise CorpusError("displacements must be finite (fill gaps before compressing)")
    if max_components < 1:
        raise CorpusError(f"max_components must be at least 1, got {max_components}")
    n_frames, n_vertices, _ = d.shape
    x = d.reshape(n_frames, -1)
    mean = x.mean(axis=0)
    xc = x - mean
    u, s, vt, removed = _leading_svd(xc, max_components)
    k = _choose_rank(xc, u, s, vt, removed, max_error_mm)
    a = u[:, :k] * s[:k]  # (F, K) weights in mm units
    lo = np.minimum(a.min(axis=0), 0.0)
    hi = np.maximum(a.max(axis=0), 0.0)
    width = np.where(hi - lo > 0, hi - lo, 1.0)
    offset = mean + lo @ vt[:k]
    targets_mm = np.concatenate([offset[None, :], width[:, None] * vt[:k]])
    targets_m = (targets_mm / MM_PER_M).reshape(k + 1, n_vertices, 3).astype(np.float32)
    w = np.clip((a - lo) / width, 0.0, 1.0)
    weights = np.concatenate([np.ones((n_frames, 1)), w], axis=1).astype(np.float32)
    shown = reconstruct_mm(targets_m, weights)
    err = _euclidean_mm(np.subtract(shown, d, out=shown), overwrite=True)
    names = ("offset", *(f"pc{i + 1:02d}" for i in range(k)))
    return MorphClip(
        targets_m, weights, names, k, float(np.sqrt((err**2).mean())), float(err.max())
    )


def _euclidean_mm(diff: np.ndarray, *, overwrite: bool = False) -> np.ndarray:
    """Per-(frame, vertex) length of ``diff`` (F, V, 3) → (F, V).

    ``sqrt(x² + y² + z²)`` summed left to right, bit for bit what ``(d**2).sum(axis=2)``
    gives, without numpy's slow reduction over an axis of length 3. ``overwrite``:
    square ``diff`` in place (a temporary the caller does not need) instead of a copy.
    """
    sq = np.multiply(diff, diff, out=diff if overwrite else None)
    out = sq[:, :, 0] + sq[:, :, 1]
    out += sq[:, :, 2]
    return np.sqrt(out, out=out)


def _choose_rank(
    xc: np.ndarray,
    u: np.ndarray,
    s: np.ndarray,
    vt: np.ndarray,
    removed: np.ndarray,
    max_error_mm: float,
) -> int:
    """The smallest K whose rank-K residual has a maximum error <= ``max_error_mm``.

    Returns ``s.size`` (the cap) when no K meets the bound. The K is that of a K-by-K
    search (form every residual, check its maximum) in two cheaper steps: the K that
    an RMS lower bound refuses are skipped (:func:`_rms_first`), and from there the
    maximum is tested exactly (:func:`_first_within`).

    Parameters
    ----------
    xc
        Shape (F, 3V): the centred displacements, mm.
    u, s, vt, removed
        The leading singular triplets of ``xc`` and the energy each removes
        (:func:`_leading_svd`): (F, C), (C,), (C, 3V), (C,).
    """
    first = _rms_first(xc, u, s, vt, removed, max_error_mm)
    if first == s.size:
        return first
    return _first_within(xc, u, s, vt, max_error_mm, first)


_RMS_BLOCK = 64


def _rms_first(
    xc: np.ndarray,
    u: np.ndarray,
    s: np.ndarray,
    vt: np.ndarray,
    removed: np.ndarray,
    max_error_mm: float,
) -> int:
    """How many K (from K = 1) an RMS lower bound refuses, the cap if all.

    The maximum over (frame, vertex) of the Euclidean error is at least its RMS, and
    the residual's energy ``‖xc - A_K V_K‖²`` follows from ``‖xc‖²``,
    ``removed = diag(Aᵀ xc Vᵀ)`` and the Gram matrices of A = U·S and V: (K × K) work,
    no pass over the data per K. The energies of K <= L need only the leading L
    components, so they are formed for L = 64, 128, … until a K is let through. A K is
    refused only if that RMS, less a worst-case bound on the rounding of the sum, still
    exceeds the bound by a relative 1e-6, so every K refused here a K-by-K search
    refuses too.
    """
    n_frames, width = xc.shape
    n_vertices = width // 3
    cap = s.size
    a = u * s  # (F, C)
    total = float(np.einsum("ij,ij->", xc, xc))
    # the sum cancels: its rounding error is below n·eps·‖xc‖² (n = entries summed;
    # each term of removed and of the Gram matrices is a dot product over F or 3V),
    # which matters only for residuals at rounding level (an exactly low-rank clip)
    slack = 8.0 * xc.size * np.finfo(np.float64).eps * total
    limit = max_error_mm * (1.0 + 1e-6)
    size = min(cap, _RMS_BLOCK)
    while True:
        # energy of the rank-K residual, K = 1..size: ‖xc‖² - 2 Σ_i<K d_i + Σ_i,j<K H_ij
        al, vl = a[:, :size], vt[:size]
        h = (al.T @ al) * (vl @ vl.T)
        lower = np.tril(h, -1)
        grow = np.diag(h) + 2.0 * lower.sum(axis=1)  # what row/column K adds to Σ H
        energy = total - 2.0 * np.cumsum(removed[:size]) + np.cumsum(grow)
        rms_low = np.sqrt(np.maximum(energy - slack, 0.0) / max(n_frames * n_vertices, 1))
        refused = rms_low > limit
        if not refused.all():
            return int(np.argmin(refused))
        if size == cap:
            return cap
        size = min(cap, 2 * size)


def _first_within(
    xc: np.ndarray,
    u: np.ndarray,
    s: np.ndarray,
    vt: np.ndarray,
    max_error_mm: float,
    first: int,
) -> int:
    """The smallest K > ``first`` whose residual passes the exact maximum test.

    The test is the one a K-by-K search makes: the residual formed by subtracting
    ``outer(u_i·s_i, vt_i)`` for i < K one after the other (float64), its Euclidean
    error per (frame, vertex), and ``max <= max_error_mm``. Every entry of that
    residual depends only on its own column of operations, so the same value can be
    computed for a few entries alone, bit for bit. Two things make the search cheap:

    - witnesses: entries that failed at an earlier checked K are carried along exactly
      (O(witnesses) per K, :func:`_witnesses_pass`); a K is refused when one of them
      still exceeds the bound, which is the K-by-K search's own verdict for that K.
    - a full check only where no witness refuses: the residual is brought up to K by
      one BLAS product of the components since the last check, not bit for bit the
      sequential sum, but both differ from the exact residual by at most
      (K + 1)·u·S per entry (u the unit roundoff, S = max|xc| + Σ_i max|a_i|·max|vt_i|,
      Higham, *Accuracy and Stability of Numerical Algorithms*, 2nd ed., §3.1); errors
      farther than a margin above that from the bound are decided by the product, the
      few inside it by their exact sequential value. Violators become witnesses.

    So the K returned is the K-by-K search's, with a handful of full passes instead
    of one per K. Which violators become witnesses (the largest errors) only decides
    how soon a K is refused, never the K returned.
    """
    n_frames, width = xc.shape
    n_vertices = width // 3
    cap = s.size
    bound = max_error_mm
    a = u * s  # the same products as u[:, i] * s[i]
    eps = np.finfo(np.float64).eps
    scale = float(np.abs(xc).max()) + np.cumsum(
        np.abs(a).max(axis=0) * np.abs(vt).max(axis=1)
    )
    wf = np.empty(0, dtype=np.intp)  # witness frames
    wc = np.empty((0, 3), dtype=np.intp)  # witness columns (x, y, z of a vertex)
    wr = np.empty((0, 3))  # their sequential residual at rank ``at``
    at = 0
    residual = xc.copy()  # the product-updated residual, at rank ``done``
    done = 0
    k = first + 1
    while k <= cap:
        if wf.size:
            k, wr = _witnesses_pass(a, vt, wf, wc, wr, at, k, bound)
            at = k
            if k > cap:
                break
        residual -= a[:, done:k] @ vt[done:k]
        done = k
        err = _euclidean_mm(residual.reshape(n_frames, n_vertices, 3))
        margin = 4.0 * (k + 2) * eps * float(scale[k - 1]) + 8.0 * eps * bound
        near_f, near_v = np.nonzero(np.abs(err - bound) <= margin)
        if near_f.size:
            exact = _euclidean_rows(_sequential(xc, a, vt, near_f, near_v, k))
            err[near_f, near_v] = np.where(exact > bound, np.inf, 0.0)
        over = err > bound
        if not over.any():
            return k
        of, ov = np.nonzero(over)
        if of.size > _NEW_WITNESSES:
            top = np.argpartition(err[of, ov], -_NEW_WITNESSES)[-_NEW_WITNESSES:]
            of, ov = of[top], ov[top]
        wf = np.concatenate([wf, of])
        wc = np.concatenate([wc, 3 * ov[:, None] + np.arange(3)])
        wr = np.concatenate([wr, _sequential(xc, a, vt, of, ov, k)])
        at = k
        k += 1
    return cap


_NEW_WITNESSES = 256
_WITNESS_BLOCK = 32


def _witnesses_pass(
    a: np.ndarray,
    vt: np.ndarray,
    wf: np.ndarray,
    wc: np.ndarray,
    wr: np.ndarray,
    at: int,
    k: int,
    bound: float,
) -> tuple[int, np.ndarray]:
    """The smallest rank K >= ``k`` at which no witness exceeds ``bound``, and the
    witnesses' sequential residual at that rank.

    ``wr`` is their residual at rank ``at`` (< ``k``). The residuals at the following
    ranks are the running differences ``wr - p_at - p_at+1 - …`` (each product
    ``p_i = a[wf, i]·vt[i, wc]`` and each difference rounded once, in that order:
    ``np.subtract.accumulate``), formed a block of ranks at a time. Returns
    (cap + 1, residual at the cap) when every rank up to the cap is refused.
    """
    cap = vt.shape[0]
    start = at
    while start < cap:
        stop = min(cap, max(start + _WITNESS_BLOCK, k))
        steps = a[wf, start:stop].T[:, :, None] * vt[start:stop][:, wc]  # (n, w, 3)
        run = np.subtract.accumulate(np.concatenate([wr[None], steps]), axis=0)
        ranks = np.arange(start + 1, stop + 1)
        sq = run[1:] * run[1:]
        err = sq[..., 0] + sq[..., 1]
        err += sq[..., 2]
        np.sqrt(err, out=err)
        ok = np.flatnonzero((ranks >= k) & ~(err > bound).any(axis=1))
        if ok.size:
            return int(ranks[ok[0]]), run[ok[0] + 1]
        wr, start = run[-1], stop
    return cap + 1, wr


def _sequential(
    xc: np.ndarray,
    a: np.ndarray,
    vt: np.ndarray,
    frames: np.ndarray,
    vertices: np.ndarray,
    k: int,
) -> np.ndarray:
    """The rank-``k`` residual at (frame, vertex) pairs, as the K-by-K search forms it.

    ``xc - outer(a_0, vt_0) - outer(a_1, vt_1) - …`` in that order, each product and
    difference rounded once, for the chosen entries only: shape (n, 3), mm.
    """
    cols = 3 * vertices[:, None] + np.arange(3)
    r = xc[frames[:, None], cols]
    if k == 0:
        return r
    chunk = max(1, _SEQUENTIAL_ENTRIES // k)  # entries at a time: bounded memory
    for lo in range(0, frames.size, chunk):
        f, c = frames[lo : lo + chunk], cols[lo : lo + chunk]
        steps = a[f, :k].T[:, :, None] * vt[:k][:, c]  # (k, n, 3)
        run = np.subtract.accumulate(np.concatenate([r[None, lo : lo + chunk], steps]))
        r[lo : lo + chunk] = run[-1]
    return r


_SEQUENTIAL_ENTRIES = 1 << 16


def _euclidean_rows(r: np.ndarray) -> np.ndarray:
    """Length of each row of ``r`` (n, 3), the same operations as :func:`_euclidean_mm`."""
    sq = r * r
    out = sq[:, 0] + sq[:, 1]
    out += sq[:, 2]
    return np.sqrt(out, out=out)


def _leading_svd(
    xc: np.ndarray, k: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The ``k`` leading singular triplets of ``xc`` (n, m), largest first.

    Through the eigenvectors of the smaller Gram matrix (n × n or m × m), which costs a
    fraction of a full SVD for the few components kept; the squared conditioning does
    not matter here because only components well above the noise are kept, and the
    reconstruction error is measured afterwards on the stored data anyway.

    Returns ``u`` (n, k), ``s`` (k,), ``vt`` (k, m) and ``removed`` (k,):
    ``removed[c] = Σ_f a_fc (xc vtᵀ)_fc`` with ``a = u·s``, the energy each component
    takes out of ``xc`` (what :func:`_rms_first` needs), from the product that made
    ``vt`` or ``u`` (no second pass over ``xc``).
    """
    n, m = xc.shape
    k = min(k, n, m)
    small_side = n <= m
    gram = xc @ xc.T if small_side else xc.T @ xc
    size = gram.shape[0]
    evals, evecs = scipy.linalg.eigh(
        gram, subset_by_index=[size - k, size - 1], overwrite_a=True, check_finite=False
    )
    order = np.argsort(evals)[::-1]
    evals, evecs = evals[order], evecs[:, order]
    s = np.sqrt(np.maximum(evals, 0.0))
    safe = np.where(s > 0, s, 1.0)
    if small_side:
        u = evecs
        xtu = xc.T @ u  # (m, k): column c is xcᵀ u_c
        vt = (xtu / safe).T
    else:
        vt = evecs.T
        xv = xc @ evecs  # (n, k): column c is xc v_c
        u = xv / safe
    # deterministic signs: the largest entry of each right vector is positive
    flip = np.sign(vt[np.arange(k), np.argmax(np.abs(vt), axis=1)])
    flip[flip == 0] = 1.0
    u, vt = u * flip, vt * flip[:, None]
    # removed[c] = a_cᵀ xc v_c: as (s_c·flip_c)·((xcᵀ u_c)ᵀ v_c) or a_cᵀ (xc v_c·flip_c),
    # the same sum of products in another order (flip_c = ±1 is exact)
    if small_side:
        removed = s * flip * np.einsum("jc,jc->c", xtu, vt.T)
    else:
        removed = np.einsum("fc,fc->c", u * s, xv * flip)
    return u, s, vt, removed


def glb_bytes(
    rest_m: np.ndarray,
    triangles: np.ndarray,
    clip: MorphClip,
    times_s: np.ndarray,
    *,
    period_s: float,
    name: str = "face",
    extras: dict[str, object] | None = None,
) -> bytes:
    """Assemble the ``.glb`` (see the module doc).

    Parameters
    ----------
    rest_m
        Shape (n_vertices, 3), metres.
    triangles
        Shape (n_triangles, 3), vertex indices, counter-clockwise seen from the front.
    clip
        From :func:`pca_morph_clip`; its frames are keyed at ``times_s``.
    times_s
        Shape (n_frames,), increasing, seconds from the clip start.
    period_s
        The mocap period; the last frame is held for one period (the final key).
    name
        Node, mesh and animation name prefix (the utterance id).
    extras
        JSON-serialisable facts stored in ``asset.extras`` (errors, source, units).
    """
    rest = np.ascontiguousarray(rest_m, dtype=np.float32)
    tri = np.asarray(triangles)
    times = np.asarray(times_s, dtype=np.float64)
    n_frames, n_targets = clip.weights.shape
    if times.shape != (n_frames,) or n_frames < 1:
        raise CorpusError(f"need one time per frame ({n_frames}), got {times.shape}")
    if n_frames > 1 and not (np.diff(times) > 0).all():
        raise CorpusError("frame times must increase")
    key_times = np.append(times, times[-1] + period_s).astype(np.float32)
    if not (np.diff(key_times) > 0).all():
        raise CorpusError("frame times are too close for float32 keys")
    key_weights = np.vstack([clip.weights, clip.weights[-1:]]).astype(np.float32)

    blob = bytearray()
    views: list[dict] = []
    accessors: list[dict] = []

    def add(
        data: np.ndarray,
        *,
        kind: str,
        ctype: int,
        target: int | None,
        minmax: bool,
        bounds: tuple[list[float], list[float]] | None = None,
    ):
        while len(blob) % 4:
            blob.append(0)
        raw = data.tobytes()
        view = {"buffer": 0, "byteOffset": len(blob), "byteLength": len(raw)}
        if target is not None:
            view["target"] = target
        blob.extend(raw)
        views.append(view)
        acc: dict[str, object] = {
            "bufferView": len(views) - 1,
            "componentType": ctype,
            "count": int(data.shape[0]),
            "type": kind,
        }
        if bounds is not None:
            acc["min"], acc["max"] = bounds
        elif minmax:
            acc["min"], acc["max"] = _column_bounds(data)
        accessors.append(acc)
        return len(accessors) - 1

    if rest.shape[0] < 65536:
        idx = np.ascontiguousarray(tri.reshape(-1), dtype="<u2")
        idx_type = _USHORT
    else:
        idx = np.ascontiguousarray(tri.reshape(-1), dtype="<u4")
        idx_type = _UINT
    i_idx = add(
        idx, kind="SCALAR", ctype=idx_type, target=_ELEMENT_ARRAY_BUFFER, minmax=False
    )
    i_pos = add(rest, kind="VEC3", ctype=_FLOAT, target=_ARRAY_BUFFER, minmax=True)
    targets = np.ascontiguousarray(clip.targets_m, dtype="<f4")
    i_targets = [
        add(t, kind="VEC3", ctype=_FLOAT, target=_ARRAY_BUFFER, minmax=True, bounds=b)
        for t, b in zip(targets, _target_bounds(targets), strict=True)
    ]
    i_time = add(key_times, kind="SCALAR", ctype=_FLOAT, target=None, minmax=True)
    i_w = add(
        np.ascontiguousarray(key_weights.reshape(-1), dtype="<f4"),
        kind="SCALAR",
        ctype=_FLOAT,
        target=None,
        minmax=False,
    )
    while len(blob) % 4:
        blob.append(0)

    asset: dict[str, object] = {"version": "2.0", "generator": GENERATOR}
    if extras:
        asset["extras"] = extras
    doc = {
        "asset": asset,
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": name}],
        "meshes": [
            {
                "name": name,
                "primitives": [
                    {
                        "attributes": {"POSITION": i_pos},
                        "indices": i_idx,
                        "material": 0,
                        "mode": 4,
                        "targets": [{"POSITION": i} for i in i_targets],
                    }
                ],
                "weights": [0.0] * n_targets,
                "extras": {"targetNames": list(clip.target_names)},
            }
        ],
        "materials": [
            {
                "name": "skin",
                "doubleSided": True,
                "pbrMetallicRoughness": {
                    "baseColorFactor": [0.85, 0.68, 0.58, 1.0],
                    "metallicFactor": 0.0,
                    "roughnessFactor": 0.7,
                },
            }
        ],
        "animations": [
            {
                "name": "clip",
                "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}],
                "samplers": [{"input": i_time, "output": i_w, "interpolation": "LINEAR"}],
            }
        ],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(blob)}],
    }
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False)
    js = text.encode("utf-8")
    js += b" " * (-len(js) % 4)
    total = 12 + 8 + len(js) + 8 + len(blob)
    out = bytearray(struct.pack("<4sII", b"glTF", 2, total))
    out += struct.pack("<I4s", len(js), b"JSON") + js
    out += struct.pack("<I4s", len(blob), b"BIN\x00") + bytes(blob)
    return bytes(out)


def _column_bounds(data: np.ndarray) -> tuple[list[float], list[float]]:
    """An accessor's ``min`` and ``max``: per component, over its elements."""
    flat = data.reshape(data.shape[0], -1)
    return flat.min(axis=0).tolist(), flat.max(axis=0).tolist()


def _target_bounds(targets: np.ndarray) -> list[tuple[list[float], list[float]]]:
    """:func:`_column_bounds` of every morph target (T, V, 3), in one pass.

    The minimum of finite numbers is one value whatever the order they are compared
    in, except a zero, which may come out as +0 or -0 depending on that order; a
    target with a zero bound is therefore done on its own, as :func:`_column_bounds`
    does it, so the JSON is the same to the sign of zero.
    """
    by_axis = np.ascontiguousarray(targets.transpose(0, 2, 1))  # (T, 3, V): fast rows
    lo, hi = by_axis.min(axis=2), by_axis.max(axis=2)
    zero = ((lo == 0) | (hi == 0)).any(axis=1)
    out = list(zip(lo.tolist(), hi.tolist(), strict=True))
    for i in np.flatnonzero(zero):
        out[i] = _column_bounds(targets[i])
    return out


def write_glb(path: str | Path, data: bytes) -> None:
    """Write ``.glb`` bytes atomically."""
    write_bytes_atomic(path, data)


@dataclass(frozen=True, eq=False)
class LoadedClip:
    """What :func:`load_glb_clip` reads back (for checks and for users)."""

    rest_m: np.ndarray
    triangles: np.ndarray
    targets_m: np.ndarray
    target_names: tuple[str, ...]
    key_times_s: np.ndarray
    key_weights: np.ndarray
    interpolation: str

    @property
    def duration_s(self) -> float:
        """Animation length: the last key time (its accessor's max), s."""
        return float(self.key_times_s.max())


def load_glb_clip(path: str | Path) -> LoadedClip:
    """Load a face ``.glb`` with pygltflib and decode its mesh, targets and animation.

    Independent of the writer above (pygltflib parses the container and JSON; the
    accessors are decoded from their declared types), so it doubles as a check.
    """
    import pygltflib

    path = Path(path)
    try:
        gltf = pygltflib.GLTF2().load_binary(str(path))
    except Exception as exc:  # pygltflib raises a variety of errors for bad files
        raise CorpusError(f"cannot load as glTF binary ({exc})", path=path) from None
    blob = gltf.binary_blob()

    def read(index: int) -> np.ndarray:
        acc = gltf.accessors[index]
        view = gltf.bufferViews[acc.bufferView]
        dtype = {_FLOAT: "<f4", _USHORT: "<u2", _UINT: "<u4", 5121: "u1"}[acc.componentType]
        width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[acc.type]
        start = (view.byteOffset or 0) + (acc.byteOffset or 0)
        arr = np.frombuffer(blob, dtype=dtype, count=acc.count * width, offset=start)
        return arr.reshape(acc.count, width) if width > 1 else arr

    try:
        prim = gltf.meshes[0].primitives[0]
        rest = read(prim.attributes.POSITION)
        tri = read(prim.indices).reshape(-1, 3).astype(np.int64)
        targets = np.stack([read(t["POSITION"]) for t in prim.targets])
        names = tuple((gltf.meshes[0].extras or {}).get("targetNames", ()))
        animation = gltf.animations[0]
        sampler = animation.samplers[animation.channels[0].sampler]
        times = read(sampler.input)
        weights = read(sampler.output).reshape(times.size, -1)
    except (IndexError, KeyError, TypeError, ValueError, AttributeError) as exc:
        raise CorpusError(
            f"not a face clip (one mesh with morph targets and a weights animation): {exc}",
            path=path,
        ) from None
    return LoadedClip(rest, tri, targets, names, times, weights, sampler.interpolation)
